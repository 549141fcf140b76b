"""ResNet18 stem (timm) with the paper's three-block trunk."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

from vsbench.api import (
    Backbone,
    load_part,
    load_weights_file,
    widen_conv,
)

TRUNK_CHANNELS = (256, 512, 1024)


def conv_blocks(in_channels: int, widths: tuple[int, ...]) -> Any:
    """Conv 3×3 stride 1, BatchNorm, ReLU, 2×2 max pooling per width; then global average pool."""
    from torch import nn

    layers: list[nn.Module] = []
    for width in widths:
        layers += [
            nn.Conv2d(in_channels, width, 3, stride=1, padding=1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
        ]
        in_channels = width
    layers += [nn.AdaptiveAvgPool2d(1), nn.Flatten(1)]
    return nn.Sequential(*layers)


class ResNet18(Backbone):
    """ResNet18 stem (conv1..layer1, ImageNet via timm) + three conv blocks to 1024 (the paper's).

    Stem: conv1, bn1, relu, maxpool, layer1 → 64 channels at 1/4 resolution. Trunk: three
    blocks of conv 3×3 (stride 1), BatchNorm, ReLU and 2×2 max pooling, 256 → 512 → 1024
    channels (1024×7×7 at 224²), then global average pooling → 1024.
    """

    stem_channels: ClassVar[int] = 64
    feature_channels: ClassVar[int] = TRUNK_CHANNELS[-1]
    weights_source: ClassVar[str] = "timm:resnet18.a1_in1k"
    # torchvision's resnet18 checkpoint uses the same tensor names as timm's.
    hf_repos: ClassVar[list[str]] = ["timm/resnet18.a1_in1k", "timm/resnet18.tv_in1k"]
    hub_patterns: ClassVar[list[str]] = ["resnet18-*.pth"]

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
        net = timm.create_model("resnet18", pretrained=False, num_classes=0)
        stem = nn.Sequential(
            OrderedDict(
                conv1=net.conv1, bn1=net.bn1, act1=net.act1, maxpool=net.maxpool, layer1=net.layer1
            )
        )
        if path is not None:
            state = load_weights_file(path)
            load_part(stem, state, {"": ""}, path)
        stem.conv1 = widen_conv(stem.conv1, image_channels, copy_weights=path is not None)
        trunk = conv_blocks(trunk_in_channels or self.stem_channels, TRUNK_CHANNELS)
        return stem, trunk
