"""Servo metrics: photometric error, per-episode outcomes and their aggregates."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vsbench.methods import MODE_NAMES, NO_MODE


def photometric_error(current: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``(b,)`` mean squared intensity difference of ``(b, H, W, 3)`` uint8 image pairs,
    with intensities in [0, 1] (averaged over pixels and channels)."""
    a = np.asarray(current, dtype=np.float32) / 255.0
    b = np.asarray(reference, dtype=np.float32) / 255.0
    return np.mean((a - b) ** 2, axis=(1, 2, 3)).astype(np.float64)


@dataclass
class Episode:
    """One servo episode: where it started, how it ended, and its traces.

    Traces: ``pe`` / ``re`` (true errors, m / rad) hold the start and the state after every
    step run (``steps_run + 1`` values); ``photometric``, ``velocity`` (‖[v, ω]‖ after the
    limits) and ``mode`` hold one value per step run. ``steps_to_converge`` is the first step
    from which the episode stayed converged to the end (``None`` unless converged);
    ``switch_step`` the first step whose mode differs from the first step's (``None``: none).
    ``start_offset`` and ``final_offset`` are the true pose of the camera in the goal camera's
    frame, ``[c*t_c, θu]`` (m, rad), at the start and at the end: the direction an episode's
    final error lies in, which PE and RE alone do not say.
    """

    index: int
    scene_seed: int
    start_offset: list[float]
    pe: list[float] = field(default_factory=list)
    re: list[float] = field(default_factory=list)
    photometric: list[float] = field(default_factory=list)
    velocity: list[float] = field(default_factory=list)
    mode: list[int] = field(default_factory=list)
    final_offset: list[float] = field(default_factory=list)
    diverged: bool = False
    diverged_reason: str = ""
    blocked_reason: str = ""
    # The policy ended the episode (a non-finite step, an image with no gradient): why.
    failed_reason: str = ""
    # Steps on which the policy had no answer (too few feature matches) and the camera held
    # still, and the first such step's reason.
    lost_steps: int = 0
    lost_reason: str = ""
    converged: bool = False
    steps_to_converge: int | None = None
    switch_step: int | None = None
    images: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def start_pe(self) -> float:
        return self.pe[0]

    @property
    def start_re(self) -> float:
        return self.re[0]

    @property
    def final_pe(self) -> float:
        return self.pe[-1]

    @property
    def final_re(self) -> float:
        return self.re[-1]

    @property
    def blocked(self) -> bool:
        """The scene could not move the camera on (an arm out of reach, at a joint limit, in
        a collision or not settling): the episode ended there."""
        return bool(self.blocked_reason)

    @property
    def failed(self) -> bool:
        """The policy gave up on the episode (``failed_reason`` says why): it ended there."""
        return bool(self.failed_reason)

    @property
    def steps_run(self) -> int:
        return len(self.pe) - 1

    def finish(self, converge_pe: float, converge_re: float) -> None:
        """Fill in convergence and switch step from the traces."""
        inside = (np.asarray(self.pe) < converge_pe) & (np.asarray(self.re) < converge_re)
        self.converged = (
            bool(inside[-1]) and not self.diverged and not self.blocked and not self.failed
        )
        self.steps_to_converge = None
        if self.converged:
            outside = np.nonzero(~inside)[0]
            self.steps_to_converge = int(outside[-1] + 1) if len(outside) else 0
        self.switch_step = None
        if self.mode and self.mode[0] != NO_MODE:
            changed = np.nonzero(np.asarray(self.mode) != self.mode[0])[0]
            self.switch_step = int(changed[0]) if len(changed) else None

    def to_dict(self, traces: bool = True) -> dict[str, Any]:
        record: dict[str, Any] = {
            "index": self.index,
            "scene_seed": self.scene_seed,
            "start_offset": self.start_offset,
            "start_pe": self.start_pe,
            "start_re": self.start_re,
            "final_offset": self.final_offset,
            "final_pe": self.final_pe,
            "final_re": self.final_re,
            "converged": self.converged,
            "diverged": self.diverged,
            "diverged_reason": self.diverged_reason,
            "blocked": self.blocked,
            "blocked_reason": self.blocked_reason,
            "failed": self.failed,
            "failed_reason": self.failed_reason,
            "lost_steps": self.lost_steps,
            "lost_reason": self.lost_reason,
            "steps_run": self.steps_run,
            "steps_to_converge": self.steps_to_converge,
            "switch_step": self.switch_step,
            "final_mode": MODE_NAMES.get(self.mode[-1], "none") if self.mode else "none",
        }
        if traces:
            record["traces"] = {
                "pe": self.pe,
                "re": self.re,
                "photometric": self.photometric,
                "velocity": self.velocity,
                "mode": self.mode,
            }
        return record


def _stats(values: list[float]) -> dict[str, float | None]:
    from vsbench.metrics import median

    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        return {"mean": None, "std": None, "median": None}
    return {
        "mean": float(array.mean()),
        "std": float(array.std()),
        "median": median(array),
    }


def summarize(episodes: list[Episode]) -> dict[str, Any]:
    """Aggregates over episodes: final PE / RE (mean, std, median), convergence rate,
    divergence rate, the share the scene blocked (an arm that could not follow), the share that ended closer to the goal than they started, and the
    median steps to converge (over converged episodes) and switch step (over switches).

    ``final_pe_ci`` and ``convergence_rate_ci``: 95 % percentile-bootstrap intervals of the
    mean final PE and of the convergence rate over the episodes, seeded
    (``bootstrap_mean_ci``, seed 0), so the same episodes give the same interval."""
    from vsbench.metrics import bootstrap_mean_ci, median

    n = len(episodes)
    converged = [e for e in episodes if e.converged]
    switched = [e.switch_step for e in episodes if e.switch_step is not None]
    final_pe = [e.final_pe for e in episodes]
    return {
        "n": n,
        "final_pe": _stats(final_pe),
        "final_pe_ci": list(bootstrap_mean_ci(final_pe)) if n else None,
        "convergence_rate_ci": (
            list(bootstrap_mean_ci([float(e.converged) for e in episodes])) if n else None
        ),
        "final_re": _stats([e.final_re for e in episodes]),
        "start_pe": _stats([e.start_pe for e in episodes]),
        "start_re": _stats([e.start_re for e in episodes]),
        "convergence_rate": len(converged) / n if n else None,
        "divergence_rate": sum(e.diverged for e in episodes) / n if n else None,
        "blocked_rate": sum(e.blocked for e in episodes) / n if n else None,
        "failure_rate": sum(e.failed for e in episodes) / n if n else None,
        # The share of all steps run on which the policy was lost (held the camera still).
        "lost_rate": (
            sum(e.lost_steps for e in episodes) / max(sum(e.steps_run for e in episodes), 1)
            if n
            else None
        ),
        "closer_rate": sum(e.final_pe < e.start_pe for e in episodes) / n if n else None,
        "median_steps_to_converge": (
            median([e.steps_to_converge for e in converged]) if converged else None
        ),
        "switch_rate": len(switched) / n if n else None,
        "median_switch_step": median(switched) if switched else None,
    }
