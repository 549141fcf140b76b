"""Where a result came from: versions, git commit, time."""

from __future__ import annotations

import subprocess
from datetime import datetime, timezone
from functools import lru_cache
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


def now() -> str:
    """The current UTC time, ISO 8601, to the second."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
