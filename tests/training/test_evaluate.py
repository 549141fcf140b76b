"""``evaluate``'s bootstrap interval of RL and its shuffled-reference check, the command's
lines, and the metrics the regression and constant suite tasks build from them."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from vsbench.metrics import derangement, pose_metrics
from vsbench.models.modules import images_to_input
from vsbench.training.data import SyntheticPairs
from vsbench.training.results import EvalResult
from vsbench.training.train import evaluate

SIZE = 32


class CurrentOnly(torch.nn.Module):
    """A pose from the current image alone: it never looks at I*."""

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> dict[str, torch.Tensor]:
        means = current.mean(dim=(2, 3))
        return {"pose": 0.1 * torch.cat([means, means], dim=1)}


class GainRatio(torch.nn.Module):
    """Reads ``SyntheticPairs``' cue: the current image's red and blue gains against the
    reference's, ``1 + 0.4 · t / 0.3``. Right only with the pair's own reference image."""

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> dict[str, torch.Tensor]:
        ratio = current.mean(dim=(2, 3)) / reference.mean(dim=(2, 3)).clamp_min(1e-6)
        pose = torch.zeros(len(current), 6)
        pose[:, 0] = (ratio[:, 0] - 1) * 0.3 / 0.4
        pose[:, 1] = (ratio[:, 2] - 1) * 0.3 / 0.4
        return {"pose": pose}


@pytest.fixture
def fake_checkpoint(monkeypatch: pytest.MonkeyPatch):
    """``evaluate`` loads ``model`` instead of a checkpoint file."""
    from vsbench.models import checkpoint

    def use(model: torch.nn.Module) -> None:
        meta = {"encoder": type(model).__name__.lower(), "label_mean": [0.0] * 6}
        monkeypatch.setattr(checkpoint, "load_checkpoint", lambda run: (model, meta))

    return use


def shuffled_rl(model: torch.nn.Module, data: SyntheticPairs, seed: int = 0) -> float:
    """RL with pair i's reference image taken from pair π(i), computed by hand."""
    mapping = derangement(len(data), seed)
    current = images_to_input(torch.from_numpy(data.images[:, 0].copy()))
    reference = images_to_input(torch.from_numpy(data.images[mapping, 1]))
    with torch.no_grad():
        prediction = model.eval()(current, reference)["pose"]
    return pose_metrics(prediction, data.labels)["rl"]


def test_a_model_that_ignores_the_reference_scores_the_same_shuffled(fake_checkpoint):
    fake_checkpoint(CurrentOnly())
    result = evaluate("run", SyntheticPairs(40, SIZE, seed=2), batch_size=16, timing_pairs=1)
    assert result.rl_shuffled == result.rl
    assert result.rl_shuffled_ci == result.rl_ci
    assert result.rl_ci[0] < result.rl < result.rl_ci[1]


def test_a_model_that_reads_the_reference_scores_far_worse_shuffled(fake_checkpoint):
    data = SyntheticPairs(64, SIZE, seed=3)
    fake_checkpoint(GainRatio())
    result = evaluate("run", data, batch_size=16, timing_pairs=1)
    assert result.rl < 0.2 * result.constant_rl  # the cue works with the pair's own I*
    assert result.rl_shuffled > 5 * result.rl
    # The shuffled score is exactly that of the deranged pairs, labels unchanged.
    assert result.rl_shuffled == pytest.approx(shuffled_rl(GainRatio(), data), rel=1e-6)
    low, high = result.rl_shuffled_ci
    assert low < result.rl_shuffled < high and high < 10 * result.rl_shuffled
    assert result.rl_ci[1] < low  # the intervals do not overlap


def test_the_seed_draws_the_derangement_and_the_resamples(fake_checkpoint):
    data = SyntheticPairs(64, SIZE, seed=3)
    fake_checkpoint(GainRatio())
    first = evaluate("run", data, timing_pairs=1)
    again = evaluate("run", data, timing_pairs=1)
    other = evaluate("run", data, timing_pairs=1, seed=5)
    assert (again.rl_ci, again.rl_shuffled, again.rl_shuffled_ci) == (
        first.rl_ci,
        first.rl_shuffled,
        first.rl_shuffled_ci,
    )
    assert other.rl == first.rl and other.rl_ci != first.rl_ci
    assert other.rl_shuffled == pytest.approx(shuffled_rl(GainRatio(), data, seed=5), rel=1e-6)
    assert other.rl_shuffled != first.rl_shuffled
    assert (first.seed, other.seed) == (0, 5)


class OnePair:
    """A dataset of one pair: nothing to take another reference from."""

    labels = np.zeros((1, 6), dtype=np.float32)

    def __len__(self) -> int:
        return 1

    def __getitem__(self, i: int):
        image = np.full((SIZE, SIZE, 3), 100, dtype=np.uint8)
        return image, image, self.labels[i], 0


def test_one_pair_has_no_shuffled_score(fake_checkpoint):
    fake_checkpoint(CurrentOnly())
    result = evaluate("run", OnePair(), timing_pairs=1)
    assert result.rl_shuffled is None and result.rl_shuffled_ci is None
    assert result.rl_ci == (result.rl, result.rl)


def test_a_real_network_is_scored_on_the_deranged_pairs(tmp_path: Path):
    """A randomly initialised ours_resnet18, saved and loaded as a run's checkpoint."""
    from vsbench.models.checkpoint import load_checkpoint, save_checkpoint
    from vsbench.models.factory import create_model

    torch.manual_seed(0)
    model = create_model("ours_resnet18", pretrained=False, allow_random_init=True)
    save_checkpoint(model, tmp_path / "best", {"label_mean": [0.0] * 6})
    data = SyntheticPairs(24, SIZE, seed=4)
    result = evaluate(tmp_path, data, batch_size=8, timing_pairs=1)
    loaded, _ = load_checkpoint(tmp_path)
    assert result.rl_shuffled == pytest.approx(shuffled_rl(loaded, data), rel=1e-4)
    assert result.rl_shuffled != pytest.approx(result.rl, rel=1e-9)
    assert result.rl_ci[0] <= result.rl <= result.rl_ci[1]
    data_json = json.loads(json.dumps(result.to_dict()))
    assert len(data_json["rl_ci"]) == 2 and len(data_json["rl_shuffled_ci"]) == 2


def test_the_command_prints_both_lines(
    fake_checkpoint, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
):
    from vsbench.cli import Parser
    from vsbench.commands import training as cli
    from vsbench.training import data

    monkeypatch.setattr(data, "load_pairs", lambda path: SyntheticPairs(32, SIZE, seed=6))
    fake_checkpoint(GainRatio())
    parser = Parser(prog="vsbench")
    cli.add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["evaluate", "run", "--data", "data/test"])
    assert args.handler(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("  RL            0.") and "  95% CI [0." in lines[1]
    assert lines[1].endswith(")") and "(constant predictor 0." in lines[1]
    assert lines[2].startswith("  RL shuffled   0.") and "  95% CI [0." in lines[2]
    args = parser.parse_args(["evaluate", "run", "--data", "data/test", "--json", "--seed", "3"])
    assert args.handler(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["seed"] == 3 and out["rl_shuffled"] > out["rl"]
    assert out["rl_ci"][0] <= out["rl"] <= out["rl_ci"][1]


def test_the_constant_task_reports_its_rl_as_the_shuffled_rl(monkeypatch: pytest.MonkeyPatch):
    from vsbench.data import dataset
    from vsbench.suites.tasks import run_constant

    sets = {"train": SyntheticPairs(50, SIZE, seed=1), "test": SyntheticPairs(30, SIZE, seed=2)}
    monkeypatch.setattr(dataset, "load_dataset", lambda path: sets[path])
    prepared = SimpleNamespace(datasets={"train": "train", "test": "test"})
    metrics, provenance = run_constant(prepared, lambda stage: None)
    rl = metrics["rl"]
    # By hand: the float32 training mean label against every test label, RL =
    # (MSE(t) + 0.2·MSE(θu)) / 1.2; the medians of 30 errors are the mean of the middle two.
    mean = sets["train"].labels.astype(np.float64).mean(0)
    assert provenance["label_mean"] == pytest.approx(mean.tolist(), rel=1e-12)
    error = sets["test"].labels.astype(np.float64) - mean.astype(np.float32)
    expected_rl = (np.mean(error[:, :3] ** 2) + 0.2 * np.mean(error[:, 3:] ** 2)) / 1.2
    assert rl.value == pytest.approx(expected_rl, rel=1e-9)
    distances = np.sort(np.linalg.norm(error[:, :3], axis=1))
    assert metrics["median_t"].value == pytest.approx((distances[14] + distances[15]) / 2, rel=1e-9)
    assert metrics["median_r"].value == 0.0  # SyntheticPairs do not rotate
    assert rl.ci_low < rl.value < rl.ci_high and rl.n == 30
    assert metrics["rl_shuffled"] == rl
    # Each test pair's loss, in order, for the board's pair-by-pair comparison.
    losses = np.asarray(provenance["test_losses"])
    pair = (np.mean(error[:, :3] ** 2, axis=1) + 0.2 * np.mean(error[:, 3:] ** 2, axis=1)) / 1.2
    np.testing.assert_allclose(losses, pair, rtol=1e-5)


def test_the_regression_task_puts_the_intervals_into_its_metrics(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
):
    from vsbench.suites import regression_task, tasks
    from vsbench.training import train as training

    scores = EvalResult(
        encoder="ours_resnet18",
        checkpoint="best.safetensors",
        data="test",
        n=100,
        rl=0.002,
        rl_ci=(0.0018, 0.0023),
        rl_shuffled=0.009,
        rl_shuffled_ci=(0.008, 0.010),
        median_t_m=0.01,
        median_r_rad=0.02,
        constant_rl=0.01,
        constant_median_t_m=0.1,
        constant_median_r_rad=0.1,
        ms_per_pair=1.0,
        ms_per_pair_batch1=2.0,
        batch_size=64,
        precision="32-true",
        device="cpu",
    )
    trained = SimpleNamespace(
        wall_s=3.0, epochs=1, model={}, precision="32-true", best_epoch=0, train_samples_per_s=1
    )
    monkeypatch.setattr(training, "train", lambda *args, **kwargs: trained)
    monkeypatch.setattr(training, "evaluate", lambda run, data: scores)
    monkeypatch.setattr(regression_task, "training_pairs", lambda path, limit: [0] * 10)
    from vsbench.training import pair_scores

    losses = np.array([0.0012345678, 0.003, 0.0015])
    monkeypatch.setattr(pair_scores, "run_pair_losses", lambda run, data, precision: losses)
    cell = SimpleNamespace(
        encoder="ours_resnet18",
        seed=0,
        training_seed=None,
        loss="mse",
        params_for=lambda profile: {},
    )
    prepared = SimpleNamespace(
        cell=cell,
        profile=SimpleNamespace(name="smoke", training=None),
        folder=tmp_path,
        datasets={"train": "train", "test": "test"},
        key="key",
    )
    metrics, provenance = tasks.run_regression(prepared, lambda stage: None)
    assert provenance["test_losses"] == [0.00123457, 0.003, 0.0015]
    assert metrics["rl"].model_dump() == {
        "value": 0.002,
        "spread": None,
        "n": 100,
        "ci_low": 0.0018,
        "ci_high": 0.0023,
    }
    assert metrics["rl_shuffled"].interval == (0.008, 0.010)
    assert metrics["rl_shuffled"].value == 0.009
    assert metrics["median_t"].interval is None


def test_the_command_marks_a_missing_shuffled_score(
    fake_checkpoint, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
):
    from vsbench.cli import Parser
    from vsbench.commands import training as cli
    from vsbench.training import data

    monkeypatch.setattr(data, "load_pairs", lambda path: OnePair())
    fake_checkpoint(CurrentOnly())
    parser = Parser(prog="vsbench")
    cli.add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["evaluate", "run", "--data", "data/one"])
    assert args.handler(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2] == "  RL shuffled   —   (needs 2 pairs or more)"


def test_the_pair_losses_are_those_whose_mean_is_evaluates_rl(fake_checkpoint) -> None:
    from vsbench.training.pair_scores import run_pair_losses

    fake_checkpoint(GainRatio())
    data = SyntheticPairs(40, SIZE, seed=3)
    losses = run_pair_losses("run", data, batch_size=16, precision="32-true")
    scores = evaluate("run", data, precision="32-true")
    assert losses.shape == (40,)
    assert float(losses.mean()) == pytest.approx(scores.rl, rel=1e-5)
    # In the test set's order: the pair the model gets worst is the same pair both ways.
    current = images_to_input(torch.from_numpy(data.images[:, 0].copy()))
    reference = images_to_input(torch.from_numpy(data.images[:, 1].copy()))
    with torch.no_grad():
        prediction = GainRatio()(current, reference)["pose"]
    error = prediction.double().numpy() - data.labels.astype(np.float64)
    pair = (np.mean(error[:, :3] ** 2, axis=1) + 0.2 * np.mean(error[:, 3:] ** 2, axis=1)) / 1.2
    np.testing.assert_allclose(losses, pair, rtol=1e-4, atol=1e-9)
