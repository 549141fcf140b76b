"""Test-wide settings: only builtin plugins load, rendering is offscreen, throwaway plugins."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

# Set before anything imports vsbench.plugins or mujoco; child processes inherit them.
os.environ["VSBENCH_PLUGINS"] = "builtin"
os.environ.pop("VSBENCH_DISABLE_PLUGINS", None)
os.environ.setdefault("MUJOCO_GL", "egl")

FIXTURES = Path(__file__).parent / "fixtures"
PLUGIN_PATH = FIXTURES / "plugin_path"


@pytest.fixture
def fresh_plugins(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Reload plugins for this test and again after it, so environment changes stay local."""
    from vsbench import plugins

    plugins.reset()
    yield
    monkeypatch.undo()
    plugins.reset()


@pytest.fixture
def add_plugin(fresh_plugins: None) -> Iterator[Callable[[object, str], None]]:
    """Register throwaway plugin objects by hand; they are unregistered after the test."""
    from vsbench import plugins

    names: list[str] = []

    def add(plugin: object, name: str) -> None:
        plugins.host().register_plugin(plugin, name)
        names.append(name)

    yield add
    for name in names:
        plugins.host().unregister_plugin(name)


@pytest.fixture
def fixture_plugin_on_path(monkeypatch: pytest.MonkeyPatch, fresh_plugins: None) -> Path:
    """Put the fixture plugin distributions (with dist-info entry points) on sys.path."""
    monkeypatch.syspath_prepend(str(PLUGIN_PATH))
    monkeypatch.setenv("PYTHONPATH", str(PLUGIN_PATH))
    return PLUGIN_PATH
