"""SE(3) geometry against scipy's Rotation and expm, round trips, conventions and the PBVS loop."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from vsbench.geometry import (
    integrate_twist,
    inverse_label,
    make_pose,
    matrix_to_theta_u,
    pbvs_velocity,
    pose_from_label,
    relative_pose_label,
    se3_compose,
    se3_exp,
    se3_inverse,
    se3_log,
    skew,
    theta_u_to_matrix,
    theta_u_to_matrix_torch,
)

PROPERTY = settings(max_examples=200, deadline=None)

# What float64 gives: about 1e-15 in matrix entries and θu everywhere (measured over 10⁵ draws
# of these strategies), except within 1000 rounding units of sin θ = 0 at π, where
# matrix_to_theta_u picks the sign of u by a fixed rule (geometry._SIGN_TOLERANCE_EPS): there
# u and −u are both right, and their matrices differ by 2 sin θ·[u]×, up to 2·1000·eps ≈
# 4.4e-13. The tolerances of 1e-12 are bounds, not luck, so the draws need no fixed seed; the
# sign-rule zone is drawn on purpose (Hypothesis alone rarely lands within 2e-13 of π).
NEAR_PI_ATOL = 1e-12

# ---------------------------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------------------------

unit_axes = (
    st.tuples(*[st.floats(-1.0, 1.0) for _ in range(3)])
    .map(np.array)
    .filter(lambda a: np.linalg.norm(a) > 0.1)
    .map(lambda a: a / np.linalg.norm(a))
)
angles_any = st.floats(0.0, np.pi)
angles_near_zero = st.one_of(st.just(0.0), st.floats(0.0, 1e-6), st.floats(0.0, 1e-3))
angles_near_pi = st.one_of(
    st.just(np.pi), st.floats(np.pi - 1e-6, np.pi), st.floats(np.pi - 1e-12, np.pi)
)
angles = st.one_of(angles_any, angles_near_zero, angles_near_pi)
# Strictly below π, where θu is unique; the sign of u is lost in rounding within ~1e-12 of π.
angles_below_pi = st.one_of(
    st.floats(0.0, np.pi - 1e-9), angles_near_zero, st.floats(np.pi - 1e-6, np.pi - 1e-9)
)
translations = st.tuples(*[st.floats(-2.0, 2.0) for _ in range(3)]).map(np.array)


def rotvecs(angle_strategy: st.SearchStrategy[float]) -> st.SearchStrategy[np.ndarray]:
    return st.tuples(unit_axes, angle_strategy).map(lambda ua: ua[0] * ua[1])


@st.composite
def poses(draw: st.DrawFn) -> np.ndarray:
    R = Rotation.from_rotvec(draw(rotvecs(angles))).as_matrix()
    return make_pose(R, draw(translations))


def twist_matrix(xi: np.ndarray) -> np.ndarray:
    M = np.zeros((4, 4))
    M[:3, :3] = skew(xi[3:])
    M[:3, 3] = xi[:3]
    return M


def same_rotation_vector(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    """Equal, or both angles are π (within atol) with opposite axes: the same rotation."""
    if np.allclose(a, b, atol=atol, rtol=0):
        return True
    at_pi = abs(np.linalg.norm(a) - np.pi) < atol and abs(np.linalg.norm(b) - np.pi) < atol
    return bool(at_pi and np.allclose(a, -b, atol=atol, rtol=0))


def random_batch(rng: np.random.Generator, n: int) -> np.ndarray:
    """θu vectors with a third of the angles near 0, a third anywhere, a third near π."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    k = n // 3
    theta = np.concatenate(
        [
            rng.uniform(0.0, 1e-6, k),
            rng.uniform(0.0, np.pi, k),
            rng.uniform(np.pi - 1e-6, np.pi - 1e-9, n - 2 * k),
        ]
    )
    theta[0] = 0.0
    return axes * theta[:, None]


# ---------------------------------------------------------------------------------------------
# θu against scipy
# ---------------------------------------------------------------------------------------------


@PROPERTY
@given(rotvecs(angles))
def test_theta_u_to_matrix_matches_scipy(tu: np.ndarray) -> None:
    np.testing.assert_allclose(
        theta_u_to_matrix(tu), Rotation.from_rotvec(tu).as_matrix(), atol=1e-14, rtol=0
    )


@PROPERTY
@given(rotvecs(angles_below_pi))
def test_matrix_to_theta_u_inverts_scipy_below_pi(tu: np.ndarray) -> None:
    R = Rotation.from_rotvec(tu).as_matrix()
    np.testing.assert_allclose(matrix_to_theta_u(R), tu, atol=1e-12, rtol=0)
    np.testing.assert_allclose(
        matrix_to_theta_u(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-12, rtol=0
    )


@PROPERTY
@given(rotvecs(angles))
@example(np.array([0.0, 0.6, 0.8]) * (np.pi - 2e-13))  # inside the sign-rule zone
@example(np.array([0.0, 0.6, 0.8]) * (np.pi - 5e-13))  # just outside it
def test_matrix_to_theta_u_is_a_rotation_vector_of_the_matrix(tu: np.ndarray) -> None:
    R = Rotation.from_rotvec(tu).as_matrix()
    got = matrix_to_theta_u(R)
    assert np.linalg.norm(got) <= np.pi + 1e-15
    np.testing.assert_allclose(theta_u_to_matrix(got), R, atol=NEAR_PI_ATOL, rtol=0)
    if np.pi - np.linalg.norm(tu) > 1e-12:  # outside the sign-rule zone: float64 rounding
        np.testing.assert_allclose(theta_u_to_matrix(got), R, atol=1e-14, rtol=0)
    assert same_rotation_vector(got, tu, atol=1e-12)
    assert same_rotation_vector(got, Rotation.from_matrix(R).as_rotvec(), atol=1e-12)


@PROPERTY
@given(unit_axes)
@example(np.array([1.0, 2.0, -2.0]) / 3)  # two components of the same magnitude
def test_theta_u_at_exactly_pi_has_a_fixed_sign(axis: np.ndarray) -> None:
    R = 2.0 * np.outer(axis, axis) - np.eye(3)  # a half turn about axis: R + I = 2uuᵀ
    got = matrix_to_theta_u(R)
    assert np.linalg.norm(got) == pytest.approx(np.pi, abs=1e-12)
    assert same_rotation_vector(got, np.pi * axis, atol=1e-12)
    # The largest component is positive; where components tie in magnitude (within rounding,
    # as for the axis (1, 2, −2) / 3), one of them is.
    largest = np.abs(got) >= np.abs(got).max() - 1e-12
    assert got[largest].max() > 0


def test_theta_u_of_identity_and_half_turns() -> None:
    np.testing.assert_array_equal(matrix_to_theta_u(np.eye(3)), np.zeros(3))
    np.testing.assert_allclose(matrix_to_theta_u(np.diag([1.0, -1.0, -1.0])), [np.pi, 0, 0])
    np.testing.assert_allclose(matrix_to_theta_u(np.diag([-1.0, 1.0, -1.0])), [0, np.pi, 0])
    np.testing.assert_allclose(matrix_to_theta_u(np.diag([-1.0, -1.0, 1.0])), [0, 0, np.pi])


def test_theta_u_is_batched_over_leading_dimensions() -> None:
    tu = random_batch(np.random.default_rng(0), 24).reshape(2, 3, 4, 3)
    R = theta_u_to_matrix(tu)
    assert R.shape == (2, 3, 4, 3, 3)
    expected = Rotation.from_rotvec(tu.reshape(-1, 3)).as_matrix().reshape(R.shape)
    np.testing.assert_allclose(R, expected, atol=1e-14, rtol=0)
    np.testing.assert_allclose(matrix_to_theta_u(R), tu, atol=1e-12, rtol=0)


# ---------------------------------------------------------------------------------------------
# SE(3)
# ---------------------------------------------------------------------------------------------


@PROPERTY
@given(translations, rotvecs(angles))
def test_se3_exp_matches_the_matrix_exponential(rho: np.ndarray, omega: np.ndarray) -> None:
    xi = np.concatenate([rho, omega])
    np.testing.assert_allclose(se3_exp(xi), expm(twist_matrix(xi)), atol=1e-12, rtol=0)


def test_se3_exp_translation_uses_the_left_jacobian() -> None:
    # A quarter turn about z while moving along x at unit speed traces a quarter circle of
    # radius 2/π: it ends at (2/π, 2/π, 0), not at (1, 0, 0).
    T = se3_exp(np.array([1.0, 0.0, 0.0, 0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(T[:3, 3], [2 / np.pi, 2 / np.pi, 0.0], atol=1e-15)


@PROPERTY
@given(translations, rotvecs(angles_below_pi))
def test_se3_log_inverts_se3_exp(rho: np.ndarray, omega: np.ndarray) -> None:
    xi = np.concatenate([rho, omega])
    np.testing.assert_allclose(se3_log(se3_exp(xi)), xi, atol=1e-11, rtol=0)


@PROPERTY
@given(poses())
def test_se3_exp_inverts_se3_log(T: np.ndarray) -> None:
    xi = se3_log(T)
    assert np.linalg.norm(xi[3:]) <= np.pi + 1e-15
    np.testing.assert_allclose(se3_exp(xi), T, atol=1e-12, rtol=0)


@PROPERTY
@given(poses(), poses())
def test_inverse_undoes_compose(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(se3_compose(se3_inverse(a), se3_compose(a, b)), b, atol=1e-13)
    np.testing.assert_allclose(se3_compose(a, se3_inverse(a)), np.eye(4), atol=1e-13)
    np.testing.assert_allclose(se3_inverse(a), np.linalg.inv(a), atol=1e-13)


def test_make_pose_broadcasts_rotation_and_translation() -> None:
    t = np.arange(15.0).reshape(5, 3)
    T = make_pose(np.eye(3), t)
    assert T.shape == (5, 4, 4)
    np.testing.assert_array_equal(T[:, :3, 3], t)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1.0], (5, 4)))


# ---------------------------------------------------------------------------------------------
# labels
# ---------------------------------------------------------------------------------------------

LOOKING_DOWN = np.diag([1.0, -1.0, -1.0])  # R_world_cam (OpenCV) of a camera looking down, z up


def test_label_of_a_camera_moved_along_its_own_x() -> None:
    T_w_cstar = make_pose(LOOKING_DOWN, [0.0, 0.0, 0.8])
    T_w_c = T_w_cstar @ make_pose(np.eye(3), [0.1, 0.0, 0.0])
    label = relative_pose_label(T_w_cstar, T_w_c)
    assert label.dtype == np.float32
    assert label.shape == (6,)
    np.testing.assert_allclose(label, [0.1, 0, 0, 0, 0, 0], atol=1e-7)
    # Looking down, the camera's x axis is the world's x axis.
    np.testing.assert_allclose(T_w_c[:3, 3], [0.1, 0.0, 0.8])


def test_label_of_a_camera_turned_about_its_optical_axis() -> None:
    T_w_cstar = make_pose(LOOKING_DOWN, [0.0, 0.0, 0.8])
    turn = Rotation.from_rotvec([0.0, 0.0, 0.2]).as_matrix()
    T_w_c = T_w_cstar @ make_pose(turn, np.zeros(3))
    np.testing.assert_allclose(
        relative_pose_label(T_w_cstar, T_w_c), [0, 0, 0, 0, 0, 0.2], atol=1e-7
    )


def test_label_of_a_camera_moved_in_the_world() -> None:
    # The desired camera looks down; the current one sits 5 cm higher in the world, which is
    # 5 cm backwards along the optical axis: c*t_c = (0, 0, −0.05).
    T_w_cstar = make_pose(LOOKING_DOWN, [0.0, 0.0, 0.8])
    T_w_c = make_pose(LOOKING_DOWN, [0.0, 0.0, 0.85])
    np.testing.assert_allclose(
        relative_pose_label(T_w_cstar, T_w_c), [0, 0, -0.05, 0, 0, 0], atol=1e-7
    )


@PROPERTY
@given(poses(), poses())
def test_label_round_trips_through_pose_from_label(
    T_w_cstar: np.ndarray, T_w_c: np.ndarray
) -> None:
    label = relative_pose_label(T_w_cstar, T_w_c)
    T_cstar_c = pose_from_label(label)
    assert T_cstar_c.dtype == np.float64
    # float32 labels carry ~1e-7 relative error; angles up to π and translations up to ~4 m.
    np.testing.assert_allclose(T_cstar_c, np.linalg.inv(T_w_cstar) @ T_w_c, atol=2e-6)
    again = relative_pose_label(np.eye(4), T_cstar_c)
    assert same_rotation_vector(again[3:].astype(np.float64), label[3:].astype(np.float64), 1e-5)
    np.testing.assert_allclose(again[:3], label[:3], atol=1e-6)


def test_label_is_batched_and_broadcasts_the_reference() -> None:
    rng = np.random.default_rng(3)
    tu = random_batch(rng, 12).reshape(3, 4, 3)
    T_w_c = make_pose(theta_u_to_matrix(tu), rng.normal(size=(3, 4, 3)))
    T_w_cstar = make_pose(LOOKING_DOWN, [0.0, 0.0, 0.8])
    labels = relative_pose_label(T_w_cstar, T_w_c)
    assert labels.shape == (3, 4, 6)
    for index in np.ndindex(3, 4):
        np.testing.assert_array_equal(labels[index], relative_pose_label(T_w_cstar, T_w_c[index]))


# ---------------------------------------------------------------------------------------------
# twist integration and control
# ---------------------------------------------------------------------------------------------


@PROPERTY
@given(poses(), translations, st.floats(0.0, 0.5))
def test_integrate_pure_translation(T_w_c: np.ndarray, v: np.ndarray, dt: float) -> None:
    T = integrate_twist(T_w_c, v, np.zeros(3), dt)
    np.testing.assert_allclose(T[:3, :3], T_w_c[:3, :3], atol=1e-15)
    # v is in the camera frame, so the world displacement is R_w_c v dt.
    np.testing.assert_allclose(T[:3, 3], T_w_c[:3, 3] + T_w_c[:3, :3] @ v * dt, atol=1e-13)


@PROPERTY
@given(poses(), rotvecs(angles_below_pi), st.floats(0.0, 1.0))
def test_integrate_pure_rotation(T_w_c: np.ndarray, w: np.ndarray, dt: float) -> None:
    T = integrate_twist(T_w_c, np.zeros(3), w, dt)
    expected = T_w_c[:3, :3] @ Rotation.from_rotvec(w * dt).as_matrix()
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-13)
    np.testing.assert_allclose(T[:3, 3], T_w_c[:3, 3], atol=1e-15)


def test_integrate_twist_broadcasts_poses_velocities_and_dt() -> None:
    rng = np.random.default_rng(4)
    T_w_c = se3_exp(rng.normal(size=(5, 6)) * 0.3)
    v, w = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    dt = np.linspace(0.0, 0.2, 5)
    T = integrate_twist(T_w_c, v, w, dt)
    assert T.shape == (5, 4, 4)
    for i in range(5):
        np.testing.assert_allclose(T[i], integrate_twist(T_w_c[i], v[i], w[i], dt[i]), atol=1e-15)
    np.testing.assert_array_equal(integrate_twist(T_w_c, v, w, 0.0), T_w_c)


def test_pbvs_velocity_points_back_to_the_reference() -> None:
    v, w = pbvs_velocity(np.array([0.1, 0, 0, 0, 0, 0], dtype=np.float32), gain=1.5)
    np.testing.assert_allclose(v, [-0.15, 0, 0], atol=1e-7)
    np.testing.assert_array_equal(w, np.zeros(3))
    label = np.array([0.1, -0.2, 0.05, 0.02, -0.1, 0.3])
    v, w = pbvs_velocity(label, gain=0.5)
    R = Rotation.from_rotvec(label[3:]).as_matrix()
    np.testing.assert_allclose(v, -0.5 * R.T @ label[:3], atol=1e-15)
    np.testing.assert_allclose(w, -0.5 * label[3:], atol=1e-15)


def test_pbvs_velocity_is_batched_with_a_gain_per_episode() -> None:
    labels = np.random.default_rng(5).normal(size=(4, 6)) * 0.1
    gains = np.array([0.5, 1.0, 1.5, 2.0])
    v, w = pbvs_velocity(labels, gains)
    assert v.shape == w.shape == (4, 3)
    for i in range(4):
        vi, wi = pbvs_velocity(labels[i], gains[i])
        np.testing.assert_allclose(v[i], vi, atol=1e-15)
        np.testing.assert_allclose(w[i], wi, atol=1e-15)


def test_closed_loop_with_exact_poses_converges_monotonically() -> None:
    gain, dt = 1.5, 0.1  # λ·dt = 0.15
    T_w_cstar = make_pose(LOOKING_DOWN, [0.0, 0.0, 0.8])
    offset = make_pose(theta_u_to_matrix([0.05, -0.04, 0.12]), [0.08, -0.06, 0.05])
    T_w_c = T_w_cstar @ offset
    position_errors, rotation_errors = [], []
    for _ in range(100):
        label = relative_pose_label(T_w_cstar, T_w_c)
        position_errors.append(np.linalg.norm(label[:3]))
        rotation_errors.append(np.linalg.norm(label[3:]))
        v, w = pbvs_velocity(label, gain)
        T_w_c = integrate_twist(T_w_c, v, w, dt)
    label = relative_pose_label(T_w_cstar, T_w_c)
    position_errors.append(np.linalg.norm(label[:3]))
    rotation_errors.append(np.linalg.norm(label[3:]))
    assert np.all(np.diff(position_errors) < 0)
    assert np.all(np.diff(rotation_errors) < 0)
    assert position_errors[-1] < 1e-6
    assert rotation_errors[-1] < 1e-6
    # ω is along the rotation axis, so each step scales θ by exactly 1 − λ·dt.
    expected = rotation_errors[0] * (1 - gain * dt) ** np.arange(101)
    np.testing.assert_allclose(rotation_errors, expected, rtol=1e-5)


# ---------------------------------------------------------------------------------------------
# torch agrees with numpy
# ---------------------------------------------------------------------------------------------


def test_torch_rotation_matches_numpy_in_float64() -> None:
    tu = random_batch(np.random.default_rng(6), 60)
    got = theta_u_to_matrix_torch(torch.from_numpy(tu))
    assert got.dtype == torch.float64
    np.testing.assert_allclose(got.numpy(), theta_u_to_matrix(tu), atol=1e-12, rtol=0)


def test_torch_rotation_keeps_float32() -> None:
    tu = torch.tensor([[0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [0.0, 0.0, float(np.pi)]])
    R = theta_u_to_matrix_torch(tu)
    assert R.dtype == torch.float32
    np.testing.assert_allclose(R.numpy(), theta_u_to_matrix(tu.numpy()), atol=1e-6)


@pytest.mark.parametrize(
    "point",
    [np.zeros(3), np.array([0.2, -0.1, 0.3]), np.array([3.1, 0, 0])],
    ids=["identity", "generic", "near_pi"],
)
def test_torch_rotation_gradients_are_finite_and_correct(point: np.ndarray) -> None:
    tu = torch.tensor(point, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(theta_u_to_matrix_torch, (tu,))


# ---------------------------------------------------------------------------------------------
# errors and imports
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: theta_u_to_matrix(np.zeros(4)),
            r"tu must have shape \(3,\) or \(\.\.\., 3\); got shape \(4,\)",
        ),
        (
            lambda: matrix_to_theta_u(np.zeros((2, 3, 4))),
            r"R must have shape .*got shape \(2, 3, 4\)",
        ),
        (lambda: se3_exp(np.zeros((5, 3))), r"xi must have shape .*got shape \(5, 3\)"),
        (lambda: se3_log(np.eye(3)), r"T must have shape \(4, 4\) .*got shape \(3, 3\)"),
        (lambda: relative_pose_label(np.eye(4), np.eye(3)), r"T_w_c must have .*\(3, 3\)"),
        (lambda: relative_pose_label(np.eye(3), np.eye(4)), r"T_w_cstar must have .*\(3, 3\)"),
        (
            lambda: integrate_twist(np.eye(4), np.zeros(2), np.zeros(3), 0.1),
            r"v must have .*\(2,\)",
        ),
        (lambda: pbvs_velocity(np.zeros(3), 1.0), r"label must have shape .*\(3,\)"),
        (lambda: pose_from_label(np.zeros(7)), r"label must have shape .*\(7,\)"),
        (lambda: make_pose(np.eye(3), np.zeros(4)), r"t must have shape .*\(4,\)"),
        (lambda: theta_u_to_matrix_torch(torch.zeros(5)), r"tu must have shape .*\(5,\)"),
        (lambda: theta_u_to_matrix_torch(np.zeros(3)), r"tu must be a torch.Tensor"),
    ],
)
def test_wrong_shapes_name_the_argument_and_shape(call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()


def test_module_imports_without_torch() -> None:
    code = "import sys, vsbench.geometry; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_inverse_label_is_the_label_of_the_swapped_pair() -> None:
    rng = np.random.default_rng(0)
    T_w_cstar = make_pose(LOOKING_DOWN, [0.0, 0.0, 1.0])
    labels = np.concatenate(
        [rng.uniform(-0.3, 0.3, (50, 3)), rng.uniform(-0.4, 0.4, (50, 3))], axis=1
    )
    T_w_c = T_w_cstar @ pose_from_label(labels)
    forward = relative_pose_label(T_w_cstar, T_w_c)
    swapped = relative_pose_label(T_w_c, np.repeat(T_w_cstar[None], 50, axis=0))
    np.testing.assert_allclose(inverse_label(forward), swapped, atol=1e-6)
    assert inverse_label(forward).dtype == np.float32
    np.testing.assert_allclose(inverse_label(inverse_label(labels)), labels, atol=1e-12)
