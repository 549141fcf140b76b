"""The servo law is PBVS's ``v = −λ Rᵀ c*t_c``: its camera centre goes straight to the goal.

The label ``[c*t_c, θu]`` is the current camera's pose in the desired camera's frame
(docs/conventions.md), and v is in the current camera's frame, so the centre moves in c* at
``d(c*t_c)/dt = R v = −λ c*t_c``: along the straight segment to the goal. The laws
``v = −λ c*t_c`` (no frame change) and ``v = −λ R c*t_c`` (the wrong way round) agree with it
only when the camera is not rotated; from a start turned about the optical axis and tilted,
their centres leave the segment. The closed-loop servo tests converge with all three, so this
one checks the path, and shows with local copies of the wrong laws that the check tells them
apart.
"""

from __future__ import annotations

import numpy as np
import pytest

from vsbench.geometry import integrate_twist, make_pose, relative_pose_label, theta_u_to_matrix
from vsbench.servo.control import ServoSettings, control_step

GOAL = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.8])  # looking straight down
# Turned 0.9 rad about the optical axis and tilted by 0.25 / −0.15 rad, offset by 27 cm.
START = GOAL @ make_pose(theta_u_to_matrix([0.25, -0.15, 0.9]), [0.15, -0.1, 0.2])
# The straight continuous path is reached as dt → 0; at dt = 0.1 the steps' arcs bend it by
# 0.54 % of the start distance (0.10 % at dt = 0.02), against ≥ 10 % for the wrong laws.
OFF_LINE_TOLERANCE = 0.01


def wrong_law_step(poses: np.ndarray, labels: np.ndarray, settings: ServoSettings, law: str):  # noqa: ANN201
    """A control step with the same ω = −λ θu and integration as vsbench, but a wrong v."""
    t, tu = labels[:, :3], labels[:, 3:]
    if law == "v = -λ t":
        v = -settings.gain * t
    else:  # "v = -λ R t"
        v = -settings.gain * np.einsum("bij,bj->bi", theta_u_to_matrix(tu), t)
    return integrate_twist(poses, v, -settings.gain * tu, settings.dt), v, -settings.gain * tu


def centre_path(step, settings: ServoSettings) -> np.ndarray:  # noqa: ANN001
    """The camera centre in c* (the label's translation) at the start and after every step."""
    poses = START[None].copy()
    centres = []
    for _ in range(settings.steps + 1):
        labels = relative_pose_label(GOAL, poses).astype(np.float64)  # the true pose
        centres.append(labels[0, :3])
        poses, _, _ = step(poses, labels, settings)
    return np.array(centres)


def off_line(centres: np.ndarray) -> float:
    """The largest distance of the path from the line through start and goal, over the start
    distance."""
    start = centres[0]
    direction = start / np.linalg.norm(start)
    along = centres @ direction
    return float(np.max(np.linalg.norm(centres - along[:, None] * direction, axis=1)))


def test_the_camera_centre_goes_straight_to_the_goal() -> None:
    settings = ServoSettings(gain=1.0, dt=0.1, steps=200)
    centres = centre_path(control_step, settings)
    distance = np.linalg.norm(centres[0])
    assert off_line(centres) < OFF_LINE_TOLERANCE * distance
    # Forward along the segment at every step, never past the goal, and there in the end.
    along = centres @ (centres[0] / distance)
    assert np.all(np.diff(along) < 0) and np.all(along > 0)
    assert np.linalg.norm(centres[-1]) < 1e-6 * distance


def test_the_bend_is_the_discretization_and_shrinks_with_dt() -> None:
    coarse = off_line(centre_path(control_step, ServoSettings(dt=0.1, steps=100)))
    fine = off_line(centre_path(control_step, ServoSettings(dt=0.02, steps=500)))
    assert fine < coarse / 4


def test_capped_speed_keeps_the_path_straight() -> None:
    # A cap scales v along its own direction, so the centre still heads for the goal.
    settings = ServoSettings(gain=1.0, dt=0.1, steps=200, max_linear=0.05)
    centres = centre_path(control_step, settings)
    assert off_line(centres) < OFF_LINE_TOLERANCE * np.linalg.norm(centres[0])
    # 5 cm/s over 0.1 s: the first step moves the centre by at most 5 mm.
    assert np.linalg.norm(centres[1] - centres[0]) == pytest.approx(0.005, rel=0.01)


@pytest.mark.parametrize("law", ["v = -λ t", "v = -λ R t"])
def test_the_check_fails_for_the_wrong_laws(law: str) -> None:
    def step(poses: np.ndarray, labels: np.ndarray, settings: ServoSettings):  # noqa: ANN202
        return wrong_law_step(poses, labels, settings, law)

    settings = ServoSettings(gain=1.0, dt=0.1, steps=200)
    centres = centre_path(step, settings)
    distance = np.linalg.norm(centres[0])
    # They still reach the goal (which is why the closed-loop tests pass with them) ...
    assert np.linalg.norm(centres[-1]) < 1e-6 * distance
    # ... but far off the straight segment, at every dt.
    assert off_line(centres) > 5 * OFF_LINE_TOLERANCE * distance
    fine = centre_path(step, ServoSettings(gain=1.0, dt=0.02, steps=1000))
    assert off_line(fine) > 5 * OFF_LINE_TOLERANCE * distance
