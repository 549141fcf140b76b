"""Every registered encoder builds, runs on small pairs and passes gradient to its stem."""

from __future__ import annotations

import pytest
import torch

from vsbench import plugins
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
