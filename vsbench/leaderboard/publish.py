"""Load a suite's stored results and turn them into a leaderboard."""

from __future__ import annotations

import json
from pathlib import Path

from vsbench.errors import UsageError
from vsbench.leaderboard import table
from vsbench.leaderboard.results import load_results
from vsbench.suites import cache
from vsbench.suites.spec import SuiteSpec


def default_results(name: str, profile: str) -> Path:
    return cache.home() / "results" / name / profile


def load_board(name: str, profile: str = "quick", results: Path | None = None) -> table.Leaderboard:
    """The leaderboard of suite ``name`` from its results folder (spec and cell results)."""
    folder = results if results is not None else default_results(name, profile)
    spec_file = folder / "suite.json"
    if not spec_file.exists():
        raise UsageError(
            f"no results of suite '{name}' (profile {profile}) in {folder}; "
            f"run it first: vsbench suite run {name} --profile {profile}"
        )
    spec = SuiteSpec.model_validate(json.loads(spec_file.read_text()))
    if spec.name != name:
        raise UsageError(f"{folder} holds results of suite '{spec.name}', not '{name}'")
    results_list = [r for r in load_results(folder) if r.suite == name]
    profiles = {r.profile for r in results_list}
    shown = profiles.pop() if len(profiles) == 1 else profile
    return table.build(spec, shown, results_list)


def terminal_table(board: table.Leaderboard):  # -> rich.table.Table
    from rich.table import Table

    from vsbench.leaderboard.render import _header_cells, _row_texts

    out = Table(title=f"{board.name} (profile {board.profile})", title_justify="left")
    out.add_column("cell", no_wrap=True)
    for _, title, is_paper in _header_cells(board):
        out.add_column(title, justify="right", style="dim" if is_paper else None)
    best = board.best_row(board.primary_metric)
    for row in board.rows:
        style = "bold" if row.cell == best else ("red" if row.status != "ok" else None)
        out.add_row(row.cell, *_row_texts(board, row), style=style)
    return out
