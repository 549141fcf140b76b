"""The Fusion interface: how an encoder combines the current and the reference image."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vsbench.models.backbone import Backbone


class Fusion:
    """Base class of fusion designs; register subclasses through ``register_fusions``."""

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        """Return a torch module mapping ``(current, reference)`` images to a feature vector.

        The module has an ``out_features`` attribute, the length of that vector.
        """
        raise NotImplementedError(f"{type(self).__name__}.build")
