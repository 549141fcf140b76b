"""Renderers for the servo runner: in this process, or a pool of render processes.

A servo step renders one image per active episode, each after ``scene.randomize(seed)``; the
images depend on (seed, pose) alone, so any process with its own copy of the scene renders the
same bytes. ``RenderPool`` splits a step's episodes into contiguous slices, one per worker,
and gathers the images in episode order; the policy runs in the parent.

A worker that dies (a native crash in the GL stack, the kernel's OOM killer) takes the pool
with it. The pool then starts new workers and renders the step again, once: the images are
the same bytes whichever process renders them, so the run is unchanged. A second death in the
same step ends the run with a one-line error.
"""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from vsbench.errors import UsageError, VsbenchError
from vsbench.scenes import Randomization, Scene
from vsbench.servo.perturbation import Moment


def render_each(
    scene: Scene, seeds: list[int], poses: np.ndarray, moments: list[Moment] | None = None
) -> np.ndarray:
    """``(n, size, size, 3)`` uint8 images: pose ``i`` rendered after ``randomize(seeds[i])``
    and, where ``moments`` are given (the perturbed scenario), ``perturb(moments[i])``."""
    images = np.empty((len(poses), scene.size, scene.size, 3), dtype=np.uint8)
    for i, (seed, pose) in enumerate(zip(seeds, poses, strict=True)):
        scene.randomize(seed)
        if moments is not None:
            scene.perturb(moments[i])  # type: ignore[attr-defined]
        images[i] = scene.render(pose[None])[0]
    return images


class LocalRenderer:
    """Renders with the given scene in this process."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene

    def render(
        self, seeds: list[int], poses: np.ndarray, moments: list[Moment] | None = None
    ) -> np.ndarray:
        return render_each(self.scene, seeds, poses, moments)

    def close(self) -> None:
        """Nothing to free: the scene belongs to the caller."""


# --------------------------------------------------------------------------- worker side

_worker_scene: dict[str, Scene] = {}


def _init_render_worker(
    scene_cls: type[Scene], seed: int, randomization: Randomization, size: int
) -> None:
    from multiprocessing.util import Finalize

    from vsbench.data.generate import _init_worker

    # One thread per worker, Ctrl-C left to the parent, and gone with the parent.
    _init_worker(None)
    _worker_scene["scene"] = scene_cls(seed=seed, randomization=randomization, size=size)
    # Closed as the worker process ends, before the interpreter's exit: there, mujoco's atexit
    # eglTerminate runs first and the scene's renderer would be freed after it, making GL calls
    # on a terminated display (or failing with "Exception ignored in ... __del__").
    Finalize(None, _close_worker_scene, exitpriority=0)


def _close_worker_scene() -> None:
    scene = _worker_scene.pop("scene", None)
    if scene is not None:
        scene.close()


def _render_slice(seeds: list[int], poses: np.ndarray, moments: list[Moment] | None) -> np.ndarray:
    return render_each(_worker_scene["scene"], seeds, poses, moments)


# --------------------------------------------------------------------------- parent side


class RenderPool:
    """``workers`` render processes, each with its own scene like ``scene``.

    A worker's scene is built from ``type(scene)`` and the scene's seed, randomization and
    size, so the class must be importable by its module and name (a registered scene is).
    """

    def __init__(self, scene: Scene, workers: int) -> None:
        from vsbench.data.generate import MAIN_GUARD

        if getattr(multiprocessing.current_process(), "_inheriting", False):
            # A spawned worker is importing a script that servos at module level.
            raise VsbenchError(
                f"a script that servos with workers > 1 must do so under {MAIN_GUARD}"
            )
        try:
            pickle.dumps(type(scene))
        except Exception as error:
            raise UsageError(
                f"scene class {type(scene).__qualname__} cannot be sent to render workers "
                f"({type(error).__name__}): define it at module level, or use one worker"
            ) from error
        self.workers = workers
        self.size = scene.size
        self._initargs = (type(scene), scene.seed, scene.randomization, scene.size)
        self._executor = self._start()

    def _start(self) -> ProcessPoolExecutor:
        # spawn, not fork: a forked child would inherit the parent's GL and thread state.
        # An executor, not multiprocessing.Pool: the executor reports a worker that dies.
        return ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_render_worker,
            initargs=self._initargs,
        )

    def render(
        self, seeds: list[int], poses: np.ndarray, moments: list[Moment] | None = None
    ) -> np.ndarray:
        """Like ``render_each``, one contiguous slice of the episodes per worker; a step whose
        worker died is rendered again, once, by new workers."""
        try:
            return self._render_once(seeds, poses, moments)
        except BrokenProcessPool:
            pass
        from vsbench.notices import notice

        notice("a render worker died; new workers render the step again")
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._executor = self._start()
        try:
            return self._render_once(seeds, poses, moments)
        except BrokenProcessPool as error:
            from vsbench.data.generate import MAIN_GUARD

            raise VsbenchError(
                "a render worker died twice in one step (killed, out of memory, crashed "
                f"building its scene or rendering, or started by a script without {MAIN_GUARD})"
            ) from error

    def _render_once(
        self, seeds: list[int], poses: np.ndarray, moments: list[Moment] | None
    ) -> np.ndarray:
        images = np.empty((len(poses), self.size, self.size, 3), dtype=np.uint8)
        bounds = np.linspace(0, len(poses), min(self.workers, len(poses)) + 1).astype(int)
        jobs: list[tuple[int, int, Future[np.ndarray]]] = []
        try:
            for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
                future = self._executor.submit(
                    _render_slice,
                    list(seeds[start:stop]),
                    np.asarray(poses[start:stop]),
                    None if moments is None else list(moments[start:stop]),
                )
                jobs.append((start, stop, future))
            for start, stop, future in jobs:
                images[start:stop] = future.result()
        except (BrokenProcessPool, VsbenchError):
            raise
        except Exception as error:
            message = " ".join(str(error).split())
            raise VsbenchError(
                f"a render worker failed: {type(error).__name__}: {message}"
            ) from error
        return images

    def close(self) -> None:
        """Stop the workers (after the renders they are running)."""
        self._executor.shutdown(wait=True, cancel_futures=True)


Renderer = LocalRenderer | RenderPool


def make_renderer(scene: Scene, workers: int, episodes: int) -> Renderer:
    """A ``LocalRenderer`` for one worker, else a pool of ``workers`` processes (no more than
    ``episodes``: a step never has more slices to render)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise UsageError(f"servo workers must be a positive integer, got {workers!r}")
    workers = min(workers, episodes)
    return LocalRenderer(scene) if workers == 1 else RenderPool(scene, workers)


def default_workers() -> int:
    """The number of cores this process may run on."""
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)
