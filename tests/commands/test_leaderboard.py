"""`vsbench leaderboard show|publish` find results under the root a suite ran with."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from vsbench.atomic import write_json_atomic
from vsbench.cli import main
from vsbench.suites.results import CellResult, MetricValue, write_result

SPEC = {
    "name": "toy",
    "primary_metric": "rl",
    "datasets": {"train": {}, "test": {"role": "test"}},
    "cells": [{"id": "constant", "task": "constant", "val": None}],
    "metrics": {"rl": {"label": "RL", "format": ".4f"}},
    "columns": ["rl"],
}


def store(root: Path) -> Path:
    """What ``vsbench suite run toy --profile smoke --results ROOT`` leaves: ROOT/toy/smoke."""
    folder = root / "toy" / "smoke"
    write_json_atomic(folder / "suite.json", SPEC)
    cell = CellResult(
        suite="toy",
        suite_version=1,
        cell="constant",
        profile="smoke",
        status="ok",
        metrics={"rl": MetricValue(value=0.0123, n=32)},
    )
    write_result(folder / "constant.json", cell)
    return folder


@pytest.mark.parametrize("inner", [False, True], ids=["results_root", "results_folder"])
def test_publish_takes_the_root_suite_run_took(
    tmp_path: Path, inner: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = store(tmp_path / "results")
    given = folder if inner else tmp_path / "results"
    out = tmp_path / "boards"
    argv = ["leaderboard", "publish", "toy", "--profile", "smoke", "--results", str(given)]
    assert main([*argv, "--out", str(out), "--formats", "md,json"]) == 0
    board = json.loads((out / "toy.json").read_text())
    assert board["rows"][0]["cell"] == "constant"
    assert "0.0123" in (out / "toy.md").read_text()
    assert capsys.readouterr().out.split() == [str(out / "toy.md"), str(out / "toy.json")]


def test_published_files_are_readable_by_others(tmp_path: Path) -> None:
    store(tmp_path / "results")
    out = tmp_path / "boards"
    argv = ["leaderboard", "publish", "toy", "--profile", "smoke"]
    previous = os.umask(0o022)  # what most systems set
    try:
        assert main([*argv, "--results", str(tmp_path / "results"), "--out", str(out)]) == 0
    finally:
        os.umask(previous)
    modes = {path.name: stat.S_IMODE(path.stat().st_mode) for path in out.iterdir()}
    assert len(modes) == 6 and set(modes.values()) == {0o644}, modes


def test_missing_results_name_the_folder_and_the_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "elsewhere"
    assert main(["leaderboard", "show", "toy", "--profile", "smoke", "--results", str(root)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("vsbench: error: no results of suite 'toy' (profile smoke) in ")
    assert error.endswith(f"vsbench suite run toy --profile smoke --results {root}")
    assert "\n" not in error


def test_show_prints_the_board_and_what_its_intervals_cover(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store(tmp_path / "results")
    argv = ["leaderboard", "show", "toy", "--profile", "smoke"]
    assert main([*argv, "--results", str(tmp_path / "results")]) == 0
    out = capsys.readouterr().out
    assert "toy (profile smoke)" in out and "│ constant " in out and "0.0123" in out
    # The footer, as the published boards carry it, without markdown's backticks.
    assert "Profile smoke, 1 cell, vsbench" in out
    assert "One training seed per row: the intervals cover" in out


@pytest.mark.parametrize(("columns", "widest"), [(None, 140), ("60", 60)])
def test_piped_show_is_page_wide_unless_columns_says(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    columns: str | None,
    widest: int,
) -> None:
    store(tmp_path / "results")
    if columns is None:
        monkeypatch.delenv("COLUMNS", raising=False)
    else:
        monkeypatch.setenv("COLUMNS", columns)
    argv = ["leaderboard", "show", "toy", "--profile", "smoke"]
    assert main([*argv, "--results", str(tmp_path / "results")]) == 0
    lines = capsys.readouterr().out.splitlines()
    # The footer is one long line: it wraps at a word near the width.
    assert widest - 20 < max(len(line) for line in lines) <= widest
