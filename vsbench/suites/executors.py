"""The Executor interface: where and how suite cells run (``local`` and ``ray`` are plugins)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

# run_cell(cell, report) -> result; report(cell_id, stage) tells the display what is running.
CellFunction = Callable[[Any, Callable[[str, str], None]], Any]


class Executor:
    """Base class of executors; register subclasses through ``register_executors``.

    ``run`` calls ``run_cell(cell, report)`` for every cell and yields ``(cell, result)``
    as each finishes, in any order. ``run_cell`` returns failures as results; what it raises
    is an interrupt (a SIGINT or SIGTERM, as ``Interrupted``, a BaseException) in the process
    that ran it. ``run`` lets that propagate, as it does an interrupt in its own process, and
    then ends promptly: it stops the cells still running, rather than waiting for them, and
    yields no result for them (an interrupted cell must not be recorded as finished).
    """

    def __init__(self, jobs: int = 1, address: str | None = None) -> None:
        self.jobs = jobs
        self.address = address

    def run(
        self,
        cells: Iterable[Any],
        run_cell: CellFunction,
        report: Callable[[str, str], None],
    ) -> Iterator[tuple[Any, Any]]:
        raise NotImplementedError(f"{type(self).__name__}.run")
