"""VGG16 (timm) split after pool4."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

from vsbench.api import (
    Backbone,
    load_part,
    load_weights_file,
    widen_conv,
)

STEM_END = 24  # features[0:24] = conv1_1 .. pool4; features[24:] = conv5_1 .. pool5


class Vgg16(Backbone):
    """VGG16 (ImageNet via timm): stem conv1_1..pool4, trunk conv5 block + fc6 → 4096.

    Stem: the first four conv blocks → 512 channels at 1/16 resolution. Trunk: the conv5
    block, pool5, average pooling to 7×7 (a no-op at 224²) and fc6 (25088 → 4096, ReLU,
    dropout 0.5). The pose head's default 4096 → 4096 → 6 then plays fc7 and a new fc8.
    """

    stem_channels: ClassVar[int] = 512
    feature_channels: ClassVar[int] = 4096
    weights_source: ClassVar[str] = "timm:vgg16.tv_in1k"
    hf_repos: ClassVar[list[str]] = ["timm/vgg16.tv_in1k"]
    hub_patterns: ClassVar[list[str]] = ["vgg16-*.pth"]

    def build(
        self,
        pretrained: bool | str | Path = False,
        *,
        image_channels: int = 3,
        trunk_in_channels: int | None = None,
    ) -> tuple[Any, Any]:
        from collections import OrderedDict

        import timm
        from torch import nn

        path = self.resolve_weights(pretrained)
        features = timm.create_model("vgg16", pretrained=False, num_classes=0).features
        stem = nn.Sequential(OrderedDict((str(i), features[i]) for i in range(STEM_END)))
        trunk_layers = OrderedDict((str(i), features[i]) for i in range(STEM_END, len(features)))
        trunk_layers["pool"] = nn.AdaptiveAvgPool2d(7)
        trunk_layers["flatten"] = nn.Flatten(1)
        trunk_layers["fc6"] = nn.Linear(512 * 7 * 7, self.feature_channels)
        trunk_layers["relu6"] = nn.ReLU(inplace=True)
        trunk_layers["drop6"] = nn.Dropout(0.5)
        trunk = nn.Sequential(trunk_layers)
        if path is not None:
            state = load_weights_file(path)
            load_part(stem, state, {"features.": ""}, path)
            # timm stores fc6 as a 7×7 conv (pre_logits.fc1), torchvision as classifier.0.
            fc6 = {"features.": "", "pre_logits.fc1.": "fc6.", "classifier.0.": "fc6."}
            load_part(trunk, state, fc6, path)
        copy = path is not None
        stem[0] = widen_conv(stem[0], image_channels, copy_weights=copy)
        first = str(STEM_END)
        trunk_in = trunk_in_channels or self.stem_channels
        setattr(trunk, first, widen_conv(getattr(trunk, first), trunk_in, copy_weights=copy))
        return stem, trunk
