"""The Scene interface: a simulated world that renders RGB images at camera poses."""

from __future__ import annotations

from typing import Any

import numpy as np


class Scene:
    """Base class of scenes; register subclasses through ``register_scenes``.

    A scene is made from a seed and a randomization config. Poses are 4×4 ``T_world_camera``
    in the OpenCV camera convention (x right, y down, z forward).
    """

    def __init__(self, seed: int = 0, randomization: Any = None, size: int = 64) -> None:
        self.seed = seed
        self.randomization = randomization
        self.size = size

    def intrinsics(self) -> np.ndarray:
        """The 3×3 pinhole camera matrix K for images of ``size``×``size`` pixels."""
        raise NotImplementedError(f"{type(self).__name__}.intrinsics")

    def nominal_pose(self) -> np.ndarray:
        """The reference camera pose ``T_world_camera*`` that offsets are taken from."""
        raise NotImplementedError(f"{type(self).__name__}.nominal_pose")

    def render(self, poses: np.ndarray) -> np.ndarray:
        """Render ``(B, 4, 4)`` camera poses to ``(B, size, size, 3)`` uint8 RGB images."""
        raise NotImplementedError(f"{type(self).__name__}.render")

    def close(self) -> None:
        """Free the renderer."""
