"""Where a result came from: versions, git commit, time; and atomic JSON writes."""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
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


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON so that a reader sees the old file or the new one, never a torn one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            json.dump(data, handle, indent=2, default=str, ensure_ascii=False)
            handle.write("\n")
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
