"""Load a suite's stored results and turn them into a leaderboard."""

from __future__ import annotations

import json
from pathlib import Path

from vsbench.errors import UsageError
from vsbench.leaderboard import table
from vsbench.suites import cache
from vsbench.suites.results import load_results
from vsbench.suites.spec import SuiteSpec


def results_folder(name: str, profile: str, results: Path | None = None) -> Path:
    """Where suite ``name`` keeps its results under ``profile``: ``ROOT/<suite>/<profile>`` of
    the results root ``results`` (what ``suite run --results`` took; default: the vsbench
    home's), or ``results`` itself where it is already such a folder."""
    if results is not None and (results / "suite.json").is_file():
        return results
    root = results if results is not None else cache.home() / "results"
    return root / name / profile


def load_board(name: str, profile: str = "quick", results: Path | None = None) -> table.Leaderboard:
    """The leaderboard of suite ``name`` from its results folder (spec and cell results)."""
    folder = results_folder(name, profile, results)
    spec_file = folder / "suite.json"
    if not spec_file.exists():
        raise UsageError(
            f"no results of suite '{name}' (profile {profile}) in {folder}; "
            f"run it first: vsbench suite run {name} --profile {profile}"
            + ("" if results is None else f" --results {results}")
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

    from vsbench.leaderboard.render import header_cells, row_texts

    out = Table(title=f"{board.name} (profile {board.profile})", title_justify="left")
    out.add_column("cell", no_wrap=True)
    for _, title, is_paper in header_cells(board):
        out.add_column(title, justify="right", style="dim" if is_paper else None)
    best = board.best_row(board.primary_metric)
    for row in board.rows:
        style = "bold" if row.cell == best else ("red" if row.status != "ok" else None)
        out.add_row(row.cell, *row_texts(board, row), style=style)
    return out
