"""Servo tests: the oracle method registered (until it is an entry point), a private home."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest


def ensure_oracle() -> None:
    """Register the oracle module by hand where no entry point has registered it."""
    import vsbench.oracle
    from vsbench import plugins

    if "oracle" not in plugins.registries()["method"].names():
        plugins.host().register_plugin(vsbench.oracle, "oracle_test")


@pytest.fixture(autouse=True)
def oracle_registered() -> Iterator[None]:
    ensure_oracle()
    yield


@pytest.fixture(autouse=True)
def private_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    home = tmp_path / "home"
    monkeypatch.setenv("VSBENCH_HOME", str(home))
    return home
