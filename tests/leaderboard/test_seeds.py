"""Boards from rows trained under several seeds: the mean over seeds with a two-level interval,
every seed's value kept, and groups of rows the board cannot tell apart."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vsbench.leaderboard import table
from vsbench.leaderboard.render import to_csv, to_html, to_json, to_latex, to_markdown
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import SuiteSpec

EPISODES = 100
SPEC = SuiteSpec.model_validate(
    {
        "name": "toy",
        "version": 1,
        "primary_metric": "proximal_pe",
        "datasets": {"lsd": {}},
        "cells": [
            {"id": row, "task": "servo", "train": "lsd", "val": None, "test": None}
            for row in ("good", "close", "poor", "size_only")
        ],
        "metrics": {
            "size_mb": {"label": "size", "direction": "down"},
            "proximal_pe": {"label": "proximal PE", "direction": "down"},
            "proximal_converged": {"label": "converged", "direction": "up"},
        },
        "columns": ["size_mb", "proximal_pe", "proximal_converged"],
    }
)


def servo_result(cell: str, seed_index: int, final_pe: np.ndarray, **kw: object) -> CellResult:
    """A servo result whose metrics are what its episodes give, as the servo task writes."""
    converged = (final_pe < 0.01).tolist()
    episodes = {
        "start_pe": [0.1] * len(final_pe),
        "start_re": [0.05] * len(final_pe),
        "final_pe": final_pe.tolist(),
        "final_re": (final_pe / 2).tolist(),
        "converged": converged,
        "failed": [False] * len(final_pe),
    }
    metrics = {
        "size_mb": MetricValue(value=40.0),
        "proximal_pe": MetricValue(
            value=float(final_pe.mean()), spread=float(final_pe.std()), n=len(final_pe)
        ),
        "proximal_converged": MetricValue(value=float(np.mean(converged)), n=len(final_pe)),
    }
    fields = {
        "suite": "toy",
        "suite_version": 1,
        "cell": cell,
        "seed_index": seed_index,
        "profile": "quick",
        "status": "ok",
        "metrics": metrics,
        "provenance": {"episodes": {"proximal": episodes}},
        **kw,
    }
    return CellResult.model_validate(fields)


def trained(cell: str, offsets: list[float], noise: float = 0.004, seed: int = 0) -> list:
    """One result per seed: the row's seed ``k`` ends each shared episode at ``offsets[k]``
    plus that episode's difficulty (the same for every row) plus noise."""
    rng = np.random.default_rng(seed)
    difficulty = np.random.default_rng(99).gamma(2.0, 0.004, EPISODES)
    return [
        servo_result(cell, k, np.abs(offset + difficulty + rng.normal(0, noise, EPISODES)))
        for k, offset in enumerate(offsets)
    ]


def board_of(results: list[CellResult]) -> table.Leaderboard:
    return table.build(SPEC, "quick", results)


def test_rows_within_their_seed_spread_tie_and_a_clear_loser_does_not() -> None:
    results = [
        *trained("good", [0.030, 0.045, 0.038], seed=1),
        *trained("close", [0.036, 0.041, 0.033], seed=2),
        *trained("poor", [0.080, 0.085, 0.090], seed=3),
    ]
    board = board_of(results)
    groups = {row.cell: row.group for row in board.rows}
    assert groups["good"] == groups["close"] == "a"
    assert groups["poor"] == "b"
    assert [row.seeds for row in board.rows] == [3, 3, 3]
    assert "Holm" in board.ranking_note and "3 seeds" in board.ranking_note
    # The value is the mean over seeds; each seed's value is kept.
    good = board.rows[0]
    per_seed = [r.metrics["proximal_pe"].value for r in results[:3]]
    assert good.values["proximal_pe"].value == pytest.approx(np.mean(per_seed), rel=1e-12)
    assert good.seed_values["proximal_pe"] == per_seed
    assert good.values["proximal_pe"].n == 3 * EPISODES
    # The interval covers the seeds' spread: wider than seed 0's over its episodes alone.
    low, high = good.values["proximal_pe"].interval
    assert low < np.mean(per_seed) < high
    alone = table.build(SPEC, "quick", results[:1]).rows[0].values["proximal_pe"]
    assert alone.interval is None  # a one-seed result shows what its cell computed
    assert high - low > 4 * 2 * 1.96 * alone.spread / np.sqrt(EPISODES)
    # A metric without episodes (the size) is the mean over seeds, without an interval.
    assert good.values["size_mb"].value == 40.0 and good.values["size_mb"].interval is None


def test_the_best_group_is_marked_in_every_format_and_survives_json() -> None:
    results = [*trained("good", [0.03, 0.031]), *trained("poor", [0.07, 0.072], seed=5)]
    board = board_of(results)
    markdown = to_markdown(board)
    assert "| cell | seeds | group |" in markdown
    assert "| **good** | 2 | a |" in markdown and "| poor | 2 | b |" in markdown
    assert "two-level bootstrap over seeds and episodes" in markdown
    assert "<strong>good</strong>" in to_html(board)
    latex = to_latex(board)
    assert r"\textbf{good} & 2 & a &" in latex
    # The seed count's column has a one-letter title, which the caption explains.
    assert "\nCell & $n$ & Group &" in latex
    assert "$n$: the row's training seeds, its values their mean." in latex
    header = to_csv(board).splitlines()[0].split(",")
    assert header[:4] == ["cell", "status", "seeds", "group"]
    again = table.from_json(json.loads(to_json(board)))
    assert [(r.cell, r.group, r.seeds, r.seed_values) for r in again.rows] == [
        (r.cell, r.group, r.seeds, r.seed_values) for r in board.rows
    ]
    assert again.ranking_note == board.ranking_note
    assert to_markdown(again) == markdown


def test_a_one_seed_board_says_its_intervals_cover_episodes_only() -> None:
    board = board_of([*trained("good", [0.03]), *trained("poor", [0.07], seed=4)])
    markdown = to_markdown(board)
    assert "seeds" not in markdown.splitlines()[4]  # the header row: no seeds column
    assert "One training seed per row: the intervals cover the sampling of episodes" in markdown
    assert {row.cell: row.group for row in board.rows} == {"good": "a", "poor": "b"}
    latex = to_latex(board)
    assert "\nCell & Group &" in latex and "$n$" not in latex


def test_a_board_names_the_machine_and_commit_of_every_seed() -> None:
    from vsbench.leaderboard.table import from_json

    epyc = {"cpu": "AMD EPYC", "cpu_count": 2, "cpu_fast_bf16": False, "gpus": []}
    xeon = {"cpu": "Intel Xeon", "cpu_count": 2, "cpu_fast_bf16": True, "gpus": []}
    h100 = {"cpu": "Intel Xeon", "cpu_count": 16, "gpus": ["NVIDIA H100"]}
    good = trained("good", [0.03, 0.031, 0.032])
    machines = [(epyc, "aaaa1111"), (xeon, "bbbb2222"), (epyc, "aaaa1111")]
    good = [
        r.model_copy(update={"hardware": hw, "git_commit": commit, "cache_key": f"k{r.seed_index}"})
        for r, (hw, commit) in zip(good, machines, strict=True)
    ]
    poor = [r.model_copy(update={"hardware": h100}) for r in trained("poor", [0.07], seed=4)]
    board = board_of([*good, *poor])
    recorded = board.rows[0].provenance["trainings"]
    assert [(t["seed_index"], t["cache_key"], t["git_commit"]) for t in recorded] == [
        (0, "k0", "aaaa1111"),
        (1, "k1", "bbbb2222"),
        (2, "k2", "aaaa1111"),
    ]
    assert "trainings" not in board.rows[1].provenance  # one seed: its provenance is its own
    sentence = (
        "Computed on AMD EPYC (2 CPUs, no bf16) for 2 runs, Intel Xeon (2 CPUs, bf16) for 1 run "
        "and Intel Xeon (16 CPUs, NVIDIA H100, no bf16) for 1 run."
    )
    markdown = to_markdown(board)
    assert sentence in markdown
    assert "commit aaaa1111, bbbb2222, unknown." in markdown
    assert sentence in to_markdown(from_json(json.loads(to_json(board))))
    # A board published before each training was kept knows the first one's machine alone.
    del board.rows[0].provenance["trainings"]
    assert "for 1 run; the machines of 2 other runs are not recorded." in to_markdown(board)


def test_a_failed_seed_is_left_out_and_named() -> None:
    results = trained("good", [0.03, 0.031, 0.032])
    failed = results[1].model_copy(update={"status": "failed", "error": "RuntimeError: nan"})
    board = board_of([results[0], failed, results[2]])
    row = board.rows[0]
    assert row.status == "ok" and row.seeds == 2
    assert row.error == "seed 1: RuntimeError: nan"
    mean = np.mean(
        [results[0].metrics["proximal_pe"].value, results[2].metrics["proximal_pe"].value]
    )
    assert row.values["proximal_pe"].value == pytest.approx(mean, rel=1e-12)


def test_rows_on_other_episodes_are_compared_unpaired_and_rows_without_episodes_unranked() -> None:
    short = [servo_result("close", 0, np.full(60, 0.05))]
    bare = servo_result("size_only", 0, np.full(EPISODES, 0.05))
    bare = bare.model_copy(update={"provenance": {}})
    board = board_of([*trained("good", [0.03]), *short, bare])
    assert "unpaired" in board.ranking_note
    assert "Not ranked (no per-episode results): size_only." in board.ranking_note
    assert {row.cell: row.group for row in board.rows}["size_only"] == ""


def test_results_from_before_episodes_were_kept_give_no_ranking() -> None:
    old = [
        r.model_copy(update={"provenance": {}})
        for r in [*trained("good", [0.03]), *trained("poor", [0.07])]
    ]
    board = board_of(old)
    assert not board.ranked and board.ranking_note == ""
    assert "group" not in to_markdown(board)


def test_regression_rows_are_grouped_over_their_test_pairs() -> None:
    spec = SuiteSpec.model_validate(
        {
            "name": "offline",
            "primary_metric": "rl",
            "datasets": {"train": {}, "val": {"role": "val"}, "test": {"role": "test"}},
            "cells": [{"id": "a"}, {"id": "b"}, {"id": "c"}],
            "metrics": {"rl": {"label": "RL"}},
            "columns": ["rl"],
        }
    )
    # Each pair as hard for every row; rows a and b differ by noise alone, c is 5 % worse.
    hardness = np.random.default_rng(7).gamma(2.0, 0.002, 1000)

    def result(cell: str, scale: float, seed: int) -> CellResult:
        losses = hardness * scale * np.random.default_rng(seed).lognormal(0, 0.1, 1000)
        return CellResult(
            suite="offline", suite_version=1, cell=cell, profile="quick", status="ok",
            metrics={"rl": MetricValue(value=float(losses.mean()), n=1000)},
            provenance={"test_losses": losses.tolist()},
        )  # fmt: skip

    board = table.build(
        spec, "quick", [result("a", 1.0, 1), result("b", 1.0, 2), result("c", 1.05, 3)]
    )
    assert [row.group for row in board.rows] == ["a", "a", "b"]
    assert "1 seed and 1000 test pairs, paired by test pair" in board.ranking_note
