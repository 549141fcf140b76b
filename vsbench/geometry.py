"""SE(3) geometry for pose-based visual servoing: θu rotations, labels, control and integration.

Poses are 4×4 homogeneous matrices ``T_a_b`` that map coordinates in frame b to frame a.
Camera frames follow OpenCV (x right, y down, z forward). A twist ``xi = [rho, omega]`` puts
the translational part first. See ``docs/conventions.md`` for the full set of conventions.

Every function is batched over leading dimensions: a rotation is ``(3, 3)`` or ``(..., 3, 3)``,
a pose ``(4, 4)`` or ``(..., 4, 4)``, a 3-vector ``(3,)`` or ``(..., 3)``. The numpy functions
compute in float64. ``theta_u_to_matrix_torch`` (for the metrics) keeps the input's float
dtype and device, is differentiable (including at the identity), and imports torch only when
called.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

__all__ = [
    "integrate_twist",
    "make_pose",
    "matrix_to_theta_u",
    "pbvs_velocity",
    "pose_from_label",
    "relative_pose_label",
    "se3_compose",
    "se3_exp",
    "se3_inverse",
    "se3_log",
    "skew",
    "skew_torch",
    "theta_u_to_matrix",
    "theta_u_to_matrix_torch",
]

# Below these squared angles the closed forms lose precision (or divide by zero) and the
# Taylor series, truncated where the next term is below float64 rounding, take over.
_SMALL_THETA_SQ = 1e-8  # coefficients without cancellation: sin θ / θ, (1 − cos θ) / θ²
_SMALL_THETA_SQ_CANCEL = 1e-4  # coefficients with cancellation: (θ − sin θ) / θ³, V⁻¹ term
# Beyond π/2 (cos θ < 0) the axis is read from the symmetric part of R, whose antisymmetric
# part sin θ · [u]× vanishes at π. Its sign comes from that antisymmetric part unless sin θ is
# below this many rounding units, where u and −u give the same rotation and a fixed rule picks.
_SIGN_TOLERANCE_EPS = 1000.0


def _check_shape(name: str, value: object, tail: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim < len(tail) or array.shape[array.ndim - len(tail) :] != tail:
        raise ValueError(_shape_message(name, tail, tuple(array.shape)))
    return array


def _shape_message(name: str, tail: tuple[int, ...], got: tuple[int, ...]) -> str:
    inner = ", ".join(str(n) for n in tail)
    plain = f"({inner},)" if len(tail) == 1 else f"({inner})"
    return f"{name} must have shape {plain} or (..., {inner}); got shape {got}"


# ---------------------------------------------------------------------------------------------
# numpy
# ---------------------------------------------------------------------------------------------


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[w]×`` of ``(..., 3)`` vectors, shape ``(..., 3, 3)``."""
    w = _check_shape("w", w, (3,))
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    zero = np.zeros_like(x)
    rows = [
        np.stack([zero, -z, y], axis=-1),
        np.stack([z, zero, -x], axis=-1),
        np.stack([-y, x, zero], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def _vee_antisymmetric(R: np.ndarray) -> np.ndarray:
    """``vee((R − Rᵀ) / 2)``, which equals ``sin θ · u`` for a rotation R."""
    return 0.5 * np.stack(
        [
            R[..., 2, 1] - R[..., 1, 2],
            R[..., 0, 2] - R[..., 2, 0],
            R[..., 1, 0] - R[..., 0, 1],
        ],
        axis=-1,
    )


def _exp_coefficients(theta_sq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sin θ / θ``, ``(1 − cos θ) / θ²`` and ``(θ − sin θ) / θ³`` from θ²."""
    small = theta_sq < _SMALL_THETA_SQ
    small_cancel = theta_sq < _SMALL_THETA_SQ_CANCEL
    theta = np.sqrt(np.where(small, 1.0, theta_sq))
    t2 = theta_sq
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(theta) / theta)
    # 2 sin²(θ/2) avoids the cancellation in 1 − cos θ.
    b = np.where(
        small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 2.0 * np.sin(0.5 * theta) ** 2 / theta**2
    )
    theta_c = np.sqrt(np.where(small_cancel, 1.0, theta_sq))
    c = np.where(
        small_cancel,
        1.0 / 6.0 - t2 / 120.0 + t2**2 / 5040.0 - t2**3 / 362880.0,
        (theta_c - np.sin(theta_c)) / theta_c**3,
    )
    return a, b, c


def _log_coefficient(theta_sq: np.ndarray) -> np.ndarray:
    """The K² coefficient of V⁻¹: ``(1 − (θ/2) cot(θ/2)) / θ²``."""
    small = theta_sq < _SMALL_THETA_SQ_CANCEL
    t2 = theta_sq
    half = 0.5 * np.sqrt(np.where(small, 1.0, theta_sq))
    direct = (1.0 - half * np.cos(half) / np.sin(half)) / (4.0 * half * half)
    series = 1.0 / 12.0 + t2 / 720.0 + t2**2 / 30240.0 + t2**3 / 1209600.0
    return np.where(small, series, direct)


def theta_u_to_matrix(tu: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of axis-angle vectors ``θu`` of shape ``(..., 3)``."""
    tu = _check_shape("tu", tu, (3,))
    a, b, _ = _exp_coefficients(np.sum(tu * tu, axis=-1))
    K = skew(tu)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def matrix_to_theta_u(R: np.ndarray) -> np.ndarray:
    """Axis-angle vectors ``θu`` ``(..., 3)`` of rotation matrices, with θ in [0, π].

    Near θ = 0 the axis comes from the antisymmetric part with a series for θ / sin θ; beyond
    π/2 it comes from the symmetric part (``R + I = 2uuᵀ`` at θ = π) with the sign of the
    antisymmetric part. At θ = π itself, where u and −u are the same rotation, the component
    of u with the largest magnitude is made positive.
    """
    R = _check_shape("R", R, (3, 3))
    sin_u = _vee_antisymmetric(R)
    sin_sq = np.sum(sin_u * sin_u, axis=-1)
    sin_theta = np.sqrt(sin_sq)
    cos_theta = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin_theta, cos_theta)

    # θ < π/2: θu = sin θ · u · θ / sin θ, with arcsin(s) / s as a series for small s.
    small = sin_sq < _SMALL_THETA_SQ
    s2 = sin_sq
    ratio = np.where(
        small,
        1.0 + s2 / 6.0 + 3.0 * s2**2 / 40.0 + 5.0 * s2**3 / 112.0,
        theta / np.where(small, 1.0, sin_theta),
    )
    near_zero = sin_u * ratio[..., None]

    # θ ≥ π/2: read the axis from the symmetric part. Elsewhere that branch is unused and gets
    # a π rotation about x in place of R, so it never divides by zero.
    obtuse = cos_theta <= 0.0
    R_obtuse = np.where(obtuse[..., None, None], R, np.diag([1.0, -1.0, -1.0]))
    cos_obtuse = np.where(obtuse, cos_theta, -1.0)
    sym = 0.5 * (R_obtuse + np.swapaxes(R_obtuse, -1, -2))
    # (sym(R) − cos θ I) / (1 − cos θ) = uuᵀ; the column of its largest diagonal entry is
    # u scaled by that entry's root, the best-conditioned choice and positive in that entry.
    uu = (sym - cos_obtuse[..., None, None] * np.eye(3)) / (1.0 - cos_obtuse)[..., None, None]
    column = np.eye(3)[np.argmax(np.diagonal(uu, axis1=-2, axis2=-1), axis=-1)]
    axis = np.einsum("...ij,...j->...i", uu, column)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    # The sign follows sin θ · u; where sin θ is lost in rounding (θ ≈ π) the rule above holds.
    tolerance = _SIGN_TOLERANCE_EPS * np.finfo(np.float64).eps
    flip = np.sum(axis * sin_u, axis=-1) < -tolerance
    axis = np.where(flip[..., None], -axis, axis)
    near_pi = axis * theta[..., None]

    return np.where(obtuse[..., None], near_pi, near_zero)


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Homogeneous poses ``(..., 4, 4)`` from rotations ``(..., 3, 3)`` and translations."""
    R = _check_shape("R", R, (3, 3))
    t = _check_shape("t", t, (3,))
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*batch, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def se3_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The product ``a @ b`` of poses, e.g. ``T_a_c = se3_compose(T_a_b, T_b_c)``."""
    a = _check_shape("a", a, (4, 4))
    b = _check_shape("b", b, (4, 4))
    return a @ b


def se3_inverse(T: np.ndarray) -> np.ndarray:
    """The inverse pose ``T_b_a`` of ``T_a_b``, using ``Rᵀ`` rather than a general inverse."""
    T = _check_shape("T", T, (4, 4))
    R_inv = np.swapaxes(T[..., :3, :3], -1, -2)
    t_inv = -np.einsum("...ij,...j->...i", R_inv, T[..., :3, 3])
    return make_pose(R_inv, t_inv)


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """The SE(3) exponential of twists ``xi = [rho, omega]`` ``(..., 6)`` -> ``(..., 4, 4)``.

    The rotation is ``exp([omega]×)`` and the translation ``V(omega) rho`` with the left
    Jacobian ``V = I + (1 − cos θ)/θ² K + (θ − sin θ)/θ³ K²``, ``K = [omega]×``.
    """
    xi = _check_shape("xi", xi, (6,))
    rho, omega = xi[..., :3], xi[..., 3:]
    a, b, c = _exp_coefficients(np.sum(omega * omega, axis=-1))
    K = skew(omega)
    K2 = K @ K
    eye = np.eye(3)
    R = eye + a[..., None, None] * K + b[..., None, None] * K2
    V = eye + b[..., None, None] * K + c[..., None, None] * K2
    return make_pose(R, np.einsum("...ij,...j->...i", V, rho))


def se3_log(T: np.ndarray) -> np.ndarray:
    """The SE(3) logarithm ``[rho, omega]`` ``(..., 6)`` of poses, with ‖omega‖ in [0, π]."""
    T = _check_shape("T", T, (4, 4))
    omega = matrix_to_theta_u(T[..., :3, :3])
    d = _log_coefficient(np.sum(omega * omega, axis=-1))
    K = skew(omega)
    V_inv = np.eye(3) - 0.5 * K + d[..., None, None] * (K @ K)
    rho = np.einsum("...ij,...j->...i", V_inv, T[..., :3, 3])
    return np.concatenate([rho, omega], axis=-1)


def relative_pose_label(T_w_cstar: np.ndarray, T_w_c: np.ndarray) -> np.ndarray:
    """The label ``[c*t_c, θu(c*R_c)]`` float32 ``(..., 6)`` of current poses against references.

    ``T_cstar_c = inverse(T_w_cstar) @ T_w_c``: the current camera c seen from the desired one.
    """
    T_w_cstar = _check_shape("T_w_cstar", T_w_cstar, (4, 4))
    T_w_c = _check_shape("T_w_c", T_w_c, (4, 4))
    T_cstar_c = se3_inverse(T_w_cstar) @ T_w_c
    label = np.concatenate(
        [T_cstar_c[..., :3, 3], matrix_to_theta_u(T_cstar_c[..., :3, :3])], axis=-1
    )
    return label.astype(np.float32)


def pose_from_label(label: np.ndarray) -> np.ndarray:
    """The pose ``T_cstar_c`` float64 ``(..., 4, 4)`` of labels ``[c*t_c, θu]`` ``(..., 6)``."""
    label = _check_shape("label", label, (6,))
    return make_pose(theta_u_to_matrix(label[..., 3:]), label[..., :3])


def inverse_label(label: np.ndarray) -> np.ndarray:
    """The label of the swapped pair: ``[c t_c*, θu(c R_c*)] = [−Rᵀ c*t_c, −θu]`` ``(..., 6)``.

    Keeps the input dtype. ``inverse_label(inverse_label(x)) == x`` up to rounding.
    """
    dtype = np.asarray(label).dtype
    label = _check_shape("label", label, (6,))
    R = theta_u_to_matrix(label[..., 3:])
    t = -np.einsum("...ji,...j->...i", R, label[..., :3])
    return np.concatenate([t, -label[..., 3:]], axis=-1).astype(dtype)


def integrate_twist(
    T_w_c: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float | np.ndarray
) -> np.ndarray:
    """Move cameras by a constant twist for ``dt`` seconds: ``T_w_c @ se3_exp([v, w] · dt)``.

    ``v`` (m/s) and ``w`` (rad/s) are ``(..., 3)`` in the current camera frame; ``dt`` is a
    scalar or broadcasts against the batch shape.
    """
    T_w_c = _check_shape("T_w_c", T_w_c, (4, 4))
    v = _check_shape("v", v, (3,))
    w = _check_shape("w", w, (3,))
    v, w = np.broadcast_arrays(v, w)
    xi = np.concatenate([v, w], axis=-1) * np.asarray(dt, dtype=np.float64)[..., None]
    return T_w_c @ se3_exp(xi)


def pbvs_velocity(label: np.ndarray, gain: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The PBVS camera velocity ``(v, w)`` for labels ``[c*t_c, θu]`` ``(..., 6)``.

    ``v = −λ Rᵀ c*t_c`` and ``w = −λ θu`` with ``R = c*R_c``, both in the current camera frame,
    float64 ``(..., 3)``. ``gain`` (λ, 1/s) is a scalar or broadcasts against the batch shape.
    """
    label = _check_shape("label", label, (6,))
    t, tu = label[..., :3], label[..., 3:]
    gain = np.asarray(gain, dtype=np.float64)[..., None]
    R = theta_u_to_matrix(tu)
    v = -gain * np.einsum("...ji,...j->...i", R, t)
    w = -gain * tu
    return v, w


# ---------------------------------------------------------------------------------------------
# torch: what the metrics need (the rotation error of a batch of predictions), in the
# input's dtype and on its device
# ---------------------------------------------------------------------------------------------


def _check_shape_torch(name: str, value: torch.Tensor, tail: tuple[int, ...]) -> torch.Tensor:
    import torch

    if not isinstance(value, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor; got {type(value).__name__}")
    if not value.is_floating_point():
        raise ValueError(f"{name} must have a floating-point dtype; got {value.dtype}")
    shape = tuple(value.shape)
    if value.ndim < len(tail) or shape[value.ndim - len(tail) :] != tail:
        raise ValueError(_shape_message(name, tail, shape))
    return value


def _eye_torch(like: torch.Tensor, n: int = 3) -> torch.Tensor:
    import torch

    return torch.eye(n, dtype=like.dtype, device=like.device)


def skew_torch(w: torch.Tensor) -> torch.Tensor:
    """Torch version of :func:`skew`."""
    import torch

    w = _check_shape_torch("w", w, (3,))
    x, y, z = w.unbind(-1)
    zero = torch.zeros_like(x)
    rows = [
        torch.stack([zero, -z, y], dim=-1),
        torch.stack([z, zero, -x], dim=-1),
        torch.stack([-y, x, zero], dim=-1),
    ]
    return torch.stack(rows, dim=-2)


def _exp_coefficients_torch(
    theta_sq: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    import torch

    # Unused branches get a harmless θ, so gradients through torch.where stay finite.
    t2 = theta_sq
    small = t2 < _SMALL_THETA_SQ
    small_cancel = t2 < _SMALL_THETA_SQ_CANCEL
    safe_sq = torch.where(small, torch.ones_like(t2), t2)
    theta = torch.sqrt(safe_sq)
    a = torch.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, torch.sin(theta) / theta)
    b = torch.where(
        small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 2.0 * torch.sin(0.5 * theta) ** 2 / safe_sq
    )
    theta_c = torch.sqrt(torch.where(small_cancel, torch.ones_like(t2), t2))
    c = torch.where(
        small_cancel,
        1.0 / 6.0 - t2 / 120.0 + t2**2 / 5040.0 - t2**3 / 362880.0,
        (theta_c - torch.sin(theta_c)) / theta_c**3,
    )
    return a, b, c


def theta_u_to_matrix_torch(tu: torch.Tensor) -> torch.Tensor:
    """Torch version of :func:`theta_u_to_matrix`."""
    tu = _check_shape_torch("tu", tu, (3,))
    a, b, _ = _exp_coefficients_torch((tu * tu).sum(-1))
    K = skew_torch(tu)
    return _eye_torch(tu) + a[..., None, None] * K + b[..., None, None] * (K @ K)
