"""Builtin plugin: ImageNet backbones (vgg16, resnet18 from timm; googlenet from torchvision)."""

from __future__ import annotations

from vsbench.api import Register, hookimpl


@hookimpl
def register_backbones(register: Register) -> None:
    from vsbench_backbones.googlenet import GoogLeNet
    from vsbench_backbones.resnet import ResNet18
    from vsbench_backbones.vgg import Vgg16

    register("resnet18", ResNet18)
    register("vgg16", Vgg16)
    register("googlenet", GoogLeNet)
