"""What ``train`` and ``evaluate`` return: typed records instead of nested dicts.

``TrainResult.to_dict()`` is the content of a run folder's ``train.json``;
``TrainResult.read(run)`` reads it back.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from vsbench.errors import UsageError
from vsbench.profiles import TrainingSchedule

TRAIN_FILE = "train.json"


@dataclass(frozen=True)
class TrainResult:
    """One finished training run.

    ``best``: the validation metrics (``val_rl``, ``val_median_t_m``, ``val_median_r_rad``, ...)
    of the epoch with the lowest validation RL, ``best_epoch``. ``history``: those metrics per
    epoch. ``constant_predictor_val``: the validation metrics of always predicting
    ``label_mean``. ``samples_seen``: training pairs × epochs. ``model``: what the encoder was
    built from (fusion, backbone, weights, stem frozen). ``provenance``: everything else the
    run depended on (data, seed, versions, git commit, hardware).
    """

    run: Path
    encoder: str
    schedule: TrainingSchedule
    precision: str
    best_epoch: int
    best: dict[str, float]
    history: list[dict[str, float]]
    constant_predictor_val: dict[str, float]
    train_pairs: int
    val_pairs: int
    train_samples_per_s: float
    wall_s: float
    input_mean: list[float]
    input_std: list[float]
    label_mean: list[float]
    model: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    checkpoint: str = "best.safetensors"

    @property
    def epochs(self) -> int:
        """Epochs run, both stages."""
        return self.schedule.epochs + self.schedule.finetune_epochs

    @property
    def samples_seen(self) -> int:
        return self.train_pairs * self.epochs

    @property
    def val_rl(self) -> float:
        return float(self.best.get("val_rl", float("nan")))

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["run"] = str(self.run)
        return data

    @classmethod
    def read(cls, run: str | Path) -> TrainResult:
        """The record of a run folder's ``train.json``."""
        path = Path(run) / TRAIN_FILE
        try:
            data = json.loads(path.read_text())
            data["run"] = Path(run)
            data["schedule"] = TrainingSchedule(**data["schedule"])
            return cls(**data)
        except FileNotFoundError:
            raise UsageError(f"{run} is not a finished training run (no {TRAIN_FILE})") from None
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise UsageError(f"{path}: not a vsbench training record ({exc})") from None


@dataclass(frozen=True)
class EvalResult:
    """A trained model scored on a dataset: RL and median errors over ``n`` pairs, the
    constant predictor's on the same pairs, and inference time per pair (at ``batch_size``
    and at batch 1).

    ``rl_ci``: a 95 % percentile-bootstrap interval ``(low, high)`` of RL over the pairs
    (``vsbench.metrics.bootstrap_mean_ci``). ``rl_shuffled`` / ``rl_shuffled_ci``: RL and its
    interval with each pair's reference image replaced by another pair's (a seeded
    derangement), labels unchanged: near ``rl`` where the model ignores the reference image,
    far above it where it uses it. None where the dataset has fewer than 2 pairs.
    """

    encoder: str
    checkpoint: str
    data: str
    n: int
    rl: float
    rl_ci: tuple[float, float]
    rl_shuffled: float | None
    rl_shuffled_ci: tuple[float, float] | None
    median_t_m: float
    median_r_rad: float
    constant_rl: float | None
    constant_median_t_m: float | None
    constant_median_r_rad: float | None
    ms_per_pair: float
    ms_per_pair_batch1: float | None
    batch_size: int
    precision: str
    device: str
    seed: int = 0  # of the derangement and the bootstrap resamples

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
