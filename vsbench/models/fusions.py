"""The builtin fusion designs: where an encoder joins the current and the reference image."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vsbench.models.backbone import Backbone
from vsbench.models.fusion import Fusion


class SingleFusion(Fusion):
    """Early fusion: both images stacked as one 6-channel input to a single network.

    The first conv takes 6 channels; pretrained weights are copied into both halves and halved.
    """

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        from vsbench.models.modules import PairEncoder

        stem, trunk = backbone.build(
            pretrained, image_channels=6, trunk_in_channels=backbone.stem_channels
        )
        return PairEncoder(stem, trunk, "early", backbone.feature_channels)


class SiameseFusion(Fusion):
    """Late fusion: each image through the whole shared backbone, feature vectors concatenated."""

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        from vsbench.models.modules import PairEncoder

        stem, trunk = backbone.build(
            pretrained, image_channels=3, trunk_in_channels=backbone.stem_channels
        )
        return PairEncoder(stem, trunk, "late", 2 * backbone.feature_channels)


class OursFusion(Fusion):
    """Mid fusion (the paper's design): per-image stem, feature maps concatenated, one trunk.

    The shared stem sees each image; its feature maps are concatenated depth-wise and pass one
    trunk whose first layer takes twice the stem's channels.
    """

    def build(self, backbone: Backbone, pretrained: bool | str | Path = False) -> Any:
        from vsbench.models.modules import PairEncoder

        stem, trunk = backbone.build(
            pretrained, image_channels=3, trunk_in_channels=2 * backbone.stem_channels
        )
        return PairEncoder(stem, trunk, "mid", backbone.feature_channels)
