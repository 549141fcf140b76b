"""Atomic file writes: a reader sees the old file or the new one, never a torn one.

Every writer goes through a temporary file in the target's folder, then ``os.replace``.
The new file gets the mode a plain ``open(path, "w")`` would give it (0666 less the umask),
not the 0600 of a temporary file.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back.
    current = os.umask(0o022)
    os.umask(current)
    return current


def atomic_write(path: Path, write: Callable[[Path], None], *, prefix: str | None = None) -> Path:
    """Call ``write(temporary_path)``, then move the temporary file onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp = tempfile.mkstemp(
        dir=path.parent, prefix=prefix or f".{path.name}.", suffix=".tmp" + path.suffix
    )
    os.close(handle)
    try:
        write(Path(temp))
        os.chmod(temp, 0o666 & ~_umask())
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: Path, text: str, *, prefix: str | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, flushed to disk before the rename."""

    def write(temp: Path) -> None:
        with open(temp, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())

    return atomic_write(path, write, prefix=prefix)


def write_json_atomic(
    path: Path, data: Any, *, sort_keys: bool = False, prefix: str | None = None
) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically (non-JSON values as strings)."""
    text = json.dumps(data, indent=2, default=str, ensure_ascii=False, sort_keys=sort_keys)
    return write_text_atomic(path, text + "\n", prefix=prefix)
