"""Training on a learnable synthetic task, the run folder, evaluation and the commands."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from vsbench.profiles import get_profile
from vsbench.training.data import SyntheticPairs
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
    assert provenance["precision"] == resolve_precision("auto", "cpu")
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


def test_augmentation_is_recorded(tmp_path: Path) -> None:
    run = train(
        "single_resnet18",
        SyntheticPairs(32, SIZE, seed=2),
        tmp_path,
        schedule=get_profile("smoke").training,
        epochs=1,
        finetune_epochs=0,
        swap_fraction=0.5,
        zero_fraction=0.1,
        progress=False,
    )
    assert run.provenance["augmentation"] == {"swap_fraction": 0.5, "zero_fraction": 0.1}
