"""The switching methods: registration, each recipe's artifact, each policy in closed loop,
checkpoints that do not match, the vanilla switch threshold."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vsbench.api import MODE_LSD, MODE_SSD, NO_MODE, get_profile, weights_bytes
from vsbench.errors import UsageError
from vsbench.servo.control import ServoSettings

SIZE = 32
ENCODER = "ours_tiny"
FAST = {"epochs": 1, "finetune_epochs": 0, "batch_size": 8}
NETWORKS = {
    "lsd_only": ["lsd"],
    "comb": ["comb"],
    "vanilla_switch": ["lsd", "ssd"],
    "cnn_switch": ["lsd", "ssd", "classifier"],
    "implicit_switch": ["joint"],
}


def _method(name: str):  # noqa: ANN202
    from vsbench import plugins

    return plugins.get("method", name).obj()


@pytest.fixture(scope="module")
def artifacts(
    data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, Path]]:
    root = tmp_path_factory.mktemp("artifacts")
    yield {
        name: _method(name).fit(
            data, root / name, encoder=ENCODER, profile=get_profile("smoke"), seed=0, **FAST
        )
        for name in NETWORKS
    }


def test_registered_and_plugin_import_is_light() -> None:
    from vsbench import plugins

    assert set(NETWORKS) <= set(plugins.registries()["method"].names())
    code = "import sys, vsbench_methods; print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "False"


@pytest.mark.parametrize("name", list(NETWORKS))
def test_fit_writes_its_networks_and_method_json(name: str, artifacts: dict[str, Path]) -> None:
    artifact = artifacts[name]
    contents = json.loads((artifact / "method.json").read_text())
    assert contents["method"] == name and contents["networks"] == NETWORKS[name]
    for network in NETWORKS[name]:
        meta = json.loads((artifact / network / "best.json").read_text())
        assert meta["encoder"] == ENCODER and meta["image_size"] == SIZE
    assert weights_bytes(artifact) > 0


def test_heads_of_the_classifier_networks(artifacts: dict[str, Path]) -> None:
    joint = json.loads((artifacts["implicit_switch"] / "joint" / "best.json").read_text())
    assert set(joint["heads"]) == {"pose", "mode"}
    assert joint["heads"]["mode"]["head"] == "classifier"
    classifier = json.loads((artifacts["cnn_switch"] / "classifier" / "best.json").read_text())
    assert set(classifier["heads"]) == {"mode"}
    # Vanilla-switch holds two networks, implicit-switch one with a 2-way head beside it.
    sizes = {name: weights_bytes(path) for name, path in artifacts.items()}
    assert sizes["vanilla_switch"] == pytest.approx(2 * sizes["lsd_only"], rel=0.01)
    assert sizes["implicit_switch"] > sizes["comb"]


@pytest.mark.parametrize("name", list(NETWORKS))
def test_policy_servos_in_closed_loop(name: str, artifacts: dict[str, Path]) -> None:
    from vsbench.servo.runner import servo

    run = servo(
        method=name,
        checkpoint=artifacts[name],
        scenario="proximal",
        episodes=2,
        settings=ServoSettings(steps=3),
    )
    assert run.scene["size"] == SIZE  # the size the networks were trained at
    for episode in run.episodes:
        assert episode.steps_run == 3 or episode.diverged
        assert len(episode.mode) == len(episode.photometric) >= 1
        allowed = {NO_MODE} if name in ("lsd_only", "comb") else {MODE_LSD, MODE_SSD}
        assert set(episode.mode) <= allowed


def test_a_checkpoint_of_another_method_is_refused(artifacts: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="was trained for method 'comb', not 'lsd_only'"):
        _method("lsd_only").policy(artifacts["comb"])
    with pytest.raises(UsageError, match="is not a cnn_switch artifact"):
        _method("cnn_switch").policy(artifacts["lsd_only"] / "lsd")
    with pytest.raises(UsageError, match="needs --checkpoint"):
        _method("comb").policy(None)


def test_cli_refuses_a_mismatched_checkpoint_with_exit_2(
    artifacts: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.cli import Parser
    from vsbench.commands.servo import add_commands
    from vsbench.errors import VsbenchError

    parser = Parser(prog="vsbench")
    add_commands(parser.add_subparsers(dest="command", required=True))
    argv = ["servo", "--method", "vanilla_switch", "--checkpoint", str(artifacts["comb"])]
    args = parser.parse_args([*argv, "--episodes", "1", "--steps", "1"])
    with pytest.raises(VsbenchError) as caught:
        args.handler(args)
    assert caught.value.exit_code == 2
    assert "trained for method 'comb', not 'vanilla_switch'" in str(caught.value)


def test_vanilla_switch_switches_below_the_threshold_and_latches(
    artifacts: dict[str, Path],
) -> None:
    from vsbench.api import Observation

    policy = _method("vanilla_switch").policy(artifacts["vanilla_switch"], threshold=0.01)
    images = np.zeros((3, SIZE, SIZE, 3), dtype=np.uint8)
    policy.start(images)

    def step(photometric: list[float]) -> list[int]:
        observation = Observation(
            images, images, np.arange(3), np.asarray(photometric), 0, np.zeros((3, 6))
        )
        return policy.estimate(observation).mode.tolist()

    assert step([0.1, 0.001, 0.1]) == [MODE_LSD, MODE_SSD, MODE_LSD]
    assert step([0.1, 0.1, 0.001]) == [MODE_LSD, MODE_SSD, MODE_SSD]  # episode 1 stays
    with pytest.raises(UsageError, match="threshold must be a positive number"):
        _method("vanilla_switch").policy(artifacts["vanilla_switch"], threshold=-1)


def test_threshold_calibration_separates_the_training_sets(
    data: dict[str, Path], artifacts: dict[str, Path]
) -> None:
    from vsbench_methods.switches import calibrate_threshold

    calibration = calibrate_threshold(data["lsd"], data["ssd"])
    assert calibration["median_ssd"] < calibration["threshold"] < calibration["median_lsd"]
    assert calibration["balanced_accuracy"] > 0.6
    stored = json.loads((artifacts["vanilla_switch"] / "method.json").read_text())
    assert stored["calibration"] == pytest.approx(calibration)
    policy = _method("vanilla_switch").policy(artifacts["vanilla_switch"])
    assert policy.describe()["threshold"] == pytest.approx(calibration["threshold"])


def test_bias_calibration_zeroes_the_estimate_at_the_goal(artifacts: dict[str, Path]) -> None:
    from vsbench.api import Observation

    policy = _method("lsd_only").policy(artifacts["lsd_only"], calibrate_bias=True)
    rng = np.random.default_rng(0)
    references = rng.integers(0, 255, (2, SIZE, SIZE, 3), dtype=np.uint8)
    policy.start(references)
    observation = Observation(
        references, references, np.arange(2), np.zeros(2), 0, np.zeros((2, 6))
    )
    np.testing.assert_allclose(policy.estimate(observation).pose, 0.0, atol=1e-6)


def test_missing_training_data_is_named(tmp_path: Path, data: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="method comb trains on lsd, ssd data; missing: ssd"):
        _method("comb").fit(
            {"lsd": data["lsd"]}, tmp_path / "comb", profile=get_profile("smoke"), encoder=ENCODER
        )


def test_symmetric_estimate_averages_the_pair_and_its_swap(artifacts: dict[str, Path]) -> None:
    from vsbench.api import Observation
    from vsbench.geometry import inverse_label

    rng = np.random.default_rng(1)
    a = rng.integers(0, 255, (3, SIZE, SIZE, 3), dtype=np.uint8)
    b = rng.integers(0, 255, (3, SIZE, SIZE, 3), dtype=np.uint8)

    def estimate(symmetric: bool, current: np.ndarray, reference: np.ndarray) -> np.ndarray:
        policy = _method("lsd_only").policy(
            artifacts["lsd_only"], calibrate_bias=False, symmetric=symmetric
        )
        policy.start(reference)
        observation = Observation(
            current, reference, np.arange(3), np.zeros(3), 0, np.zeros((3, 6))
        )
        assert policy.describe()["symmetric"] is symmetric
        return policy.estimate(observation).pose

    expected = 0.5 * (estimate(False, a, b) + inverse_label(estimate(False, b, a)))
    np.testing.assert_allclose(estimate(True, a, b), expected, atol=1e-9)
    # Rotations flip exactly with the pair's order.
    np.testing.assert_allclose(estimate(True, a, b)[:, 3:], -estimate(True, b, a)[:, 3:], atol=1e-9)


def test_learned_policies_calibrate_and_symmetrize_by_default(artifacts: dict[str, Path]) -> None:
    for name in NETWORKS:
        described = _method(name).policy(artifacts[name]).describe()
        assert described["calibrate_bias"] and described["symmetric"], name


def test_recipes_train_with_swapped_and_zero_pairs(artifacts: dict[str, Path]) -> None:
    from vsbench_methods.pose_training import AUGMENTATION

    for name, networks in NETWORKS.items():
        for network in networks:
            train = json.loads((artifacts[name] / network / "train.json").read_text())
            assert train["provenance"]["augmentation"] == AUGMENTATION, (name, network)


def test_switches_share_the_regressors_and_fine_tune_ssd_from_lsd(
    artifacts: dict[str, Path], home: Path
) -> None:
    def weights(name: str, network: str) -> bytes:
        return (artifacts[name] / network / "best.safetensors").read_bytes()

    # One LSD training serves lsd_only and both switches; one SSD training both switches.
    assert weights("lsd_only", "lsd") == weights("vanilla_switch", "lsd")
    assert weights("vanilla_switch", "lsd") == weights("cnn_switch", "lsd")
    assert weights("vanilla_switch", "ssd") == weights("cnn_switch", "ssd")
    ssd = json.loads((artifacts["cnn_switch"] / "ssd" / "train.json").read_text())
    assert Path(ssd["provenance"]["init_from"]).name == "lsd"
    assert (home / "networks").is_dir()
    assert len([p for p in (home / "networks").iterdir() if (p / "run").is_dir()]) >= 3


def test_a_shared_training_runs_once(tmp_path: Path, home: Path) -> None:
    from vsbench_methods.training_cache import shared_training

    calls = []

    def train(folder: Path) -> None:
        calls.append(folder)
        folder.mkdir(parents=True)
        (folder / "best.json").write_text("{}")

    identity = {"kind": "test", "n": len(list(tmp_path.iterdir()))}
    assert shared_training(identity, tmp_path / "a", train) is True
    assert shared_training(identity, tmp_path / "b", train) is False
    assert len(calls) == 1 and (tmp_path / "b" / "best.json").is_file()


def test_a_shared_training_replaces_a_previous_copy(tmp_path: Path, home: Path) -> None:
    from vsbench_methods.training_cache import shared_training

    def train(folder: Path) -> None:
        folder.mkdir(parents=True)
        (folder / "best.json").write_text("{}")

    stale = tmp_path / "a"
    stale.mkdir()
    (stale / "stale.txt").write_text("from an earlier fit")
    shared_training({"kind": "test-refit"}, stale, train)
    assert sorted(p.name for p in stale.iterdir()) == ["best.json"]
    assert not (tmp_path / "a.partial").exists()


def test_a_killed_shared_training_is_redone(tmp_path: Path, home: Path) -> None:
    from vsbench_methods.training_cache import shared_training

    def killed(folder: Path) -> None:
        folder.mkdir(parents=True)
        raise KeyboardInterrupt

    identity = {"kind": "test-killed"}
    with pytest.raises(KeyboardInterrupt):
        shared_training(identity, tmp_path / "a", killed)
    trained = shared_training(
        identity, tmp_path / "b", lambda folder: (folder.mkdir(), (folder / "best.json").touch())
    )
    assert trained and (tmp_path / "b" / "best.json").is_file()


def test_cnn_switch_trims_its_classifier_and_ssd_regressor(
    tmp_path: Path, data: dict[str, Path]
) -> None:
    artifact = _method("cnn_switch").fit(
        data,
        tmp_path / "cnn_switch",
        encoder=ENCODER,
        profile=get_profile("smoke"),
        seed=0,
        classifier_pairs=8,
        ssd_epochs=2,
        **FAST,
    )

    def provenance(network: str) -> dict:
        return json.loads((artifact / network / "train.json").read_text())

    assert provenance("classifier")["provenance"]["max_train_pairs"] == 8
    assert provenance("classifier")["provenance"]["train_pairs"] == 8
    assert len(provenance("ssd")["history"]) == 2 and len(provenance("lsd")["history"]) == 1
