"""The tables a suite run ends with: a value per metric, one table per scenario, nothing cut."""

from __future__ import annotations

from rich.console import Console

from vsbench.leaderboard import table
from vsbench.leaderboard.publish import summary_tables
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
    console.print(summary_tables(board))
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


def test_a_board_without_groups_is_one_table() -> None:
    text = shown(board_of("cnn_design"), 140)
    assert [line.strip() for line in text.splitlines() if line.startswith("cnn_design (")] == [
        "cnn_design (profile quick)"
    ]
    assert "…" not in text
