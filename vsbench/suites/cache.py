"""Where vsbench keeps what it computed: content-addressed cells, datasets and results."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from vsbench.errors import UsageError


def home() -> Path:
    """``$VSBENCH_HOME``, or the user's cache folder (``$XDG_CACHE_HOME/vsbench``)."""
    if os.environ.get("VSBENCH_HOME"):
        return Path(os.environ["VSBENCH_HOME"]).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "vsbench"


def content_key(data: Any) -> str:
    """A stable hash of JSON-able data (key order does not matter)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def ensure_writable(folder: Path, what: str) -> Path:
    """Create ``folder`` if needed and check that files can be written in it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"cannot write the {what} folder {folder}: {exc.strerror}") from None
    return folder
