"""The field's success rules, computed by the board from each episode's start and final
errors: vsbench's, CNS's (relative to the camera's distance) and ViT-VS's (a 90 % reduction)."""

from __future__ import annotations

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.leaderboard import success, table
from vsbench.leaderboard.render import to_markdown
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import SuiteSpec

# Four episodes, each a case the rules tell apart (the camera 1 m above the target).
EPISODES = {
    "start_pe": [0.20, 0.20, 0.05, 0.30],
    "start_re": [0.10, 0.10, 0.02, 0.20],
    "final_pe": [0.005, 0.05, 0.006, 0.02],
    "final_re": [0.005, 0.05, 0.001, 0.19],
    "converged": [True, False, True, False],
    "failed": [False] * 4,
}
# vsbench: < 1 cm and < 1° (0.01745 rad); cns: < 0.1 m and < 10° (0.1745 rad);
# vitvs: final <= 10 % of start for both errors.
EXPECTED = {
    "vsbench": [1, 0, 1, 0],
    "cns": [1, 1, 1, 0],
    "vitvs": [1, 0, 0, 0],
}
PROVENANCE = {
    "episodes": {"proximal": EPISODES},
    "runs": {"proximal": {"scene": {"camera_height": 1.0}}},
}


@pytest.mark.parametrize("rule", sorted(EXPECTED))
def test_each_rule_counts_the_episodes_it_defines(rule: str) -> None:
    shares = success.outcomes(rule, EPISODES, PROVENANCE, "proximal")
    assert shares.tolist() == EXPECTED[rule]


def test_cns_is_relative_to_the_cameras_distance() -> None:
    far = {"runs": {"proximal": {"scene": {"camera_height": 2.0}}}}
    near = {"runs": {"proximal": {"scene": {"camera_height": 0.3}}}}
    # 5 cm is within 10 % of 2 m, not of 0.3 m.
    assert success.outcomes("cns", EPISODES, far, "proximal").tolist()[1] == 1
    assert success.outcomes("cns", EPISODES, near, "proximal").tolist()[1] == 0
    assert success.outcomes("cns", EPISODES, {}, "proximal") is None  # no camera height kept


def spec(rules: list[str]) -> SuiteSpec:
    return SuiteSpec.model_validate(
        {
            "name": "toy",
            "primary_metric": "proximal_pe",
            "datasets": {"lsd": {}},
            "cells": [{"id": "a", "task": "servo", "train": "lsd", "val": None, "test": None}],
            "metrics": {
                "proximal_pe": {"label": "proximal PE"},
                "proximal_converged": {
                    "label": "proximal converged", "direction": "up", "scale": 100,
                    "format": ".0f", "unit": "%", "group": "proximal", "short": "converged",
                },
            },
            "columns": ["proximal_pe", "proximal_converged"],
            "success_rules": rules,
        }
    )  # fmt: skip


def result(provenance: dict) -> CellResult:
    return CellResult(
        suite="toy", suite_version=1, cell="a", profile="quick", status="ok",
        metrics={
            "proximal_pe": MetricValue(value=float(np.mean(EPISODES["final_pe"])), n=4),
            "proximal_converged": MetricValue(value=0.5, n=4),
        },
        provenance=provenance,
    )  # fmt: skip


def test_a_board_shows_a_converged_column_per_rule_beside_the_scenarios_own() -> None:
    board = table.build(spec(["vsbench", "cns", "vitvs"]), "quick", [result(PROVENANCE)])
    assert board.columns == [
        "proximal_pe",
        "proximal_converged",
        "proximal_converged_cns",
        "proximal_converged_vitvs",
    ]
    row = board.rows[0]
    assert row.values["proximal_converged_cns"].value == pytest.approx(0.75)
    assert row.values["proximal_converged_vitvs"].value == pytest.approx(0.25)
    assert row.values["proximal_converged_cns"].interval is not None
    assert board.metrics["proximal_converged_cns"].short == "converged (cns)"
    markdown = to_markdown(board)
    assert "proximal converged (cns) (%) ↑" in markdown
    assert "cns, PE < 10 % of the camera's distance to the target and RE < 10°" in markdown
    # Without its camera height a result has no cns share; the other rules still show.
    bare = {**PROVENANCE, "runs": {}}
    row = table.build(spec(["cns", "vitvs"]), "quick", [result(bare)]).rows[0]
    assert row.values["proximal_converged_cns"] is None
    assert row.values["proximal_converged_vitvs"].value == pytest.approx(0.25)


def test_the_default_rule_adds_no_column() -> None:
    board = table.build(spec(["vsbench"]), "quick", [result(PROVENANCE)])
    assert board.columns == ["proximal_pe", "proximal_converged"] and board.rules_note == ""


def test_an_unknown_rule_is_one_line_naming_the_allowed(tmp_path) -> None:
    from vsbench.suites.spec import load_spec

    path = tmp_path / "toy.yaml"
    text = (
        spec(["vsbench"])
        .model_dump_json()
        .replace('"success_rules":["vsbench"]', '"success_rules":["cnss"]')
    )
    path.write_text(text)
    with pytest.raises(UsageError) as error:
        load_spec(path)
    message = str(error.value)
    assert "\n" not in message
    assert (
        "field success_rules: unknown success rule 'cnss' (allowed: vsbench, cns, vitvs)" in message
    )


def test_the_rules_columns_stay_out_of_latex() -> None:
    from vsbench.leaderboard.render import to_latex

    board = table.build(spec(["cns", "vitvs"]), "quick", [result(PROVENANCE)])
    assert board.columns_for_latex("all") == ["proximal_pe", "proximal_converged"]
    assert "cns" not in to_latex(board, "all")
    assert success.is_rule_column("distal_converged_vitvs")
    assert not success.is_rule_column("distal_converged") and not success.is_rule_column("cns")


def test_every_rule_a_suite_may_name_is_defined_here() -> None:
    from vsbench.suites.spec import SUCCESS_RULES

    assert tuple(success.RULES) == SUCCESS_RULES
