"""The terminal's tables: what a suite run ends with (a value per metric, one table per
scenario) and `leaderboard show` (whole values, as many tables as the width needs); nothing cut."""

from __future__ import annotations

import pytest
from rich.console import Console

from vsbench.leaderboard import table
from vsbench.leaderboard.publish import summary_tables, terminal_table
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.runner import suite_files
from vsbench.suites.spec import load_spec


def board_of(name: str) -> table.Leaderboard:
    """Suite ``name``'s board with every metric of every row at a value of its own; the last
    row failed."""
    spec = load_spec(suite_files()[name][0])
    cells = spec.all_cells()
    stamp = {"suite": spec.name, "suite_version": spec.version, "profile": "quick"}
    stamp |= {"git_commit": "0123456789abcdef", "versions": {"vsbench": "0.1.0"}}
    results = [
        CellResult(
            cell=cell.id,
            status="ok",
            metrics={
                key: MetricValue(value=(i + 1) + 0.01 * k, spread=0.005, n=20)
                for k, key in enumerate(spec.columns)
            },
            **stamp,
        )
        for i, cell in enumerate(cells[:-1])
    ]
    failed = {"status": "failed", "error": "RuntimeError: synthetic"}
    results.append(CellResult(cell=cells[-1].id, metrics={}, **failed, **stamp))
    return table.build(spec, "quick", results)


def shown(board: table.Leaderboard, width: int) -> str:
    console = Console(width=width, record=True)
    console.print(summary_tables(board, width))
    return console.export_text()


def test_a_wide_board_prints_a_table_per_scenario_with_every_value_whole() -> None:
    board = board_of("switching")
    text = shown(board, 140)
    titles = [line.strip() for line in text.splitlines() if line.startswith("switching (")]
    assert titles == [
        "switching (profile quick): proximal",
        "switching (profile quick): distal",
        "switching (profile quick): perturbed",
    ]
    assert "…" not in text  # no value or header cut short
    assert max(len(line) for line in text.splitlines()) <= 140
    row = next(line for line in text.splitlines() if line.startswith("│ lsd_only "))
    # Values alone: no spread, no interval, no paper column.
    assert "±" not in text and "[" not in row and "paper" not in text
    # lsd_only is the second row: its proximal PE is 2 + 0.01 × the column's index (1).
    assert board.rows[1].cell == "lsd_only"
    assert f" {board.number('proximal_pe', 2.01)} │" in row
    last = next(line for line in text.splitlines() if line.startswith("│ cnn_dvs_128 "))
    assert "failed" in last


def test_the_run_summary_on_a_narrow_terminal_splits_a_scenario_rather_than_cut_it() -> None:
    board = board_of("switching")
    text = shown(board, 80)
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 80
    assert "…" not in text
    titles = [line.strip() for line in lines if line.startswith("switching (")]
    assert "switching (profile quick): proximal (1/2)" in titles
    assert len(titles) > 3
    # Every proximal value of lsd_only is in one of its rows: 2 + 0.01 × the column's index
    # among the suite's columns (those the fixture gives values).
    columns = load_spec(suite_files()["switching"][0]).columns
    keys = [key for key in columns if board.metrics[key].group == "proximal"]
    assert len(keys) == 5
    rows = " ".join(line for line in lines if line.startswith("│ lsd_only "))
    for key in keys:
        assert f" {board.number(key, 2 + 0.01 * columns.index(key))} │" in rows, key


def test_a_board_without_groups_is_one_table() -> None:
    text = shown(board_of("cnn_design"), 140)
    assert [line.strip() for line in text.splitlines() if line.startswith("cnn_design (")] == [
        "cnn_design (profile quick)"
    ]
    assert "…" not in text


def with_intervals(board: table.Leaderboard) -> table.Leaderboard:
    for row in board.rows:
        for measured in filter(None, row.values.values()):
            measured.ci_low, measured.ci_high = measured.value - 0.25, measured.value + 0.25
    return board


def shown_whole(board: table.Leaderboard, width: int) -> str:
    console = Console(width=width, record=True)
    console.print(terminal_table(board, width))
    return console.export_text()


@pytest.mark.parametrize("width", [80, 100, 140])
def test_show_splits_a_wide_board_into_tables_that_fit_and_cuts_no_value(width: int) -> None:
    board = with_intervals(board_of("switching"))
    text = shown_whole(board, width)
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= width
    assert "…" not in text
    titles = [line.strip() for line in lines if line.startswith("switching (")]
    scenarios = ["proximal", "distal", "perturbed"]
    assert [t for t in titles if not any(s in t for s in scenarios)] == []
    assert all(any(scenario in t for t in titles) for scenario in scenarios)
    # Every value keeps its spread on its line and its interval on the line under it.
    value = board.number("proximal_pe", 2.01)
    spread = board.number("proximal_pe", 0.005)
    interval = f"[{board.number('proximal_pe', 1.76)}, {board.number('proximal_pe', 2.26)}]"
    row = next(i for i, line in enumerate(lines) if line.startswith("│ lsd_only "))
    assert f"{value} ± {spread}" in lines[row]
    assert interval in lines[row + 1]


def test_show_puts_more_columns_in_a_table_the_wider_the_terminal() -> None:
    board = with_intervals(board_of("switching"))

    def tables(width: int) -> int:
        return sum(1 for line in shown_whole(board, width).splitlines() if "━┓" in line)

    assert tables(80) > tables(140) > tables(400) == 3  # one per scenario, at last
