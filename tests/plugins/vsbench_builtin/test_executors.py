"""The local executor: cells in order in this process, or as they finish in a process pool."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from vsbench import plugins


@dataclass(frozen=True)
class Cell:
    id: str
    seconds: float = 0.0


def run_cell(cell: Cell, report) -> tuple[str, int]:
    import time

    report(cell.id, "running")
    time.sleep(cell.seconds)
    return cell.id, os.getpid()


def test_one_job_runs_every_cell_here_in_order() -> None:
    executor = plugins.get("executor", "local").obj(jobs=1)
    stages: list[tuple[str, str]] = []
    done = list(executor.run([Cell("a"), Cell("b")], run_cell, lambda *s: stages.append(s)))
    assert [(cell.id, result) for cell, result in done] == [
        ("a", ("a", os.getpid())),
        ("b", ("b", os.getpid())),
    ]
    assert stages == [("a", "running"), ("b", "running")]


def test_two_jobs_run_in_other_processes_and_yield_as_cells_finish(monkeypatch) -> None:
    # Spawned workers take this sys.path and unpickle run_cell by importing this module.
    monkeypatch.syspath_prepend(str(Path(__file__).parents[3]))
    executor = plugins.get("executor", "local").obj(jobs=2)
    stages: list[tuple[str, str]] = []
    cells = [Cell("slow", 1.5), Cell("fast", 0.0)]
    done = list(executor.run(cells, run_cell, lambda *s: stages.append(s)))
    assert [cell.id for cell, _ in done] == ["fast", "slow"]
    assert all(pid != os.getpid() for _, (_, pid) in done)
    assert sorted(stages) == [("fast", "running"), ("slow", "running")]
