"""GoogLeNet (torchvision) split after the second max pooling."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

from vsbench.api import (
    Backbone,
    load_part,
    load_weights_file,
    widen_conv,
)

STEM = ("conv1", "maxpool1", "conv2", "conv3", "maxpool2")
TRUNK = (
    "inception3a",
    "inception3b",
    "maxpool3",
    "inception4a",
    "inception4b",
    "inception4c",
    "inception4d",
    "inception4e",
    "maxpool4",
    "inception5a",
    "inception5b",
)


class GoogLeNet(Backbone):
    """GoogLeNet (ImageNet via torchvision): stem conv1..maxpool2, trunk inception3a..5b → 1024.

    Stem: conv1, maxpool1, conv2, conv3, maxpool2 → 192 channels at 1/8 resolution. Trunk:
    the nine inception modules and their poolings, then global average pooling → 1024. No
    auxiliary classifiers; inputs use this project's normalization (no ``transform_input``).
    """

    stem_channels: ClassVar[int] = 192
    feature_channels: ClassVar[int] = 1024
    weights_source: ClassVar[str] = "torchvision:GoogLeNet_Weights.IMAGENET1K_V1"
    hub_patterns: ClassVar[list[str]] = ["googlenet-*.pth"]

    def build(
        self,
        pretrained: bool | str | Path = False,
        *,
        image_channels: int = 3,
        trunk_in_channels: int | None = None,
    ) -> tuple[Any, Any]:
        from collections import OrderedDict

        from torch import nn
        from torchvision.models import googlenet

        path = self.resolve_weights(pretrained)
        net = googlenet(weights=None, aux_logits=False, init_weights=True, transform_input=False)
        stem = nn.Sequential(OrderedDict((name, getattr(net, name)) for name in STEM))
        layers = OrderedDict((name, getattr(net, name)) for name in TRUNK)
        layers["avgpool"] = nn.AdaptiveAvgPool2d(1)
        layers["flatten"] = nn.Flatten(1)
        trunk = nn.Sequential(layers)
        if path is not None:
            state = load_weights_file(path)
            load_part(stem, state, {"": ""}, path)
            load_part(trunk, state, {"": ""}, path)
        copy = path is not None
        stem.conv1.conv = widen_conv(stem.conv1.conv, image_channels, copy_weights=copy)
        trunk_in = trunk_in_channels or self.stem_channels
        first = trunk.inception3a
        # Every branch of the first inception module reads the stem output.
        first.branch1.conv = widen_conv(first.branch1.conv, trunk_in, copy)
        first.branch2[0].conv = widen_conv(first.branch2[0].conv, trunk_in, copy)
        first.branch3[0].conv = widen_conv(first.branch3[0].conv, trunk_in, copy)
        first.branch4[1].conv = widen_conv(first.branch4[1].conv, trunk_in, copy)
        return stem, trunk
