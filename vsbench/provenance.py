"""Where a result came from: versions, git commit, time."""

from __future__ import annotations

import subprocess
from datetime import datetime, timezone
from functools import cache, lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import vsbench

# Distributions whose versions decide what a result is; recorded beside every result.
RECORDED_DISTRIBUTIONS = ("torch", "torchvision", "timm", "pytorch-lightning", "mujoco", "numpy")


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the vsbench source tree (``-dirty`` with local edits), when it runs from a
    git checkout; None otherwise."""
    source = Path(vsbench.__file__).resolve().parent.parent
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True, timeout=10
        )
        if done.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=source,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() + ("-dirty" if dirty else "")


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def versions() -> dict[str, Any]:
    """Versions of vsbench, the libraries it runs on, and the distribution of every plugin."""
    from vsbench import plugins

    dists = {ep.name: ep.dist for ep in metadata.entry_points(group="vsbench")}
    plugin_versions = {}
    for name in plugins.registries().plugins:
        dist = dists.get(name)
        plugin_versions[name] = f"{dist.metadata['Name']} {dist.version}" if dist else "in process"
    libraries = {name: _version(name) for name in RECORDED_DISTRIBUTIONS}
    return {"vsbench": vsbench.__version__, **libraries, "plugins": plugin_versions}


def _source_files(module: Any) -> list[Path]:
    """The Python files of a plugin: its package folder's, or its one module file."""
    file = getattr(module, "__file__", None)
    if not file:
        return []
    path = Path(file)
    if path.name == "__init__.py":
        return sorted(p for p in path.parent.rglob("*.py") if "__pycache__" not in p.parts)
    return [path]


@cache
def plugin_code(name: str) -> str:
    """What identifies the code of loaded plugin ``name``: the distribution that provides it
    and its version, and a hash of its source files (so that an editable or local install
    that changed, without a new version, gives another identity)."""
    import hashlib

    from vsbench import plugins

    dists = {ep.name: ep.dist for ep in metadata.entry_points(group="vsbench")}
    dist = dists.get(name)
    module = plugins.host().manager.get_plugin(name)
    files = _source_files(module)
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    source = digest.hexdigest()[:16] if files else "no source file"
    provider = f"{dist.metadata['Name']} {dist.version}" if dist else "in process"
    return f"{provider}, source {source}"


def now() -> str:
    """The current UTC time, ISO 8601, to the second."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
