"""A board row from all the trainings of its cell, and which rows the board can tell apart.

A row trained under several seeds (``vsbench suite run --seeds``) shows the mean over its
seeds, with a 95 % interval from a two-level bootstrap over seeds and episodes
(``vsbench.leaderboard.stats``). That needs each episode's outcome, which a servo result keeps
in ``provenance.episodes``; a metric without per-episode values (a model's size, a result
from before they were kept) shows the mean over seeds without an interval.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from vsbench.suites.results import CellResult, MetricValue

if TYPE_CHECKING:
    from vsbench.leaderboard.stats import Ranking

# Metrics whose units are test pairs (a regression or constant cell keeps each pair's loss in
# ``provenance.test_losses``), not episodes.
PAIR_METRICS = {"rl": "test_losses"}

# A servo metric ``<scenario>_<suffix>`` -> (the episode column it is computed from, the
# statistic over episodes). ``closer`` compares two columns and is built in ``unit_values``.
EPISODE_METRICS = {
    "pe": ("final_pe", "mean"),
    "re": ("final_re", "mean"),
    "pe_median": ("final_pe", "median"),
    "converged": ("converged", "mean"),
    "closer": ("final_pe", "mean"),
    "failed": ("failed", "mean"),
}


def rule_of(key: str, scenarios: list[str]) -> tuple[str, str] | None:
    """(scenario, rule) of a success rule's converged column (``<scenario>_converged_<rule>``,
    ``vsbench.leaderboard.success.column``), or None for any other key."""
    from vsbench.leaderboard.success import RULES

    for scenario in scenarios:
        rule = key.removeprefix(f"{scenario}_converged_")
        if rule != key and rule in RULES:
            return scenario, rule
    return None


def unit_values(result: CellResult, key: str) -> tuple[np.ndarray, str] | None:
    """Metric ``key`` of a result unit by unit (a servo result's episodes, a regression
    result's test pairs), and the statistic over units that gives the metric's value; None
    where the result keeps no such values."""
    from vsbench.leaderboard import success

    if result.status != "ok":
        return None
    if key in PAIR_METRICS:
        losses = result.provenance.get(PAIR_METRICS[key])
        return None if losses is None else (np.asarray(losses, dtype=np.float64), "mean")
    episodes = result.provenance.get("episodes")
    if not isinstance(episodes, dict):
        return None
    ruled = rule_of(key, list(episodes))
    if ruled is not None:
        scenario, rule = ruled
        shares = success.outcomes(rule, episodes[scenario], result.provenance, scenario)
        return None if shares is None else (shares, "mean")
    for scenario, columns in episodes.items():
        suffix = key.removeprefix(f"{scenario}_")
        if suffix == key or suffix not in EPISODE_METRICS or "final_pe" not in columns:
            continue
        column, statistic = EPISODE_METRICS[suffix]
        if suffix == "closer":
            final, start = np.asarray(columns["final_pe"]), np.asarray(columns["start_pe"])
            return (final < start).astype(np.float64), statistic
        if column not in columns:
            return None
        return np.asarray(columns[column], dtype=np.float64), statistic
    return None


def seed_of(*names: str) -> int:
    """A bootstrap seed from names (board, row, metric): the same interval on every rerun."""
    digest = hashlib.sha256("/".join(names).encode()).digest()
    return int.from_bytes(digest[:8], "little")


def combined(results: Sequence[CellResult], key: str, board: str) -> MetricValue | None:
    """Metric ``key`` of a row over the trainings ``results`` (its finished seeds): the mean
    over seeds, the mean of their spreads, and a two-level bootstrap interval where every seed
    kept its episodes. One result is shown as it is."""
    measured = [r.metrics.get(key) for r in results]
    if all(m is None for m in measured):
        # A column the board computes from the episodes (a success rule's share), with an
        # interval over seeds and episodes, or over episodes for one seed.
        return _bootstrapped(results, key, board, spread=None)
    if len(results) == 1 or any(m is None or m.value is None for m in measured):
        return measured[0] if len(results) == 1 else None
    spreads = [m.spread for m in measured]
    spread = None if any(s is None for s in spreads) else float(np.mean(spreads))
    found = _bootstrapped(results, key, board, spread)
    if found is None:
        value = float(np.mean([m.value for m in measured]))
        return MetricValue(value=value, spread=spread, n=sum(m.n for m in measured))
    return found


def _bootstrapped(
    results: Sequence[CellResult], key: str, board: str, spread: float | None
) -> MetricValue | None:
    """The row value of ``key`` from every seed's units, with its two-level interval; None
    where a seed kept no units or the seeds' unit counts differ."""
    from vsbench.leaderboard.stats import two_level_interval

    units = [unit_values(r, key) for r in results]
    if any(u is None for u in units) or len({len(u[0]) for u in units}) != 1:
        return None
    arrays, statistic = [u[0] for u in units], units[0][1]
    interval = two_level_interval(arrays, statistic, seed=seed_of(board, results[0].cell, key))
    return MetricValue(
        value=interval.value,
        spread=spread,
        n=sum(len(a) for a in arrays),
        ci_low=interval.low,
        ci_high=interval.high,
    )


def ranking(
    rows: dict[str, Sequence[CellResult]], key: str, higher_is_better: bool, board: str
) -> Ranking | None:
    """Letters for the rows by metric ``key`` from paired comparisons over their shared
    episodes and over seeds (``stats.rank_groups``), among the rows whose every finished seed
    kept its episodes; None where fewer than two rows can be compared."""
    from vsbench.leaderboard.stats import rank_groups

    values: dict[str, list[np.ndarray]] = {}
    statistic = "mean"
    for cell, results in rows.items():
        units = [unit_values(r, key) for r in results if r.status == "ok"]
        if units and all(u is not None for u in units):
            values[cell] = [u[0] for u in units]
            statistic = units[0][1]
    if len(values) < 2:
        return None
    return rank_groups(
        values, higher_is_better=higher_is_better, statistic=statistic, seed=seed_of(board, key)
    )


def unit_name(key: str) -> str:
    """What a metric's units are called in a board's footer."""
    return "test pairs" if key in PAIR_METRICS else "episodes"
