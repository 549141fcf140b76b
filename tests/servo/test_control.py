"""The control step: settings checks, velocity limits, and the PBVS law it applies."""

from __future__ import annotations

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.geometry import pbvs_velocity, relative_pose_label
from vsbench.servo.control import ServoSettings, clip_norm, control_step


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


def test_defaults_are_the_issue_s() -> None:
    settings = ServoSettings()
    assert settings.steps == 200 and settings.converge_pe == 0.01
    assert settings.converge_re == pytest.approx(np.radians(1.0))


def test_clip_norm_caps_the_length_and_keeps_the_direction() -> None:
    vectors = np.array([[3.0, 4.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    clipped = clip_norm(vectors, 1.0)
    np.testing.assert_allclose(clipped[0], [0.6, 0.8, 0.0])
    np.testing.assert_allclose(clipped[1:], vectors[1:])
    assert clip_norm(vectors, None) is vectors


def test_control_step_applies_the_pbvs_law_with_limits() -> None:
    rng = np.random.default_rng(0)
    label = np.concatenate([rng.uniform(-0.3, 0.3, (4, 3)), rng.uniform(-0.2, 0.2, (4, 3))], 1)
    poses = np.repeat(np.eye(4)[None], 4, axis=0)
    settings = ServoSettings(gain=2.0, dt=0.05)
    _, v, w = control_step(poses, label, settings)
    expected_v, expected_w = pbvs_velocity(label, 2.0)
    np.testing.assert_allclose(v, expected_v)
    np.testing.assert_allclose(w, expected_w)
    limited = ServoSettings(gain=2.0, dt=0.05, max_linear=0.05, max_angular=0.01)
    _, v, w = control_step(poses, label, limited)
    assert np.all(np.linalg.norm(v, axis=1) <= 0.05 + 1e-12)
    assert np.all(np.linalg.norm(w, axis=1) <= 0.01 + 1e-12)


def test_one_step_with_the_true_pose_moves_towards_the_goal() -> None:
    goal = np.eye(4)
    start = np.eye(4)
    start[:3, 3] = [0.1, -0.05, 0.08]
    label = relative_pose_label(goal, start[None]).astype(np.float64)
    moved, _, _ = control_step(start[None], label, ServoSettings(gain=1.0, dt=0.1))
    after = relative_pose_label(goal, moved)
    np.testing.assert_allclose(after[0, :3], 0.9 * label[0, :3], rtol=1e-6)
