"""Builtin plugin: ImageNet backbones (vgg16, resnet18 from timm; googlenet from torchvision)."""
