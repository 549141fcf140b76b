"""The ur10e scene: kinematics against the published DH table, resolved-rate control, what the
arm reports when it cannot follow, and closed-loop servo with the oracle."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.geometry import relative_pose_label
from vsbench.offsets import offset_pose
from vsbench.scenes import Scene

SIZE = 32

# Universal Robots' published standard DH table of the UR10e: (d, a, alpha) per joint.
PUBLISHED_DH = [
    (0.1807, 0.0, math.pi / 2),
    (0.0, -0.6127, 0.0),
    (0.0, -0.57155, 0.0),
    (0.17415, 0.0, math.pi / 2),
    (0.11985, 0.0, -math.pi / 2),
    (0.11655, 0.0, 0.0),
]


def dh_flange(q: np.ndarray) -> np.ndarray:
    """The flange pose in the base frame: the product of Rz(θ) Tz(d) Tx(a) Rx(α)."""
    pose = np.eye(4)
    for theta, (d, a, alpha) in zip(q, PUBLISHED_DH, strict=True):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        pose = pose @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return pose


@pytest.fixture(scope="module")
def arm() -> Iterator[Scene]:
    from vsbench_mujoco.ur10e import UR10eScene

    scene = UR10eScene(size=SIZE, randomization="none")
    yield scene
    scene.close()


def _flange_in_base(scene: Scene) -> np.ndarray:
    import mujoco

    model, data = scene.model, scene.data
    flange = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ur10e_flange")
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ur10e_base")

    def pose(body: int) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3] = data.xmat[body].reshape(3, 3)
        out[:3, 3] = data.xpos[body]
        return out

    return np.linalg.inv(pose(base)) @ pose(flange)


def test_registered_as_a_scene() -> None:
    from vsbench_mujoco.ur10e import UR10eScene

    from vsbench import plugins

    assert plugins.get("scene", "ur10e").obj is UR10eScene


def test_forward_kinematics_match_the_published_dh_parameters(arm: Scene) -> None:
    # At zero angles the UR10e's flange sits at (a2 + a3, −(d4 + d6), d1 − d5).
    arm.camera_pose(np.zeros(6))
    np.testing.assert_allclose(_flange_in_base(arm)[:3, 3], [-1.18425, -0.2907, 0.06085], atol=1e-9)
    rng = np.random.default_rng(7)
    for q in [arm.home, *rng.uniform(-math.pi, math.pi, (5, 6))]:
        arm.camera_pose(q)
        np.testing.assert_allclose(_flange_in_base(arm), dh_flange(q), atol=1e-9)


def test_the_camera_looks_along_the_tool_axis(arm: Scene) -> None:
    from vsbench_mujoco.ur10e import BASE_POSITION, CAMERA_OFFSET

    for q in ([0.3, -1.2, 1.1, -0.4, 0.7, 0.2], [2.0, -2.2, 0.4, 1.3, -0.9, -2.5]):
        camera = arm.camera_pose(np.array(q))
        # The camera is the DH flange moved CAMERA_OFFSET along its own z, its OpenCV axes
        # the flange's: what is left over is the base's own pose in the world.
        world_base = camera @ np.linalg.inv(dh_flange(np.array(q)) @ _translate_z(CAMERA_OFFSET))
        np.testing.assert_allclose(world_base[:3, :3], np.eye(3), atol=1e-9)
        np.testing.assert_allclose(world_base[:3, 3], BASE_POSITION, atol=1e-9)


def _translate_z(dz: float) -> np.ndarray:
    pose = np.eye(4)
    pose[2, 3] = dz
    return pose


def test_home_reaches_the_nominal_pose_clear_of_the_table(arm: Scene) -> None:
    label = relative_pose_label(arm.nominal_pose()[None], arm.reach(arm.nominal_pose()[None]))
    assert np.abs(label).max() < 1e-3
    started = arm.start_episodes(arm.nominal_pose()[None])
    assert started.blocked == [""]


def test_reach_returns_the_achieved_pose_for_one_out_of_reach(arm: Scene) -> None:
    far = arm.nominal_pose().copy()
    far[:3, 3] += (3.0, 0.0, 0.0)
    reached = arm.reach(far[None])[0]
    assert np.linalg.norm(reached[:3, 3] - far[:3, 3]) > 1.0
    # The pose returned is where the camera is: the arm's own forward kinematics there.
    started = arm.start_episodes(far[None])
    assert started.blocked[0].startswith("pose out of reach")
    np.testing.assert_allclose(started.poses[0], reached, atol=1e-9)


def test_a_small_twist_is_followed_within_a_millimetre(arm: Scene) -> None:
    start = arm.nominal_pose()[None]
    arm.start_episodes(start)
    target = offset_pose(start, np.array([[0.01, -0.008, 0.005, 0.01, -0.02, 0.03]]))
    moved = arm.move_episodes(np.array([0]), target, 0.1)
    assert moved.blocked == [""]
    error = relative_pose_label(target, moved.poses)[0]
    assert np.linalg.norm(error[:3]) < 1e-3 and np.linalg.norm(error[3:]) < 1e-3
    # The joints moved, not a free camera: the next step starts where this one ended.
    again = arm.move_episodes(np.array([0]), target, 0.1)
    np.testing.assert_allclose(again.poses, moved.poses, atol=1e-4)


def test_a_jump_beyond_the_joint_speeds_does_not_settle(arm: Scene) -> None:
    start = arm.nominal_pose()[None]
    arm.start_episodes(start)
    target = offset_pose(start, np.array([[0.5, 0.0, 0.0, 0.0, 0.0, 0.0]]))
    moved = arm.move_episodes(np.array([0]), target, 0.1)
    assert moved.blocked[0].startswith("controller did not settle")
    gone = np.linalg.norm(moved.poses[0, :3, 3] - start[0, :3, 3])
    # The fastest joints at 120–180 °/s move the camera a few centimetres in 0.1 s, not 0.5 m.
    assert 0.01 < gone < 0.3


def test_turning_the_wrist_on_and_on_ends_at_its_joint_limit(arm: Scene) -> None:
    pose = arm.nominal_pose()[None]
    arm.start_episodes(pose)
    reasons = []
    for _ in range(30):  # 0.25 rad per 0.1 s about the optical axis, within wrist 3's speed
        pose = offset_pose(pose, np.array([[0, 0, 0, 0, 0, -0.25]]))
        moved = arm.move_episodes(np.array([0]), pose, 0.1)
        reasons.append(moved.blocked[0])
        if moved.blocked[0]:
            break
    assert reasons[-1] == "joint wrist_3 at its limit"
    assert all(r == "" for r in reasons[:-1]) and len(reasons) > 5


def test_a_camera_pose_inside_the_table_is_a_collision(arm: Scene) -> None:
    low = arm.nominal_pose().copy()
    low[2, 3] = -0.02  # the camera 2 cm into the table top
    started = arm.start_episodes(low[None])
    assert re.fullmatch(
        r"the (camera|wrist_3 link|wrist_3 joint) hits the table", started.blocked[0]
    )


def test_every_episode_keeps_its_own_arm_state(arm: Scene) -> None:
    starts = offset_pose(
        np.repeat(arm.nominal_pose()[None], 2, 0),
        np.array([[0.05, 0, 0, 0, 0, 0], [-0.05, 0.02, 0, 0, 0, 0.1]]),
    )
    arm.start_episodes(starts)
    # Moving episode 1 alone leaves episode 0 where it was.
    arm.move_episodes(
        np.array([1]), offset_pose(starts[1:], np.array([[0, 0.01, 0, 0, 0, 0]])), 0.1
    )
    stay = arm.move_episodes(np.array([0]), starts[:1], 0.1)
    np.testing.assert_allclose(stay.poses[0], starts[0], atol=1e-4)


def test_renders_show_the_arm_the_same_in_any_instance(arm: Scene) -> None:
    from vsbench_mujoco.tabletop import TabletopScene
    from vsbench_mujoco.ur10e import UR10eScene

    pose = offset_pose(arm.nominal_pose()[None], np.array([[0.1, -0.05, 0.05, 0.02, 0.0, 0.1]]))
    other = UR10eScene(size=SIZE, randomization="none")
    try:
        np.testing.assert_array_equal(arm.render(pose), other.render(pose))
    finally:
        other.close()
    free = TabletopScene(size=SIZE, randomization="none")
    try:
        # The pedestal and the arm are in view: the image is not the free camera's.
        assert np.abs(arm.render(pose).astype(int) - free.render(pose)).max() > 50
    finally:
        free.close()


def test_fovy_jitter_is_refused_naming_the_scene() -> None:
    from vsbench_mujoco.ur10e import UR10eScene

    with pytest.raises(UsageError, match=r"^scene ur10e: randomization fovy_jitter=3"):
        UR10eScene(size=SIZE, randomization="fovy_jitter=3")


def test_the_oracle_converges_from_the_real_world_range(arm: Scene) -> None:
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.runner import load_policy, run_episodes

    run = run_episodes(arm, load_policy("oracle", None), "real", 4, ServoSettings(steps=80))
    summary = run.summary()
    assert summary["blocked_rate"] == 0.0
    assert summary["convergence_rate"] == 1.0
    assert summary["final_pe"]["mean"] < 1e-3


def test_the_servo_command_starts_from_the_real_range_with_ten_episodes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from vsbench.cli import main

    argv = ["servo", "--scene", "ur10e", "--method", "oracle", "--size", str(SIZE)]
    assert main([*argv, "--steps", "30", "--workers", "1", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert run["scenario"] == "real" and run["summary"]["n"] == 10
    assert run["scene"]["arm"] == "ur10e" and run["summary"]["blocked_rate"] == 0.0
