"""Camera offsets: the limits of each preset and sampling within them.

Offsets are 6-vectors ``[tx, ty, tz, rx, ry, rz]`` (metres, radians) of the current camera
``c`` with respect to the reference camera ``c*``: ``T_world_c = T_world_c* · T(θu = r, t)``,
so the label of a pair, ``[c*t_c, θu(c*R_c)]``, equals its offset. numpy loads inside the
functions that need it, so the preset names are cheap to list.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError, unknown_choice

if TYPE_CHECKING:
    import numpy as np

AXES = ("tx", "ty", "tz", "rx", "ry", "rz")


@dataclass(frozen=True)
class OffsetRanges:
    """Closed ``[min, max]`` limits of the six offset components ``tx ty tz rx ry rz``."""

    low: tuple[float, float, float, float, float, float]
    high: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        if len(self.low) != 6 or len(self.high) != 6:
            raise UsageError("offset ranges need six components: tx, ty, tz, rx, ry, rz")
        for axis, lo, hi in zip(AXES, self.low, self.high, strict=True):
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise UsageError(f"range {axis}={lo}:{hi}: limits must be finite numbers")
            if lo > hi:
                raise UsageError(
                    f"range {axis}={lo:g}:{hi:g}: min {lo:g} is above max {hi:g} "
                    "(write AXIS=MIN:MAX with MIN <= MAX)"
                )

    @classmethod
    def symmetric(cls, txy: float, tz: float, rxy: float, rz: float) -> OffsetRanges:
        high = (txy, txy, tz, rxy, rxy, rz)
        return cls(tuple(-h for h in high), high)  # type: ignore[arg-type]

    @property
    def array(self) -> np.ndarray:
        """``(6, 2)`` float64 of ``[min, max]`` rows."""
        import numpy as np

        return np.stack([np.asarray(self.low, float), np.asarray(self.high, float)], axis=1)

    def to_dict(self) -> dict[str, list[float]]:
        return {
            a: [float(lo), float(hi)] for a, lo, hi in zip(AXES, self.low, self.high, strict=True)
        }

    def with_ranges(self, ranges: Mapping[str, tuple[float, float]]) -> OffsetRanges:
        """These limits with some components replaced, e.g. ``{"tz": (-0.1, 0.1)}``."""
        low, high = list(self.low), list(self.high)
        for axis, (lo, hi) in ranges.items():
            if axis not in AXES:
                raise UsageError(f"unknown offset axis '{axis}' (allowed: {', '.join(AXES)})")
            low[AXES.index(axis)], high[AXES.index(axis)] = float(lo), float(hi)
        return OffsetRanges(tuple(low), tuple(high))  # type: ignore[arg-type]


# The paper's data limits (LSD, SSD) and servo start limits (proximal, distal, real).
PRESETS: dict[str, OffsetRanges] = {
    "lsd": OffsetRanges.symmetric(txy=0.30, tz=0.20, rxy=0.15, rz=0.40),
    "ssd": OffsetRanges.symmetric(txy=0.05, tz=0.04, rxy=0.05, rz=0.10),
    "proximal": OffsetRanges.symmetric(txy=0.15, tz=0.10, rxy=0.07, rz=0.15),
    "distal": OffsetRanges.symmetric(txy=0.30, tz=0.20, rxy=0.15, rz=0.40),
    "real": OffsetRanges.symmetric(txy=0.20, tz=0.15, rxy=0.08, rz=0.15),
}
ZERO_RANGES = OffsetRanges((0.0,) * 6, (0.0,) * 6)  # type: ignore[arg-type]


def preset_ranges(name: str) -> OffsetRanges:
    """The limits of preset ``name``; an unknown name fails with the allowed ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise unknown_choice("offset preset", name, list(PRESETS)) from None


def parse_range(text: str) -> tuple[str, tuple[float, float]]:
    """``"tz=-0.1:0.1"`` -> ``("tz", (-0.1, 0.1))``."""
    axis, sep, limits = text.partition("=")
    lo_text, colon, hi_text = limits.partition(":")
    axis = axis.strip()
    if not sep or not colon:
        raise UsageError(f"range '{text}': write AXIS=MIN:MAX, e.g. tz=-0.1:0.1")
    if axis not in AXES:
        raise UsageError(f"range '{text}': unknown axis '{axis}' (allowed: {', '.join(AXES)})")
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        raise UsageError(f"range '{text}': MIN and MAX must be numbers") from None
    OffsetRanges((0.0,) * 6, (0.0,) * 6).with_ranges({axis: (lo, hi)})  # checks min <= max
    return axis, (lo, hi)


def resolve_ranges(
    preset_or_ranges: str | OffsetRanges | Mapping[str, tuple[float, float]] | np.ndarray,
) -> OffsetRanges:
    """Offset limits from a preset name, an OffsetRanges, a mapping ``axis -> (min, max)``
    (missing axes are 0) or a ``(6, 2)`` array of ``[min, max]`` rows."""
    import numpy as np

    if isinstance(preset_or_ranges, OffsetRanges):
        return preset_or_ranges
    if isinstance(preset_or_ranges, str):
        return preset_ranges(preset_or_ranges)
    if isinstance(preset_or_ranges, Mapping):
        return ZERO_RANGES.with_ranges(preset_or_ranges)
    limits = np.asarray(preset_or_ranges, dtype=float)
    if limits.shape != (6, 2):
        raise UsageError(f"offset ranges must have shape (6, 2), got {limits.shape}")
    return OffsetRanges(tuple(limits[:, 0]), tuple(limits[:, 1]))  # type: ignore[arg-type]


def sample_offsets(
    preset_or_ranges: str | OffsetRanges | Mapping[str, tuple[float, float]] | np.ndarray,
    n: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """``(n, 6)`` float64 offsets ``[tx, ty, tz, rx, ry, rz]`` drawn as in the paper.

    Half of the samples (``n // 2``, at random positions) are Gaussian, the rest uniform over
    the range. A Gaussian sample has, per component, mean at the centre of the range (0 for
    the paper's symmetric ranges) and a standard deviation drawn uniformly in
    ``[0, half-width / 3]`` (one third of the upper limit). Gaussian draws beyond the range are
    clipped to it, so every offset lies inside its limits; at most 0.3 % of Gaussian draws are
    clipped, since the standard deviation never exceeds a third of the half-width.
    """
    import numpy as np

    if n < 0:
        raise UsageError(f"number of offsets must be >= 0, got {n}")
    limits = resolve_ranges(preset_or_ranges).array
    low, high = limits[:, 0], limits[:, 1]
    centre, half = (low + high) / 2, (high - low) / 2
    gaussian = rng.permutation(n) < n // 2
    uniform_draws = rng.uniform(low, high, size=(n, 6))
    std = rng.uniform(0.0, 1.0, size=(n, 6)) * half / 3
    gaussian_draws = np.clip(centre + std * rng.standard_normal((n, 6)), low, high)
    return np.where(gaussian[:, None], gaussian_draws, uniform_draws)


START_DISTRIBUTIONS = ("uniform", "mixture")


def check_start_distribution(distribution: Any) -> str:
    """``distribution`` if it names a start distribution; a one-line error otherwise."""
    if distribution not in START_DISTRIBUTIONS:
        raise UsageError(
            f"unknown start distribution {distribution!r} "
            f"(allowed: {', '.join(START_DISTRIBUTIONS)})"
        )
    return distribution


def sample_start_offsets(
    preset_or_ranges: str | OffsetRanges | Mapping[str, tuple[float, float]] | np.ndarray,
    n: int,
    rng: np.random.Generator,
    distribution: str = "uniform",
) -> np.ndarray:
    """``(n, 6)`` servo start offsets: ``uniform`` within the limits, per component, as the
    paper's servo protocol draws its initial poses "between the limits"; or ``mixture``, the
    datasets' draw (``sample_offsets``), whose Gaussian half sits near the goal and so gives
    starts about half as far from it."""
    if check_start_distribution(distribution) == "mixture":
        return sample_offsets(preset_or_ranges, n, rng)
    if n < 0:
        raise UsageError(f"number of offsets must be >= 0, got {n}")
    limits = resolve_ranges(preset_or_ranges).array
    return rng.uniform(limits[:, 0], limits[:, 1], size=(n, 6))


def offset_pose(nominal: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """The camera pose ``T_world_c`` at ``offset`` from the reference pose ``T_world_c*``.

    The offset is expressed in the reference camera's frame: ``T_c*_c`` has rotation
    ``exp([r]×)`` (θu = r) and translation t, so ``relative_pose_label(nominal, pose)`` gives
    back the offset. Works on one offset ``(6,)`` or a batch ``(n, 6)``.
    """
    import numpy as np

    from vsbench.geometry import make_pose, se3_compose, theta_u_to_matrix

    offset = np.asarray(offset, dtype=np.float64)
    relative = make_pose(theta_u_to_matrix(offset[..., 3:]), offset[..., :3])
    return se3_compose(np.asarray(nominal, dtype=np.float64), relative)
