"""The paper's three fusion designs: where an encoder joins the current and reference image.

Each design asks the backbone for its stem and trunk at the right widths and wraps them in a
``PairEncoder`` (``encoders.py``, which imports torch) whose ``forward`` says where the two
images meet.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vsbench.api import Backbone, Fusion


class SingleFusion(Fusion):
    """Early fusion: both images stacked as one 6-channel input to a single network.

    The first conv takes 6 channels; pretrained weights are copied into both halves and halved.
    """

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        stem, trunk = backbone.build(
            pretrained, image_channels=6, trunk_in_channels=backbone.stem_channels
        )
        from vsbench_builtin.encoders import SingleEncoder

        return SingleEncoder(stem, trunk, backbone.feature_channels)


class SiameseFusion(Fusion):
    """Late fusion: each image through the whole shared backbone, feature vectors concatenated."""

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        stem, trunk = backbone.build(
            pretrained, image_channels=3, trunk_in_channels=backbone.stem_channels
        )
        from vsbench_builtin.encoders import SiameseEncoder

        return SiameseEncoder(stem, trunk, 2 * backbone.feature_channels)


class OursFusion(Fusion):
    """Mid fusion (the paper's design): per-image stem, feature maps concatenated, one trunk.

    The shared stem sees each image; its feature maps are concatenated depth-wise and pass one
    trunk whose first layer takes twice the stem's channels.
    """

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        stem, trunk = backbone.build(
            pretrained, image_channels=3, trunk_in_channels=2 * backbone.stem_channels
        )
        from vsbench_builtin.encoders import OursEncoder

        return OursEncoder(stem, trunk, backbone.feature_channels)
