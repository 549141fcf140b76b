"""Training on a learnable synthetic task, the run folder, evaluation and the commands."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import torch

from vsbench.geometry import inverse_label
from vsbench.hardware import cpu_has_fast_bf16
from vsbench.methods import MODE_SSD
from vsbench.profiles import TrainingSchedule, get_profile
from vsbench.training.data import SyntheticPairs
from vsbench.training.module import PoseRegression
from vsbench.training.results import TrainResult
from vsbench.training.train import evaluate, resolve_precision, train

SIZE = 32


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, TrainResult]:
    out = tmp_path_factory.mktemp("run")
    summary = train(
        "ours_resnet18",
        SyntheticPairs(320, SIZE, seed=1),
        out,
        schedule=get_profile("smoke").training,
        progress=False,
    )
    return out, summary


def test_learns_well_below_the_constant_predictor(trained: tuple[Path, TrainResult]) -> None:
    _, summary = trained
    assert summary.best["val_rl"] < 0.3 * summary.constant_predictor_val["rl"]


def test_run_folder_holds_checkpoint_logs_and_provenance(trained: tuple[Path, TrainResult]) -> None:
    out, summary = trained
    assert (out / "best.safetensors").is_file()
    meta = json.loads((out / "best.json").read_text())
    assert meta["encoder"] == "ours_resnet18"
    assert meta["epoch"] == summary.best_epoch
    assert meta["input_mean"] == pytest.approx(summary.input_mean, rel=1e-6)
    recorded = json.loads((out / "train.json").read_text())
    provenance = recorded["provenance"]
    # "auto": bf16 autocast where training ran on a CPU with native bf16, fp32 elsewhere.
    on_fast_bf16_cpu = cpu_has_fast_bf16() and not torch.cuda.is_available()
    assert provenance["precision"] == ("bf16-mixed" if on_fast_bf16_cpu else "32-true")
    assert summary.precision == provenance["precision"]
    assert provenance["model"]["weights"] == "random"
    assert provenance["seed"] == 0
    assert provenance["schedule"] == get_profile("smoke").training.to_dict()
    assert TrainResult.read(out) == summary
    assert provenance["versions"]["torch"]
    # 4 + 1 epochs, one validation per epoch
    assert [row["epoch"] for row in recorded["history"]] == [0, 1, 2, 3, 4]
    with open(out / "logs" / "metrics.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert any(row.get("val_rl") for row in rows) and any(row.get("train_loss") for row in rows)
    assert summary.train_samples_per_s > 0


@pytest.mark.parametrize(
    ("fast_bf16", "accelerator", "cuda", "expected"),
    [
        (True, "cpu", False, "bf16-mixed"),
        (False, "cpu", False, "32-true"),
        (True, "auto", False, "bf16-mixed"),
        (True, "auto", True, "32-true"),  # auto picks the GPU
        (True, "gpu", False, "32-true"),
        (True, "cpu", True, "bf16-mixed"),  # told to train on the CPU
    ],
)
def test_auto_precision_is_bf16_only_on_a_cpu_with_native_bf16(
    monkeypatch: pytest.MonkeyPatch, fast_bf16: bool, accelerator: str, cuda: bool, expected: str
) -> None:
    from vsbench import hardware

    monkeypatch.setattr(hardware, "cpu_has_fast_bf16", lambda: fast_bf16)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: cuda)
    assert resolve_precision("auto", accelerator) == expected
    assert resolve_precision("16-mixed", accelerator) == "16-mixed"  # a named one stays


def test_per_channel_normalization_comes_from_the_training_set(
    trained: tuple[Path, TrainResult],
) -> None:
    _, summary = trained
    # Texture values lie in [40, 170] / 255 before the gains: the mean is near 105 / 255.
    assert all(0.3 < m < 0.5 for m in summary.input_mean)
    assert all(0.05 < s < 0.25 for s in summary.input_std)


def test_evaluate_scores_the_run_folder(trained: tuple[Path, TrainResult]) -> None:
    out, _ = trained
    result = evaluate(out, SyntheticPairs(64, SIZE, seed=7), timing_pairs=3)
    assert result.n == 64
    assert result.rl < 0.3 * result.constant_rl
    assert result.median_t_m < result.constant_median_t_m
    assert result.ms_per_pair > 0 and result.ms_per_pair_batch1 > 0


def test_same_seed_same_numbers(tmp_path: Path) -> None:
    data = SyntheticPairs(48, SIZE, seed=3)
    settings = {
        "schedule": get_profile("smoke").training,
        "epochs": 1,
        "finetune_epochs": 0,
        "progress": False,
        "precision": "32-true",
    }
    first = train("single_resnet18", data, tmp_path / "a", **settings)
    second = train("single_resnet18", data, tmp_path / "b", **settings)
    assert first.best["val_rl"] == second.best["val_rl"]
    assert first.precision == "32-true"


def test_bad_settings_are_usage_errors(tmp_path: Path) -> None:
    from vsbench.errors import UsageError

    data = SyntheticPairs(8, SIZE)
    with pytest.raises(UsageError, match="unknown training setting 'epoch'; did you mean epochs"):
        train("ours_resnet18", data, tmp_path, schedule=get_profile("smoke").training, epoch=3)
    with pytest.raises(UsageError, match="unknown precision 'bf16'"):
        train(
            "ours_resnet18",
            data,
            tmp_path,
            schedule=get_profile("smoke").training,
            precision="bf16",
        )


def test_train_and_evaluate_commands(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.cli import Parser
    from vsbench.commands import training as cli
    from vsbench.training import data

    datasets = {"train": SyntheticPairs(40, SIZE, seed=4), "test": SyntheticPairs(16, SIZE, seed=5)}
    monkeypatch.setattr(data, "load_pairs", lambda path: datasets[Path(path).name])
    parser = Parser(prog="vsbench")
    cli.add_commands(parser.add_subparsers(dest="command", required=True))
    run = tmp_path / "run"
    args = parser.parse_args(
        [
            "train",
            "--encoder",
            "ours_resnet18",
            "--data",
            str(tmp_path / "train"),
            "--out",
            str(run),
            "--profile",
            "smoke",
            "--epochs",
            "1",
            "--finetune-epochs",
            "0",
            "--quiet",
            "--accelerator",
            "cpu",
            "--devices",
            "1",
            "--pretrained",
            "false",
        ]
    )
    assert args.handler(args) == 0
    assert "validation RL" in capsys.readouterr().out
    args = parser.parse_args(["evaluate", str(run), "--data", str(tmp_path / "test"), "--json"])
    assert args.handler(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["encoder"] == "ours_resnet18" and result["n"] == 16


def test_init_from_starts_from_a_trained_run(
    trained: tuple[Path, TrainResult], tmp_path: Path
) -> None:
    out, summary = trained
    # A learning rate too small to learn anything: what the run knows came from init_from.
    settings = {
        "schedule": get_profile("smoke").training,
        "epochs": 1,
        "finetune_epochs": 0,
        "lr": 1e-12,
    }
    data = SyntheticPairs(320, SIZE, seed=1)
    resumed = train(
        "ours_resnet18", data, tmp_path / "a", init_from=out, progress=False, **settings
    )
    fresh = train("ours_resnet18", data, tmp_path / "b", progress=False, **settings)
    constant = summary.constant_predictor_val["rl"]
    assert resumed.best["val_rl"] < 0.5 * constant < fresh.best["val_rl"]
    assert resumed.provenance["init_from"] == str(out)
    assert resumed.input_mean == pytest.approx(summary.input_mean, rel=1e-6)


class RecordingRegression(PoseRegression):
    """``PoseRegression`` that keeps a copy of every batch it trains and validates on."""

    def __init__(self, model: torch.nn.Module, settings: TrainingSchedule) -> None:
        super().__init__(
            model, loss=settings.loss, lr=settings.lr, weight_decay=settings.weight_decay
        )
        self.trained_on: list[tuple[torch.Tensor, ...]] = []
        self.validated_on: list[tuple[torch.Tensor, ...]] = []

    def training_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> torch.Tensor:
        self.trained_on.append(tuple(t.detach().clone() for t in batch))
        return super().training_step(batch, batch_idx)

    def validation_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> None:
        self.validated_on.append(tuple(t.detach().clone() for t in batch))
        super().validation_step(batch, batch_idx)


def stamped_pairs(n: int, seed: int) -> SyntheticPairs:
    """Synthetic pairs whose top-left pixel names the image: (i % 256, i // 256, 0) for the
    current image of pair i, (i % 256, i // 256, 255) for its reference."""
    pairs = SyntheticPairs(n, SIZE, seed=seed)
    for i in range(n):
        pairs.images[i, 0, 0, 0] = (i % 256, i // 256, 0)
        pairs.images[i, 1, 0, 0] = (i % 256, i // 256, 255)
    return pairs


def served_as(pairs: SyntheticPairs, sample: tuple[torch.Tensor, ...]) -> tuple[int, str]:
    """Which pair of ``pairs`` a training sample is, and how it was served: ``plain`` (I, I*)
    with its label, ``swapped`` (I*, I) with the inverse label, or ``zero`` (I*, I*) with
    label 0 and the SSD mode. Anything else fails the test."""
    current, reference, label, domain = (t.numpy() for t in sample)
    i = int(current[0, 0, 0]) + 256 * int(current[0, 0, 1])
    image, goal = pairs.images[i]
    if np.array_equal(current, image) and np.array_equal(reference, goal):
        kind, expected_label, expected_domain = "plain", pairs.labels[i], pairs.domains[i]
    elif np.array_equal(current, goal) and np.array_equal(reference, image):
        kind, expected_label = "swapped", inverse_label(pairs.labels[i])
        expected_domain = pairs.domains[i]
    elif np.array_equal(current, goal) and np.array_equal(reference, goal):
        kind, expected_label, expected_domain = "zero", np.zeros(6), MODE_SSD
    else:
        raise AssertionError(f"a sample is pair {i} neither plain, swapped nor as (I*, I*)")
    np.testing.assert_allclose(label, expected_label, atol=1e-6, err_msg=f"{kind} pair {i}")
    assert domain == expected_domain, (kind, i, domain)
    return i, kind


# 225 training pairs × 2 epochs: shares within ±0.09 (swapped) and ±0.06 (zero); without
# augmentation every pair is served plain, which a few pairs show.
@pytest.mark.parametrize(("swap", "zero", "n", "epochs"), [(0.4, 0.1, 250, 2), (0.0, 0.0, 40, 1)])
def test_training_batches_hold_swapped_and_zero_pairs_in_their_shares(
    tmp_path: Path, swap: float, zero: float, n: int, epochs: int
) -> None:
    pairs = stamped_pairs(n, seed=2)
    modules: list[RecordingRegression] = []

    def make_module(model: torch.nn.Module, settings: TrainingSchedule) -> RecordingRegression:
        modules.append(RecordingRegression(model, settings))
        return modules[-1]

    run = train(
        "single_resnet18",
        pairs,
        tmp_path,
        schedule=get_profile("smoke").training,
        epochs=epochs,
        finetune_epochs=0,
        batch_size=64,
        precision="32-true",
        swap_fraction=swap,
        zero_fraction=zero,
        make_module=make_module,
        progress=False,
    )
    assert run.provenance["augmentation"] == {"swap_fraction": swap, "zero_fraction": zero}
    (module,) = modules

    def samples(batches: list[tuple[torch.Tensor, ...]]) -> list[tuple[int, str]]:
        return [
            served_as(pairs, sample) for batch in batches for sample in zip(*batch, strict=True)
        ]

    served = samples(module.trained_on)
    assert len(served) == epochs * run.train_pairs
    kinds = [kind for _, kind in served]
    for kind, expected in (("swapped", swap), ("zero", zero), ("plain", 1 - swap - zero)):
        share = kinds.count(kind) / len(kinds)
        # Four binomial standard deviations of a share of this many draws.
        tolerance = 4 * math.sqrt(expected * (1 - expected) / len(kinds))
        assert share == pytest.approx(expected, abs=tolerance), (kind, share)
    if swap or zero:
        # Each read draws afresh, so a pair is not served the same way in every epoch.
        ways: dict[int, set[str]] = defaultdict(set)
        for i, kind in served:
            ways[i].add(kind)
        assert sum(len(ways_of_pair) > 1 for ways_of_pair in ways.values()) > len(ways) / 2
    validated = samples(module.validated_on)
    assert len(validated) == epochs * run.val_pairs
    assert {kind for _, kind in validated} == {"plain"}  # validation pairs as they are
