"""Freezing by prefix and by head: which parameters train, and what BatchNorm does in the
frozen parts (they keep normalizing with, and keeping, their running statistics)."""

from __future__ import annotations

import copy
import re

import pytest
import torch
from torch import nn

from vsbench.errors import UsageError
from vsbench.models.freeze import freeze, freeze_all_but, frozen_names, is_held_in_eval, unfreeze
from vsbench.models.modules import PairEncoder, PairModel


class TinyPairEncoder(PairEncoder):
    """Stem and trunk with BatchNorm, on 3×8×8 images, to 8 features."""

    def __init__(self) -> None:
        stem = nn.Sequential(nn.Conv2d(3, 4, 3, padding=1), nn.BatchNorm2d(4), nn.ReLU())
        trunk = nn.Sequential(
            nn.Conv2d(8, 8, 3, stride=2, padding=1),
            nn.BatchNorm2d(8),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(1),
            nn.Flatten(),
        )
        super().__init__(stem, trunk, 8)

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        return self.trunk(torch.cat([self.stem(current), self.stem(reference)], dim=1))


def pair_model() -> PairModel:
    torch.manual_seed(0)
    heads = {
        "lsd": nn.Sequential(nn.Linear(8, 16), nn.Dropout(0.5), nn.Linear(16, 6)),
        "ssd": nn.Sequential(nn.Linear(8, 6)),
        "mode": nn.Linear(8, 2),
    }
    return PairModel(TinyPairEncoder(), heads, [0.5] * 3, [0.25] * 3)


def images(seed: int, n: int = 6) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 3, 8, 8, generator=g), torch.rand(n, 3, 8, 8, generator=g)


def norm_stats(module: nn.Module) -> dict[str, torch.Tensor]:
    return {name: b.clone() for name, b in module.named_buffers() if "running" in name}


def trainable(model: nn.Module) -> set[str]:
    return {name for name, p in model.named_parameters() if p.requires_grad}


def test_freeze_by_prefix_stops_at_name_boundaries() -> None:
    model = nn.ModuleDict({"encoder": nn.Linear(2, 2), "encoder_extra": nn.Linear(2, 2)})
    freeze(model, prefixes=["encoder."])
    assert frozen_names(model) == ["encoder.weight", "encoder.bias"]
    freeze(model, prefixes=["encoder_extra.weight"])
    assert trainable(model) == {"encoder_extra.bias"}


def test_freeze_all_but_a_head_leaves_exactly_that_head_trainable() -> None:
    model = pair_model()
    freeze_all_but(model, heads=["lsd"])
    assert trainable(model) == {
        "heads.lsd.0.weight",
        "heads.lsd.0.bias",
        "heads.lsd.2.weight",
        "heads.lsd.2.bias",
    }
    # The next head: freeze_all_but also makes the kept part trainable again.
    freeze_all_but(model, heads=["ssd"])
    assert trainable(model) == {"heads.ssd.0.weight", "heads.ssd.0.bias"}


def test_frozen_batchnorm_keeps_and_uses_its_running_statistics_in_training_mode() -> None:
    model = pair_model()
    model.train()
    model(*images(0))  # give the running statistics values other than the defaults
    freeze(model, prefixes=["encoder"])
    stats = norm_stats(model)
    model.eval()
    expected = model(*images(1))["ssd"]
    model.train()  # as Lightning does at the start of every training epoch
    output = model(*images(1))["ssd"]
    assert all(torch.equal(b, stats[n]) for n, b in norm_stats(model).items())
    # The same as in eval mode: normalized with the running statistics, not the batch's.
    torch.testing.assert_close(output, expected)
    assert is_held_in_eval(model.encoder.trunk[1]) and not model.encoder.trunk[1].training
    assert model.heads.ssd.training  # the trainable part follows train() as usual


def test_dropout_in_a_frozen_part_is_off() -> None:
    model = pair_model()
    freeze(model, heads=["lsd"])
    model.train()
    features = torch.randn(4, 8)
    first, second = model.heads.lsd(features), model.heads.lsd(features)
    torch.testing.assert_close(first, second)
    unfreeze(model, heads=["lsd"])
    model.train()
    assert not torch.equal(model.heads.lsd(features), model.heads.lsd(features))


def test_unfreezing_releases_batchnorm_at_the_next_train_call() -> None:
    model = pair_model()
    freeze(model, prefixes=["encoder.trunk"])
    unfreeze(model, prefixes=["encoder.trunk"])
    assert not frozen_names(model)
    model.train()
    stats = norm_stats(model.encoder.trunk)
    model(*images(2))
    assert not torch.equal(model.encoder.trunk[1].running_mean, stats["1.running_mean"])
    assert not is_held_in_eval(model.encoder.trunk[1])


def test_partly_frozen_modules_keep_training_their_statistics() -> None:
    model = nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3), nn.Linear(3, 1))
    freeze(model, prefixes=["1.weight"])  # the BatchNorm's bias still trains
    model.train()
    model(torch.randn(8, 2))
    assert model[1].num_batches_tracked.item() == 1
    freeze(model, prefixes=["1.bias"])  # now all of its parameters are frozen
    model.train()
    model(torch.randn(8, 2))
    assert model[1].num_batches_tracked.item() == 1


def test_a_module_frozen_in_two_calls_holds_its_parameterless_layers_too() -> None:
    model = nn.ModuleDict(
        {"block": nn.Sequential(nn.Linear(4, 16), nn.Dropout(0.5), nn.Linear(16, 4))}
    )
    freeze(model, prefixes=["block.0"])
    freeze(model, prefixes=["block.2"])  # the block's parameters are now all frozen
    model.train()
    x = torch.randn(8, 4)
    torch.testing.assert_close(model["block"](x), model["block"](x))  # its dropout is off
    unfreeze(model, prefixes=["block.2"])
    model.train()
    assert not torch.equal(model["block"](x), model["block"](x))


def test_a_parameterless_batchnorm_is_held_when_selected() -> None:
    model = nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3, affine=False), nn.Linear(3, 1))
    freeze(model, prefixes=["1"])
    model.train()
    model(torch.randn(8, 2))
    assert model[1].num_batches_tracked.item() == 0
    assert trainable(model) == {"0.weight", "0.bias", "2.weight", "2.bias"}


def test_a_copy_keeps_the_hold_and_unfreezes_on_its_own() -> None:
    model = pair_model()
    freeze(model, prefixes=["encoder"])
    twin = copy.deepcopy(model)
    unfreeze(twin, prefixes=["encoder"])
    model.train()
    twin.train()
    model(*images(3))
    twin(*images(3))
    assert model.encoder.trunk[1].num_batches_tracked.item() == 0
    assert twin.encoder.trunk[1].num_batches_tracked.item() == 1


def test_each_head_fine_tunes_alone_after_meta_training() -> None:
    model = pair_model()
    model.train()
    model(*images(4))  # statistics as meta-training would have left them
    # Targets a head alone can reach from frozen features: mostly a constant per head.
    g = torch.Generator().manual_seed(7)
    targets = {
        "lsd": 2 + 0.1 * torch.randn(6, 6, generator=g),
        "ssd": -1 + 0.1 * torch.randn(6, 6, generator=g),
        "mode": torch.ones(6, dtype=torch.long),
    }
    losses = {
        "lsd": nn.functional.mse_loss,
        "ssd": nn.functional.mse_loss,
        "mode": nn.functional.cross_entropy,
    }
    encoder_state = copy.deepcopy(model.encoder.state_dict())
    for head in ("lsd", "ssd", "mode"):
        freeze_all_but(model, heads=[head])
        others = {n: p.clone() for n, p in model.named_parameters() if not p.requires_grad}
        optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], 1e-2)

        def loss() -> torch.Tensor:
            return losses[head](model(*images(5))[head], targets[head])  # noqa: B023

        model.eval()
        with torch.no_grad():
            before = loss().item()
        model.train()
        for _ in range(30):
            optimizer.zero_grad()
            loss().backward()
            optimizer.step()
        model.eval()
        with torch.no_grad():
            assert loss().item() < 0.7 * before, head
        for name, parameter in model.named_parameters():
            if name in others:
                assert torch.equal(parameter, others[name]), name
            else:
                assert name.startswith(f"heads.{head}."), name
    # The encoder (weights and BatchNorm statistics) came through all three unchanged.
    for name, value in model.encoder.state_dict().items():
        assert torch.equal(value, encoder_state[name]), name


def test_freeze_stem_still_holds_its_stem() -> None:
    model = pair_model()
    model.encoder.freeze_stem()
    freeze_all_but(model, heads=["ssd"])
    unfreeze(model, prefixes=["encoder", "heads"])
    # Everything trains again, but freeze_stem's decision stands: its stem stays in eval mode
    # (and keeps its statistics), the trunk goes back to training mode.
    assert not frozen_names(model)
    assert model.encoder.stem_frozen
    model.train()
    stem_stats = norm_stats(model.encoder.stem)
    model(*images(6))
    assert not model.encoder.stem.training and model.encoder.trunk.training
    assert all(torch.equal(b, stem_stats[n]) for n, b in norm_stats(model.encoder.stem).items())
    assert model.encoder.trunk[1].num_batches_tracked.item() == 1


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda m: freeze(m, heads=["lds"]), "unknown head 'lds'; did you mean lsd?"),
        (lambda m: freeze(m, prefixes=["encodr."]), "prefix 'encodr' selects no parameter"),
        (lambda m: freeze(m, prefixes=["encoder.stem.9"]), "prefix 'encoder.stem.9' selects"),
        (lambda m: freeze_all_but(m), "give prefixes or heads"),
        (lambda m: unfreeze(m, prefixes="encoder"), "lists of names, not a single string"),
        (lambda m: freeze(m.encoder, heads=["lsd"]), "TinyPairEncoder has no 'heads' ModuleDict"),
    ],
)
def test_bad_selections_are_one_line_usage_errors(call: object, message: str) -> None:
    model = pair_model()
    with pytest.raises(UsageError, match=re.escape(message)) as caught:
        call(model)  # type: ignore[operator]
    assert "\n" not in str(caught.value)
    assert not frozen_names(model)  # nothing was half done
