"""The ``regression`` and ``constant`` suite tasks: train and score a pose regressor, or score
the constant predictor (the training set's mean label), on a test set.

Each returns the cell's metrics (keys named in the suite's ``metrics:``) and the provenance of
its weights.
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING, Any

from vsbench.suites.results import MetricValue

if TYPE_CHECKING:
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.tasks import Outcome, Stage


def _offline_metrics(
    rl: float,
    median_t_m: float,
    median_r_rad: float,
    n: int,
    *,
    rl_ci: tuple[float, float] | None = None,
    rl_shuffled: float | None = None,
    rl_shuffled_ci: tuple[float, float] | None = None,
) -> dict[str, MetricValue]:
    def with_interval(value: float | None, ci: tuple[float, float] | None) -> MetricValue:
        low, high = ci if ci is not None else (None, None)
        return MetricValue(value=value, n=n, ci_low=low, ci_high=high)

    return {
        "rl": with_interval(rl, rl_ci),
        "rl_shuffled": with_interval(rl_shuffled, rl_shuffled_ci),
        "median_t": MetricValue(value=median_t_m, n=n),
        "median_r": MetricValue(value=median_r_rad, n=n),
    }


def run_constant(prepared: PreparedCell, stage: Stage) -> Outcome:
    """Always predict the training set's mean label: what a model that learned nothing scores.

    It reads no image, so shuffling the reference images changes nothing: its ``rl_shuffled``
    is its ``rl``, interval included."""
    import numpy as np

    from vsbench.data.dataset import load_dataset
    from vsbench.metrics import bootstrap_mean_ci, constant_predictor_metrics, pair_losses

    stage("evaluate")
    mean = np.asarray(load_dataset(prepared.datasets["train"]).labels, dtype=np.float64).mean(0)
    test = load_dataset(prepared.datasets["test"])
    scores = constant_predictor_metrics(mean, test.labels)
    # float32, as constant_predictor_metrics predicts, so that the interval is of that RL.
    prediction = np.tile(mean.astype(np.float32), (len(test.labels), 1))
    rl_ci = bootstrap_mean_ci(pair_losses(prediction, test.labels))
    metrics = _offline_metrics(
        scores["rl"],
        scores["median_t_m"],
        scores["median_r_rad"],
        int(scores["n"]),
        rl_ci=rl_ci,
        rl_shuffled=scores["rl"],
        rl_shuffled_ci=rl_ci,
    )
    metrics["params"] = MetricValue(value=0.0)
    return metrics, {"weights": "none: the training set's mean label", "label_mean": mean.tolist()}


def training_pairs(path: Any, limit: int | None) -> Any:
    """The training set, or its first ``limit`` pairs where a profile cannot afford them all."""
    from vsbench.data.dataset import load_dataset
    from vsbench.training.data import PairSubset

    dataset = load_dataset(path)
    if limit is None or limit >= len(dataset):
        return dataset
    return PairSubset(dataset, list(range(int(limit))))


def run_regression(prepared: PreparedCell, stage: Stage) -> Outcome:
    """Train the cell's encoder with a pose head, then score it on the test set."""
    from vsbench.models.factory import parameter_count
    from vsbench.training.train import evaluate, train

    cell = prepared.cell
    params = cell.params_for(prepared.profile.name)
    run = prepared.folder / "run"
    if run.exists():  # what a killed attempt left behind; its result was never recorded
        shutil.rmtree(run)
    train_set = training_pairs(prepared.datasets["train"], params.pop("train_pairs", None))
    stage("train")
    trained = train(
        cell.encoder,
        train_set,
        run,
        schedule=prepared.profile.training,
        val_data=prepared.datasets.get("val"),
        seed=cell.seed,
        loss=cell.loss,
        progress=stage,
        **params,
    )
    stage("evaluate")
    scores = evaluate(run, prepared.datasets["test"])
    metrics = _offline_metrics(
        scores.rl,
        scores.median_t_m,
        scores.median_r_rad,
        scores.n,
        rl_ci=scores.rl_ci,
        rl_shuffled=scores.rl_shuffled,
        rl_shuffled_ci=scores.rl_shuffled_ci,
    )
    metrics["params"] = MetricValue(value=float(parameter_count(cell.encoder)))
    metrics["train_time"] = MetricValue(value=trained.wall_s)
    metrics["train_samples"] = MetricValue(value=float(len(train_set) * trained.epochs))
    metrics["inference_ms"] = MetricValue(value=scores.ms_per_pair_batch1)
    weights = {
        **trained.model,
        "precision": trained.precision,
        "best_epoch": trained.best_epoch,
        "train_samples_per_s": trained.train_samples_per_s,
        "run": f"cells/{prepared.key}/run",  # under VSBENCH_HOME
    }
    return metrics, weights
