"""Data tests: each gets a private VSBENCH_HOME."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(autouse=True)
def private_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test gets its own VSBENCH_HOME, so nothing reaches the user's cache."""
    home = tmp_path / "home"
    monkeypatch.setenv("VSBENCH_HOME", str(home))
    return home
