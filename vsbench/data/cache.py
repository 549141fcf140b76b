"""The content-addressed dataset cache under ``VSBENCH_HOME``."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

LOCK = ".lock"


def home() -> Path:
    """``$VSBENCH_HOME``, or the user's cache folder (``$XDG_CACHE_HOME/vsbench``, by default
    ``~/.cache/vsbench``)."""
    if os.environ.get("VSBENCH_HOME"):
        return Path(os.environ["VSBENCH_HOME"]).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "vsbench"


def datasets_dir() -> Path:
    """The folder that holds one dataset per content key."""
    return home() / "datasets"


def content_key(data: Any) -> str:
    """A stable hash of JSON-able data (key order does not matter)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@contextlib.contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on a cache folder, so two runs never write it at once."""
    with open(Path(folder) / LOCK, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
