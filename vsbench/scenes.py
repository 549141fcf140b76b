"""The Scene interface and its randomization config.

A scene is a simulated world that renders RGB images at camera poses (the offsets it renders
at come from ``vsbench.offsets``). This module imports no numpy at import time, so that
listing plugins stays fast.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError, did_you_mean

if TYPE_CHECKING:
    import numpy as np


# --------------------------------------------------------------------------- randomization


@dataclass(frozen=True)
class Randomization:
    """Which domain-randomization factors a scene applies for every sample.

    ``texture``: textures and colours of table, floor and objects. ``distractors``: which
    distractor objects stand on the table and where. ``lighting``: number, position, colour and
    intensity of lights. ``goal``: the reference camera pose (around the scene's nominal one)
    and the target object's pose on the table; off, both are the scene's fixed ones, as in the
    paper. ``noise``: sensor noise and blur of every image. ``fovy_jitter``: the camera's
    vertical field of view varies by up to this many degrees either way (0 = fixed).
    ``shadows``: render shadows (about 3× slower). A factor that is off keeps one fixed,
    seed-independent setting.
    """

    texture: bool = True
    distractors: bool = True
    lighting: bool = True
    goal: bool = True
    noise: bool = True
    fovy_jitter: float = 0.0
    shadows: bool = False

    SWITCHES = ("texture", "distractors", "lighting", "goal", "noise", "shadows")
    # What ``all`` turns on and ``none`` off (shadows are a cost, not a factor of appearance).
    FACTORS = ("texture", "distractors", "lighting", "goal", "noise")

    @classmethod
    def none(cls) -> Randomization:
        """Everything fixed: the scene looks the same for every seed."""
        return cls(**dict.fromkeys(cls.FACTORS, False))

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
            return replace(self, **dict.fromkeys(self.FACTORS, True))
        if token == "none":
            return replace(self, **dict.fromkeys(self.FACTORS, False), fovy_jitter=0.0)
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
    hint = did_you_mean(token, words)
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


# Set in worker processes that render and never train (``vsbench.data.generate``'s workers).
RENDER_ONLY = "VSBENCH_RENDER_ONLY"


def load_triton_before_gl() -> None:
    """Import triton, where installed, before the first offscreen GL context exists.

    Triton carries its own LLVM. Loaded after Mesa's software rasterizer (llvmpipe, which links
    the system LLVM) it crashes the process with a segmentation fault; loaded before, both work.
    torch loads triton lazily (Lightning and torch.compile do), so a process that renders and
    then trains would crash without this. A worker process that only renders (data generation
    and servo render workers set ``RENDER_ONLY``) never loads triton: one LLVM in the process
    instead of two.
    """
    import importlib.util
    import os

    if os.environ.get(RENDER_ONLY) == "1":
        return
    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


@dataclass
class Motion:
    """Where a scene's cameras got to when asked to move, and why any could not follow.

    ``poses``: ``(B, 4, 4)`` camera poses reached. ``blocked``: one entry per pose, ``""``
    where the camera followed, else a short reason (a pose out of reach, a joint at its limit,
    a collision, a controller that did not settle); a blocked episode ends there.
    """

    poses: np.ndarray
    blocked: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.blocked:
            self.blocked = [""] * len(self.poses)
        if len(self.blocked) != len(self.poses):
            raise ValueError(f"{len(self.blocked)} blocked reasons for {len(self.poses)} poses")


class Scene:
    """Base class of scenes; register subclasses through ``register_scenes``.

    A scene is made from a seed and a randomization config. Poses are 4×4 ``T_world_camera``
    in the OpenCV camera convention (x right, y down, z forward). ``randomize(seed)`` draws a
    new domain randomization; every render until the next call shares it.
    """

    # Part of the content key of every dataset the scene renders: bump it when renders change.
    version = "1"
    # What ``vsbench servo`` runs in this scene unless told: a start-offset preset and a number
    # of episodes (an arm scene: the paper's real-world range and its 10 episodes).
    servo_scenario = "proximal"
    servo_episodes = 100
    # Whether ``render_depth`` works: the classical methods need the reference's depth.
    renders_depth = False

    def __init__(
        self, seed: int = 0, randomization: Randomization | str | None = None, size: int = 64
    ) -> None:
        # Here, not in each scene plugin: any scene that renders through Mesa needs it.
        load_triton_before_gl()
        self.seed = seed
        self.randomization = Randomization.parse(randomization)
        self.size = size

    @classmethod
    def check_randomization(cls, randomization: Randomization) -> None:
        """Raise a one-line UsageError for a randomization this scene cannot apply (this
        default: it applies every factor). Checked before a dataset renders or a scene builds."""

    def intrinsics(self) -> np.ndarray:
        """The 3×3 pinhole camera matrix K for images of ``size``×``size`` pixels.

        Pixel centres sit at integer coordinates (OpenCV), so ``cx = cy = (size − 1) / 2``.
        """
        raise NotImplementedError(f"{type(self).__name__}.intrinsics")

    def nominal_pose(self) -> np.ndarray:
        """The scene's nominal reference camera pose ``T_world_camera*``."""
        raise NotImplementedError(f"{type(self).__name__}.nominal_pose")

    def reference_pose(self) -> np.ndarray:
        """The reference camera pose ``T_world_camera*`` of the current randomization, which
        offsets are taken from. This default: the nominal pose (a scene whose goal never
        moves); a scene with a ``goal`` factor draws it in ``randomize``."""
        return self.nominal_pose()

    def randomize(self, seed: int) -> None:
        """Draw the domain randomization of the next renders from ``seed`` alone."""

    def reach(self, poses: np.ndarray) -> np.ndarray:
        """The camera poses the scene actually reaches when asked for ``poses``.

        A free-flying camera reaches every pose; a scene that moves the camera through a
        robot arm returns the poses its kinematics achieved.
        """
        import numpy as np

        return np.asarray(poses, dtype=np.float64)

    def start_episodes(self, poses: np.ndarray) -> Motion:
        """Put the cameras of ``B`` servo episodes at their start ``poses``, ``(B, 4, 4)``.

        A scene whose camera rides on an arm keeps each episode's arm state from here on; this
        default (a free-flying camera) keeps nothing and reaches every pose.
        """
        return Motion(self.reach(poses))

    def move_episodes(self, episodes: np.ndarray, targets: np.ndarray, dt: float) -> Motion:
        """Move the cameras of ``episodes`` (indices into the batch given to
        ``start_episodes``) towards ``targets`` ``(n, 4, 4)`` over ``dt`` seconds.

        The servo law has integrated its twist into ``targets``; an arm follows it with its
        own controller and returns the poses it reached, blocking an episode it cannot move on.
        """
        return Motion(self.reach(targets))

    def render(self, poses: np.ndarray) -> np.ndarray:
        """Render ``(B, 4, 4)`` camera poses to ``(B, size, size, 3)`` uint8 RGB images."""
        raise NotImplementedError(f"{type(self).__name__}.render")

    def render_depth(self, poses: np.ndarray) -> np.ndarray:
        """Render ``(B, 4, 4)`` camera poses to ``(B, size, size)`` float32 depth maps: each
        pixel's depth in metres along the optical axis (z in the camera frame), under the
        current randomization. A scene that can sets ``renders_depth = True``."""
        raise UsageError(f"scene {type(self).__name__} cannot render depth (no render_depth)")

    def describe(self) -> dict[str, Any]:
        """What a dataset manifest records about the scene (JSON-ready)."""
        return {"version": self.version, "randomization": self.randomization.to_dict()}

    def close(self) -> None:
        """Free the renderer."""

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
