"""Render workers: the same run for any worker count; a worker that dies once is replaced, one
that dies again is a one-line error; workers close their scenes, and a run leaves no
"Exception ignored" on stderr."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vsbench.cli import Parser
from vsbench.errors import UsageError, VsbenchError
from vsbench.methods import NO_MODE, Estimate, Observation, Policy
from vsbench.scenes import Scene
from vsbench.servo.control import ServoSettings
from vsbench.servo.runner import run_episodes

SIZE = 32


class Truth(Policy):
    """The true pose, plus a push that depends on the images: a run that rendered different
    images would move the cameras differently."""

    def estimate(self, observation: Observation) -> Estimate:
        pose = observation.truth.copy()
        pose[:, 0] += 1e-3 * observation.current.mean(axis=(1, 2, 3)) / 255.0
        return Estimate(pose, np.full(len(pose), NO_MODE))


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    from vsbench_mujoco.tabletop import TabletopScene

    world = TabletopScene(seed=3, size=SIZE)
    yield world
    world.close()


@pytest.mark.timeout(120)
def test_two_workers_give_the_run_of_one(scene: Scene) -> None:
    settings = ServoSettings(steps=4)
    runs = [
        run_episodes(scene, Truth(), "proximal", 3, settings, seed=5, workers=workers)
        for workers in (1, 2)
    ]
    one, two = (run.to_dict(traces=True)["episodes"] for run in runs)
    assert one == two  # poses (offsets), PE, RE, photometric errors, velocities
    for a, b in zip(runs[0].episodes, runs[1].episodes, strict=True):
        assert a.images.keys() == b.images.keys()
        for key in a.images:
            np.testing.assert_array_equal(a.images[key], b.images[key])
    # Different episodes see different scenes: a pool that rendered one seed for all would fail.
    first = runs[1].episodes[0].images["reference"]
    assert not np.array_equal(first, runs[1].episodes[1].images["reference"])


CRASHING_SCENE = '''
import multiprocessing
import os

import numpy as np

from vsbench.scenes import Scene


class CrashingScene(Scene):
    """Renders grey images in the main process; a render worker {what} on its first render."""

    def nominal_pose(self):
        pose = np.eye(4)
        pose[2, 3] = -0.5
        return pose

    def render(self, poses):
        if multiprocessing.parent_process() is not None:
            {crash}
        return np.full((len(poses), self.size, self.size, 3), 128, dtype=np.uint8)
'''


def crashing_scene(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, crash: str) -> Scene:
    """A scene whose class lives in an importable module, as the spawned workers need."""
    what = "dies" if "_exit" in crash else "raises"
    source = CRASHING_SCENE.replace("{what}", what).replace("{crash}", crash)
    (tmp_path / f"{name}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    module = __import__(name)
    return module.CrashingScene(size=8)


@pytest.mark.timeout(60)
def test_a_worker_that_dies_once_is_replaced_and_the_run_is_unchanged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench import notices

    marker = tmp_path / "died"
    # The first worker to render dies (both may, racing); the workers that replace them do not.
    path = str(marker)
    crash = f"if not os.path.exists({path!r}): open({path!r}, 'w').close(); os._exit(3)"
    scene = crashing_scene(tmp_path, monkeypatch, "once_dying_scene", crash)
    notices.forget()
    settings = ServoSettings(steps=3)
    pooled = run_episodes(scene, Truth(), "proximal", 4, settings, seed=2, workers=2)
    assert marker.exists()  # a worker did die
    assert "vsbench: a render worker died; new workers render the step again" in (
        capsys.readouterr().err
    )
    local = run_episodes(scene, Truth(), "proximal", 4, settings, seed=2, workers=1)
    assert pooled.to_dict(traces=True)["episodes"] == local.to_dict(traces=True)["episodes"]


@pytest.mark.timeout(60)
def test_a_worker_that_dies_again_stops_the_run_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = crashing_scene(tmp_path, monkeypatch, "dying_scene", "os._exit(3)")
    assert scene.render(np.eye(4)[None]).shape == (1, 8, 8, 3)  # fine here, not in a worker
    with pytest.raises(VsbenchError) as caught:
        run_episodes(scene, Truth(), "proximal", 4, ServoSettings(steps=2), workers=2)
    message = str(caught.value)
    assert message.startswith("a render worker died twice in one step (killed")
    assert "__main__" in message and "\n" not in message


@pytest.mark.timeout(60)
def test_a_worker_that_raises_stops_the_run_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    crash = 'raise RuntimeError("renderer lost\\n its context")'
    scene = crashing_scene(tmp_path, monkeypatch, "raising_scene", crash)
    with pytest.raises(VsbenchError) as caught:
        run_episodes(scene, Truth(), "proximal", 4, ServoSettings(steps=2), workers=2)
    message = str(caught.value)
    assert message == "a render worker failed: RuntimeError: renderer lost its context"


CLOSING_SCENE = '''
import os

import numpy as np

from vsbench.scenes import Scene


class ClosingScene(Scene):
    """Renders grey images; close() notes the process that closed it in {log}."""

    def nominal_pose(self):
        pose = np.eye(4)
        pose[2, 3] = -0.5
        return pose

    def render(self, poses):
        return np.full((len(poses), self.size, self.size, 3), 128, dtype=np.uint8)

    def close(self):
        with open({log!r}, "a") as log:
            log.write(f"{os.getpid()}\\n")
'''


@pytest.mark.timeout(60)
def test_render_workers_close_their_scenes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    log = tmp_path / "closed"
    (tmp_path / "closing_scene.py").write_text(CLOSING_SCENE.replace("{log!r}", repr(str(log))))
    monkeypatch.syspath_prepend(str(tmp_path))
    scene = __import__("closing_scene").ClosingScene(size=8)
    run_episodes(scene, Truth(), "proximal", 2, ServoSettings(steps=1), workers=2)
    closed_by = log.read_text().split() if log.exists() else []
    assert len(closed_by) == 2 and len(set(closed_by)) == 2, closed_by
    assert str(os.getpid()) not in closed_by  # the caller's scene stays the caller's to close


@pytest.mark.timeout(120)
def test_a_servo_with_render_workers_leaves_no_exception_on_stderr() -> None:
    code = (
        "from vsbench import cli\n"
        "raise SystemExit(cli.main(['servo', '--method', 'oracle', '--episodes', '2',"
        " '--steps', '2', '--size', '32', '--workers', '2']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Exception ignored" not in done.stderr, done.stderr[-2000:]
    assert "Traceback" not in done.stderr, done.stderr[-2000:]


def test_a_scene_class_the_workers_cannot_import_is_refused() -> None:
    class Local(Scene):
        def nominal_pose(self) -> np.ndarray:
            return np.eye(4)

    with pytest.raises(UsageError, match="scene class .*Local cannot be sent to render workers"):
        run_episodes(Local(size=8), Truth(), "proximal", 2, ServoSettings(steps=1), workers=2)


@pytest.mark.parametrize("workers", [0, -2, True, 1.5])
def test_bad_worker_counts_are_refused(scene: Scene, workers: object) -> None:
    with pytest.raises(UsageError, match="servo workers must be a positive integer"):
        run_episodes(scene, Truth(), "proximal", 2, ServoSettings(steps=1), workers=workers)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", ["0", "-1", "two"])
def test_cli_workers_below_one_is_a_usage_error(
    value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.commands.servo import add_commands

    parser = Parser(prog="vsbench")
    add_commands(parser.add_subparsers(dest="command", required=True))
    with pytest.raises(UsageError) as caught:
        parser.parse_args(["servo", "--method", "oracle", "--workers", value])
    assert caught.value.exit_code == 2
    message = str(caught.value)
    assert f"--workers must be a positive integer, got '{value}'" in message
    assert "\n" not in message
