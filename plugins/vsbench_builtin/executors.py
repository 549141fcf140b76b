"""The builtin executors: ``local`` (this process, or a pool of processes) and ``ray``."""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from vsbench.api import CellFunction, Executor, UsageError

# The queue on which a pool worker reports its cells' stages; set once per worker process.
_stages: Any = None


def _start_worker(stages: Any) -> None:
    """Set up a pool worker: its stage queue, and Ctrl-C left to the parent process."""
    global _stages
    _stages = stages
    # Ctrl-C reaches every process of the terminal: the parent alone stops the run (and ends
    # the workers), so that no worker prints its own traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _report(cell_id: str, stage: str) -> None:
    _stages.put((cell_id, stage))


def _run_in_child(run_cell: CellFunction, cell: Any) -> Any:
    return run_cell(cell, _report)


def _end_workers(pool: Any) -> None:
    """Kill the pool's worker processes now: what they run is abandoned, not awaited."""
    # ProcessPoolExecutor gets a public terminate_workers in Python 3.14; until then, its
    # processes. A killed worker breaks the pool, which then shuts down without waiting.
    for process in list((pool._processes or {}).values()):
        process.kill()
    pool.shutdown(wait=True, cancel_futures=True)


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
        stages = context.Queue()
        with ProcessPoolExecutor(
            self.jobs, context, initializer=_start_worker, initargs=(stages,)
        ) as pool:
            try:
                futures = {pool.submit(_run_in_child, run_cell, c): c for c in cells}
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                    while True:
                        try:
                            report(*stages.get_nowait())
                        except queue_module.Empty:
                            break
                    for future in done:
                        # run_cell returns failures as results: what a future raises is an
                        # interrupt in the worker (re-raised here), or a worker that died.
                        yield futures[future], future.result()
            except BaseException:
                # An interrupt, a dead worker, or a caller that stopped reading: leaving the
                # pool normally would wait for every running cell to finish.
                _end_workers(pool)
                raise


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
            on_sigterm = signal.getsignal(signal.SIGTERM)
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
            # ray.init makes SIGTERM exit at once (status 15); keep a handler that the caller
            # installed (the command line's stops the run and reports it in one line).
            if callable(on_sigterm):
                signal.signal(signal.SIGTERM, on_sigterm)
        pending: list[Any] = []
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
        except BaseException:
            # An interrupt or a caller that stopped reading: the cells still out are abandoned
            # (on a cluster they would otherwise run on).
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        finally:
            if started_here:
                ray.shutdown()
