"""The PBVS control step: gain λ, time step dt and velocity limits, on top of the geometry."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from vsbench.errors import UsageError
from vsbench.geometry import integrate_twist, pbvs_velocity


@dataclass(frozen=True)
class ServoSettings:
    """How a servo episode runs and when it counts as converged.

    ``gain`` λ (1/s) and ``dt`` (s) set the control law ``v = −λ Rᵀ c*t_c``, ``ω = −λ θu``
    integrated over dt; ``max_linear`` (m/s) and ``max_angular`` (rad/s) cap the norms of v
    and ω (``None``: no cap), scaling the vector down along its direction. An episode runs
    ``steps`` steps; it converged when its final PE < ``converge_pe`` (m) and RE <
    ``converge_re`` (rad). ``stop_at_convergence`` drops an episode from the batch as soon as
    it is converged; by default every episode runs all its steps, as in the paper.
    ``diverge_pe`` (m): a camera farther than this from the goal has lost it; the episode
    stops, marked diverged.
    """

    gain: float = 1.0
    dt: float = 0.1
    steps: int = 200
    max_linear: float | None = None
    max_angular: float | None = None
    converge_pe: float = 0.01
    converge_re: float = math.radians(1.0)
    stop_at_convergence: bool = False
    diverge_pe: float = 2.0

    def __post_init__(self) -> None:
        positive = {
            "gain (λ)": self.gain,
            "dt": self.dt,
            "converge_pe": self.converge_pe,
            "converge_re": self.converge_re,
            "diverge_pe": self.diverge_pe,
        }
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise UsageError(f"servo {name} must be a positive number, got {value!r}")
        for name in ("max_linear", "max_angular"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise UsageError(f"servo {name} must be a positive number or unset, got {value!r}")
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 1:
            raise UsageError(f"servo steps must be a positive integer, got {self.steps!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def clip_norm(vectors: np.ndarray, limit: float | None) -> np.ndarray:
    """``(b, 3)`` vectors scaled down to norm ``limit`` where longer (direction kept)."""
    if limit is None:
        return vectors
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    scale = np.minimum(1.0, limit / np.maximum(norms, 1e-300))
    return vectors * scale


def control_step(
    poses: np.ndarray, estimates: np.ndarray, settings: ServoSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One PBVS step for ``(b, 4, 4)`` camera poses from ``(b, 6)`` pose estimates.

    Returns ``(new poses, v (b, 3), ω (b, 3))``, velocities after the limits.
    """
    v, w = pbvs_velocity(estimates, settings.gain)
    v = clip_norm(v, settings.max_linear)
    w = clip_norm(w, settings.max_angular)
    return integrate_twist(poses, v, w, settings.dt), v, w


def velocity_step(
    poses: np.ndarray, velocities: np.ndarray, settings: ServoSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step for ``(b, 4, 4)`` camera poses from ``(b, 6)`` camera velocities ``[v, ω]``
    a policy commanded for a gain of 1: scaled by the gain, then the same limits and
    integration as ``control_step``. Returns ``(new poses, v, ω)``."""
    v = clip_norm(settings.gain * velocities[:, :3], settings.max_linear)
    w = clip_norm(settings.gain * velocities[:, 3:], settings.max_angular)
    return integrate_twist(poses, v, w, settings.dt), v, w
