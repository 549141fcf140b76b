"""The Backbone interface: an image CNN that splits into a per-image stem and a trunk.

This module imports no torch, so that listing plugins stays fast; subclasses import it inside
their methods.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class Backbone:
    """Base class of backbones; register subclasses through ``register_backbones``.

    A subclass declares its channel counts and normalization as class attributes, and builds
    its two parts. The stem sees one image; the trunk sees stem features (or, for early fusion,
    a stem widened to take both images).
    """

    stem_channels: ClassVar[int]
    feature_channels: ClassVar[int]
    mean: ClassVar[tuple[float, float, float]] = IMAGENET_MEAN
    std: ClassVar[tuple[float, float, float]] = IMAGENET_STD
    # Where pretrained weights come from, e.g. "timm:resnet18.a1_in1k" or "torchvision:...".
    weights_source: ClassVar[str] = ""

    def build(self, pretrained: bool | str | Path = False) -> tuple[Any, Any]:
        """Return ``(stem, trunk)`` as torch modules; ``pretrained`` may be a weights file."""
        raise NotImplementedError(f"{type(self).__name__}.build")

    @classmethod
    def find_local_weights(cls) -> Path | None:
        """The locally cached pretrained weights file, or None when there is none."""
        return None
