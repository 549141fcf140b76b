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


@pytest.fixture(scope="session")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Path]]:
    """An LSD set of 10 pairs in 3 shards and an SSD set of 4 pairs, both 32²."""
    from vsbench.data.generate import generate_dataset, make_spec

    size = 32

    root = tmp_path_factory.mktemp("datasets")
    previous = os.environ.get("VSBENCH_HOME")
    os.environ["VSBENCH_HOME"] = str(root / "home")
    try:
        lsd = make_spec(preset="lsd", n=10, size=size, seed=0, shard_size=4)
        ssd = make_spec(preset="ssd", n=4, size=size, seed=1, shard_size=4)
        yield {
            "lsd": generate_dataset(lsd, root / "lsd", progress=False),
            "ssd": generate_dataset(ssd, root / "ssd", progress=False),
        }
    finally:
        if previous is None:
            os.environ.pop("VSBENCH_HOME", None)
        else:
            os.environ["VSBENCH_HOME"] = previous
