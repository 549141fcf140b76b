"""The ``regression`` suite task: train a pose regressor, then score it on a test set.

It returns the cell's metrics (keys named in the suite's ``metrics:``) and the provenance of
its weights.
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING, Any

from vsbench.suites.constant_task import offline_metrics, rounded
from vsbench.suites.results import MetricValue

if TYPE_CHECKING:
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.tasks import Outcome, Stage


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
    from vsbench.training.pair_scores import run_pair_losses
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
        seed=cell.seed if cell.training_seed is None else cell.training_seed,
        loss=cell.loss,
        progress=stage,
        **params,
    )
    stage("evaluate")
    scores = evaluate(run, prepared.datasets["test"])
    # Each test pair's loss, for the board's pair-by-pair comparison of rows.
    losses = run_pair_losses(run, prepared.datasets["test"], precision=scores.precision)
    metrics = offline_metrics(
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
        "test_losses": rounded(losses),
    }
    return metrics, weights
