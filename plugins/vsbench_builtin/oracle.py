"""The builtin ``oracle`` method: the true relative pose, optionally with Gaussian noise.

It is the servo benchmark's baseline row: what the control loop achieves when the pose estimate
is exact (or off by noise of a known size). It trains nothing and needs no checkpoint.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vsbench.api import NO_MODE, Estimate, Method, Observation, Policy, Profile, UsageError


class OraclePolicy(Policy):
    """Returns ``truth + N(0, σ²)`` per component: ``noise_t`` (m) on c*t_c and ``noise_r``
    (rad) on θu, drawn from ``seed`` (independently at every step)."""

    def __init__(self, noise_t: float = 0.0, noise_r: float = 0.0, seed: int = 0) -> None:
        import numpy as np

        for name, value in (("noise_t", noise_t), ("noise_r", noise_r)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise UsageError(f"oracle {name} must be a number >= 0, got {value!r}")
        self.noise_t = float(noise_t)
        self.noise_r = float(noise_r)
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)

    def start(self, references: Any) -> None:
        import numpy as np

        self._rng = np.random.default_rng(self.seed)

    def estimate(self, observation: Observation) -> Estimate:
        import numpy as np

        truth = np.asarray(observation.truth, dtype=np.float64)
        sigma = np.array([self.noise_t] * 3 + [self.noise_r] * 3)
        noise = self._rng.standard_normal(truth.shape) * sigma
        return Estimate(truth + noise, np.full(len(truth), NO_MODE))

    def describe(self) -> dict[str, Any]:
        return {"noise_t": self.noise_t, "noise_r": self.noise_r, "seed": self.seed}


class OracleMethod(Method):
    """Ground-truth relative pose with optional Gaussian noise: the servo baseline."""

    name = "oracle"
    datasets = ()

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile | None = None,
        encoder: str = "",
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        return self.write_artifact(Path(out), {"models": {}})

    def policy(
        self,
        artifact: Path | None = None,
        *,
        noise_t: float = 0.0,
        noise_r: float = 0.0,
        seed: int = 0,
    ) -> OraclePolicy:
        """``noise_t`` (m) and ``noise_r`` (rad): standard deviations of the Gaussian noise on
        c*t_c and θu; ``seed``: where the noise is drawn from."""
        if artifact is not None:
            self.read_artifact(artifact)
        return OraclePolicy(noise_t=noise_t, noise_r=noise_r, seed=seed)
