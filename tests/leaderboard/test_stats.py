"""Significance on a board: two-level bootstrap intervals over seeds and units, paired
comparisons of rows, Holm's correction and the compact letter display."""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.leaderboard.stats import (
    STATISTICS,
    Interval,
    compact_letters,
    difference_pvalue,
    holm,
    paired,
    rank_groups,
    row_value,
    two_level_interval,
)


def seeded_row(
    offsets: Sequence[float], *, units: int = 100, noise: float = 0.01, seed: int = 0
) -> list[np.ndarray]:
    """One seed per offset: the offset plus independent normal noise on each unit."""
    rng = np.random.default_rng(seed)
    return [offset + noise * rng.standard_normal(units) for offset in offsets]


def width(interval: Interval) -> float:
    return interval.high - interval.low


# --------------------------------------------------------------------------- ranking rows


def test_rows_closer_than_their_seed_spread_share_a_letter() -> None:
    rows = {
        "A": seeded_row([0.030, 0.045, 0.038], seed=1),
        "B": seeded_row([0.036, 0.041, 0.033], seed=2),
    }
    ranking = rank_groups(rows, higher_is_better=False)
    assert ranking.letters == {"A": "a", "B": "a"}
    assert ranking.best == ["A", "B"]
    assert ranking.adjusted[("A", "B")] > 0.05


@pytest.mark.parametrize(
    ("higher_is_better", "letters"),
    [(False, {"low": "a", "high": "b"}), (True, {"low": "b", "high": "a"})],
)
def test_rows_far_apart_get_different_letters_the_better_one_a(
    higher_is_better: bool, letters: dict[str, str]
) -> None:
    rows = {
        "low": seeded_row([0.020, 0.021, 0.019], noise=0.002, seed=3),
        "high": seeded_row([0.060, 0.061, 0.059], noise=0.002, seed=4),
    }
    ranking = rank_groups(rows, higher_is_better=higher_is_better)
    assert ranking.letters == letters
    assert ranking.best == [name for name, text in letters.items() if text == "a"]
    assert ranking.adjusted[("low", "high")] < 0.01


def test_a_ranking_is_reproducible_and_a_pair_does_not_depend_on_row_order() -> None:
    rows = {
        name: seeded_row([offset, offset + 0.004, offset - 0.003], seed=number)
        for number, (name, offset) in enumerate([("A", 0.03), ("B", 0.034), ("C", 0.05)])
    }
    ranking = rank_groups(rows, higher_is_better=False)
    assert rank_groups(rows, higher_is_better=False) == ranking
    backwards = rank_groups(dict(reversed(rows.items())), higher_is_better=False)
    by_pair = {frozenset(pair): p for pair, p in ranking.adjusted.items()}
    assert {frozenset(pair): p for pair, p in backwards.adjusted.items()} == by_pair
    assert list(backwards.letters) == ["C", "B", "A"]
    assert backwards.letters == ranking.letters
    assert rank_groups(rows, higher_is_better=False, seed=1).adjusted != ranking.adjusted


def test_the_footer_names_seeds_units_pairing_and_correction() -> None:
    rows = {name: seeded_row([0.03, 0.04, 0.05], seed=number) for number, name in enumerate("AB")}
    ranking = rank_groups(rows, higher_is_better=False)
    assert ranking.paired and ranking.correction == "Holm"
    assert ranking.footer() == (
        "Rows sharing a letter do not differ significantly (two-level bootstrap over 3 seeds "
        "and 100 episodes, paired by episode; Holm-corrected, α = 0.05)."
    )
    one_seed = rank_groups(
        {"A": rows["A"][:1], "B": rows["B"][:1]}, higher_is_better=False, alpha=0.01
    )
    assert one_seed.footer(unit="test pairs") == (
        "Rows sharing a letter do not differ significantly (two-level bootstrap over 1 seed "
        "and 100 test pairs, paired by test pair; Holm-corrected, α = 0.01)."
    )
    median = rank_groups(rows, higher_is_better=False, statistic="median")
    assert "(two-level bootstrap of per-seed medians over 3 seeds" in median.footer()


def test_rows_on_different_units_are_compared_unpaired_and_the_footer_says_so() -> None:
    rows = {
        "A": seeded_row([0.03, 0.04], seed=1),
        "B": seeded_row([0.03, 0.04, 0.05], seed=2),
        "C": seeded_row([0.03, 0.04], units=120, seed=3),
    }
    ranking = rank_groups(rows, higher_is_better=False)
    assert not ranking.paired
    assert ranking.unpaired == [("A", "C"), ("B", "C")]
    assert set(ranking.adjusted) == {("A", "B"), ("A", "C"), ("B", "C")}
    assert ranking.footer() == (
        "Rows sharing a letter do not differ significantly (two-level bootstrap over 2–3 seeds "
        "and 100–120 episodes, paired by episode except A vs C, B vs C, unpaired as those rows "
        "were evaluated on different episodes; Holm-corrected, α = 0.05)."
    )
    alone = rank_groups({"A": rows["A"], "C": rows["C"]}, higher_is_better=False)
    assert alone.footer().endswith(
        "unpaired, as the rows were evaluated on different episodes; Holm-corrected, α = 0.05)."
    )


def test_a_board_of_one_row_gives_it_a() -> None:
    ranking = rank_groups({"A": seeded_row([0.03, 0.04])}, higher_is_better=True)
    assert ranking.letters == {"A": "a"} and ranking.best == ["A"]
    assert ranking.adjusted == {} and ranking.paired


# --------------------------------------------------------------------------- paired tests


def test_the_paired_test_finds_a_small_consistent_improvement_the_unpaired_one_misses() -> None:
    rng = np.random.default_rng(5)
    # Episodes differ far more from each other than the rows do: the same hard episodes are
    # hard for both, which pairing cancels and independent resampling does not.
    difficulty = 0.05 * rng.standard_normal(200)
    a = [
        0.5 + offset + difficulty + 0.001 * rng.standard_normal(200) for offset in (0, 5e-4, -5e-4)
    ]
    b = [seed - 0.002 for seed in a]
    assert paired(a, b)
    assert difference_pvalue(a, b) < 0.05
    assert difference_pvalue(a, b, paired=False) > 0.05


def test_a_pvalue_is_two_sided_above_zero_and_one_for_identical_rows() -> None:
    a = seeded_row([0.02, 0.021, 0.019], noise=0.001, seed=6)
    b = [seed + 0.03 for seed in a]
    forwards, backwards = difference_pvalue(a, b), difference_pvalue(b, a)
    assert forwards == backwards == pytest.approx(2 / 2001)
    assert type(forwards) is float
    assert difference_pvalue(a[:1], a[:1]) == 1.0
    assert difference_pvalue(a, b, seed=3, resamples=500) == pytest.approx(2 / 501)


def test_paired_needs_every_seed_of_both_rows_on_the_same_number_of_units() -> None:
    assert paired([np.zeros(5), np.ones(5)], [np.zeros(5)])
    assert not paired([np.zeros(5)], [np.zeros(6)])
    assert not paired([np.zeros(5), np.zeros(6)], [np.zeros(5)])


# --------------------------------------------------------------------------- intervals


def test_the_two_level_interval_is_wider_when_seeds_disagree() -> None:
    agree = seeded_row([0.5, 0.5, 0.5], units=200, noise=0.05, seed=7)
    disagree = [seed + offset for seed, offset in zip(agree, (-0.02, 0.0, 0.02), strict=True)]
    wide = two_level_interval(disagree)
    assert width(wide) > 2 * width(two_level_interval(agree))
    # The same scores as if they came from one seed: only the units are resampled.
    assert width(wide) > 2 * width(two_level_interval([np.concatenate(disagree)]))


def test_the_interval_covers_the_row_value_and_is_reproducible() -> None:
    values = seeded_row([0.03, 0.045, 0.038], seed=8)
    interval = two_level_interval(values)
    assert interval.value == pytest.approx(row_value(values))
    assert interval.low < interval.value < interval.high
    assert (interval.seeds, interval.units) == (3, 100)
    assert two_level_interval(values) == interval
    assert two_level_interval(values, seed=1) != interval
    assert interval.to_dict() == {
        "value": interval.value,
        "low": interval.low,
        "high": interval.high,
        "seeds": 3,
        "units": 100,
    }
    assert width(two_level_interval(values, confidence=0.5)) < width(interval)


def test_with_one_seed_the_interval_is_a_bootstrap_over_units() -> None:
    scores = np.random.default_rng(9).standard_normal(400)
    interval = two_level_interval([scores])
    expected = 2 * 1.96 * scores.std(ddof=1) / np.sqrt(len(scores))
    assert width(interval) == pytest.approx(expected, rel=0.2)
    assert (interval.seeds, interval.units) == (1, 400)


def test_the_median_statistic_is_the_mean_of_per_seed_medians() -> None:
    values = [np.array([1.0, 2.0, 100.0]), np.array([3.0, 4.0, 5.0])]
    assert set(STATISTICS) == {"mean", "median"}
    assert row_value(values, "median") == 3.0
    assert row_value(values) == pytest.approx((103 / 3 + 4) / 2)
    interval = two_level_interval(values, "median")
    assert interval.value == 3.0 and interval.low <= 3.0 <= interval.high
    # Converged shares: 0/1 unit scores.
    shares = [np.array([1, 1, 0, 1]), np.array([True, False, True, True])]
    assert row_value(shares) == 0.75


# --------------------------------------------------------------------------- Holm


def test_holm_against_a_hand_computed_example() -> None:
    adjusted = holm({"w": 0.01, "x": 0.04, "y": 0.03, "z": 0.005})
    assert list(adjusted) == ["w", "x", "y", "z"]
    assert list(adjusted.values()) == pytest.approx([0.03, 0.06, 0.06, 0.02])


def test_holm_is_capped_at_one_and_monotone() -> None:
    assert holm({"a": 0.6, "b": 0.7}) == {"a": 1.0, "b": 1.0}
    adjusted = holm({"a": 0.02, "b": 0.021, "c": 0.5})
    # 0.021 · 2 = 0.042 is below 0.02 · 3 = 0.06: raised to it, so the order holds.
    assert adjusted == pytest.approx({"a": 0.06, "b": 0.06, "c": 0.5})
    assert holm({}) == {}


# --------------------------------------------------------------------------- letters


def test_letters_of_overlapping_groups() -> None:
    values = {"A": 0.9, "B": 0.8, "C": 0.7, "D": 0.6}
    different = [("A", "C"), ("A", "D"), ("B", "D")]
    assert compact_letters(values, different, higher_is_better=True) == {
        "A": "a",
        "B": "ab",
        "C": "bc",
        "D": "c",
    }
    # Lower is better: D is best and its group gets a; the rows keep their order.
    assert compact_letters(values, different, higher_is_better=False) == {
        "A": "c",
        "B": "bc",
        "C": "ab",
        "D": "a",
    }


def test_letters_of_all_different_and_of_no_different_rows() -> None:
    values = {"B": 0.5, "A": 0.9, "C": 0.1}
    everything = list(itertools.combinations(values, 2))
    assert compact_letters(values, everything, higher_is_better=True) == {
        "B": "b",
        "A": "a",
        "C": "c",
    }
    assert compact_letters(values, [], higher_is_better=True) == {"B": "a", "A": "a", "C": "a"}
    assert compact_letters({}, [], higher_is_better=True) == {}


@pytest.mark.parametrize("seed", range(5))
def test_rows_share_a_letter_exactly_when_they_are_not_different(seed: int) -> None:
    rng = np.random.default_rng(seed)
    names = list("ABCDEFG")
    values = {name: float(value) for name, value in zip(names, rng.random(len(names)), strict=True)}
    pairs = list(itertools.combinations(names, 2))
    different = [pair for pair in pairs if rng.random() < 0.4]
    letters = compact_letters(values, different, higher_is_better=True)
    assert list(letters) == names
    for first, second in pairs:
        share = bool(set(letters[first]) & set(letters[second]))
        assert share == ((first, second) not in different), (first, second, letters)
    best = max(values, key=values.__getitem__)
    assert "a" in letters[best]
    for text in letters.values():
        assert text and list(text) == sorted(text)


# --------------------------------------------------------------------------- errors


ROW = [np.array([0.1, 0.2, 0.3])]

ERRORS = [
    (lambda: row_value([]), "a row has no seeds"),
    (lambda: row_value([ROW[0], np.array([])]), "seed 2 of a row has no units"),
    (lambda: row_value([np.ones((2, 2))]), "seed 1 of a row is not a 1-D array of unit scores"),
    (
        lambda: row_value([np.array([0.1, np.nan])]),
        "seed 1 of a row has a score that is not finite",
    ),
    (
        lambda: row_value([np.ones(3), np.ones(4)]),
        "the seeds of a row were scored on different numbers of units (3, 4)",
    ),
    (lambda: row_value(ROW, "mode"), "unknown statistic 'mode' (allowed: mean, median)"),
    (lambda: two_level_interval(ROW, "medain"), "did you mean median?"),
    (lambda: two_level_interval(ROW, resamples=99), "resamples must be at least 100, got 99"),
    (lambda: two_level_interval(ROW, confidence=1.0), "confidence must be in (0, 1), got 1.0"),
    (lambda: two_level_interval(ROW, confidence=0.0), "confidence must be in (0, 1), got 0.0"),
    (lambda: difference_pvalue(ROW, ROW, resamples=10), "resamples must be at least 100"),
    (lambda: difference_pvalue(ROW, [np.array([])]), "seed 1 of the second row has no units"),
    (
        lambda: difference_pvalue(ROW, [np.ones(4)]),
        "rows scored on 3 and 4 units cannot be compared unit by unit; compare them with "
        "paired=False",
    ),
    (lambda: rank_groups({"A": ROW}, higher_is_better=True, alpha=0), "alpha must be in (0, 1)"),
    (lambda: rank_groups({"A": ROW}, higher_is_better=True, alpha=1.5), "got 1.5"),
    (lambda: rank_groups({"A": ROW, "B": []}, higher_is_better=True), "row 'B' has no seeds"),
    (
        lambda: rank_groups({"A": ROW}, higher_is_better=True, statistic="max"),
        "unknown statistic 'max'",
    ),
    (lambda: holm({"x": float("nan")}), "p-value of 'x' is not in [0, 1]: nan"),
    (
        lambda: compact_letters({"A": 1.0}, [("A", "Z")], higher_is_better=True),
        "the different pair ('A', 'Z') names no row 'Z'",
    ),
    (
        lambda: compact_letters({"A": 1.0}, [("A", "A")], higher_is_better=True),
        "row 'A' cannot differ from itself",
    ),
    (
        lambda: compact_letters({"A": float("inf")}, [], higher_is_better=True),
        "row 'A' has a value that is not finite: inf",
    ),
]


@pytest.mark.parametrize(("call", "message"), ERRORS, ids=[message for _, message in ERRORS])
def test_bad_input_is_a_one_line_usage_error(call, message: str) -> None:
    with pytest.raises(UsageError, match=re.escape(message)) as raised:
        call()
    assert "\n" not in str(raised.value)


def test_twelve_clearly_different_rows_get_twelve_groups() -> None:
    """66 Holm-corrected pairs: with a fixed 2,000 replicates no p-value could fall below
    alpha, and every row tied with every other (the oracle with the worst row included)."""
    rng = np.random.default_rng(3)
    rows = {f"row{i}": [0.01 * i + 0.0005 * rng.random(100)] for i in range(12)}
    ranking = rank_groups(rows, higher_is_better=False)
    assert len(set(ranking.letters.values())) == 12, ranking.letters
    assert ranking.letters["row0"] == "a" and ranking.best == ["row0"]
