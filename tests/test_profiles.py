"""The one profile registry: the paper's schedule at the paper's scale, overrides, names."""

from __future__ import annotations

import pytest

from vsbench.errors import UsageError
from vsbench.profiles import PROFILES, get_profile, profile_help


def test_paper_profile_is_the_papers_schedule() -> None:
    paper = get_profile("paper")
    schedule = paper.training
    assert (schedule.epochs, schedule.finetune_epochs) == (50, 20)
    assert (schedule.lr, schedule.finetune_lr, schedule.weight_decay) == (1e-4, 1e-5, 4e-5)
    assert schedule.pretrained and not schedule.allow_random_init
    assert (paper.image_size, paper.episodes, paper.steps) == (224, 100, 200)


def test_every_profile_scales_the_same_recipe() -> None:
    assert set(PROFILES) == {"smoke", "quick", "paper"}
    for profile in PROFILES.values():
        assert profile.training.finetune_lr < profile.training.lr
        assert profile.training.loss == "mse"
        assert set(profile.pairs) == {"train", "val", "test"}


def test_identity_holds_sizes_schedule_and_servo_lengths() -> None:
    identity = get_profile("quick").identity()
    assert identity["image_size"] == 64 and identity["steps"] == 100
    assert identity["training"]["epochs"] == get_profile("quick").training.epochs


def test_overrides_and_unknown_names() -> None:
    quick = get_profile("quick").training.with_overrides(epochs=7, lr=None)
    assert quick.epochs == 7 and quick.lr == get_profile("quick").training.lr
    with pytest.raises(UsageError, match=r"unknown training setting 'epoch'; did you mean epochs"):
        get_profile("quick").training.with_overrides(epoch=3)
    with pytest.raises(UsageError, match=r"unknown profile 'quik'; did you mean quick\?"):
        get_profile("quik")
    with pytest.raises(UsageError, match="allowed: smoke, quick, paper"):
        get_profile("tiny")


def test_help_text_lists_every_profile() -> None:
    assert profile_help() == "smoke, quick (default) or paper"
