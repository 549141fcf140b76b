"""The control step: settings checks, velocity limits, and the PBVS law it applies.

The law is the one docs/conventions.md states, ``v = −λ Rᵀ c*t_c`` and ``ω = −λ θu`` with
``R = c*R_c``, integrated over dt on the right of ``T_w_c``. The expected values below are
derived by hand (closed forms for rotations about one axis), not by calling the geometry.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.geometry import make_pose, matrix_to_theta_u, relative_pose_label, theta_u_to_matrix
from vsbench.servo.control import ServoSettings, clip_norm, control_step
from vsbench.servo.metrics import Episode

# The desired camera of the docs: 0.8 m above the world origin, looking straight down. A goal
# that is not the identity makes sure the law works in camera frames, not world ones.
GOAL = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.8])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_at(offset_R: np.ndarray, offset_t: list[float]) -> np.ndarray:
    """``(1, 4, 4)`` T_w_c of a camera whose pose in the desired camera's frame is given."""
    return (GOAL @ make_pose(offset_R, offset_t))[None]


def true_label(poses: np.ndarray) -> np.ndarray:
    return relative_pose_label(GOAL, poses).astype(np.float64)


@pytest.mark.parametrize("gain", [0.0, -1.0, float("nan")])
def test_non_positive_gain_is_refused(gain: float) -> None:
    with pytest.raises(UsageError, match=r"servo gain \(λ\) must be a positive number"):
        ServoSettings(gain=gain)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("dt", 0.0, "servo dt must be a positive number"),
        ("steps", 0, "servo steps must be a positive integer"),
        ("max_linear", -0.1, "servo max_linear must be a positive number or unset"),
        ("converge_pe", 0.0, "servo converge_pe must be a positive number"),
    ],
)
def test_other_bad_settings_are_refused(field: str, value: float, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        ServoSettings(**{field: value})


def test_clip_norm_caps_the_length_and_keeps_the_direction() -> None:
    vectors = np.array([[3.0, 4.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    clipped = clip_norm(vectors, 1.0)
    np.testing.assert_allclose(clipped[0], [0.6, 0.8, 0.0])
    np.testing.assert_allclose(clipped[1:], vectors[1:])
    assert clip_norm(vectors, None) is vectors


def test_velocity_of_a_camera_turned_about_its_optical_axis() -> None:
    # Current camera 0.1 m along c*'s x axis, turned by +90° about the optical axis. Its own
    # x axis is c*'s y axis, so the goal (−0.1 m along c*'s x) lies along its own +y:
    # Rᵀ (0.1, 0, 0) = (0, −0.1, 0), and v = −2 · (0, −0.1, 0) = (0, 0.2, 0).
    label = np.array([[0.1, 0.0, 0.0, 0.0, 0.0, math.pi / 2]])
    _, v, w = control_step(
        camera_at(rot_z(math.pi / 2), [0.1, 0.0, 0.0]), label, ServoSettings(gain=2.0)
    )
    np.testing.assert_allclose(v, [[0.0, 0.2, 0.0]], atol=1e-12)
    np.testing.assert_allclose(w, [[0.0, 0.0, -math.pi]], atol=1e-12)


def test_one_step_follows_the_arc_of_the_constant_twist() -> None:
    # The same camera, λ = 2, dt = 0.1: the step turns by a = ω_z·dt = −0.1π while moving
    # v·dt = (0, 0.02, 0) in its own frame. For a rotation about z the SE(3) exponential turns
    # a move (x, y) into (sin a / a)·(x, y) + ((1 − cos a) / a)·(−y, x): here
    # (0.02 (1 − cos 0.1π) / 0.1π, 0.02 sin 0.1π / 0.1π, 0) in the camera frame, which
    # R = Rz(90°) turns into (−0.02 sin 0.1π / 0.1π, 0.02 (1 − cos 0.1π) / 0.1π, 0) in c*.
    start = camera_at(rot_z(math.pi / 2), [0.1, 0.0, 0.0])
    moved, _, _ = control_step(start, true_label(start), ServoSettings(gain=2.0, dt=0.1))
    a = 0.1 * math.pi
    expected_t = [0.1 - 0.02 * math.sin(a) / a, 0.02 * (1 - math.cos(a)) / a, 0.0]
    after = true_label(moved)[0]
    np.testing.assert_allclose(after[:3], expected_t, atol=1e-7)  # float32 labels
    # A chord (t + R v dt = (0.08, 0, 0)) would be 3 mm off: the step is the exponential.
    assert abs(after[1]) > 3e-3
    # θ shrinks by exactly 1 − λ·dt = 0.8 about the same axis: 0.5π → 0.4π.
    np.testing.assert_allclose(after[3:], [0.0, 0.0, 0.4 * math.pi], atol=1e-6)


def test_the_worked_control_step_of_the_docs() -> None:
    # docs/conventions.md, "A worked control step": the figures printed there.
    start = camera_at(theta_u_to_matrix([0.05, -0.04, 0.12]), [0.08, -0.06, 0.05])
    label = true_label(start)
    moved, v, w = control_step(start, label, ServoSettings(gain=1.5, dt=0.1))
    np.testing.assert_allclose(v[0], [-0.11158, 0.100157, -0.075123], atol=1e-6)
    np.testing.assert_allclose(w[0], [-0.075, 0.06, -0.18], atol=1e-6)
    np.testing.assert_allclose(
        true_label(moved)[0], [0.068059, -0.05092, 0.042502, 0.0425, -0.034, 0.102], atol=1e-6
    )
    # Where the docs say the current camera sits in the world.
    np.testing.assert_allclose(start[0, :3, 3], [0.08, 0.06, 0.75], atol=1e-12)


def test_limits_cap_each_velocity_at_its_own_bound() -> None:
    # λ = 2: unlimited v = (−0.6, 0, 0) m/s and ω = (0, 0, −0.4) rad/s; capped at 0.05 m/s and
    # 0.01 rad/s along the same directions. A small error under both caps is left alone.
    labels = np.array([[0.3, 0.0, 0.0, 0.0, 0.0, 0.2], [0.01, 0.0, 0.0, 0.0, 0.0, 0.002]])
    poses = np.repeat(np.eye(4)[None], 2, axis=0)
    limited = ServoSettings(gain=2.0, dt=0.05, max_linear=0.05, max_angular=0.01)
    _, v, w = control_step(poses, labels, limited)
    # Row 0's Rᵀ t: a rotation about z by 0.2 turns (0.3, 0, 0) into 0.3 (cos 0.2, −sin 0.2, 0).
    np.testing.assert_allclose(v[0], [-0.05 * math.cos(0.2), 0.05 * math.sin(0.2), 0.0])
    np.testing.assert_allclose(w[0], [0.0, 0.0, -0.01])
    np.testing.assert_allclose(v[1], [-0.02 * math.cos(0.002), 0.02 * math.sin(0.002), 0.0])
    np.testing.assert_allclose(w[1], [0.0, 0.0, -0.004])


def test_one_step_with_the_true_pose_moves_towards_the_goal() -> None:
    # A pure translation: ω = 0, so one step takes exactly λ·dt = 0.1 of the offset away.
    start = camera_at(np.eye(3), [0.1, -0.05, 0.08])
    moved, _, _ = control_step(start, true_label(start), ServoSettings(gain=1.0, dt=0.1))
    np.testing.assert_allclose(true_label(moved)[0, :3], [0.09, -0.045, 0.072], atol=1e-7)
    # The camera moved in the world by the same 1 cm / 0.5 cm / 0.8 cm, with c*'s axes
    # x → world x, y → world −y, z → world −z.
    np.testing.assert_allclose(moved[0, :3, 3] - start[0, :3, 3], [-0.01, -0.005, 0.008])


def test_the_default_settings_shrink_the_error_by_a_tenth_a_step_for_200_steps() -> None:
    defaults = ServoSettings()
    start = camera_at(theta_u_to_matrix([0.0, 0.0, 0.3]), [0.0, 0.0, 0.0])
    moved, _, _ = control_step(start, true_label(start), defaults)
    np.testing.assert_allclose(true_label(moved)[0, 3:], [0.0, 0.0, 0.27], atol=1e-7)
    # No velocity caps by default: a 3 m error asks for 3 m/s.
    _, v, _ = control_step(np.eye(4)[None], np.array([[3.0, 0, 0, 0, 0, 0]]), defaults)
    np.testing.assert_allclose(v, [[-3.0, 0.0, 0.0]])
    # A whole default episode: 0.1 rad → 0.1 · 0.9²⁰⁰ ≈ 7.1e-11 rad.
    poses = camera_at(theta_u_to_matrix([0.06, 0.0, 0.08]), [0.05, 0.0, 0.0])
    for _ in range(defaults.steps):
        poses, _, _ = control_step(poses, true_label(poses), defaults)
    T_cstar_c = np.linalg.inv(GOAL) @ poses[0]  # float64, not the float32 label
    angle = np.linalg.norm(matrix_to_theta_u(T_cstar_c[:3, :3]))
    assert angle == pytest.approx(0.1 * 0.9**200, rel=1e-3)


@pytest.mark.parametrize(
    ("final_pe", "final_re_deg", "converged"),
    [(0.0099, 0.99, True), (0.0101, 0.5, False), (0.005, 1.01, False)],
)
def test_the_default_thresholds_are_one_centimetre_and_one_degree(
    final_pe: float, final_re_deg: float, converged: bool
) -> None:
    defaults = ServoSettings()
    episode = Episode(0, 0, [0.0] * 6, pe=[0.2, final_pe], re=[0.2, math.radians(final_re_deg)])
    episode.finish(defaults.converge_pe, defaults.converge_re)
    assert episode.converged is converged
    assert episode.steps_to_converge == (1 if converged else None)
