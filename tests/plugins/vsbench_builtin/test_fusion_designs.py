"""Where each builtin fusion design joins the current and the reference image, and the heads."""

from __future__ import annotations

import pytest
import torch

from vsbench.models.factory import create_encoder, create_model

SIZE = 32


def pair(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    return tuple(torch.rand(2, 3, SIZE, SIZE, generator=generator) for _ in range(2))  # type: ignore[return-value]


def inputs_of(module: torch.nn.Module, run) -> list[tuple[int, ...]]:
    """The shapes of the first positional input of ``module`` during ``run()``."""
    shapes: list[tuple[int, ...]] = []
    handle = module.register_forward_pre_hook(lambda _, args: shapes.append(tuple(args[0].shape)))
    try:
        run()
    finally:
        handle.remove()
    return shapes


@pytest.mark.parametrize(
    ("design", "stem_input", "trunk_channels"),
    [
        ("single", (2, 6, SIZE, SIZE), 64),
        ("siamese", (4, 3, SIZE, SIZE), 64),
        ("ours", (4, 3, SIZE, SIZE), 128),
    ],
)
def test_where_the_images_meet(design: str, stem_input: tuple, trunk_channels: int) -> None:
    encoder = create_encoder(f"{design}_resnet18").eval()
    current, reference = pair()
    with torch.no_grad():
        stems = inputs_of(encoder.stem, lambda: encoder(current, reference))
        trunks = inputs_of(encoder.trunk, lambda: encoder(current, reference))
    assert stems == [stem_input]  # one stem call: stacked channels, or both images as one batch
    assert len(trunks) == 1 and trunks[0][1] == trunk_channels


def test_siamese_features_swap_halves_with_the_images() -> None:
    encoder = create_encoder("siamese_resnet18").eval()
    current, reference = pair(1)
    with torch.no_grad():
        forward, backward = encoder(current, reference), encoder(reference, current)
    half = encoder.out_features // 2
    torch.testing.assert_close(forward[:, :half], backward[:, half:])
    torch.testing.assert_close(forward[:, half:], backward[:, :half])


@pytest.mark.parametrize("design", ["single", "ours"])
def test_early_and_mid_fusion_see_the_order_of_the_pair(design: str) -> None:
    encoder = create_encoder(f"{design}_resnet18").eval()
    current, reference = pair(2)
    with torch.no_grad():
        assert not torch.allclose(encoder(current, reference), encoder(reference, current))


def test_heads_give_a_pose_and_class_logits() -> None:
    heads = {
        "pose": "pose",
        "small": {"head": "pose", "options": {"hidden": 0}},
        "mode": {"head": "classifier", "options": {"classes": 3}},
    }
    model = create_model("ours_resnet18", heads).eval()
    with torch.no_grad():
        out = model(*pair())
    assert {name: tuple(value.shape) for name, value in out.items()} == {
        "pose": (2, 6),
        "small": (2, 6),
        "mode": (2, 3),
    }
    assert isinstance(model.heads["small"], torch.nn.Linear)  # hidden 0: one layer
