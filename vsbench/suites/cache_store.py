"""What the cache under ``VSBENCH_HOME`` holds, whether the current code still reaches it,
and how to remove or check it: the machinery of ``vsbench cache list / gc / verify``.

Three kinds of entries: suite cells (``cells/<key>``), shared networks (``networks/<key>``) and
datasets (``datasets/<key>``). Each records what its key was made of, so its state is decided
without running anything:

- ``current``: the key the current code and specs compute for it is its own;
- ``stale``: no current key reaches it (the code, the suite or the profile changed, or it
  predates the code identities); ``gc`` removes it;
- ``partial``: a killed run's leftover that never finished; ``gc`` removes it;
- ``unknown``: its current key cannot be computed here (a plugin it needs is not installed);
  ``gc`` keeps it.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsbench.data.cache import datasets_dir, home
from vsbench.errors import VsbenchError

CURRENT, STALE, PARTIAL, UNKNOWN = "current", "stale", "partial", "unknown"
REMOVABLE = (STALE, PARTIAL)
# Folders ``gc`` moved aside before deleting them: a kill leaves only these, never a
# half-deleted entry under its own key.
TRASH_PREFIX = ".trash-"


@dataclass
class CacheEntry:
    kind: str  # cell, network or dataset
    key: str
    path: Path
    state: str
    what: str  # suite/profile/cell, encoder and data, or scene and size
    reason: str = ""
    size: int = 0
    modified: float = 0.0
    networks: list[str] = field(default_factory=list)  # a cell's shared networks


def folder_size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink())


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _folders(root: Path) -> list[Path]:
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


# --------------------------------------------------------------------------- datasets


def dataset_state(manifest: dict[str, Any] | None) -> tuple[str, str]:
    from vsbench.code_identity import is_current
    from vsbench.data import format as fmt

    if manifest is None or not manifest.get("complete"):
        return PARTIAL, "not finished"
    if manifest.get("format_version") != fmt.FORMAT_VERSION:
        return STALE, f"format version {manifest.get('format_version')}"
    code = manifest.get("code")
    if not code:
        return STALE, "made before code identities"
    if not is_current(code):
        return STALE, "the code that renders it changed"
    return CURRENT, ""


def dataset_entries() -> list[CacheEntry]:
    from vsbench.data import format as fmt

    entries = []
    for folder in _folders(datasets_dir()):
        manifest = _read_json(folder / fmt.MANIFEST)
        state, reason = dataset_state(manifest)
        scene = (manifest or {}).get("scene", {})
        what = (
            f"{scene.get('name', 'combined')} {(manifest or {}).get('preset') or ''} "
            f"n={(manifest or {}).get('n', '?')} {(manifest or {}).get('size', '?')}²"
        )
        entries.append(
            CacheEntry("dataset", folder.name, folder, state, " ".join(what.split()), reason)
        )
    return entries


# --------------------------------------------------------------------------- networks


def _code_maps(value: Any) -> Iterable[dict[str, str]]:
    """Every recorded code identity inside a network's identity (its start's included)."""
    if isinstance(value, dict):
        for name, inner in value.items():
            if name in ("code", "parts") and isinstance(inner, dict):
                yield inner
            else:
                yield from _code_maps(inner)
    elif isinstance(value, list):
        for inner in value:
            yield from _code_maps(inner)


def network_state(folder: Path, datasets: dict[str, CacheEntry]) -> tuple[str, str]:
    from vsbench.code_identity import is_current
    from vsbench.training.shared import IDENTITY_FILE, RUN

    if not (folder / RUN / "best.json").is_file():
        return PARTIAL, "not finished"
    identity = _read_json(folder / IDENTITY_FILE)
    if identity is None or "code" not in identity:
        return STALE, "trained before code identities"
    if not all(is_current(code) for code in _code_maps(identity)):
        return STALE, "the code that trains it changed"
    data = datasets.get(str(identity.get("data")))
    if data is not None and data.state == STALE:
        return STALE, f"its dataset {data.key} is stale"
    return CURRENT, ""


def network_entries(datasets: dict[str, CacheEntry]) -> list[CacheEntry]:
    from vsbench.training.shared import IDENTITY_FILE, networks_dir

    entries = []
    for folder in _folders(networks_dir()):
        state, reason = network_state(folder, datasets)
        identity = _read_json(folder / IDENTITY_FILE) or {}
        what = f"{identity.get('kind', '?')} {identity.get('encoder', '')} seed {identity.get('seed', '?')}"
        entries.append(CacheEntry("network", folder.name, folder, state, what, reason))
    return entries


# --------------------------------------------------------------------------- cells


@dataclass
class _SuiteLookup:
    """The current spec of each suite a cell names: the registered one, else the one its last
    run saved beside its results (``results/<suite>/<profile>/suite.json``)."""

    specs: dict[tuple[str, str], Any] = field(default_factory=dict)
    identities: dict[tuple[str, str, int], dict[str, Any] | str] = field(default_factory=dict)

    def spec(self, suite: str, profile: str) -> Any:
        from vsbench.suites.cache import spec_file
        from vsbench.suites.runner import find_suite, suite_files
        from vsbench.suites.spec import SuiteSpec, load_spec

        if (suite, profile) not in self.specs:
            spec = None
            if suite in suite_files():
                spec = load_spec(find_suite(suite))
            else:
                # Where runs keep it, or (a cache filled before they did) the default results.
                saved = _read_json(spec_file(suite, profile)) or _read_json(
                    home() / "results" / suite / profile / "suite.json"
                )
                if saved is not None:
                    spec = SuiteSpec.model_validate(saved)
            self.specs[(suite, profile)] = spec
        return self.specs[(suite, profile)]

    def cell_identities(self, suite: str, profile: str, seeds: int = 1) -> dict[str, Any] | str:
        """Run label -> current identity (``SeedRun.label``; every row's first ``seeds``
        trainings, or fewer where a row sets its own count), or why none can be computed."""
        from vsbench.profiles import PROFILES
        from vsbench.suites.work import cell_identities

        if (suite, profile, seeds) not in self.identities:
            try:
                spec = self.spec(suite, profile)
                if spec is None:
                    found: dict[str, Any] | str = f"suite {suite} is neither registered nor run"
                elif profile not in PROFILES:
                    found = f"profile {profile} no longer exists"
                else:
                    runs = spec.seed_runs(max(seeds, spec.seeds))
                    found = cell_identities(spec, PROFILES[profile], runs)
            except VsbenchError as exc:
                found = f"{UNKNOWN}: {exc}"
            self.identities[(suite, profile, seeds)] = found
        return self.identities[(suite, profile, seeds)]


def cell_state(folder: Path, suites: _SuiteLookup) -> tuple[str, str, str, list[str]]:
    """(state, reason, what, networks) of one cell folder."""
    result = _read_json(folder / "result.json")
    if result is None:
        return PARTIAL, "not finished", "?", []
    index = int(result.get("seed_index") or 0)
    label = str(result.get("cell")) + (f".seed{index}" if index else "")
    what = f"{result.get('suite')}/{result.get('profile')}/{label}"
    networks = list(result.get("networks") or [])
    stored = result.get("identity")
    if not stored:
        return STALE, "computed before code identities", what, networks
    current = suites.cell_identities(
        str(result.get("suite")), str(result.get("profile")), index + 1
    )
    if isinstance(current, str):
        if current.startswith(UNKNOWN):
            return UNKNOWN, current.removeprefix(f"{UNKNOWN}: "), what, networks
        return STALE, current, what, networks
    mine = current.get(label)
    if mine is None:
        return STALE, "its suite has no such cell now", what, networks
    if mine != stored:
        return STALE, f"its {_what_changed(mine, stored)} changed", what, networks
    return CURRENT, "", what, networks


def _what_changed(current: dict[str, Any], stored: dict[str, Any]) -> str:
    """The parts of a cell's identity that differ, in words: "code", "config (suite)"."""
    parts = []
    for part in ("config", "datasets", "code"):
        now, then = current.get(part), stored.get(part)
        if now == then:
            continue
        if part == "config" and isinstance(now, dict) and isinstance(then, dict):
            fields = sorted(k for k in {*now, *then} if now.get(k) != then.get(k))
            parts.append(f"config ({', '.join(fields)})")
        else:
            parts.append(part)
    return " and ".join(parts)


def cell_entries() -> list[CacheEntry]:
    from vsbench.suites.cache import cells_dir

    suites = _SuiteLookup()
    entries = []
    for folder in _folders(cells_dir()):
        state, reason, what, networks = cell_state(folder, suites)
        entries.append(
            CacheEntry("cell", folder.name, folder, state, what, reason, networks=networks)
        )
    return entries


# --------------------------------------------------------------------------- all of it


def entries(sizes: bool = True) -> list[CacheEntry]:
    """Every cell, shared network and dataset in the cache, with its state. A network or a
    dataset that a current cell used is current, whatever its own record says."""
    datasets = {entry.key: entry for entry in dataset_entries()}
    networks = {entry.key: entry for entry in network_entries(datasets)}
    cells = cell_entries()
    for cell in cells:
        if cell.state in (CURRENT, UNKNOWN):
            for key in cell.networks:
                if key in networks and networks[key].state == STALE:
                    networks[key].state, networks[key].reason = cell.state, "a current cell uses it"
    found = [
        *sorted(cells, key=lambda e: (e.what, e.state)),
        *sorted(networks.values(), key=lambda e: (e.what, e.state)),
        *sorted(datasets.values(), key=lambda e: (e.what, e.state)),
    ]
    if sizes:
        for entry in found:
            entry.size = folder_size(entry.path)
            entry.modified = entry.path.stat().st_mtime
    return found


def remove(entry: CacheEntry) -> None:
    """Delete an entry's folder so that a kill at any moment leaves nothing a later run takes
    as done: the folder is first renamed out of its key (one atomic step), then deleted."""
    trash = entry.path.with_name(f"{TRASH_PREFIX}{entry.path.name}-{time.time_ns()}")
    entry.path.rename(trash)
    shutil.rmtree(trash, ignore_errors=True)


def leftover_trash() -> list[Path]:
    """Folders a killed ``gc`` moved aside but did not finish deleting."""
    from vsbench.suites.cache import cells_dir
    from vsbench.training.shared import networks_dir

    found: list[Path] = []
    for root in (cells_dir(), networks_dir(), datasets_dir()):
        if root.is_dir():
            found += sorted(p for p in root.iterdir() if p.name.startswith(TRASH_PREFIX))
    return found


# --------------------------------------------------------------------------- verify


def _checkpoints_load(folder: Path) -> list[str]:
    from safetensors import safe_open

    problems = []
    for file in sorted(folder.rglob("*.safetensors")):
        try:
            with safe_open(str(file), framework="pt") as handle:
                for name in handle.keys():  # noqa: SIM118 (a safetensors handle is no mapping)
                    handle.get_tensor(name)
        except Exception as exc:  # any failure to read is the finding
            problems.append(f"{file}: does not load ({type(exc).__name__}: {exc})")
    return problems


def verify(entry: CacheEntry) -> list[str]:
    """What is wrong with one entry: missing files, checkpoints that do not load, hashes that
    do not match."""
    from vsbench.data import format as fmt
    from vsbench.suites import cache

    if entry.state == PARTIAL:
        return []  # nothing that counts as done: a run redoes it
    problems: list[str] = []
    if entry.kind == "dataset":
        problems += fmt.verify(entry.path)
    elif entry.kind == "network":
        from vsbench.training.shared import RUN

        for name in ("best.json", "best.safetensors"):
            if not (entry.path / RUN / name).is_file():
                problems.append(f"{entry.path / RUN / name}: missing")
        problems += _checkpoints_load(entry.path)
    else:
        result = _read_json(entry.path / "result.json") or {}
        if result.get("cache_key") and result["cache_key"] != entry.key:
            problems.append(
                f"{entry.path}: result.json records key {result['cache_key']}, not {entry.key}"
            )
        # A result taken from a results folder (``vsbench.suites.runner.adopt_stored_results``)
        # came without the run folder and artifact it names.
        adopted = (entry.path / cache.ADOPTED_FILE).is_file()
        run = (result.get("provenance") or {}).get("run")
        if run and not adopted and not (home() / run).exists():
            problems.append(f"{home() / run}: missing (the cell's run folder)")
        artifact = (result.get("provenance") or {}).get("artifact")
        if artifact and not adopted and not Path(artifact).exists():
            problems.append(f"{artifact}: missing (the cell's method artifact)")
        problems += _checkpoints_load(entry.path)
    return problems
