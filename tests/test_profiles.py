"""The one profile registry: the paper's schedule at the paper's scale, overrides, names."""

from __future__ import annotations

from dataclasses import replace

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
    for name, profile in PROFILES.items():
        assert profile.name == name  # the registry key is the name results are filed under
        assert profile.training.finetune_lr < profile.training.lr
        assert set(profile.pairs) == {"train", "val", "test"}


def test_identity_changes_with_everything_a_result_depends_on() -> None:
    quick = get_profile("quick")
    identity = quick.identity()
    assert identity == get_profile("quick").identity()  # the same profile, the same identity
    changed = [
        replace(quick, steps=101),
        replace(quick, image_size=32),
        replace(quick, pairs={**quick.pairs, "train": 1}),
        replace(quick, training=quick.training.with_overrides(lr=5e-4)),
        replace(quick, training=quick.training.with_overrides(loss="auto")),
    ]
    for profile in changed:
        assert profile.identity() != identity


def test_unknown_profile_is_one_line_naming_every_allowed_one() -> None:
    with pytest.raises(UsageError) as caught:
        get_profile("tiny")
    assert str(caught.value) == "unknown profile 'tiny' (allowed: smoke, quick, paper)"
    with pytest.raises(UsageError) as caught:
        get_profile("quik")
    assert str(caught.value) == (
        "unknown profile 'quik'; did you mean quick? (allowed: smoke, quick, paper)"
    )


def test_an_unknown_override_is_refused_by_name_with_the_known_fields() -> None:
    schedule = get_profile("quick").training
    with pytest.raises(UsageError) as caught:
        schedule.with_overrides(epochs=3, learning_rate=1e-3)
    message = str(caught.value)
    assert message.startswith("unknown training setting 'learning_rate' (allowed: epochs, ")
    for field in ("finetune_epochs", "batch_size", "lr", "loss", "pretrained", "num_workers"):
        assert field in message
    with pytest.raises(UsageError, match=r"unknown training setting 'epoch'; did you mean epochs"):
        schedule.with_overrides(epoch=3)


def test_overrides_apply_and_none_never_overrides() -> None:
    for profile in PROFILES.values():
        schedule = profile.training
        # Every field set to None (what an unset command-line option passes) is a no-op.
        assert schedule.with_overrides(**dict.fromkeys(schedule.to_dict())) == schedule
    quick = get_profile("quick").training
    changed = quick.with_overrides(epochs=7, lr=None, batch_size=4, pretrained=False)
    assert (changed.epochs, changed.batch_size, changed.pretrained) == (7, 4, False)
    assert changed.lr == quick.lr and changed.finetune_lr == quick.finetune_lr
    # False and 0 are values, not "unset".
    assert quick.with_overrides(pretrained=False).pretrained is False
    assert get_profile("paper").training.with_overrides(finetune_epochs=0).finetune_epochs == 0
    # A copy: the registry's profile is untouched.
    assert get_profile("quick").training == quick and changed != quick


def test_help_text_lists_every_profile() -> None:
    assert profile_help() == "smoke, quick (default) or paper"
