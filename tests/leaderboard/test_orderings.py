"""Which of the paper's orderings a board reproduces, reverses or cannot resolve."""

from __future__ import annotations

import json

import numpy as np

from vsbench.leaderboard import table
from vsbench.leaderboard.orderings import REPRODUCED, REVERSED, UNRESOLVED
from vsbench.leaderboard.render import to_html, to_json, to_markdown
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import SuiteSpec

ROWS = ("ahead", "tied", "behind", "unpublished")
SPEC = SuiteSpec.model_validate(
    {
        "name": "orders",
        "version": 1,
        "primary_metric": "proximal_pe",
        "datasets": {"lsd": {}},
        "cells": [
            {"id": row, "task": "servo", "train": "lsd", "val": None, "test": None} for row in ROWS
        ],
        "metrics": {
            "size_mb": {"label": "size", "direction": "down"},
            "proximal_pe": {"label": "proximal PE", "direction": "down", "format": ".3f"},
        },
        "columns": ["size_mb", "proximal_pe"],
        # The paper: ahead < tied < behind on PE; by size, behind is the smallest.
        "paper": {
            "ahead": {"proximal_pe": 0.010, "size_mb": 60.0},
            "tied": {"proximal_pe": 0.020, "size_mb": 60.0},
            "behind": {"proximal_pe": 0.040, "size_mb": 30.0},
        },
    }
)


def seeds_of(cell: str, offsets: list[float], size: float, seed: int) -> list[CellResult]:
    """One result per seed; seed ``k`` ends the 100 shared episodes near ``offsets[k]``."""
    rng = np.random.default_rng(seed)
    difficulty = np.random.default_rng(7).gamma(2.0, 0.004, 100)  # the same for every row
    results = []
    for k, offset in enumerate(offsets):
        final = np.abs(offset + difficulty + rng.normal(0, 0.003, 100))
        columns = {
            "start_pe": [0.1] * 100,
            "start_re": [0.05] * 100,
            "final_pe": final.tolist(),
            "final_re": (final / 2).tolist(),
            "converged": (final < 0.01).tolist(),
        }
        metrics = {
            "size_mb": MetricValue(value=size),
            "proximal_pe": MetricValue(value=float(final.mean()), n=100),
        }
        fields = {
            "suite": "orders",
            "suite_version": 1,
            "cell": cell,
            "seed_index": k,
            "profile": "quick",
            "status": "ok",
            "metrics": metrics,
            "provenance": {"episodes": {"proximal": columns}},
        }
        results.append(CellResult.model_validate(fields))
    return results


def board() -> table.Leaderboard:
    results = [
        # behind is clearly worse than both, as the paper says; ahead and tied differ by less
        # than their seeds spread, so the board cannot order them.
        *seeds_of("ahead", [0.031, 0.040, 0.035], 40.0, 1),
        *seeds_of("tied", [0.036, 0.033, 0.039], 40.0, 2),
        *seeds_of("behind", [0.080, 0.085, 0.082], 45.0, 3),
        *seeds_of("unpublished", [0.001, 0.002, 0.001], 10.0, 4),
    ]
    return table.build(SPEC, "quick", results)


def verdicts(found: table.Leaderboard, metric: str) -> dict[tuple[str, str], str]:
    return {(o.better, o.worse): o.verdict for o in found.orderings if o.metric == metric}


def test_each_pair_the_paper_orders_gets_the_boards_verdict() -> None:
    found = board()
    # Rows without paper figures are not compared; all three PE pairs are.
    assert verdicts(found, "proximal_pe") == {
        ("ahead", "tied"): UNRESOLVED,
        ("ahead", "behind"): REPRODUCED,
        ("tied", "behind"): REPRODUCED,
    }
    tested = {(o.better, o.worse): o for o in found.orderings if o.metric == "proximal_pe"}
    assert tested[("ahead", "tied")].adjusted_p >= 0.05
    assert tested[("ahead", "behind")].adjusted_p < 0.05
    assert tested[("ahead", "behind")].paper == (0.010, 0.040)
    # A size does not vary: by value, and the paper's tie (ahead, tied: 60 and 60) is left out.
    assert verdicts(found, "size_mb") == {
        ("behind", "ahead"): REVERSED,
        ("behind", "tied"): REVERSED,
    }
    assert all(
        o.by_value and o.adjusted_p is None for o in found.orderings if o.metric == "size_mb"
    )


def test_the_orderings_are_in_the_markdown_html_and_json() -> None:
    found = board()
    markdown = to_markdown(found)
    assert "## The paper's orderings" in markdown
    assert "| size ↓ | 0 | 2 | 0 |" in markdown
    assert "| proximal PE ↓ | 2 | 0 | 1 |" in markdown
    assert "| ahead < tied | 0.010 < 0.020 |" in markdown
    page = to_html(found)
    assert "<h2>The paper's orderings</h2>" in page
    assert "<td>ahead &lt; tied</td><td>0.010 &lt; 0.020</td>" in page
    again = table.from_json(json.loads(to_json(found)))
    assert again.orderings == found.orderings
    assert to_markdown(again) == markdown


def test_a_board_without_paper_figures_has_no_orderings_section() -> None:
    spec = SuiteSpec.model_validate({**SPEC.model_dump(), "paper": {}})
    found = table.build(spec, "quick", seeds_of("ahead", [0.03], 40.0, 1))
    assert found.orderings == []
    assert "paper's orderings" not in to_markdown(found)
