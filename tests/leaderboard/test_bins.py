"""Difficulty bins: converged share and median final PE per bin of start error, per row, from
the episodes a servo result keeps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.leaderboard import bins, table
from vsbench.leaderboard.render import to_json, to_markdown
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import SuiteSpec, load_spec

START_PE = np.array([0.02, 0.05, 0.08, 0.12, 0.15, 0.19])
START_RE = np.array([0.01, 0.02, 0.03, 0.05, 0.08, 0.10])


def spec(edges: dict | None = None) -> SuiteSpec:
    return SuiteSpec.model_validate(
        {
            "name": "toy",
            "primary_metric": "proximal_pe",
            "datasets": {"lsd": {}},
            "cells": [
                {"id": row, "task": "servo", "train": "lsd", "val": None, "test": None}
                for row in ("near_only", "everywhere")
            ],
            "metrics": {"proximal_pe": {"label": "proximal PE"}},
            "columns": ["proximal_pe"],
            "bins": {"proximal": edges} if edges else {},
        }
    )


def result(cell: str, seed_index: int, converged: list[bool], final_pe: list[float]) -> CellResult:
    episodes = {
        "start_pe": START_PE.tolist(),
        "start_re": START_RE.tolist(),
        "final_pe": final_pe,
        "final_re": [0.001] * 6,
        "converged": converged,
        "failed": [False] * 6,
    }
    return CellResult(
        suite="toy", suite_version=1, cell=cell, seed_index=seed_index, profile="quick",
        status="ok", metrics={"proximal_pe": MetricValue(value=float(np.mean(final_pe)))},
        provenance={"episodes": {"proximal": episodes}},
    )  # fmt: skip


# near_only converges from the three nearest starts only; everywhere from every other start,
# under two seeds that end at other distances.
RESULTS = [
    result("near_only", 0, [True] * 3 + [False] * 3, [0.004, 0.005, 0.006, 0.05, 0.08, 0.1]),
    result("everywhere", 0, [True, False] * 3, [0.002, 0.03, 0.002, 0.03, 0.002, 0.03]),
    result("everywhere", 1, [True, False] * 3, [0.004, 0.05, 0.004, 0.05, 0.004, 0.05]),
]


def test_the_default_bins_are_thirds_of_the_scenarios_limits() -> None:
    edges = bins.default_edges("proximal")
    translation, rotation = math.hypot(0.15, 0.15, 0.10), math.hypot(0.07, 0.07, 0.15)
    assert edges["translation"] == pytest.approx(
        [0, translation / 3, 2 * translation / 3, translation]
    )
    assert edges["rotation"] == pytest.approx([0, rotation / 3, 2 * rotation / 3, rotation])
    # The perturbed scenario starts within the proximal limits.
    assert bins.default_edges("perturbed") == edges
    assert bins.default_edges("distal") != edges


def test_each_bin_holds_its_episodes_and_their_shares() -> None:
    board = table.build(spec({"translation": [0.0, 0.1, 0.2]}), "quick", RESULTS)
    translation = board.difficulty["proximal"]["translation"]
    assert translation["edges"] == [0.0, 0.1, 0.2]
    near, anywhere = (translation["rows"][cell] for cell in ("near_only", "everywhere"))
    assert [b["n"] for b in near] == [3, 3]
    assert [b["converged"][0] for b in near] == [1.0, 0.0]
    assert [b["converged"][0] for b in anywhere] == pytest.approx([2 / 3, 1 / 3])
    # The median final PE of a bin, averaged over the seeds: (0.002 + 0.004) / 2 in bin 0.
    assert anywhere[0]["pe_median"][0] == pytest.approx(0.003)
    for item in [*near, *anywhere]:
        value, low, high = item["converged"]
        assert low <= value <= high
    # The rotation axis takes the default thirds: 0.0553 rad each.
    rotation = board.difficulty["proximal"]["rotation"]
    assert [b["n"] for b in rotation["rows"]["near_only"]] == [4, 2, 0]
    assert rotation["rows"]["near_only"][2]["converged"] is None  # no episode there


def test_the_section_is_in_the_markdown_and_survives_the_json() -> None:
    board = table.build(spec({"translation": [0.0, 0.1, 0.2]}), "quick", RESULTS)
    markdown = to_markdown(board)
    assert "## Difficulty bins" in markdown and "### proximal, start translation" in markdown
    assert "| cell | 0–10 cm | 10–20 cm |" in markdown
    assert "| near_only | 100 [100, 100] · 0.005 (n 3) | 0 [0, 0] · 0.080 (n 3) |" in markdown
    again = table.from_json(json.loads(to_json(board)))
    assert again.difficulty == json.loads(json.dumps(board.difficulty))
    assert to_markdown(again) == markdown


def test_results_without_final_errors_have_no_bins() -> None:
    old = [r.model_copy(update={"provenance": {}}) for r in RESULTS]
    board = table.build(spec(), "quick", old)
    assert board.difficulty == {} and "Difficulty bins" not in to_markdown(board)


@pytest.mark.parametrize(
    ("bins_text", "message"),
    [
        ("{proximl: {translation: [0, 0.1]}}", "unknown scenario 'proximl' (allowed: lsd, ssd,"),
        ("{proximal: {translation: [0.1, 0.05]}}", "bin edges are two or more increasing numbers"),
        ("{proximal: {translation: [0.1]}}", "bin edges are two or more increasing numbers"),
        ("{proximal: {rotation: [-0.1, 0.2]}}", "bin edges are two or more increasing numbers"),
        ("{proximal: {angle: [0, 0.1]}}", "unknown field 'angle' in bins.proximal"),
    ],
)
def test_a_bad_bin_spec_is_one_line(tmp_path, bins_text: str, message: str) -> None:
    text = json.dumps(spec().model_dump(mode="json", exclude={"bins"}))
    path = tmp_path / "toy.yaml"
    path.write_text(text[:-1] + f', "bins": {json.dumps(bins_text)}' + "}")
    path.write_text(path.read_text().replace(f'"{bins_text}"', bins_text))
    with pytest.raises(UsageError) as error:
        load_spec(path)
    assert "\n" not in str(error.value) and message in str(error.value)
