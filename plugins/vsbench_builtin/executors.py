"""The builtin executors: ``local`` (this process, or a pool of processes) and ``ray``."""

from __future__ import annotations

import signal
from collections import Counter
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


def _run_reserved(run_cell: CellFunction, cell: Any, cpus: int, gpus: float) -> Any:
    """Run one cell in a Ray task with what the task reserved: ``cpus`` torch threads, and no
    GPU where it reserved none."""
    import os

    if gpus == 0:
        # Ray leaves the GPUs of a task that reserved none visible, and Lightning would train
        # on them; this must come before torch first touches CUDA.
        os.environ["CUDA_VISIBLE_DEVICES"] = ""
    # Ray sets OMP_NUM_THREADS to the task's CPUs only where the node's environment leaves it
    # unset; the variable is for the processes a cell starts (render and loader workers).
    os.environ["OMP_NUM_THREADS"] = str(cpus)
    import torch

    torch.set_num_threads(cpus)
    return run_cell(cell, lambda *_: None)


def _check_feasible(nodes: list[dict[str, Any]], cpus: int, gpus: float) -> None:
    """Raise a one-line UsageError where no node of the cluster could run a cell: Ray would
    keep such tasks pending for ever."""
    alive = [node["Resources"] for node in nodes if node["Alive"]]
    if any(r.get("CPU", 0) >= cpus and r.get("GPU", 0) >= gpus for r in alive):
        return
    shapes = Counter(f"{r.get('CPU', 0):g} CPU + {r.get('GPU', 0):g} GPU" for r in alive)
    described = ", ".join(f"{n} × ({shape})" for shape, n in sorted(shapes.items()))
    raise UsageError(
        f"no node of the Ray cluster has the {cpus} CPU + {gpus:g} GPU that a cell reserves "
        f"(--cpus-per-cell {cpus}, --gpus-per-cell {gpus:g}); its nodes: {described or 'none'}"
    )


class RayExecutor(Executor):
    """Runs cells as Ray tasks on an existing cluster (``--address``) or a local one.

    Each cell reserves ``cpus_per_cell`` CPUs (default 1) and trains with as many torch
    threads, and ``gpus_per_cell`` GPUs (default 1 where the cluster has GPUs, else 0).
    """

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
            # ray.init makes SIGTERM exit at once (status 15); keep what the caller had (the
            # command line's handler stops the run and reports it in one line; a library user
            # keeps the default).
            if on_sigterm is not None:
                signal.signal(signal.SIGTERM, on_sigterm)
        pending: list[Any] = []
        try:
            cpus = 1 if self.cpus_per_cell is None else self.cpus_per_cell
            gpus = self.gpus_per_cell
            if gpus is None:
                gpus = 1 if ray.cluster_resources().get("GPU", 0) > 0 else 0
            _check_feasible(ray.nodes(), cpus, gpus)
            remote = ray.remote(num_cpus=cpus, num_gpus=gpus)(_run_reserved)
            refs = {remote.remote(run_cell, cell, cpus, gpus): cell for cell in cells}
            for cell in refs.values():
                report(cell.label, f"queued on ray ({cpus} CPU + {gpus:g} GPU)")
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
