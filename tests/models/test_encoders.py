"""Every registered encoder builds, runs on small pairs and passes gradient to its stem; a
backbone whose parts do not give the widths it declares fails on first build, in one line."""

from __future__ import annotations

import re
import types

import pytest
import torch

from vsbench import plugins
from vsbench.errors import PluginError
from vsbench.models import factory
from vsbench.models.factory import PAPER_PARAMS_M, create_encoder, create_model, parameter_count

ENCODERS = plugins.registries().encoders.names()


def test_every_fusion_meets_every_backbone() -> None:
    assert len(ENCODERS) == 9
    for fusion in ("single", "siamese", "ours"):
        for backbone in ("vgg16", "resnet18", "googlenet"):
            assert f"{fusion}_{backbone}" in ENCODERS


@pytest.mark.parametrize("name", ENCODERS)
def test_encoder_forwards_and_gradient_reaches_stem(name: str) -> None:
    torch.manual_seed(0)
    model = create_model(name, ["pose"])
    size = 32
    current = torch.rand(2, 3, size, size)
    reference = torch.rand(2, 3, size, size)
    out = model(current, reference)
    assert set(out) == {"pose"}
    assert out["pose"].shape == (2, 6)
    assert torch.isfinite(out["pose"]).all()
    out["pose"].pow(2).sum().backward()
    stem_grads = [p.grad for p in model.encoder.stem.parameters() if p.grad is not None]
    assert stem_grads, f"{name}: no gradient reached the stem"
    assert any(g.abs().sum() > 0 for g in stem_grads)
    assert model.provenance["weights"] == "random"
    assert model.provenance["stem_frozen"] is False


def test_ours_resnet18_is_the_papers_size() -> None:
    count = parameter_count("ours_resnet18")
    assert abs(count / 10.5e6 - 1) < 0.05, count


def test_counts_near_the_paper_where_the_design_matches() -> None:
    # vgg16 single/ours and all resnet18 designs follow the paper's layers (see docs/models.md).
    for name in ("single_vgg16", "ours_vgg16", "single_resnet18", "siamese_resnet18"):
        count = parameter_count(name)
        assert abs(count / (PAPER_PARAMS_M[name] * 1e6) - 1) < 0.05, (name, count)


def test_ours_resnet18_layers_and_feature_map() -> None:
    encoder = create_encoder("ours_resnet18")
    stem = encoder.stem(torch.rand(1, 3, 224, 224))
    assert stem.shape == (1, 64, 56, 56)
    fused = torch.cat([stem, stem], dim=1)
    blocks = encoder.trunk[:-2](fused)
    assert blocks.shape == (1, 1024, 7, 7)
    assert encoder.out_features == 1024
    pose = create_model(encoder, ["pose"]).heads["pose"]
    linear = [m for m in pose.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linear] == [(1024, 4096), (4096, 6)]


def test_named_heads_share_one_encoder() -> None:
    model = create_model("ours_resnet18", {"lsd": "pose", "ssd": "pose", "mode": "classifier"})
    out = model(torch.rand(3, 3, 32, 32), torch.rand(3, 3, 32, 32))
    assert out["lsd"].shape == (3, 6) and out["ssd"].shape == (3, 6)
    assert out["mode"].shape == (3, 2)
    assert model.head_specs["mode"] == {"head": "classifier", "options": {"classes": 2}}


def test_head_options_are_recorded() -> None:
    model = create_model("ours_resnet18", {"pose": {"head": "pose", "options": {"hidden": 0}}})
    assert isinstance(model.heads["pose"], torch.nn.Linear)
    assert model.head_specs["pose"]["options"] == {"hidden": 0, "dropout": 0.0}


def test_unknown_encoder_suggests_close_names() -> None:
    from vsbench.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="did you mean ours_resnet18"):
        create_encoder("ours_resnet19")


# ---------------------------------------------------------------- the feature-shape check


def tiny_backbone(stem_out: int = 4, trunk_out: int = 16, flat: bool = True) -> type:
    """A two-layer backbone declaring stem_channels = 4 and feature_channels = 16, whose stem
    gives ``stem_out`` maps and whose trunk gives ``trunk_out`` features (flat or not)."""
    from vsbench.api import Backbone

    class Tiny(Backbone):
        """A two-layer backbone for tests."""

        stem_channels = 4
        feature_channels = 16

        def build(self, pretrained=False, *, image_channels=3, trunk_in_channels=None):
            self.resolve_weights(pretrained)
            stem = torch.nn.Sequential(
                torch.nn.Conv2d(image_channels, stem_out, 3, stride=2, padding=1), torch.nn.ReLU()
            )
            trunk = [
                torch.nn.Conv2d(trunk_in_channels or stem_out, trunk_out, 3, padding=1),
                torch.nn.AdaptiveAvgPool2d(1),
            ]
            if flat:
                trunk.append(torch.nn.Flatten())
            return stem, torch.nn.Sequential(*trunk)

    return Tiny


@pytest.fixture
def add_backbone(add_plugin):
    """Register ``cls`` as backbone ``name`` of a throwaway plugin called ``plugin``."""
    from vsbench import hookimpl

    def add(name: str, cls: type, plugin: str = "tinyplug") -> None:
        @hookimpl
        def register_backbones(register):
            register(name, cls)

        add_plugin(types.SimpleNamespace(register_backbones=register_backbones), plugin)

    return add


FUSIONS = ("single", "siamese", "ours")


@pytest.mark.parametrize("fusion", FUSIONS)
def test_a_right_backbone_passes_the_check_on_cpu_and_on_meta(add_backbone, fusion) -> None:
    add_backbone("tiny", tiny_backbone())
    model = create_model(f"{fusion}_tiny")
    assert model(torch.rand(2, 3, 32, 32), torch.rand(2, 3, 32, 32))["pose"].shape == (2, 6)
    assert parameter_count(f"{fusion}_tiny") > 0


def test_the_check_runs_on_meta_tensors_for_every_builtin_encoder(monkeypatch) -> None:
    checked: set = set()
    monkeypatch.setattr(factory, "_checked", checked)
    for name in ENCODERS:
        parameter_count(name)
    assert len(checked) == len(ENCODERS)  # each one forwarded (on meta) and passed


@pytest.mark.parametrize("fusion", FUSIONS)
@pytest.mark.parametrize("build", [create_encoder, parameter_count], ids=["cpu", "meta"])
def test_a_trunk_of_the_wrong_width_is_one_line_naming_backbone_plugin_and_shapes(
    add_backbone, fusion, build
) -> None:
    add_backbone("wide_trunk", tiny_backbone(trunk_out=12))
    with pytest.raises(PluginError) as error:
        build(f"{fusion}_wide_trunk")
    message = str(error.value)
    assert "\n" not in message
    assert re.fullmatch(
        r"backbone 'wide_trunk' \(plugin 'tinyplug'\) declares feature_channels = 16, but its "
        rf"trunk returns shape \([24], 12\) in encoder {fusion}_wide_trunk: the trunk must "
        r"return a flat \(B, feature_channels\) tensor",
        message,
    )


@pytest.mark.parametrize("build", [create_encoder, parameter_count], ids=["cpu", "meta"])
def test_a_trunk_that_is_not_flat_is_one_line(add_backbone, build) -> None:
    add_backbone("square_trunk", tiny_backbone(flat=False))
    with pytest.raises(PluginError, match=r"trunk returns shape \(2, 16, 1, 1\) in encoder ours_"):
        build("ours_square_trunk")


@pytest.mark.parametrize("fusion", FUSIONS)
@pytest.mark.parametrize("build", [create_encoder, parameter_count], ids=["cpu", "meta"])
def test_a_stem_of_the_wrong_width_is_one_line_naming_the_backbone(
    add_backbone, fusion, build
) -> None:
    add_backbone("wide_stem", tiny_backbone(stem_out=6))
    with pytest.raises(PluginError) as error:
        build(f"{fusion}_wide_stem")
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(
        "backbone 'wide_stem' (plugin 'tinyplug') declares stem_channels = 4, but its stem "
        "gives maps of shape ("
    )
    assert ", 6, 32, 32) in encoder" in message


def test_a_name_registered_again_with_another_class_is_checked_again(add_backbone) -> None:
    from vsbench import plugins

    add_backbone("tiny_again", tiny_backbone())
    create_encoder("ours_tiny_again")
    plugins.host().unregister_plugin("tinyplug")
    add_backbone("tiny_again", tiny_backbone(trunk_out=12))
    with pytest.raises(PluginError, match="declares feature_channels = 16"):
        create_encoder("ours_tiny_again")


def test_models_list_params_reports_a_wrong_backbone_in_one_line(add_backbone, capsys) -> None:
    from vsbench.cli import main

    add_backbone("wide_trunk", tiny_backbone(trunk_out=12))
    assert main(["models", "list", "*_wide_trunk", "--params"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("vsbench: error: backbone 'wide_trunk' (plugin 'tinyplug') ")
    assert captured.err.count("\n") == 1
    assert "declares feature_channels = 16, but its trunk returns shape (2, 12)" in captured.err
