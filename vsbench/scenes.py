"""The Scene interface, its randomization config, and camera offset sampling.

A scene is a simulated world that renders RGB images at camera poses. Offsets are 6-vectors
``[tx, ty, tz, rx, ry, rz]`` (metres, radians) of the current camera ``c`` with respect to the
reference camera ``c*``: ``T_world_c = T_world_c* · T(θu = r, t)``, so the label of a pair,
``[c*t_c, θu(c*R_c)]``, equals its offset.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from vsbench.errors import UsageError
from vsbench.geometry import make_pose, se3_compose, theta_u_to_matrix

AXES = ("tx", "ty", "tz", "rx", "ry", "rz")


# --------------------------------------------------------------------------- randomization


@dataclass(frozen=True)
class Randomization:
    """Which domain-randomization factors a scene applies for every sample.

    ``texture``: textures and colours of table, floor and objects. ``distractors``: which
    distractor objects stand on the table and where. ``lighting``: number, position, colour and
    intensity of lights. ``fovy_jitter``: the camera's vertical field of view varies by up to
    this many degrees either way (0 = fixed). ``shadows``: render shadows (about 3× slower).
    A factor that is off keeps one fixed, seed-independent setting.
    """

    texture: bool = True
    distractors: bool = True
    lighting: bool = True
    fovy_jitter: float = 0.0
    shadows: bool = False

    SWITCHES = ("texture", "distractors", "lighting", "shadows")

    @classmethod
    def none(cls) -> Randomization:
        """Everything fixed: the scene looks the same for every seed."""
        return cls(texture=False, distractors=False, lighting=False)

    @classmethod
    def parse(cls, spec: str | Mapping[str, Any] | Randomization | None) -> Randomization:
        """A Randomization from a spec string, a mapping of fields, or ``None`` (all on).

        A spec string is a comma list applied left to right, starting from the defaults:
        ``all``, ``none``, a factor name (turn it on), ``no_<factor>`` (turn it off) and
        ``fovy_jitter=<degrees>``. Examples: ``no_texture``; ``none,lighting``.
        """
        if spec is None:
            return cls()
        if isinstance(spec, Randomization):
            return spec
        if isinstance(spec, Mapping):
            return cls._from_mapping(spec)
        result = cls()
        for token in (part.strip() for part in str(spec).split(",")):
            if not token:
                continue
            result = result._apply(token)
        return result

    @classmethod
    def _from_mapping(cls, spec: Mapping[str, Any]) -> Randomization:
        known = [f.name for f in fields(cls)]
        for key in spec:
            if key not in known:
                raise _unknown_factor(str(key))
        values = dict(spec)
        for key in cls.SWITCHES:
            if key in values and not isinstance(values[key], bool):
                raise UsageError(f"randomization {key}={values[key]!r}: expected true or false")
        if "fovy_jitter" in values:
            values["fovy_jitter"] = _fovy_jitter(values["fovy_jitter"])
        return cls(**values)

    def _apply(self, token: str) -> Randomization:
        if token == "all":
            return replace(self, texture=True, distractors=True, lighting=True)
        if token == "none":
            return replace(self, texture=False, distractors=False, lighting=False, fovy_jitter=0.0)
        if token.startswith("fovy_jitter="):
            return replace(self, fovy_jitter=_fovy_jitter(token.split("=", 1)[1]))
        name, on = (token[3:], False) if token.startswith("no_") else (token, True)
        if name == "fovy_jitter" and not on:
            return replace(self, fovy_jitter=0.0)
        if name not in self.SWITCHES:
            raise _unknown_factor(token)
        return replace(self, **{name: on})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _unknown_factor(token: str) -> UsageError:
    allowed = [*Randomization.SWITCHES, "fovy_jitter"]
    words = ["all", "none", *allowed, *(f"no_{a}" for a in allowed)]
    close = difflib.get_close_matches(token, words, n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    return UsageError(
        f"unknown randomization factor '{token}'{hint} (allowed: all, none, "
        f"{', '.join(Randomization.SWITCHES)}, fovy_jitter=DEGREES, each also as no_<factor>)"
    )


def _fovy_jitter(value: Any) -> float:
    try:
        degrees = float(value)
    except (TypeError, ValueError):
        degrees = -1.0
    if not (0.0 <= degrees < 30.0):
        raise UsageError(f"randomization fovy_jitter={value!r}: expected degrees in [0, 30)")
    return degrees


# --------------------------------------------------------------------------- scene


def load_triton_before_gl() -> None:
    """Import triton, where installed, before the first offscreen GL context exists.

    Triton carries its own LLVM. Loaded after Mesa's software rasterizer (llvmpipe, which links
    the system LLVM) it crashes the process with a segmentation fault; loaded before, both work.
    torch loads triton lazily (Lightning and torch.compile do), so a process that renders and
    then trains would crash without this.
    """
    import importlib.util

    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


class Scene:
    """Base class of scenes; register subclasses through ``register_scenes``.

    A scene is made from a seed and a randomization config. Poses are 4×4 ``T_world_camera``
    in the OpenCV camera convention (x right, y down, z forward). ``randomize(seed)`` draws a
    new domain randomization; every render until the next call shares it.
    """

    # Part of the content key of every dataset the scene renders: bump it when renders change.
    version = "1"

    def __init__(
        self, seed: int = 0, randomization: Randomization | str | None = None, size: int = 64
    ) -> None:
        # Here, not in each scene plugin: any scene that renders through Mesa needs it.
        load_triton_before_gl()
        self.seed = seed
        self.randomization = Randomization.parse(randomization)
        self.size = size

    def intrinsics(self) -> np.ndarray:
        """The 3×3 pinhole camera matrix K for images of ``size``×``size`` pixels.

        Pixel centres sit at integer coordinates (OpenCV), so ``cx = cy = (size − 1) / 2``.
        """
        raise NotImplementedError(f"{type(self).__name__}.intrinsics")

    def nominal_pose(self) -> np.ndarray:
        """The reference camera pose ``T_world_camera*`` that offsets are taken from."""
        raise NotImplementedError(f"{type(self).__name__}.nominal_pose")

    def randomize(self, seed: int) -> None:
        """Draw the domain randomization of the next renders from ``seed`` alone."""

    def reach(self, poses: np.ndarray) -> np.ndarray:
        """The camera poses the scene actually reaches when asked for ``poses``.

        A free-flying camera reaches every pose; a scene that moves the camera through a
        robot arm returns the poses its kinematics achieved.
        """
        return np.asarray(poses, dtype=np.float64)

    def render(self, poses: np.ndarray) -> np.ndarray:
        """Render ``(B, 4, 4)`` camera poses to ``(B, size, size, 3)`` uint8 RGB images."""
        raise NotImplementedError(f"{type(self).__name__}.render")

    def describe(self) -> dict[str, Any]:
        """What a dataset manifest records about the scene (JSON-ready)."""
        return {"version": self.version, "randomization": self.randomization.to_dict()}

    def close(self) -> None:
        """Free the renderer."""

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- offsets


@dataclass(frozen=True)
class OffsetRanges:
    """Closed ``[min, max]`` limits of the six offset components ``tx ty tz rx ry rz``."""

    low: tuple[float, float, float, float, float, float]
    high: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        if len(self.low) != 6 or len(self.high) != 6:
            raise UsageError("offset ranges need six components: tx, ty, tz, rx, ry, rz")
        for axis, lo, hi in zip(AXES, self.low, self.high, strict=True):
            if not (np.isfinite(lo) and np.isfinite(hi)):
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
        close = difflib.get_close_matches(name, list(PRESETS), n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        raise UsageError(
            f"unknown offset preset '{name}'{hint} (allowed: {', '.join(PRESETS)})"
        ) from None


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


def offset_pose(nominal: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """The camera pose ``T_world_c`` at ``offset`` from the reference pose ``T_world_c*``.

    The offset is expressed in the reference camera's frame: ``T_c*_c`` has rotation
    ``exp([r]×)`` (θu = r) and translation t, so ``relative_pose_label(nominal, pose)`` gives
    back the offset. Works on one offset ``(6,)`` or a batch ``(n, 6)``.
    """
    offset = np.asarray(offset, dtype=np.float64)
    relative = make_pose(theta_u_to_matrix(offset[..., 3:]), offset[..., :3])
    return se3_compose(np.asarray(nominal, dtype=np.float64), relative)
