"""Each builtin backbone's parts match what it declares."""

from __future__ import annotations

import pytest
import torch

from vsbench import plugins
from vsbench.models.backbone import Backbone

# stem resolution divisor per backbone
STRIDES = {"resnet18": 4, "vgg16": 16, "googlenet": 8}


@pytest.mark.parametrize("name", sorted(STRIDES))
def test_stem_and_trunk_match_the_declared_channels(name: str) -> None:
    cls = plugins.get("backbone", name).obj
    assert issubclass(cls, Backbone) and cls.weights_source
    backbone = cls()
    with torch.no_grad():
        stem, trunk = backbone.build(False)
        stem.eval()
        trunk.eval()
        features = stem(torch.rand(1, 3, 64, 64))
        assert features.shape == (1, cls.stem_channels, 64 // STRIDES[name], 64 // STRIDES[name])
        assert trunk(features).shape == (1, cls.feature_channels)
        wide_stem, wide_trunk = backbone.build(
            False, image_channels=6, trunk_in_channels=2 * cls.stem_channels
        )
        wide_trunk.eval()
        doubled = wide_stem.eval()(torch.rand(1, 6, 64, 64))
        assert doubled.shape[1] == cls.stem_channels
        assert wide_trunk(torch.cat([doubled, doubled], 1)).shape == (1, cls.feature_channels)
    assert backbone.weights == "random"


def test_backbones_are_imported_lazily() -> None:
    import subprocess
    import sys

    code = (
        "import sys; from vsbench import plugins; plugins.registries();"
        "print('torch' in sys.modules, 'timm' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.split() == ["False", "False"], done.stderr
