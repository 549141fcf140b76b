"""The Executor interface: where and how suite cells run (``local`` and ``ray`` are plugins)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

from vsbench.errors import UsageError

# run_cell(cell, report) -> result; report(cell_id, stage) tells the display what is running.
CellFunction = Callable[[Any, Callable[[str, str], None]], Any]


def check_cell_resources(cpus_per_cell: int | None, gpus_per_cell: float | None) -> None:
    """Raise a one-line ``UsageError`` for a per-cell reservation no executor could make.

    ``None`` leaves the choice to the executor. A cell trains one network on one device, so it
    has no use for more than one GPU; a fraction shares one GPU between cells.
    """
    if cpus_per_cell is not None and (
        isinstance(cpus_per_cell, bool) or not isinstance(cpus_per_cell, int) or cpus_per_cell < 1
    ):
        raise UsageError(
            f"--cpus-per-cell must be a whole number of CPUs, 1 or more (got {cpus_per_cell!r})"
        )
    if gpus_per_cell is not None and (
        isinstance(gpus_per_cell, bool)
        or not isinstance(gpus_per_cell, int | float)
        or not 0 <= gpus_per_cell <= 1
    ):
        raise UsageError(
            "--gpus-per-cell must be 0, 1 or a fraction between them (0.5: two cells share a "
            f"GPU) (got {gpus_per_cell!r})"
        )


class Executor:
    """Base class of executors; register subclasses through ``register_executors``.

    ``run`` calls ``run_cell(cell, report)`` for every cell and yields ``(cell, result)``
    as each finishes, in any order. ``run_cell`` returns failures as results; what it raises
    is an interrupt (a SIGINT or SIGTERM, as ``Interrupted``, a BaseException) in the process
    that ran it. ``run`` lets that propagate, as it does an interrupt in its own process, and
    then ends promptly: it stops the cells still running, rather than waiting for them, and
    yields no result for them (an interrupted cell must not be recorded as finished).

    ``cpus_per_cell`` / ``gpus_per_cell``: what an executor that schedules cells on shared
    machines reserves for each (``None``: its default); one that runs cells here may ignore
    them.
    """

    def __init__(
        self,
        jobs: int = 1,
        address: str | None = None,
        cpus_per_cell: int | None = None,
        gpus_per_cell: float | None = None,
    ) -> None:
        check_cell_resources(cpus_per_cell, gpus_per_cell)
        self.jobs = jobs
        self.address = address
        self.cpus_per_cell = cpus_per_cell
        self.gpus_per_cell = gpus_per_cell

    def run(
        self,
        cells: Iterable[Any],
        run_cell: CellFunction,
        report: Callable[[str, str], None],
    ) -> Iterator[tuple[Any, Any]]:
        raise NotImplementedError(f"{type(self).__name__}.run")
