"""The ``constant`` suite task: score the constant predictor (the training set's mean label)
on a test set, what a model that learned nothing scores. It trains nothing, so no training
code is part of its cells' identity.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from vsbench.suites.results import MetricValue

if TYPE_CHECKING:
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.tasks import Outcome, Stage


def offline_metrics(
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


def rounded(losses: Any) -> list[float]:
    """Test pairs' losses as a result stores them (``provenance.test_losses``): six
    significant digits, a thousand pairs in about 12 kB."""
    import numpy as np

    return [float(f"{value:.6g}") for value in np.asarray(losses, dtype=np.float64)]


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
    losses = pair_losses(prediction, test.labels)
    rl_ci = bootstrap_mean_ci(losses)
    metrics = offline_metrics(
        scores["rl"],
        scores["median_t_m"],
        scores["median_r_rad"],
        int(scores["n"]),
        rl_ci=rl_ci,
        rl_shuffled=scores["rl"],
        rl_shuffled_ci=rl_ci,
    )
    metrics["params"] = MetricValue(value=0.0)
    return metrics, {
        "weights": "none: the training set's mean label",
        "label_mean": mean.tolist(),
        "test_losses": rounded(losses),
    }
