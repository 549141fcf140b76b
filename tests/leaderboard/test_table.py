"""Which row a leaderboard marks best, and the local paths its provenance leaves out."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from vsbench.leaderboard import table
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import MetricSpec, SuiteSpec


def board(rows: list[tuple[str, str, float | None]], direction: str = "down") -> table.Leaderboard:
    """A one-column board (metric ``rl``) of ``(cell, status, value)`` rows; ``None``: the row
    has no value."""
    return table.Leaderboard(
        name="toy",
        description="",
        profile="smoke",
        primary_metric="rl",
        columns=["rl"],
        metrics={"rl": MetricSpec(label="RL", direction=direction)},
        rows=[
            table.Row(
                cell=cell,
                status=status,
                values={"rl": None if value is None else MetricValue(value=value)},
                paper={},
            )
            for cell, status, value in rows
        ],
    )


@pytest.mark.parametrize("direction", ["down", "up"])
def test_a_leading_nan_is_never_best(direction: str) -> None:
    rows = [("nan_net", "ok", math.nan), ("low_net", "ok", 0.2), ("high_net", "ok", 0.5)]
    best = "low_net" if direction == "down" else "high_net"
    assert board(rows, direction).best_row("rl") == best
    assert board(rows[::-1], direction).best_row("rl") == best


@pytest.mark.parametrize("direction", ["down", "up"])
def test_infinite_values_and_failed_rows_are_never_best(direction: str) -> None:
    # The failed row still holds a value that would win; the infinities would win too.
    winner = 0.0 if direction == "down" else 10.0
    rows = [
        ("failed_net", "failed", winner),
        ("minus_inf_net", "ok", -math.inf),
        ("inf_net", "ok", math.inf),
        ("empty_net", "ok", None),
        ("ok_net", "ok", 1.0),
        ("other_net", "ok", 2.0),
    ]
    assert board(rows, direction).best_row("rl") == (
        "ok_net" if direction == "down" else "other_net"
    )


def test_no_best_row_without_a_finite_value_of_an_ok_row() -> None:
    rows = [("nan_net", "ok", math.nan), ("failed_net", "failed", 0.1), ("empty_net", "ok", None)]
    assert board(rows).best_row("rl") is None
    assert board([]).best_row("rl") is None


HOME = "/data/vsbench"


@pytest.mark.parametrize(
    ("value", "published"),
    [
        (HOME, "$VSBENCH_HOME"),
        (f"{HOME}/cells/0123/artifact/lsd", "$VSBENCH_HOME/cells/0123/artifact/lsd"),
        # A sibling that shares the prefix is another folder, not the home.
        ("/data/vsbench-old/cells/0123", "/data/vsbench-old/cells/0123"),
        ("/elsewhere/data/vsbench/cells", "/elsewhere/data/vsbench/cells"),
        ("cells/0123/run", "cells/0123/run"),
        (3, 3),
        (None, None),
    ],
)
def test_paths_inside_the_home_are_written_relative_to_it(value: object, published: object) -> None:
    assert table._without_home(value, HOME) == published


def test_paths_are_rewritten_at_any_depth() -> None:
    nested = {"a": [f"{HOME}/x", {"b": f"{HOME}/y", "n": 1.5}], "c": ("kept", f"{HOME}/z")}
    assert table._without_home(nested, HOME) == {
        "a": ["$VSBENCH_HOME/x", {"b": "$VSBENCH_HOME/y", "n": 1.5}],
        "c": ("kept", f"{HOME}/z"),  # JSON has no tuples: provenance never holds one
    }


def test_provenance_of_a_result_carries_no_path_of_the_home(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home = tmp_path / "home"
    monkeypatch.setenv("VSBENCH_HOME", str(home))
    result = CellResult(
        suite="toy",
        suite_version=1,
        cell="lsd_only",
        profile="smoke",
        status="ok",
        config={"datasets": {"train": str(home / "datasets" / "abc")}, "epochs": 4},
        versions={"vsbench": "0.1.0"},
        git_commit="0123456789abcdef",
        seed=3,
        hardware={"cpu": "a CPU"},
        wall_time_s=12.5,
        provenance={
            "artifact": str(home / "cells" / "key" / "artifact"),
            "networks": [str(home / "cells" / "key" / "artifact" / "lsd"), "pretrained"],
            "data": str(tmp_path / "outside"),
        },
        cache_key="key",
        finished_at="2024-01-01T00:00:00",
    )
    assert table.provenance_of(result) == {
        "cache_key": "key",
        "git_commit": "0123456789abcdef",
        "versions": {"vsbench": "0.1.0"},
        "hardware": {"cpu": "a CPU"},
        "seed": 3,
        "wall_time_s": 12.5,
        "finished_at": "2024-01-01T00:00:00",
        "weights": {
            "artifact": "$VSBENCH_HOME/cells/key/artifact",
            "networks": ["$VSBENCH_HOME/cells/key/artifact/lsd", "pretrained"],
            "data": str(tmp_path / "outside"),  # outside the home: as it was
        },
        "config": {"datasets": {"train": "$VSBENCH_HOME/datasets/abc"}, "epochs": 4},
    }
    # The board built from the result publishes the same.
    spec = SuiteSpec.model_validate(
        {
            "name": "toy",
            "primary_metric": "rl",
            "datasets": {"train": {}, "val": {"role": "val"}, "test": {"role": "test"}},
            "cells": [{"id": "lsd_only", "task": "constant"}],
            "metrics": {"rl": {"label": "RL"}},
            "columns": ["rl"],
        }
    )
    (row,) = table.build(spec, "smoke", [result]).rows
    assert row.provenance == table.provenance_of(result)
    assert str(home) not in repr(row.provenance)
