"""The suite runner: resolve every name, prepare the data, run the cells that are not done."""

from __future__ import annotations

import gc
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench import interrupts, plugins, provenance
from vsbench.atomic import write_json_atomic
from vsbench.errors import UsageError
from vsbench.profiles import Profile, get_profile
from vsbench.suites import cache
from vsbench.suites.results import CellResult, read_result, write_result
from vsbench.suites.spec import CellSpec, SeedRun, SuiteSpec, load_spec
from vsbench.suites.work import RunWork, plan_work

if TYPE_CHECKING:
    from vsbench.training.progress import TrainProgress

# report(cell_id, stage): a stage name ("train", "evaluate", ...), or a running training's
# progress (a ``TrainProgress``, whose text reads as its stage where an executor passes text).
Report = Callable[[str, "str | TrainProgress"], None]


@dataclass(frozen=True)
class PreparedCell:
    """A cell with its names resolved and its data ready: all a worker needs to run it."""

    suite: str
    suite_version: int
    profile: Profile
    cell: CellSpec
    key: str
    folder: Path
    datasets: dict[str, Path]
    config: dict[str, Any]
    git_commit: str | None = None  # taken when the run started, before anything could change
    identity: dict[str, Any] = field(default_factory=dict)  # vsbench.suites.keys.cell_identity
    seed_index: int = 0  # which training of its row (``SeedRun.index``)

    @property
    def label(self) -> str:
        """The run's name in results and messages (``SeedRun.label``)."""
        return SeedRun(self.cell.id, self.seed_index, self.cell).label


@dataclass
class SuiteOutcome:
    spec: SuiteSpec
    profile: Profile
    results_folder: Path
    results: list[CellResult] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    # Cell id -> why it was left out (--skip-missing: a plugin it needs is not installed).
    skipped: dict[str, str] = field(default_factory=dict)
    wall_time_s: float = 0.0

    @property
    def failed(self) -> list[CellResult]:
        return [r for r in self.results if r.status != "ok"]


def suite_files() -> dict[str, tuple[Path, str]]:
    """Suite name -> (spec file, plugin) over every registered suite folder."""
    found: dict[str, tuple[Path, str]] = {}
    for suite_path in plugins.registries().suite_paths:
        for path in sorted(suite_path.path.glob("*.yaml")):
            found.setdefault(path.stem, (path, suite_path.plugin))
    return found


def find_suite(target: str) -> Path:
    """A suite spec file from a registered suite name or a path to a YAML file."""
    if target.endswith((".yaml", ".yml")) or "/" in target:
        path = Path(target)
        if not path.is_file():
            raise UsageError(f"suite file not found: {path}")
        return path
    known = suite_files()
    if target not in known:
        from vsbench.registry import unknown_name_error

        error = unknown_name_error("suite", target, sorted(known))
        raise UsageError(
            str(error).replace("vsbench plugins list --kind suite", "vsbench suite list")
        )
    return known[target][0]


def check(spec: SuiteSpec, profile: Profile) -> list[str]:
    """Every problem with the names a suite uses, all at once."""
    from vsbench.suites import datasets, tasks

    problems = []
    for name, dataset in spec.datasets.items():
        problems += [f"dataset {name}: {p}" for p in datasets.check(dataset, profile)]
    for cell in spec.all_cells():
        problems += [f"cell {cell.id}: {p}" for p in tasks.check(cell)]
    if not problems:
        problems += tasks.missing_weights(spec.all_cells(), profile)
    return problems


def unregistered_names(spec: SuiteSpec, cell: CellSpec) -> list[tuple[str, str]]:
    """The (kind, name) pairs a cell names that no installed plugin registers: its encoder,
    its method, the scenes of its data."""
    found = plugins.registries()
    named = [("encoder", cell.encoder)] if cell.encoder else []
    method = cell.params.get("method") if cell.task == "servo" else None
    if isinstance(method, str):
        named.append(("method", method))
    named += [
        ("scene", spec.datasets[getattr(cell, r)].scene)
        for r in ("train", "val", "test")
        if getattr(cell, r) in spec.datasets
    ]
    return [(kind, name) for kind, name in named if name not in found[kind]]


def missing_plugin_problem(
    spec: SuiteSpec, profile: Profile, cell: CellSpec, results_root: Path
) -> str:
    """Why a cell cannot run here: the names no plugin registers, and the plugins its stored
    result was computed with that are not installed now, with how to install them."""
    from vsbench.registry import unknown_name_error

    found = plugins.registries()
    missing = unregistered_names(spec, cell)
    names = "; ".join(
        str(unknown_name_error(kind, name, found[kind].names())).split(" (list them")[0]
        for kind, name in missing
    )
    stored = results_folder(results_root, spec.name, profile.name) / f"{cell.id}.json"
    recorded: dict[str, str] = {}
    if stored.is_file():
        try:
            recorded = dict(read_result(stored).versions.get("plugins", {}))
        except UsageError:
            recorded = {}
    absent = {name: dist for name, dist in recorded.items() if name not in found.plugins}
    if absent:
        listed = ", ".join(f"plugin {name} ({dist})" for name, dist in absent.items())
        dists = " ".join(d.split()[0] for d in absent.values() if d != "in process")
        install = f"pip install {dists}" if dists else "install it"
        where = f"; its stored result was computed with {listed}, not installed here: {install}"
    else:
        where = "; install the plugin that provides it"
    return f"{names}{where}"


def without_cells(spec: SuiteSpec, skipped: set[str]) -> SuiteSpec:
    """``spec`` with the cells ``skipped`` left out (a matrix becomes its listed cells)."""
    kept = [cell.model_dump() for cell in spec.all_cells() if cell.id not in skipped]
    return SuiteSpec.model_validate({**spec.model_dump(), "cells": kept, "matrix": None})


def execute_cell(prepared: PreparedCell, report: Report) -> CellResult:
    """Run one cell; a failure becomes a failed result rather than an exception.

    A SIGINT or SIGTERM raises ``Interrupted`` instead: an interrupted cell has no result.
    """
    from vsbench import hardware
    from vsbench.suites import tasks
    from vsbench.training.shared import recording

    started = time.perf_counter()
    base = {
        "suite": prepared.suite,
        "suite_version": prepared.suite_version,
        "cell": prepared.cell.id,
        "seed_index": prepared.seed_index,
        "profile": prepared.profile.name,
        "config": prepared.config,
        "identity": prepared.identity,
        "seed": prepared.cell.seed,
        "cache_key": prepared.key,
        "git_commit": prepared.git_commit,
    }
    # Here too, not only on the command line: a cell may run in a worker process.
    with interrupts.raise_on_signals():
        try:
            prepared.folder.mkdir(parents=True, exist_ok=True)
            with recording() as networks:
                metrics, weights = tasks.run(prepared, lambda stage: report(prepared.label, stage))
            status, error = "ok", None
        except Exception as exc:  # a failing cell must not stop the others
            interrupts.raise_if_received()  # what an interrupt broke did not fail
            metrics, weights, networks = {}, {}, []
            status, error = "failed", f"{type(exc).__name__}: {exc}"
            (prepared.folder / "error.txt").write_text(traceback.format_exc())
        finally:
            # A trained model, its optimizer state and Lightning's trainer hold each other in
            # reference cycles, which Python's collector may leave for many cells (VGG16's
            # cost ~2.5 GB each): free them before the next cell.
            gc.collect()
    if status == "ok":
        _check_plan(prepared, networks)
    return CellResult(
        **base,
        status=status,
        error=error,
        metrics=metrics,
        versions=provenance.versions(),
        hardware=hardware.summary(),
        wall_time_s=round(time.perf_counter() - started, 3),
        provenance=weights,
        networks=list(dict.fromkeys(networks)),
        finished_at=provenance.now(),
    )


def _check_plan(prepared: PreparedCell, networks: list[str]) -> None:
    """Say so, in one line, where a servo cell's fit used other shared trainings than its
    method's training plan lists: the run's estimate priced the plan, not what ran."""
    from vsbench.notices import notice
    from vsbench.suites.estimate import planned_trainings

    if prepared.cell.task != "servo":
        return
    method = prepared.cell.params.get("method")
    try:
        planned = planned_trainings(prepared.cell, prepared.profile)
    except Exception as exc:  # a plugin's plan that fails must not fail a finished cell
        notice(f"cell {prepared.label}: the training plan of method {method} raised {exc!r}")
        return
    if planned is None:
        return
    listed, used = sum(t.shared for t in planned), len(set(networks))
    if listed != used:
        notice(
            f"cell {prepared.label}: the training plan of method {method} lists {listed} shared "
            f"training{'s' * (listed != 1)}, its fit used {used}: the run's estimate counted the "
            "plan (see docs/plugins.md, A training plan for the estimate)"
        )


# How an interrupt's message names a cell's stage: "while cell ours_resnet18 was training".
STAGE_WORDS = {"train": "training", "evaluate": "evaluating"}


@contextmanager
def _naming_interrupts(running: dict[str, str]) -> Iterator[None]:
    """Complete the message of an ``Interrupted`` raised inside: what was running, that the
    finished cells are kept, and how to resume."""
    try:
        yield
    except interrupts.Interrupted as interrupted:
        during = f" while {' and '.join(running.values())}" if running else ""
        interrupted.context = (
            f"{during}; finished cells are kept, run the same command again to resume it"
        )
        raise


def results_folder(root: Path, suite: str, profile: str) -> Path:
    return root / suite / profile


def adopt_stored_results(folder: Path, work: RunWork) -> list[str]:
    """Copy into the cache every finished result in the results folder that the cache lacks
    and whose recorded identity is its run's current one; the labels copied.

    So a results folder carried from another machine (a cluster's, a colleague's) resumes the
    run here. A result keeps the key it was computed under, which holds its data's bytes: where
    this machine renders other bytes, its runs' keys differ and they run again.
    """
    adopted = []
    for item in work.runs:
        stored = folder / f"{item.label}.json"
        if not stored.is_file():
            continue
        try:
            result = read_result(stored)
        except UsageError:
            continue  # not a result: the run writes its own over it
        if result.status != "ok" or not result.cache_key or result.identity != item.identity:
            continue
        cell_folder = cache.cells_dir() / result.cache_key
        if (cell_folder / "result.json").exists():
            continue
        cell_folder.mkdir(parents=True, exist_ok=True)
        write_json_atomic(
            cell_folder / cache.ADOPTED_FILE, {"from": stored.name, "at": provenance.now()}
        )
        write_result(cell_folder / "result.json", result)
        adopted.append(item.label)
    return adopted


def run_suite(
    target: str,
    profile_name: str = "quick",
    executor_name: str = "local",
    jobs: int = 1,
    address: str | None = None,
    cpus_per_cell: int | None = None,
    gpus_per_cell: float | None = None,
    results_root: Path | None = None,
    display: Any = None,
    estimate: bool = True,
    skip_missing: bool = False,
    seeds: int | None = None,
) -> SuiteOutcome:
    """Run a suite; finished cells are reused from the cache and a killed run resumes.

    ``estimate``: before the first cell, time a few training batches per encoder design and a
    few renders on this machine, print the whole run's estimated wall time (one line), and
    let the display's ETA follow it (``vsbench.suites.estimate``).

    A cell that names an encoder, method or scene no installed plugin registers stops the
    run before anything runs, naming the plugins its stored result was computed with;
    ``skip_missing`` runs the other cells instead (``SuiteOutcome.skipped`` says why each was
    left out).

    ``seeds``: trainings of every row that does not set its own ``seeds`` (default: the
    suite's); each is its own cached cell, ``<row>.seed<k>`` in results and messages.

    A SIGINT or SIGTERM (inside ``vsbench.interrupts.raise_on_signals``, as on the command
    line) raises ``Interrupted`` naming the cells it stopped; they have no result, so the next
    run reruns them, and the cells that finished before stay recorded.
    """
    from vsbench.suites import datasets
    from vsbench.suites.display import Display

    started = time.perf_counter()
    commit = provenance.git_commit()
    spec = load_spec(find_suite(target))
    profile = get_profile(profile_name)
    executor_entry = plugins.get("executor", executor_name)
    home = cache.home()
    root = results_root if results_root is not None else home / "results"
    missing = {
        cell.id: missing_plugin_problem(spec, profile, cell, root)
        for cell in spec.all_cells()
        if unregistered_names(spec, cell)
    }
    full_spec = spec
    if missing:
        spec = without_cells(spec, set(missing))
    # Every problem at once: the cells of missing plugins, then the others' (a typo, too).
    problems = [] if skip_missing else [f"cell {c}: {why}" for c, why in missing.items()]
    problems += check(spec, profile)
    if problems:
        hint = (
            ", or run the other cells with --skip-missing (the installed plugins: vsbench "
            "plugins list)"
            if missing and not skip_missing
            else ""
        )
        raise UsageError("; ".join(problems) + hint)
    work = plan_work(spec, profile, seeds)
    cache.ensure_writable(home, "vsbench home")
    folder = cache.ensure_writable(results_folder(root, spec.name, profile.name), "results")
    # The whole spec, skipped cells included: what ``leaderboard`` renders, and what
    # ``vsbench cache`` reads the suite from where no plugin registers it.
    resolved = full_spec.model_dump(mode="json")
    write_json_atomic(folder / "suite.json", resolved)
    write_json_atomic(cache.spec_file(spec.name, profile.name), resolved)

    jobs_at_once = jobs if executor_name == "local" else 1
    display = display or Display(spec.name, profile.name, len(work.runs), jobs=jobs_at_once)
    outcome = SuiteOutcome(spec, profile, folder, skipped=missing)
    running: dict[str, str] = {}  # what runs now, for the message of an interrupt

    def report(cell_id: str, stage: str | TrainProgress) -> None:
        if isinstance(stage, str):
            words = STAGE_WORDS.get(stage, f"at stage {stage}")
            running[cell_id] = f"cell {cell_id} was {words}"
            display.stage(cell_id, stage)
        else:
            display.progress(cell_id, stage)

    with cache.in_use(), display, _naming_interrupts(running):
        adopted = adopt_stored_results(folder, work)
        if adopted:
            display.note(
                f"vsbench: {len(adopted)} finished cell{'s' * (len(adopted) != 1)} taken into "
                "the cache from the results folder"
            )
        if estimate:
            from vsbench.suites.estimate import estimate_run

            running["estimate"] = "the run's time was being estimated"
            try:
                estimated = estimate_run(spec, profile, status=display.status, work=work)
            except Exception as exc:  # an estimate that fails must not stop the run
                interrupts.raise_if_received()
                display.status("")
                display.note(f"vsbench: no estimate of the run's time: {type(exc).__name__}: {exc}")
            else:
                display.set_estimate(estimated)
                display.note(estimated.line())
            running.clear()
        ready = {}
        for item in work.datasets:
            display.stage("data", f"dataset {item.name}")
            running["data"] = f"dataset {item.name} was being prepared"
            ready[item.name] = datasets.ensure(item.dataset, profile)
        display.finished_data()
        running.clear()
        hashes = {name: dataset.data_hash for name, dataset in ready.items()}
        pending = []
        for item in work.runs:
            label = item.label
            key = item.key(hashes)
            assert key is not None  # every dataset of every run is ready
            cell_folder = cache.cells_dir() / key
            finished = cell_folder / "result.json"
            if finished.exists():
                result = read_result(finished)
                write_result(folder / f"{label}.json", result)
                outcome.results.append(result)
                outcome.reused.append(label)
                display.finished(label, result.status, reused=True)
                continue
            pending.append(
                PreparedCell(
                    spec.name,
                    spec.version,
                    profile,
                    item.cell,
                    key,
                    cell_folder,
                    {role: ready[name].path for role, name in item.roles.items()},
                    item.identity["config"],
                    commit,
                    item.identity,
                    item.run.index,
                )
            )
        # Only what was asked for: an executor written for ``cls(jobs, address)`` still works.
        resources = {"cpus_per_cell": cpus_per_cell, "gpus_per_cell": gpus_per_cell}
        asked = {name: value for name, value in resources.items() if value is not None}
        executor = executor_entry.obj(jobs=jobs, address=address, **asked)
        for prepared, result in executor.run(pending, execute_cell, report):
            running.pop(prepared.label, None)
            if result.status == "ok":
                write_result(prepared.folder / "result.json", result)
            write_result(folder / f"{prepared.label}.json", result)
            outcome.results.append(result)
            display.finished(prepared.label, result.status)
    order = {cell.id: i for i, cell in enumerate(spec.all_cells())}
    outcome.results.sort(key=lambda r: (r.seed_index, order[r.cell]))
    outcome.wall_time_s = time.perf_counter() - started
    return outcome
