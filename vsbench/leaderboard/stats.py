"""Significance on a board: a row's value with an interval over training seeds and units, paired
comparisons of rows, and the compact letter display of the rows that do not differ.

A row is scored under several independent training seeds, each on the same evaluation units
(servo episodes or test pairs) in the same order across rows and seeds: one 1-D array of unit
scores per seed (0/1 for a converged share). Both sources of variation are resampled: another
training gives another network, and another draw of units gives another score.
"""

from __future__ import annotations

import hashlib
import json
import math
import string
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

import numpy as np

from vsbench.errors import UsageError, unknown_choice

K = TypeVar("K", bound=Hashable)

# The per-seed statistics over units, by name; each reduces an array along ``axis``.
STATISTICS: dict[str, Callable[..., Any]] = {"mean": np.mean, "median": np.median}

# Fewer replicates leave a 95 % interval's tails to two or three of them, and a p-value's floor,
# 2 / (resamples + 1), near the level it is compared with.
MIN_RESAMPLES = 100

# The names of letter groups, best first: as many as a board of a few dozen rows can need.
LETTERS = string.ascii_lowercase + string.ascii_uppercase


@dataclass(frozen=True)
class Interval:
    """A row value with its percentile interval, and the seeds and units per seed behind it."""

    value: float
    low: float
    high: float
    seeds: int
    units: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Ranking:
    """Which rows of a board differ: the letters of each row (rows sharing a letter do not
    differ significantly), the rows holding ``a``, and the adjusted p-value of every pair, keyed
    by the pair's names in board order. ``unpaired`` lists the pairs compared without pairing
    by unit, as their rows were scored on different numbers of units; ``seeds`` and ``units``
    are the fewest and the most of any row."""

    letters: dict[str, str]
    best: list[str]
    adjusted: dict[tuple[str, str], float]
    paired: bool
    correction: str = "Holm"
    alpha: float = 0.05
    statistic: str = "mean"
    seeds: tuple[int, int] = (0, 0)
    units: tuple[int, int] = (0, 0)
    unpaired: list[tuple[str, str]] = field(default_factory=list)

    def footer(self, unit: str = "episodes") -> str:
        """One sentence for the board's footer that says how the letters were found; ``unit``
        is the plural name of a unit (``episodes``, ``test pairs``)."""
        one = _singular(unit)
        method = "two-level bootstrap"
        if self.statistic != "mean":
            method += f" of per-seed {self.statistic}s"
        over = f"over {_count(self.seeds, 'seeds')} and {_count(self.units, unit)}"
        if not self.unpaired:
            pairing = f"paired by {one}"
        elif len(self.unpaired) == len(self.adjusted):
            pairing = f"unpaired, as the rows were evaluated on different {unit}"
        else:
            pairs = ", ".join(f"{first} vs {second}" for first, second in self.unpaired)
            pairing = (
                f"paired by {one} except {pairs}, unpaired as those rows were evaluated on "
                f"different {unit}"
            )
        return (
            f"Rows sharing a letter do not differ significantly ({method} {over}, {pairing}; "
            f"{self.correction}-corrected, α = {self.alpha:g})."
        )


def row_value(values: Sequence[np.ndarray], statistic: str = "mean") -> float:
    """The value of a row: the per-seed ``statistic`` over units, averaged over seeds."""
    function = _statistic(statistic)
    return float(function(_seeds(values), axis=1).mean())


def two_level_interval(
    values: Sequence[np.ndarray],
    statistic: str = "mean",
    *,
    resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Interval:
    """The row value with a two-level (hierarchical) percentile bootstrap interval.

    Each replicate draws as many seeds as the row has, with replacement, and one resample of
    the units, with replacement, that scores every drawn seed; its value is the mean over the
    drawn seeds of their ``statistic``. Every seed was scored on the same units (the same
    episodes or test pairs), so the units' draw is one for all seeds: drawing it per seed would
    average the units' variation away by the number of seeds. ``low`` and ``high`` are the
    ``(1 − confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of the replicates. With one
    seed this is a bootstrap over units. The same values and ``seed`` give the same interval.
    """
    function = _statistic(statistic)
    _check_resamples(resamples)
    _check_fraction("confidence", confidence)
    scores = _seeds(values)
    seeds, units = scores.shape
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    drawn = rng.integers(0, seeds, size=(resamples, seeds))
    picks = rng.integers(0, units, size=(resamples, units))
    per_seed = np.empty((resamples, seeds))
    # One pass per place in the draw (as many as seeds, a handful), each over every replicate
    # and unit at once.
    for place in range(seeds):
        per_seed[:, place] = function(scores[drawn[:, place, None], picks], axis=1)
    tail = (1.0 - confidence) / 2
    low, high = np.quantile(per_seed.mean(axis=1), [tail, 1.0 - tail])
    value = float(function(scores, axis=1).mean())
    return Interval(value=value, low=float(low), high=float(high), seeds=seeds, units=units)


def paired(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> bool:
    """Whether rows ``a`` and ``b`` can be compared unit by unit: every seed of both was scored
    on the same number of units. Rows scored on different units (a suite whose episode count
    changed between them) are not paired."""
    lengths = {len(np.asarray(array).ravel()) for array in [*a, *b]}
    return len(lengths) == 1


def difference_pvalue(
    a: Sequence[np.ndarray],
    b: Sequence[np.ndarray],
    statistic: str = "mean",
    *,
    resamples: int = 2000,
    seed: int = 0,
    paired: bool = True,
) -> float:
    """The two-sided bootstrap p-value of ``row_value(a) − row_value(b) = 0``.

    The seeds of ``a`` and of ``b`` are independent trainings, so each replicate draws each
    row's seeds on its own, with replacement. The units are shared: with ``paired`` one resample
    of unit indices per replicate scores every drawn seed of both rows, so what a unit does to
    both rows cancels in the difference; without it each row draws its own resample of units
    (still one per replicate for all of that row's seeds). A replicate's difference ``D*`` is
    the difference of the rows' means over drawn seeds of their ``statistic``.

    The p-value is the percentile form, not recentred: twice the smaller tail of the
    replicates at zero, ``min(1, 2 · min(P*(D* ≤ 0), P*(D* ≥ 0)))``, the smallest level at which
    the percentile interval of the difference leaves out zero. Each tail is counted as
    ``(count + 1) / (resamples + 1)``, so a p-value is never zero: ``resamples`` replicates
    cannot show one below that.
    """
    function = _statistic(statistic)
    _check_resamples(resamples)
    first = _seeds(a, "the first row")
    second = _seeds(b, "the second row")
    if paired and first.shape[1] != second.shape[1]:
        raise UsageError(
            f"rows scored on {first.shape[1]} and {second.shape[1]} units cannot be compared "
            "unit by unit; compare them with paired=False"
        )
    return _difference_pvalue(first, second, function, resamples, seed, paired)


def holm(pvalues: Mapping[K, float]) -> dict[K, float]:
    """Holm–Bonferroni adjusted p-values, in the order of ``pvalues``: the ``i``-th smallest of
    ``m`` is multiplied by ``m − i + 1``, capped at 1, and raised to the largest adjusted value
    before it, so that a smaller p-value never gets a larger adjusted one."""
    for key, value in pvalues.items():
        if not 0.0 <= value <= 1.0:  # a NaN fails too, and would sort anywhere
            raise UsageError(f"p-value of {key!r} is not in [0, 1]: {value!r}")
    ordered = sorted(pvalues, key=lambda key: pvalues[key])
    count = len(ordered)
    adjusted: dict[K, float] = {}
    running = 0.0
    for place, key in enumerate(ordered):
        running = max(running, min(1.0, (count - place) * float(pvalues[key])))
        adjusted[key] = running
    return {key: adjusted[key] for key in pvalues}


def compact_letters(
    values: Mapping[str, float],
    different: Iterable[tuple[str, str]],
    *,
    higher_is_better: bool,
) -> dict[str, str]:
    """The compact letter display of the rows of ``values``: rows that share a letter are not
    significantly different, and every pair in ``different`` shares none.

    Insert and absorb (Piepho 2004): start with one group of every row; for each different pair
    split every group holding both into one without the first and one without the second, then
    drop every group inside another. Groups are lettered ``a, b, c, …`` by their members, best
    first, in the board's direction (the group of the best row gets ``a``); each row's letters
    are in letter order, and the rows in the order of ``values``.
    """
    names = list(values)
    for name, value in values.items():
        if not math.isfinite(value):
            raise UsageError(f"row {name!r} has a value that is not finite: {value!r}")
    pairs: list[tuple[str, str]] = []
    for first, second in different:
        for name in (first, second):
            if name not in values:
                raise UsageError(
                    f"the different pair ({first!r}, {second!r}) names no row {name!r}"
                )
        if first == second:
            raise UsageError(f"row {first!r} cannot differ from itself")
        pairs.append((first, second))
    groups: list[frozenset[str]] = [frozenset(names)] if names else []
    for first, second in pairs:
        split: list[frozenset[str]] = []
        for group in groups:
            if first in group and second in group:
                split += [group - {second}, group - {first}]
            else:
                split.append(group)
        groups = _absorb(split)
    sign = -1.0 if higher_is_better else 1.0
    best_first = sorted(names, key=lambda name: (sign * values[name], names.index(name)))
    rank = {name: place for place, name in enumerate(best_first)}
    groups.sort(key=lambda group: sorted(rank[name] for name in group))
    if len(groups) > len(LETTERS):
        raise UsageError(f"{len(groups)} letter groups are more than {len(LETTERS)} letters")
    return {
        name: "".join(LETTERS[place] for place, group in enumerate(groups) if name in group)
        for name in names
    }


def holm_resamples(pairs: int, alpha: float) -> int:
    """The fewest bootstrap replicates with which ``pairs`` Holm-corrected comparisons can
    reach ``alpha``: a p-value is at least 2 / (resamples + 1), and Holm multiplies the smallest
    by ``pairs``. Asks for ten times that resolution, so that a clear difference is not lost to
    the resampling's grain (with 2,000 replicates, 12 rows' 66 pairs could never differ)."""
    return math.ceil(20 * max(pairs, 1) / alpha)


def rank_groups(
    rows: Mapping[str, Sequence[np.ndarray]],
    *,
    higher_is_better: bool,
    statistic: str = "mean",
    alpha: float = 0.05,
    resamples: int = 2000,
    seed: int = 0,
) -> Ranking:
    """Which rows of a board differ significantly: a bootstrap p-value of the difference of
    every pair of rows (``difference_pvalue``: paired by unit where both rows were scored on the
    same number of units, unpaired where not), Holm-adjusted over all pairs; the pairs with an
    adjusted p-value below ``alpha`` differ, and ``compact_letters`` groups the rest.

    Each pair's resampling is seeded from ``seed`` and the pair's names, so a pair gets the same
    p-value on every run and in any row order.
    """
    function = _statistic(statistic)
    _check_fraction("alpha", alpha)
    _check_resamples(resamples)
    scores = {name: _seeds(values, f"row {name!r}") for name, values in rows.items()}
    names = list(scores)
    resamples = max(resamples, holm_resamples(len(names) * (len(names) - 1) // 2, alpha))
    pvalues: dict[tuple[str, str], float] = {}
    unpaired: list[tuple[str, str]] = []
    for place, first in enumerate(names):
        for second in names[place + 1 :]:
            together = scores[first].shape[1] == scores[second].shape[1]
            if not together:
                unpaired.append((first, second))
            # By sorted names: which row is drawn first changes the draws, not the pair.
            low, high = sorted((first, second))
            pvalues[(first, second)] = _difference_pvalue(
                scores[low],
                scores[high],
                function,
                resamples,
                _pair_seed(seed, low, high),
                together,
            )
    adjusted = holm(pvalues)
    values = {name: float(function(scores[name], axis=1).mean()) for name in names}
    different = [pair for pair, value in adjusted.items() if value < alpha]
    letters = compact_letters(values, different, higher_is_better=higher_is_better)
    shapes = [array.shape for array in scores.values()] or [(0, 0)]
    return Ranking(
        letters=letters,
        best=[name for name in names if "a" in letters[name]],
        adjusted=adjusted,
        paired=not unpaired,
        alpha=alpha,
        statistic=statistic,
        seeds=(min(s for s, _ in shapes), max(s for s, _ in shapes)),
        units=(min(u for _, u in shapes), max(u for _, u in shapes)),
        unpaired=unpaired,
    )


def _difference_pvalue(
    first: np.ndarray,
    second: np.ndarray,
    function: Callable[..., Any],
    resamples: int,
    seed: int,
    paired: bool,
) -> float:
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    picks_first = rng.integers(0, first.shape[1], size=(resamples, first.shape[1]))
    if paired:
        picks_second = picks_first
    else:
        picks_second = rng.integers(0, second.shape[1], size=(resamples, second.shape[1]))
    differences = _replicates(first, picks_first, function, rng) - _replicates(
        second, picks_second, function, rng
    )
    below = np.count_nonzero(differences <= 0.0)
    above = np.count_nonzero(differences >= 0.0)
    return float(min(1.0, 2.0 * (min(below, above) + 1) / (resamples + 1)))


def _replicates(
    scores: np.ndarray, picks: np.ndarray, function: Callable[..., Any], rng: np.random.Generator
) -> np.ndarray:
    """The row value of each replicate: the row's seeds drawn with replacement, all of them
    scored on the replicate's units ``picks[replicate]``."""
    seeds = scores.shape[0]
    resamples = picks.shape[0]
    # Every seed under every resample of units (one pass per seed), then each replicate's pick.
    per_seed = np.stack([function(row[picks], axis=1) for row in scores])
    drawn = rng.integers(0, seeds, size=(resamples, seeds))
    return per_seed[drawn, np.arange(resamples)[:, None]].mean(axis=1)


def _pair_seed(seed: int, first: str, second: str) -> int:
    """The seed of one pair's resampling. Python's ``hash`` of a string changes from one process
    to the next, so it would change the p-values between runs."""
    digest = hashlib.sha256(json.dumps([seed, first, second]).encode()).digest()
    return int.from_bytes(digest[:8], "big")


def _seeds(values: Sequence[np.ndarray], what: str = "a row") -> np.ndarray:
    """The unit scores of a row as one ``(seeds, units)`` array; a one-line UsageError where a
    row has no seeds, a seed no units or a score that is not finite, or where its seeds were
    scored on different numbers of units (then they are not the same units)."""
    if len(values) == 0:
        raise UsageError(f"{what} has no seeds")
    arrays = []
    for number, array in enumerate(values, start=1):
        array = np.asarray(array, dtype=np.float64)
        where = f"seed {number} of {what}"
        if array.ndim != 1:
            raise UsageError(f"{where} is not a 1-D array of unit scores (shape {array.shape})")
        if array.size == 0:
            raise UsageError(f"{where} has no units")
        if not np.isfinite(array).all():
            raise UsageError(f"{where} has a score that is not finite")
        arrays.append(array)
    lengths = sorted({len(array) for array in arrays})
    if len(lengths) > 1:
        counts = ", ".join(str(length) for length in lengths)
        raise UsageError(
            f"the seeds of {what} were scored on different numbers of units ({counts})"
        )
    return np.stack(arrays)


def _statistic(name: str) -> Callable[..., Any]:
    if name not in STATISTICS:
        raise unknown_choice("statistic", name, list(STATISTICS))
    return STATISTICS[name]


def _check_resamples(resamples: int) -> None:
    if resamples < MIN_RESAMPLES:
        raise UsageError(f"resamples must be at least {MIN_RESAMPLES}, got {resamples!r}")


def _check_fraction(name: str, value: float) -> None:
    if not 0.0 < value < 1.0:  # a NaN fails too
        raise UsageError(f"{name} must be in (0, 1), got {value!r}")


def _absorb(groups: list[frozenset[str]]) -> list[frozenset[str]]:
    """``groups`` without repeats and without any group inside another."""
    unique: list[frozenset[str]] = []
    for group in groups:
        if group not in unique:
            unique.append(group)
    return [group for group in unique if not any(group < other for other in unique)]


def _singular(plural: str) -> str:
    return plural.removesuffix("s")


def _count(span: tuple[int, int], plural: str) -> str:
    """``3 seeds``, ``1 seed``, ``100–120 episodes``."""
    low, high = span
    noun = _singular(plural) if high == 1 else plural
    return f"{low} {noun}" if low == high else f"{low}–{high} {noun}"
