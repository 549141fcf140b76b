"""What the plugin tests share: a private VSBENCH_HOME and tiny throwaway backbones, so that
a method's recipe trains in seconds."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from types import ModuleType

import pytest

from vsbench.hookspecs import hookimpl
from vsbench.models.backbone import Backbone


class TinyBackbone(Backbone):
    """Two small conv layers: a stand-in for ResNet18; ``batchnorm`` adds a BatchNorm to the
    stem (which MAML and freezing must handle)."""

    stem_channels = 4
    feature_channels = 8
    batchnorm = False

    def build(self, pretrained=False, *, image_channels=3, trunk_in_channels=None):  # noqa: ANN001
        from torch import nn

        self.resolve_weights(False)
        norm = [nn.BatchNorm2d(4)] if self.batchnorm else []
        stem = nn.Sequential(nn.Conv2d(image_channels, 4, 3, stride=2, padding=1), *norm, nn.ReLU())
        trunk = nn.Sequential(
            nn.Conv2d(trunk_in_channels or 4, 8, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(1),
            nn.Flatten(),
        )
        return stem, trunk


class TinyBatchNormBackbone(TinyBackbone):
    batchnorm = True


@contextlib.contextmanager
def _registered(name: str, batchnorm: bool) -> Iterator[str]:
    from vsbench import plugins

    module = ModuleType(f"vsbench_{name}_backbone_test")

    @hookimpl
    def register_backbones(register):  # noqa: ANN001, ANN202
        register(name, TinyBatchNormBackbone if batchnorm else TinyBackbone)

    module.register_backbones = register_backbones  # type: ignore[attr-defined]
    plugins.host().register_plugin(module, f"{name}_backbone_test")
    try:
        yield f"ours_{name}"
    finally:
        plugins.host().unregister_plugin(f"{name}_backbone_test")


@pytest.fixture(scope="session")
def register_tiny_backbone() -> Callable[..., AbstractContextManager[str]]:
    """``with register_tiny_backbone(name, batchnorm=False) as encoder:`` registers backbone
    ``name`` for the block; ``encoder`` is ``ours_<name>``."""
    return lambda name, batchnorm=False: _registered(name, batchnorm)


@pytest.fixture(scope="session")
def home(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One private VSBENCH_HOME for the session (combined datasets go to its cache)."""
    folder = tmp_path_factory.mktemp("home")
    # A session fixture cannot take the function-scoped monkeypatch; this one undoes the
    # change when the session ends.
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("VSBENCH_HOME", str(folder))
        yield folder
