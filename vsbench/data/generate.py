"""Dataset generation: image pairs rendered by a scene at sampled camera offsets.

Every random draw depends on the dataset seed and the sample index alone, never on the worker
that renders it, so the same seed gives the same bytes whatever the worker count:

- offsets: ``sample_offsets(ranges, n, default_rng(SeedSequence([seed, 0])))``;
- scene randomization of pair i: ``scene.randomize(SeedSequence([seed, 1, i]).generate_state(1)[0])``.

Both images of a pair share that randomization. The reference image is rendered at the scene's
reference pose of that randomization (``scene.reference_pose()``: the nominal pose where the
goal does not vary), the current one at the reference pose moved by the pair's offset (in the
reference camera's frame, so a label equals its offset).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import platform
import signal
import sys
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsbench.code_identity import code_identity, module_of
from vsbench.data import format as fmt
from vsbench.data.cache import content_key, datasets_dir, in_use, locked
from vsbench.errors import UsageError, VsbenchError
from vsbench.geometry import relative_pose_label
from vsbench.offsets import (
    PRESETS,
    OffsetRanges,
    offset_pose,
    preset_ranges,
    resolve_ranges,
    sample_offsets,
)
from vsbench.scenes import RENDER_ONLY, Randomization, Scene

DEFAULT_SHARD_SIZE = 250
PROGRESS_EVERY = 8  # pairs between progress messages from a worker


@dataclass(frozen=True)
class DatasetSpec:
    """Everything that determines a dataset's bytes (and so its content key)."""

    scene: str
    scene_version: str
    ranges: OffsetRanges
    preset: str | None
    domain: str
    n: int
    size: int
    seed: int
    randomization: Randomization
    shard_size: int
    # The code identity of what renders the pairs (module -> hash, vsbench.code_identity).
    code: tuple[tuple[str, str], ...] = ()

    @property
    def key(self) -> str:
        return content_key(self.identity())

    def identity(self) -> dict[str, Any]:
        return {
            "format_version": fmt.FORMAT_VERSION,
            "scene": self.scene,
            "scene_version": self.scene_version,
            "ranges": self.ranges.to_dict(),
            "domain": self.domain,
            "n": self.n,
            "size": self.size,
            "seed": self.seed,
            "randomization": self.randomization.to_dict(),
            "shard_size": self.shard_size,
            "code": dict(self.code),
        }

    @property
    def shard_count(self) -> int:
        return -(-self.n // self.shard_size)

    def shard_bounds(self, index: int) -> tuple[int, int]:
        start = index * self.shard_size
        return start, min(start + self.shard_size, self.n)


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise UsageError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def scene_class(name: str) -> type[Scene]:
    """The registered scene class called ``name`` (an unknown name lists the known ones)."""
    from vsbench import plugins

    return plugins.get("scene", name).obj


def make_spec(
    *,
    scene: str = "tabletop",
    preset: str | None = None,
    ranges: Mapping[str, tuple[float, float]] | OffsetRanges | None = None,
    n: int,
    size: int,
    seed: int = 0,
    randomization: Randomization | str | Mapping[str, Any] | None = None,
    domain: str | None = None,
    shard_size: int = DEFAULT_SHARD_SIZE,
) -> DatasetSpec:
    """Check and resolve generation settings.

    ``ranges`` overrides components of ``preset`` (e.g. ``{"tz": (-0.1, 0.1)}``); without a
    preset, components not given are 0, and with neither the preset is ``lsd``. ``domain`` is the
    label stored per pair, ``lsd`` or ``ssd``; by default ``ssd`` for the ssd preset and ``lsd``
    otherwise.
    """
    n = _positive_int("n", n)
    size = _positive_int("size", size)
    shard_size = _positive_int("shard_size", shard_size)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UsageError(f"seed must be a non-negative integer, got {seed!r}")
    if preset is None and ranges is None:
        preset = "lsd"
    if isinstance(ranges, OffsetRanges):
        limits = ranges
    else:
        limits = preset_ranges(preset) if preset is not None else resolve_ranges({})
        if ranges:
            limits = limits.with_ranges(ranges)
    if domain is None:
        domain = "ssd" if preset == "ssd" else "lsd"
    if domain not in fmt.DOMAINS:
        raise UsageError(f"unknown domain '{domain}' (allowed: {', '.join(fmt.DOMAINS)})")
    cls = scene_class(scene)
    parsed = Randomization.parse(randomization)
    cls.check_randomization(parsed)  # before anything renders
    code = code_identity([__name__, module_of(cls)])
    return DatasetSpec(
        scene=scene,
        scene_version=str(getattr(cls, "version", "1")),
        ranges=limits,
        preset=preset if preset in PRESETS else None,
        domain=domain,
        n=n,
        size=size,
        seed=int(seed),
        randomization=parsed,
        shard_size=shard_size,
        code=tuple(code.items()),
    )


def sample_seed(seed: int, index: int) -> int:
    """The scene-randomization seed of pair ``index`` of a dataset with ``seed``."""
    return int(np.random.SeedSequence([seed, 1, index]).generate_state(1)[0])


def dataset_offsets(spec: DatasetSpec) -> np.ndarray:
    """All ``(n, 6)`` offsets of a dataset, drawn from its seed alone."""
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 0]))
    return sample_offsets(spec.ranges, spec.n, rng)


def render_pairs(
    scene: Scene, offsets: np.ndarray, seeds: list[int], progress: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render one pair per offset: ``(images (n, 2, H, W, 3), labels (n, 6), poses (n, 2, 4, 4))``.

    ``progress(k)`` is called with the number of pairs done since its last call.
    """
    n = len(offsets)
    images = np.empty((n, 2, scene.size, scene.size, 3), dtype=np.uint8)
    poses = np.empty((n, 2, 4, 4), dtype=np.float64)
    pending = 0
    for i in range(n):
        scene.randomize(seeds[i])
        reference = scene.reference_pose()
        asked = offset_pose(reference, offsets[i][None])[0]
        poses[i] = scene.reach(np.stack([asked, reference]))
        images[i] = scene.render(poses[i])
        pending += 1
        if progress is not None and (pending == PROGRESS_EVERY or i == n - 1):
            progress(pending)
            pending = 0
    labels = relative_pose_label(poses[:, 1], poses[:, 0])
    return images, labels, poses


# --------------------------------------------------------------------------- shard work

_worker_scene: dict[str, Any] = {}
_worker_queue: Any = None


def _init_worker(queue: Any) -> None:
    global _worker_queue
    _worker_queue = queue
    # Parallelism comes from the processes; a software GL rasterizer (Mesa llvmpipe) that also
    # starts a thread per core in each of them only oversubscribes the CPUs.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    # It never trains, so it never needs triton's LLVM beside Mesa's (load_triton_before_gl).
    os.environ[RENDER_ONLY] = "1"
    # A terminal's Ctrl-C reaches the whole process group: the parent handles it alone.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    # Close the worker's scene as the process ends, before the interpreter's exit handlers:
    # there mujoco shuts EGL down, and a renderer freed after that prints EGL errors.
    from multiprocessing.util import Finalize

    Finalize(None, close_worker_scene, exitpriority=0)


def _die_with_parent() -> None:
    """Ask Linux to stop this worker when the generating process is killed."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            import signal

            PR_SET_PDEATHSIG = 1
            ctypes.CDLL("libc.so.6").prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _scene_for(spec: DatasetSpec) -> Scene:
    """One scene (and so one renderer) per process and per scene settings, reused from shard
    to shard; the seed does not matter, since every pair re-randomizes the scene."""
    key = (spec.scene, spec.scene_version, spec.size, spec.randomization)
    if _worker_scene.get("key") != key:
        if "scene" in _worker_scene:
            _worker_scene["scene"].close()
        cls = scene_class(spec.scene)
        _worker_scene["scene"] = cls(
            seed=spec.seed, randomization=spec.randomization, size=spec.size
        )
        _worker_scene["key"] = key
    return _worker_scene["scene"]


def close_worker_scene() -> None:
    if "scene" in _worker_scene:
        _worker_scene.pop("scene").close()
        _worker_scene.pop("key", None)


def _make_shard(
    spec: DatasetSpec, index: int, offsets: np.ndarray, folder: str, progress: Any = None
) -> dict[str, Any]:
    start, stop = spec.shard_bounds(index)
    scene = _scene_for(spec)
    seeds = [sample_seed(spec.seed, i) for i in range(start, stop)]
    if progress is None and _worker_queue is not None:
        queue = _worker_queue

        def progress(k: int) -> None:
            queue.put(k)

    images, labels, poses = render_pairs(scene, offsets, seeds, progress)
    domains = np.full(stop - start, fmt.DOMAINS[spec.domain], dtype=np.uint8)
    return fmt.write_shard(Path(folder) / fmt.shard_name(index), images, labels, domains, poses)


# --------------------------------------------------------------------------- manifest


def versions() -> dict[str, str]:
    from importlib import metadata

    found = {"python": platform.python_version(), "numpy": np.__version__}
    for package in ("vsbench", "mujoco"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "unknown"
    return found


def build_manifest(
    spec: DatasetSpec, scene_info: dict[str, Any], shards: list[dict[str, Any]], complete: bool
) -> dict[str, Any]:
    counts = {name: 0 for name in fmt.DOMAINS}
    counts[spec.domain] = spec.n
    return {
        "format": fmt.FORMAT,
        "format_version": fmt.FORMAT_VERSION,
        "key": spec.key,
        "code": dict(spec.code),
        "complete": complete,
        "scene": {"name": spec.scene, **scene_info},
        "randomization": spec.randomization.to_dict(),
        "preset": spec.preset,
        "ranges": spec.ranges.to_dict(),
        "offsets": {
            "frame": "reference camera c*: T_world_c = T_world_c* @ T(theta_u = r, t)",
            "sampling": "n // 2 gaussian (mean at range centre, std ~ U(0, half-width / 3), "
            "clipped to the range), the rest uniform; positions drawn at random",
            "seed_stream": "SeedSequence([seed, 0])",
        },
        "sample_seeds": "scene.randomize(SeedSequence([seed, 1, i]).generate_state(1)[0])",
        "domain": spec.domain,
        "n": spec.n,
        "size": spec.size,
        "image_shape": [spec.size, spec.size, 3],
        "seed": spec.seed,
        "shard_size": spec.shard_size,
        "counts": {"pairs": spec.n, **counts},
        "arrays": {
            "images": "(n, 2, H, W, 3) uint8; [:, 0] current image I, [:, 1] reference I*",
            "labels": "(n, 6) float32 [c*t_c (m), theta_u(c*R_c) (rad)]",
            "domains": "(n,) uint8, 0 = lsd, 1 = ssd",
            "poses": "(n, 2, 4, 4) float64 T_world_cam (OpenCV) of current, reference",
        },
        "shards": shards,
        "versions": versions(),
    }


# --------------------------------------------------------------------------- driver


def cached_path(spec: DatasetSpec) -> Path:
    """Where the content-addressed cache keeps the dataset of ``spec``."""
    return datasets_dir() / spec.key


def _prepare(folder: Path, spec: DatasetSpec) -> dict[str, Any] | None:
    """Check what ``folder`` holds; the manifest if it already holds this dataset."""
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {folder}: exists and is not a directory")
    if not folder.exists():
        return None
    if (folder / fmt.MANIFEST).exists():
        manifest = fmt.read_manifest(folder)
        if manifest.get("key") != spec.key:
            raise UsageError(
                f"--out {folder}: holds a different dataset (key {manifest.get('key')}, "
                f"n {manifest.get('n')}, size {manifest.get('size')}, seed "
                f"{manifest.get('seed')}); choose another --out or delete it"
            )
        return manifest
    if not fmt.is_empty_dir(folder):
        raise UsageError(
            f"--out {folder}: holds files that are not a vsbench dataset; choose an empty or "
            "new directory"
        )
    return None


MAIN_GUARD = '`if __name__ == "__main__":`'


def generate_dataset(
    spec: DatasetSpec,
    out: str | Path | None = None,
    *,
    workers: int = 1,
    progress: bool = True,
) -> Path:
    """Generate the dataset of ``spec`` into ``out`` (default: the cache) and return its path.

    An existing complete copy (in ``out`` or in the cache) is reused; an interrupted one is
    resumed, keeping its finished shards. ``out`` holding another dataset is an error, and
    nothing in it is changed.
    """
    workers = _positive_int("workers", workers)
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # A spawned worker is importing a script that calls us at module level: it would
        # wait forever on the lock its parent holds. multiprocessing's own check uses the
        # same flag.
        raise VsbenchError(
            f"a script that calls generate_dataset with workers > 1 must do so under {MAIN_GUARD}"
        )
    cache = cached_path(spec)
    folder = Path(out) if out is not None else cache
    manifest = _prepare(folder, spec)
    if manifest is not None and manifest.get("complete"):
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    with in_use(), locked(folder):
        manifest = _prepare(folder, spec)  # another run may have finished it meanwhile
        if manifest is not None and manifest.get("complete"):
            return folder
        if folder != cache and _is_complete(cache, spec):
            _copy_dataset(cache, folder)
            return folder
        _generate_into(folder, spec, workers, progress)
    return folder


def _is_complete(folder: Path, spec: DatasetSpec) -> bool:
    try:
        manifest = fmt.read_manifest(folder)
    except VsbenchError:
        return False
    return manifest.get("key") == spec.key and bool(manifest.get("complete"))


def _copy_dataset(source: Path, folder: Path) -> None:
    manifest = fmt.read_manifest(source)
    fmt.remove_temporaries(folder)
    for shard in manifest["shards"]:
        if not (folder / shard["name"]).exists():
            fmt.copy_shard(source / shard["name"], folder / shard["name"])
    fmt.write_json_atomic(folder / fmt.MANIFEST, manifest)


def _scene_info(spec: DatasetSpec) -> dict[str, Any]:
    scene = scene_class(spec.scene)(
        seed=spec.seed, randomization=spec.randomization, size=spec.size
    )
    try:
        return {
            **scene.describe(),
            "intrinsics": scene.intrinsics().tolist(),
            "nominal_pose": scene.nominal_pose().tolist(),
        }
    finally:
        scene.close()


def finished_shards(
    folder: Path, spec: DatasetSpec, indices: Iterable[int]
) -> dict[int, dict[str, Any]]:
    """The records of the shards among ``indices`` already written to ``folder`` (a shard is
    written whole or not at all)."""
    records = {}
    for i in indices:
        shard = folder / fmt.shard_name(i)
        if (shard / "images.npy").exists():
            start, stop = spec.shard_bounds(i)
            records[i] = fmt.shard_record(shard, stop - start)
    return records


def _generate_into(folder: Path, spec: DatasetSpec, workers: int, progress: bool) -> None:
    fmt.remove_temporaries(folder)
    scene_info = _scene_info(spec)
    fmt.write_json_atomic(folder / fmt.MANIFEST, build_manifest(spec, scene_info, [], False))
    offsets = dataset_offsets(spec)
    records = finished_shards(folder, spec, range(spec.shard_count))
    todo = [i for i in range(spec.shard_count) if i not in records]
    already = sum(r["n"] for r in records.values())
    with _progress_bar(spec, already, progress) as advance:
        if workers == 1 or len(todo) <= 1:
            try:
                for i in todo:
                    start, stop = spec.shard_bounds(i)
                    records[i] = _make_shard(spec, i, offsets[start:stop], str(folder), advance)
            finally:
                close_worker_scene()
        else:
            _pool_with_restarts(spec, todo, offsets, folder, workers, advance, records)
    shards = [records[i] for i in range(spec.shard_count)]
    fmt.write_json_atomic(folder / fmt.MANIFEST, build_manifest(spec, scene_info, shards, True))


# How often a pool whose worker died is started again for the shards left. A worker once died
# of native heap corruption (``free(): corrupted unsorted chunks``) mid-dataset without
# reproducing; a shard's pairs depend on the seed and their index alone and a shard is
# written atomically, so the shards left render the same in new workers.
POOL_RESTARTS = 2


class WorkerDied(VsbenchError):
    """A generation worker process died (killed, out of memory, a native crash)."""


def _pool_with_restarts(
    spec: DatasetSpec,
    todo: list[int],
    offsets: np.ndarray,
    folder: Path,
    workers: int,
    advance: Any,
    records: dict[int, dict[str, Any]],
) -> None:
    """Render shards ``todo`` into ``records`` in a pool, started again (``POOL_RESTARTS``
    times at most) for the shards left when a worker dies."""
    from vsbench.notices import notice

    left = list(todo)
    for attempt in range(POOL_RESTARTS + 1):
        try:
            records.update(_run_pool(spec, left, offsets, folder, workers, advance))
            return
        except WorkerDied as died:
            # What the other workers finished before the pool broke is on disk.
            fmt.remove_temporaries(folder)
            records.update(finished_shards(folder, spec, [i for i in left if i not in records]))
            left = [i for i in left if i not in records]
            if not left:
                return
            if attempt == POOL_RESTARTS:
                raise
            notice(
                f"{died}; starting new workers for the {len(left)} shards left (their pairs "
                "are the same: each depends on the seed and its index alone)"
            )


def _run_pool(
    spec: DatasetSpec,
    todo: list[int],
    offsets: np.ndarray,
    folder: Path,
    workers: int,
    advance: Any,
) -> dict[int, dict[str, Any]]:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # spawn, not fork: a forked child would inherit the parent's GL and thread state.
    # An executor, not multiprocessing.Pool: a Pool replaces a worker that dies at start-up
    # and waits forever, the executor reports it.
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    results: dict[int, dict[str, Any]] = {}
    executor = ProcessPoolExecutor(
        min(workers, len(todo)), mp_context=context, initializer=_init_worker, initargs=(queue,)
    )
    try:
        pending = {}
        for i in todo:
            start, stop = spec.shard_bounds(i)
            future = executor.submit(_make_shard, spec, i, offsets[start:stop], str(folder))
            pending[future] = i
        while pending:
            finished, _ = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            while not queue.empty():
                advance(queue.get())
            for future in finished:
                results[pending.pop(future)] = future.result()
    except BrokenProcessPool as error:
        raise WorkerDied(
            "a generation worker died (killed, out of memory, or started by a script without "
            f"{MAIN_GUARD})"
        ) from error
    except VsbenchError:
        raise
    except Exception as error:
        raise VsbenchError(
            f"a generation worker failed: {type(error).__name__}: {error}"
        ) from error
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
    while not queue.empty():
        advance(queue.get())
    return results


@contextlib.contextmanager
def _progress_bar(spec: DatasetSpec, already: int, show: bool) -> Iterator[Any]:
    if not show:
        yield lambda k: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task: Any) -> Text:
            speed = task.finished_speed or task.speed
            return Text(f"{speed:6.1f} pairs/s" if speed else "   ... pairs/s")

    label = spec.preset or "custom"
    columns = (
        TextColumn(f"[bold]{spec.scene}[/] {label} {spec.size}²"),
        BarColumn(),
        MofNCompleteColumn(),
        RateColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(file=sys.stderr)) as bar:
        task = bar.add_task("pairs", total=spec.n, completed=already)
        yield lambda k: bar.advance(task, k)
