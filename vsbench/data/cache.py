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


# Held shared by every run that reads or writes the cache, exclusively by ``vsbench cache gc``.
IN_USE = ".in-use.lock"


@contextlib.contextmanager
def in_use() -> Iterator[None]:
    """Hold a shared lock on ``VSBENCH_HOME`` while a run uses it: ``vsbench cache gc`` never
    deletes while one is held (runs hold it together; it waits for a gc in progress)."""
    root = home()
    root.mkdir(parents=True, exist_ok=True)
    with open(root / IN_USE, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextlib.contextmanager
def exclusive() -> Iterator[bool]:
    """Try to hold ``VSBENCH_HOME`` alone, without waiting: yields False where a run holds it."""
    root = home()
    root.mkdir(parents=True, exist_ok=True)
    with open(root / IN_USE, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
