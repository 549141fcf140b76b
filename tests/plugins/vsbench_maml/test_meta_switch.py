"""meta_switch: registration, a smoke-size fit of each recipe, its policy in closed loop, one
encoder pass per step, the classifier picking the head, bias calibration, foreign artifacts,
bad fit settings."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vsbench.api import MODE_LSD, MODE_SSD, Observation, get_profile, inverse_label
from vsbench.errors import UsageError

SIZE = 32
ENCODER = "ours_mamltiny"
TINY = {"meta_steps": 2, "batch_size": 4, "head_epochs": 1}


def _method(name: str):  # noqa: ANN202
    from vsbench import plugins

    return plugins.get("method", name).obj()


def _fit(data: dict[str, Path], out: Path, recipe: str, **settings: object) -> Path:
    from vsbench import recipes

    fit, _ = recipes.resolve(type(_method("meta_switch")), recipe, {**TINY, **settings})
    return _method("meta_switch").fit(
        data, out, encoder=ENCODER, profile=get_profile("smoke"), seed=0, **fit
    )


@pytest.fixture(scope="module")
def artifacts(
    data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, Path]]:
    root = tmp_path_factory.mktemp("meta")
    yield {recipe: _fit(data, root / recipe, recipe) for recipe in ("vsbench", "paper")}


def test_registered_listed_and_plugin_import_is_light() -> None:
    from vsbench import plugins

    assert "meta_switch" in plugins.registries()["method"].names()
    listing = subprocess.run(
        [sys.executable, "-c", "from vsbench.cli import main; main()", "plugins", "list"]
        + ["--kind", "method", "--json"],
        capture_output=True,
        text=True,
    )
    rows = json.loads(listing.stdout)["entries"]
    assert {"name": "meta_switch", "plugin": "maml"}.items() <= next(
        row for row in rows if row["name"] == "meta_switch"
    ).items()
    code = "import sys, vsbench_maml; print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "False"


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("recipe", ["vsbench", "paper"])
def test_fit_writes_one_network_with_three_heads(recipe: str, artifacts: dict[str, Path]) -> None:
    artifact = artifacts[recipe]
    contents = json.loads((artifact / "method.json").read_text())
    assert contents == {"method": "meta_switch", "encoder": ENCODER, "networks": ["meta"]}
    best = json.loads((artifact / "meta" / "best.json").read_text())
    assert best["image_size"] == SIZE
    assert {name: spec["head"] for name, spec in best["heads"].items()} == {
        "mode": "classifier",
        "lsd": "pose",
        "ssd": "pose",
    }
    record = json.loads((artifact / "meta" / "meta.json").read_text())
    assert record["settings"]["first_order"] is (recipe == "vsbench")
    assert record["settings"]["meta_steps"] == 2
    # Two meta steps logged, each with the weighted objective and every task's sᵢ; Adam moved
    # every sᵢ away from its start.
    steps = [
        row for row in _csv(artifact / "meta" / "logs" / "meta" / "metrics.csv") if row.get("s_lsd")
    ]
    assert len(steps) == 2 and all(row["meta_loss"] for row in steps)
    for task in ("lsd", "ssd", "mode"):
        assert record["learned_s"][task] != pytest.approx(record["initial_s"][task], abs=1e-7)
        finetune = _csv(artifact / "meta" / "logs" / f"finetune_{task}" / "metrics.csv")
        assert any(row.get(f"finetune_loss_{task}") for row in finetune)


def test_balanced_initial_s_is_the_log_of_an_untrained_tasks_loss(
    artifacts: dict[str, Path],
) -> None:
    record = json.loads((artifacts["paper"] / "meta" / "meta.json").read_text())
    assert record["initial_s"]["mode"] == pytest.approx(math.log(math.log(2)))
    # SSD offsets are smaller than LSD ones, so is an untrained SSD head's loss.
    assert record["initial_s"]["ssd"] < record["initial_s"]["lsd"] < 0


def test_policy_servos_in_closed_loop(artifacts: dict[str, Path]) -> None:
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.runner import servo

    run = servo(
        method="meta_switch",
        checkpoint=artifacts["vsbench"],
        scenario="proximal",
        episodes=2,
        settings=ServoSettings(steps=3),
    )
    assert run.scene["size"] == SIZE
    for episode in run.episodes:
        assert not episode.diverged, episode.diverged_reason
        assert episode.steps_run == 3 and len(episode.pe) == 4
        assert all(np.isfinite(episode.velocity)) and min(episode.velocity) > 0
        assert episode.pe[1] != episode.pe[0]
        assert set(episode.mode) <= {MODE_LSD, MODE_SSD}


class ForcedLogits:
    """A stand-in classifier head: SSD for the rows where ``ssd[row % len(ssd)]``, else LSD
    (the rows of a both-orders batch repeat the pattern)."""

    def __init__(self, ssd: list[bool]) -> None:
        self.ssd = list(ssd)

    def __call__(self, features):  # noqa: ANN001, ANN204
        import torch

        pattern = torch.tensor([self.ssd[i % len(self.ssd)] for i in range(len(features))])
        logits = torch.zeros(len(features), 2, dtype=features.dtype)
        logits[:, MODE_SSD] = torch.where(pattern, 5.0, -5.0).to(features.dtype)
        return logits


def _policy(artifact: Path, forced: list[bool] | None = None, **options: object):  # noqa: ANN202
    from torch import nn

    policy = _method("meta_switch").policy(artifact, precision="32-true", **options)
    if forced is not None:

        class Head(nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.forced = ForcedLogits(forced)

            def forward(self, features):  # noqa: ANN001, ANN202
                return self.forced(features)

        policy.model.heads["mode"] = Head()
    return policy


def _images(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(n, SIZE, SIZE, 3), dtype=np.uint8)


def _full_forward(policy, current: np.ndarray, reference: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
    """Every head's answer from a plain full forward of the policy's model."""
    import torch

    from vsbench.api import images_to_input

    with torch.no_grad():
        out = policy.model(
            images_to_input(torch.from_numpy(current)), images_to_input(torch.from_numpy(reference))
        )
    return {name: value.double().numpy() for name, value in out.items()}


ACTIVE = np.array([2, 0, 3])  # a subset, out of order, of four episodes started


def _step(policy, references: np.ndarray, current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    obs = Observation(current, references[ACTIVE], ACTIVE, np.zeros(3), 0, np.zeros((3, 6)))
    estimate = policy.estimate(obs)
    return np.asarray(estimate.pose), np.asarray(estimate.mode)


@pytest.mark.parametrize("symmetric", [False, True])
def test_one_encoder_pass_per_order_and_step(symmetric: bool, artifacts: dict[str, Path]) -> None:
    policy = _policy(artifacts["vsbench"], symmetric=symmetric, calibrate_bias=True)
    calls: dict[str, list[int]] = {"stem": [], "trunk": []}
    for part in calls:
        module = getattr(policy.model.encoder, part)
        module.register_forward_hook(lambda m, i, o, part=part: calls[part].append(len(o)))
    references = _images(0, 4)
    policy.start(references)
    # Once per batch of episodes: the references encoded, then the (I*, I*) pass of the bias.
    assert calls["stem"] == [4, 4] and calls["trunk"] == [4]
    for values in calls.values():
        values.clear()
    for step in range(2):
        _step(policy, references, _images(10 + step, 3))
    # Per step: the stem on the 3 current images (references reused), the trunk once on the
    # pairs, or on one batch of both orders with the symmetric estimate.
    assert calls["stem"] == [3, 3]
    assert calls["trunk"] == ([6, 6] if symmetric else [3, 3])


@pytest.mark.parametrize("calibrate_bias", [False, True])
@pytest.mark.parametrize("symmetric", [False, True])
def test_the_classifier_picks_the_head_and_its_bias_is_subtracted(
    calibrate_bias: bool, symmetric: bool, artifacts: dict[str, Path]
) -> None:
    forced = [True, False, True]  # per active row: SSD, LSD, SSD
    policy = _policy(
        artifacts["vsbench"], forced, calibrate_bias=calibrate_bias, symmetric=symmetric
    )
    references, current = _images(1, 4), _images(2, 3)
    policy.start(references)
    pose, mode = _step(policy, references, current)
    assert mode.tolist() == [MODE_SSD, MODE_LSD, MODE_SSD]

    reference = references[ACTIVE]
    direct = _full_forward(policy, current, reference)
    swapped = _full_forward(policy, reference, current)
    goal = _full_forward(policy, reference, reference)
    assert np.abs(direct["lsd"] - direct["ssd"]).max() > 1e-3  # the heads answer differently
    for row, head in enumerate(["ssd", "lsd", "ssd"]):
        bias = goal[head][row] if calibrate_bias else 0.0
        want = direct[head][row] - bias
        if symmetric:
            want = 0.5 * (want + inverse_label(swapped[head][row] - bias))
        np.testing.assert_allclose(pose[row], want, rtol=1e-5, atol=1e-6)
    if calibrate_bias and not symmetric:
        assert np.abs(goal["ssd"]).max() > 1e-4  # so the subtraction changed the answer


@pytest.mark.parametrize("latch", [False, True])
def test_latch_keeps_an_episode_on_ssd(latch: bool, artifacts: dict[str, Path]) -> None:
    policy = _policy(artifacts["vsbench"], [False, True, False], latch=latch)
    references = _images(3, 4)
    policy.start(references)
    assert _step(policy, references, _images(4, 3))[1].tolist() == [MODE_LSD, MODE_SSD, MODE_LSD]
    policy.model.heads["mode"].forced.ssd = [False, False, False]
    second = _step(policy, references, _images(5, 3))[1].tolist()
    assert second == ([MODE_LSD, MODE_SSD, MODE_LSD] if latch else [MODE_LSD] * 3)
    policy.start(references)  # a new batch of episodes starts unlatched
    assert _step(policy, references, _images(6, 3))[1].tolist() == [MODE_LSD] * 3


def test_foreign_artifacts_are_refused(artifacts: dict[str, Path], tmp_path: Path) -> None:
    foreign = _method("cnn_switch").write_artifact(tmp_path / "cnn", {"networks": []})
    with pytest.raises(UsageError, match="trained for method 'cnn_switch', not 'meta_switch'"):
        _method("meta_switch").policy(foreign)
    with pytest.raises(UsageError, match="trained for method 'meta_switch', not 'cnn_switch'"):
        _method("cnn_switch").policy(artifacts["vsbench"])
    with pytest.raises(UsageError, match="is not a meta_switch artifact"):
        _method("meta_switch").policy(artifacts["vsbench"] / "meta")
    with pytest.raises(UsageError, match="needs --checkpoint"):
        _method("meta_switch").policy(None)


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [
        ("alpha", 0.0, "alpha (the inner step size) must be > 0, got 0.0"),
        ("alpha", -0.1, "alpha (the inner step size) must be > 0, got -0.1"),
        ("alpha", float("nan"), "alpha (the inner step size) must be > 0, got nan"),
        ("inner_steps", 0, "inner_steps must be an integer >= 1, got 0"),
        ("meta_steps", 0, "meta_steps must be an integer >= 1, got 0"),
        ("initial_s", "ones", "unknown initial_s 'ones'"),
        ("loss", "auto", "loss 'auto' has learned weights"),
    ],
)
def test_a_bad_fit_setting_is_a_one_line_error(
    setting: str, value: object, message: str, data: dict[str, Path], tmp_path: Path
) -> None:
    with pytest.raises(UsageError) as caught:
        _fit(data, tmp_path / "bad", "vsbench", **{setting: value})
    assert message in str(caught.value) and "\n" not in str(caught.value)
    assert not (tmp_path / "bad").exists()  # refused before anything was written


def test_head_finetuning_moves_only_the_heads(data: dict[str, Path], tmp_path: Path) -> None:
    """The same seeded meta-training with and without the fine-tuning stage: the encoder
    (weights and BatchNorm statistics) comes out the same, every head differs."""
    from safetensors.torch import load_file

    def weights(head_epochs: int) -> dict:
        artifact = _fit(data, tmp_path / str(head_epochs), "vsbench", head_epochs=head_epochs)
        return load_file(str(artifact / "meta" / "best.safetensors"))

    before, after = weights(0), weights(1)
    encoder = [name for name in before if name.startswith("encoder.")]
    assert any("running_mean" in name for name in encoder)
    for name in encoder:
        assert before[name].equal(after[name]), name
    for head in ("mode", "lsd", "ssd"):
        names = [name for name in before if name.startswith(f"heads.{head}.")]
        assert any(not before[name].equal(after[name]) for name in names), head


def test_warm_start_reuses_lsd_onlys_regressor_and_starts_from_it(
    data: dict[str, Path], tmp_path: Path
) -> None:
    """lsd_only fits first; meta_switch with ``warm_start_epochs`` equal to its ``epochs`` then
    trains no regressor of its own (the shared networks folder gains nothing), starts from that
    one (with no meta steps to move them, its encoder and both pose heads are lsd_only's), and
    keeps nothing but the meta network in its artifact."""
    from safetensors.torch import load_file

    from vsbench import plugins, recipes
    from vsbench.api import vsbench_home
    from vsbench.plans import training_signatures
    from vsbench.training.shared import recording

    profile = get_profile("smoke")
    lsd_fit, _ = recipes.resolve(type(_method("lsd_only")), "vsbench", {"epochs": 1})
    with recording() as lsd_used:
        lsd_only = _method("lsd_only").fit(
            data, tmp_path / "lsd_only", encoder=ENCODER, profile=profile, seed=0, **lsd_fit
        )
    networks = sorted((vsbench_home() / "networks").iterdir())
    settings = {"warm_start_epochs": 1, "head_epochs": 0, "alpha": 1e-12, "lr": 1e-12}
    with recording() as meta_used:
        artifact = _fit(data, tmp_path / "meta", "vsbench", weight_decay=0.0, **settings)
    assert sorted((vsbench_home() / "networks").iterdir()) == networks
    assert meta_used == lsd_used
    # The run's estimate prices the plans: the warm start is lsd_only's training, shared.
    meta_fit, _ = recipes.resolve(
        type(_method("meta_switch")), "vsbench", {**TINY, **settings, "weight_decay": 0.0}
    )

    def planned(method: str, fit: dict) -> dict[str, str]:
        plan = plugins.training_plan(method)(fit, profile=profile, seed=0)
        return training_signatures(plan, {"lsd": "L", "ssd": "S"}, ENCODER)

    assert list(planned("meta_switch", meta_fit).values()) == list(
        planned("lsd_only", lsd_fit).values()
    )
    assert sorted(p.name for p in artifact.iterdir()) == ["meta", "method.json"]

    source = load_file(str(lsd_only / "lsd" / "best.safetensors"))
    started = load_file(str(artifact / "meta" / "best.safetensors"))
    for name, value in source.items():
        if name.startswith("encoder.") and "running" not in name and "num_batches" not in name:
            assert np.allclose(started[name].numpy(), value.numpy(), atol=1e-6), name
        if name.startswith("heads.pose."):
            for head in ("lsd", "ssd"):
                twin = name.replace("heads.pose.", f"heads.{head}.")
                assert np.allclose(started[twin].numpy(), value.numpy(), atol=1e-6), twin
    record = json.loads((artifact / "meta" / "meta.json").read_text())
    assert record["warm_start"]["settings"]["epochs"] == 1
    # Without a learning rate given, a warm start meta-trains at the schedule's fine-tune rate.
    assert _fit_lr(data, tmp_path / "default_lr") == profile.training.finetune_lr


def _fit_lr(data: dict[str, Path], out: Path) -> float:
    artifact = _fit(data, out, "vsbench", warm_start_epochs=1, head_epochs=0)
    return json.loads((artifact / "meta" / "meta.json").read_text())["settings"]["lr"]


def test_a_bad_warm_start_is_a_one_line_error(data: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(UsageError) as caught:
        _fit(data, tmp_path / "bad", "vsbench", warm_start_epochs=-1)
    assert "warm_start_epochs must be an integer >= 1 (or 0: none), got -1" in str(caught.value)
    assert not (tmp_path / "bad").exists()


def test_gradient_initial_s_is_the_log_of_each_tasks_encoder_gradient_norm(
    artifacts: dict[str, Path],
) -> None:
    """The vsbench recipe starts each sᵢ at the log of its task's gradient norm on the encoder,
    so each weighted gradient starts at norm 1; the norms are those of the first meta batch."""
    record = json.loads((artifacts["vsbench"] / "meta" / "meta.json").read_text())
    norms = record["initial_gradient_norms"]
    assert set(norms) == {"lsd", "ssd", "mode"}
    assert all(value > 0 for value in norms.values())
    for task, value in norms.items():
        assert record["initial_s"][task] == pytest.approx(math.log(value))
    assert len({round(v, 6) for v in norms.values()}) == 3  # measured per task, not one value


def test_measuring_gradient_norms_leaves_no_trace(data: dict[str, Path]) -> None:
    """Same norms twice in a row (the BatchNorm statistics were put back), and the same
    running statistics as before the measurement."""
    import torch
    from vsbench_maml import training

    from vsbench.api import collate_pairs, create_model, load_dataset

    torch.manual_seed(0)
    model = create_model(ENCODER, training.HEADS, pretrained=False)
    lsd, ssd = load_dataset(data["lsd"]), load_dataset(data["ssd"])
    support = {
        "lsd": collate_pairs([lsd[i] for i in range(4)]),
        "ssd": collate_pairs([ssd[i] for i in range(4)]),
        "mode": collate_pairs([lsd[i] for i in range(2)] + [ssd[i] for i in range(2)]),
    }
    batches = {task: (batch, batch) for task, batch in support.items()}
    losses = {task: training.PoseLoss("mse") for task in training.POSE_TASKS}
    losses["mode"] = training.domain_loss
    splits = {task: training._pose_split for task in training.POSE_TASKS}
    splits["mode"] = training._domain_split
    before = {name: b.clone() for name, b in model.named_buffers()}
    first = training.encoder_gradient_norms(model, losses, splits, batches)
    second = training.encoder_gradient_norms(model, losses, splits, batches)
    assert first == second
    for name, buffer in model.named_buffers():
        assert buffer.equal(before[name]), name
