"""The builtin executors: ``local`` (this process, or a pool of processes) and ``ray``."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

from vsbench.api import CellFunction, Executor, UsageError


def _report_to_queue(queue: Any) -> Callable[[str, str], None]:
    def report(cell_id: str, stage: str) -> None:
        queue.put((cell_id, stage))

    return report


def _run_in_child(run_cell: CellFunction, cell: Any, queue: Any) -> Any:
    return run_cell(cell, _report_to_queue(queue))


class LocalExecutor(Executor):
    """Runs cells on this machine: one after another, or in ``--jobs N`` processes."""

    def run(
        self,
        cells: Iterable[Any],
        run_cell: CellFunction,
        report: Callable[[str, str], None],
    ) -> Iterator[tuple[Any, Any]]:
        cells = list(cells)
        if self.jobs <= 1:
            for cell in cells:
                yield cell, run_cell(cell, report)
            return
        yield from self._run_pool(cells, run_cell, report)

    def _run_pool(
        self, cells: list[Any], run_cell: CellFunction, report: Callable[[str, str], None]
    ) -> Iterator[tuple[Any, Any]]:
        import multiprocessing
        import queue as queue_module
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        # spawn, not fork: renderers and torch thread pools do not survive a fork.
        context = multiprocessing.get_context("spawn")
        with context.Manager() as manager, ProcessPoolExecutor(self.jobs, context) as pool:
            stages = manager.Queue()
            futures = {pool.submit(_run_in_child, run_cell, c, stages): c for c in cells}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                while True:
                    try:
                        report(*stages.get_nowait())
                    except queue_module.Empty:
                        break
                for future in done:
                    yield futures[future], future.result()


class RayExecutor(Executor):
    """Runs cells as Ray tasks on an existing cluster (``--address``) or a local one."""

    def run(
        self,
        cells: Iterable[Any],
        run_cell: CellFunction,
        report: Callable[[str, str], None],
    ) -> Iterator[tuple[Any, Any]]:
        try:
            import ray
        except ImportError:
            raise UsageError("the ray executor needs Ray: pip install 'vsbench[ray]'") from None
        started_here = not ray.is_initialized()
        if started_here:
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
        try:
            remote = ray.remote(num_cpus=1)(lambda cell: run_cell(cell, lambda *_: None))
            refs = {remote.remote(cell): cell for cell in cells}
            for cell in refs.values():
                report(cell.cell.id, "queued on ray")
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield refs[ref], ray.get(ref)
        finally:
            if started_here:
                ray.shutdown()
