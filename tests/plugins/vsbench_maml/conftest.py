"""A tiny backbone and tiny LSD / SSD datasets, so that meta_switch fits in seconds."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

from vsbench.hookspecs import hookimpl
from vsbench.models.backbone import Backbone

SIZE = 32


class TinyBackbone(Backbone):
    """Two small conv layers (with BatchNorm, which MAML and freezing must handle)."""

    stem_channels = 4
    feature_channels = 8

    def build(self, pretrained=False, *, image_channels=3, trunk_in_channels=None):  # noqa: ANN001
        from torch import nn

        self.resolve_weights(False)
        stem = nn.Sequential(
            nn.Conv2d(image_channels, 4, 3, stride=2, padding=1), nn.BatchNorm2d(4), nn.ReLU()
        )
        trunk = nn.Sequential(
            nn.Conv2d(trunk_in_channels or 4, 8, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(1),
            nn.Flatten(),
        )
        return stem, trunk


def _plugin() -> ModuleType:
    module = ModuleType("vsbench_maml_tiny_backbone_test")

    @hookimpl
    def register_backbones(register):  # noqa: ANN001, ANN202
        register("mamltiny", TinyBackbone)

    module.register_backbones = register_backbones  # type: ignore[attr-defined]
    return module


# Per module, so the throwaway backbone is gone before tests elsewhere list the registries.
@pytest.fixture(scope="module", autouse=True)
def tiny_backbone() -> Iterator[str]:
    from vsbench import plugins

    plugins.host().register_plugin(_plugin(), "maml_tiny_backbone_test")
    yield "ours_mamltiny"
    plugins.host().unregister_plugin("maml_tiny_backbone_test")


@pytest.fixture(scope="session")
def home(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    folder = tmp_path_factory.mktemp("home")
    previous = os.environ.get("VSBENCH_HOME")
    os.environ["VSBENCH_HOME"] = str(folder)
    yield folder
    if previous is None:
        os.environ.pop("VSBENCH_HOME", None)
    else:
        os.environ["VSBENCH_HOME"] = previous


@pytest.fixture(scope="session")
def data(home: Path) -> dict[str, Path]:
    from vsbench.data.generate import generate_dataset, make_spec

    return {
        "lsd": generate_dataset(make_spec(preset="lsd", n=16, size=SIZE, seed=0), progress=False),
        "ssd": generate_dataset(make_spec(preset="ssd", n=16, size=SIZE, seed=1), progress=False),
    }
