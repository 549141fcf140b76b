"""Training profiles keep the paper's schedule at the paper's scale."""

from __future__ import annotations

import pytest

from vsbench.errors import UsageError
from vsbench.training.profiles import PROFILES, get_profile


def test_paper_profile_is_the_papers_schedule() -> None:
    paper = get_profile("paper")
    assert (paper.epochs, paper.finetune_epochs) == (50, 20)
    assert (paper.lr, paper.finetune_lr, paper.weight_decay) == (1e-4, 1e-5, 4e-5)
    assert paper.pretrained and not paper.allow_random_init


def test_every_profile_scales_the_same_recipe() -> None:
    assert set(PROFILES) == {"smoke", "quick", "paper"}
    for profile in PROFILES.values():
        assert profile.finetune_lr < profile.lr
        assert profile.loss == "mse"


def test_overrides_and_unknown_names() -> None:
    quick = get_profile("quick").with_overrides(epochs=2, lr=None)
    assert quick.epochs == 2 and quick.lr == get_profile("quick").lr
    with pytest.raises(UsageError, match="allowed: smoke, quick, paper"):
        get_profile("tiny")
