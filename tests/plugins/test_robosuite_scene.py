"""The ur5e scene: camera extrinsics, image orientation, determinism, reach and servoing."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest

from vsbench.geometry import relative_pose_label
from vsbench.offsets import offset_pose
from vsbench.scenes import Scene

SIZE = 64
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="module")
def plain() -> Iterator[Scene]:
    """No randomization: robosuite's floor and table, the red brick, fixed lights."""
    from vsbench_robosuite.ur5e import UR5eScene

    scene = UR5eScene(size=SIZE, randomization="none")
    yield scene
    scene.close()


@pytest.fixture(scope="module")
def randomized() -> Iterator[Scene]:
    from vsbench_robosuite.ur5e import UR5eScene

    scene = UR5eScene(size=SIZE)
    yield scene
    scene.close()


def _errors(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    label = relative_pose_label(a, b).astype(np.float64)
    return np.linalg.norm(label[:, :3], axis=1), np.linalg.norm(label[:, 3:], axis=1)


def _brick_pixels(image: np.ndarray) -> np.ndarray:
    """``(n, 2)`` (row, column) of the brick's red pixels in an unrandomized image."""
    rgb = image.astype(int)
    red = (rgb[..., 0] > 100) & (rgb[..., 0] > 2 * rgb[..., 1]) & (rgb[..., 0] > 2 * rgb[..., 2])
    return np.argwhere(red)


def test_the_scene_is_registered_under_its_name() -> None:
    from vsbench_robosuite.ur5e import UR5eScene

    from vsbench import plugins

    assert plugins.get("scene", "ur5e").obj is UR5eScene


def test_an_end_effector_displacement_moves_the_camera_by_the_same_amount(plain: Scene) -> None:
    # Drive the arm 5 cm along world y through the controller: the end-effector site (what OSC
    # controls) and the camera, read from the simulator's extrinsics, move alike.
    start = plain.start_episodes(plain.nominal_pose()[None]).poses[0]
    site_before = plain._site_pose(plain._pose_data).copy()  # where start_episodes put the arm
    target = start.copy()
    target[1, 3] += 0.05
    moved = plain.move_episodes(np.array([0]), target[None], 0.5)
    assert moved.blocked == [""]
    site_after = plain._site_pose(plain.data)
    camera_shift = moved.poses[0] @ np.linalg.inv(start)
    site_shift = site_after @ np.linalg.inv(site_before)
    np.testing.assert_allclose(camera_shift, site_shift, atol=1e-6)
    assert camera_shift[1, 3] == pytest.approx(0.05, abs=0.003)


def test_the_brick_is_seen_where_the_pose_and_intrinsics_project_it(plain: Scene) -> None:
    # The camera moved along its +y (image down) sees the brick higher up in the image: top
    # rows, which an image left upside down would put at the bottom.
    from vsbench_robosuite.ur5e import BRICK_SIZE, BRICK_XY, TABLE_TOP

    pose = offset_pose(plain.nominal_pose(), np.array([[0.0, 0.12, 0.0, 0.0, 0.0, 0.0]]))[0]
    image = plain.render(pose[None])[0]
    pixels = _brick_pixels(image)
    assert len(pixels) > 20
    centre = np.array([*BRICK_XY, TABLE_TOP + BRICK_SIZE[2]])
    in_camera = np.linalg.inv(pose) @ np.append(centre, 1.0)
    u, v, _ = plain.intrinsics() @ (in_camera[:3] / in_camera[2])
    assert v < SIZE / 2 - 8  # the top face's centre projects into the upper half
    row, column = pixels.mean(axis=0)
    assert abs(row - v) < 2.5 and abs(column - u) < 2.5
    assert pixels[:, 0].max() < SIZE / 2


def test_renders_depend_only_on_the_seed_and_the_pose(randomized: Scene) -> None:
    from vsbench_robosuite.ur5e import UR5eScene

    poses = offset_pose(
        randomized.nominal_pose(), np.array([[0.05, -0.04, 0.1, 0.03, -0.02, 0.1], [0.0] * 6])
    )
    with UR5eScene(seed=5, size=SIZE) as other:
        other.randomize(7)
        theirs = other.render(poses)
    randomized.randomize(3)
    randomized.render(poses)  # another randomization in between changes nothing
    randomized.randomize(7)
    ours = randomized.render(poses)
    np.testing.assert_array_equal(ours, theirs)
    randomized.randomize(8)
    assert np.abs(randomized.render(poses).astype(int) - ours).mean() > 10


def test_reach_returns_the_pose_the_arm_achieves(plain: Scene) -> None:
    near = offset_pose(plain.nominal_pose(), np.array([[0.15, -0.15, 0.1, 0.05, -0.05, 0.1]]))
    far = plain.nominal_pose().copy()
    far[0, 3] += 3.0  # 3 m away: beyond the arm
    asked = np.concatenate([near, far[None]])
    reached = plain.reach(asked)
    pe, re = _errors(asked, reached)
    assert pe[0] < 1e-3 and re[0] < 1e-3
    assert pe[1] > 2.0
    # The reached pose is the arm's own: the camera there, measured, is the label.
    np.testing.assert_allclose(plain.reach(reached), reached, atol=1e-6)

    start = plain.start_episodes(asked)
    assert start.blocked[0] == ""
    assert start.blocked[1].startswith("pose out of reach")
    moved = plain.move_episodes(np.array([0]), far[None], 0.1)
    assert moved.blocked[0] != ""
    assert _errors(far[None], moved.poses)[0][0] > 2.0


def test_the_oracle_servos_the_arm_to_the_goal_from_real_starts(randomized: Scene) -> None:
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.runner import load_policy, run_episodes

    policy = load_policy("oracle", None)
    run = run_episodes(randomized, policy, "real", 2, ServoSettings(steps=40), seed=0)
    for episode in run.episodes:
        assert not episode.blocked_reason and not episode.diverged
        assert episode.pe[0] > 0.05
        assert episode.pe[-1] < 0.01


def test_building_the_scene_prints_nothing_from_robosuite() -> None:
    code = (
        "from vsbench_robosuite.ur5e import UR5eScene\n"
        "scene = UR5eScene(size=16)\n"
        "scene.render(scene.nominal_pose()[None])\n"
        "scene.close()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert "robosuite" not in done.stderr + done.stdout
