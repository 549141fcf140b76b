"""Where a result came from: versions, git commit, hardware, time."""

from __future__ import annotations

import subprocess
from datetime import datetime, timezone
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import vsbench


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the vsbench source tree, when it runs from a git checkout."""
    source = Path(vsbench.__file__).resolve().parent.parent
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    if done.returncode != 0:
        return None
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no"],
        cwd=source,
        capture_output=True,
        text=True,
        timeout=10,
    ).stdout.strip()
    return done.stdout.strip() + ("-dirty" if dirty else "")


def versions() -> dict[str, Any]:
    """Versions of vsbench, torch and the distribution of every loaded plugin."""
    import torch

    from vsbench import plugins

    dists = {ep.name: ep.dist for ep in metadata.entry_points(group="vsbench")}
    plugin_versions = {}
    for name in plugins.registries().plugins:
        dist = dists.get(name)
        plugin_versions[name] = f"{dist.metadata['Name']} {dist.version}" if dist else "in process"
    return {"vsbench": vsbench.__version__, "torch": torch.__version__, "plugins": plugin_versions}


def now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
