"""Where a suite keeps what it computed: cells under content keys beside the dataset cache."""

from __future__ import annotations

import os
from pathlib import Path

from vsbench.data.cache import content_key, exclusive, home, in_use
from vsbench.errors import UsageError

__all__ = [
    "ADOPTED_FILE",
    "cells_dir",
    "content_key",
    "ensure_writable",
    "exclusive",
    "home",
    "in_use",
    "spec_file",
]

# Beside a cell's result that a run took from a results folder, which carries no run folder
# (``vsbench.suites.runner.adopt_stored_results``).
ADOPTED_FILE = "adopted.json"


def cells_dir() -> Path:
    """The folder that holds one suite cell (checkpoints, result) per content key."""
    return home() / "cells"


def spec_file(suite: str, profile: str) -> Path:
    """Where a run keeps the spec it ran, wherever it wrote its results (``--results``): what
    ``vsbench cache`` reads a suite from that no plugin registers."""
    return home() / "suites" / suite / f"{profile}.json"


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
