"""Test-wide settings: only builtin plugins load, rendering is offscreen, throwaway plugins."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

# Set before anything imports vsbench.plugins or mujoco; child processes inherit them.
os.environ["VSBENCH_PLUGINS"] = "builtin"
os.environ.pop("VSBENCH_DISABLE_PLUGINS", None)
os.environ.setdefault("MUJOCO_GL", "egl")

FIXTURES = Path(__file__).parent / "fixtures"
PLUGIN_PATH = FIXTURES / "plugin_path"


def _vsbench_environment() -> dict[str, str]:
    return {key: value for key, value in os.environ.items() if key.startswith("VSBENCH_")}


VSBENCH_ENVIRONMENT_AT_START = _vsbench_environment()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the run where the VSBENCH_ variables did not end as they started: a fixture that
    sets one (VSBENCH_HOME, say) must undo it, or a later run in this process, and every test
    after it, would see it. Session fixtures are torn down before this hook."""
    left = _vsbench_environment()
    if left != VSBENCH_ENVIRONMENT_AT_START:
        changed = sorted(set(left.items()) ^ set(VSBENCH_ENVIRONMENT_AT_START.items()))
        print(f"\nthe tests left the environment changed: {changed}")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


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
def datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """An LSD set of 10 pairs in 3 shards and an SSD set of 4 pairs, both 32²."""
    from vsbench.data.generate import generate_dataset, make_spec

    size = 32

    root = tmp_path_factory.mktemp("datasets")
    # Generating takes the home's lock: a private home while it runs, and VSBENCH_HOME as it
    # was once it is done (or failed), so that no test after it sees this one.
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("VSBENCH_HOME", str(root / "home"))
        lsd = make_spec(preset="lsd", n=10, size=size, seed=0, shard_size=4)
        ssd = make_spec(preset="ssd", n=4, size=size, seed=1, shard_size=4)
        return {
            "lsd": generate_dataset(lsd, root / "lsd", progress=False),
            "ssd": generate_dataset(ssd, root / "ssd", progress=False),
        }


def smoke_run_command(suite: Path, *extra: str) -> list[str]:
    """``vsbench suite run SUITE --profile smoke --no-estimate`` in a new Python process (no
    estimate: its probe line would stand before the lines tests read)."""
    import sys

    return [
        sys.executable,
        "-m",
        "vsbench.cli",
        "suite",
        "run",
        str(suite),
        "--profile",
        "smoke",
        "--no-estimate",
        *extra,
    ]


@pytest.fixture(scope="session")
def smoke_command() -> Callable[..., list[str]]:
    """``smoke_command(suite, *extra)``: the argv of ``smoke_run_command``, for tests that start
    the run themselves (to signal or kill it)."""
    return smoke_run_command


@pytest.fixture(scope="session")
def smoke_run() -> Callable[..., Any]:
    """``smoke_run(suite, env, *extra)``: run ``smoke_run_command`` to its end; the finished
    process, its return code checked to be 0."""
    import subprocess

    def run(suite: Path, env: dict[str, str], *extra: str) -> subprocess.CompletedProcess:
        done = subprocess.run(
            smoke_run_command(suite, *extra),
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr[-2000:]
        return done

    return run
