"""The randomization config that every scene takes."""

from __future__ import annotations

import pytest

from vsbench.errors import UsageError
from vsbench.scenes import Randomization


def test_randomization_switches_alone() -> None:
    assert Randomization.parse(None) == Randomization()
    no_texture = Randomization.parse("no_texture")
    assert (no_texture.texture, no_texture.distractors, no_texture.lighting) == (
        False,
        True,
        True,
    )
    only_lights = Randomization.parse("none,lighting")
    assert (only_lights.texture, only_lights.distractors, only_lights.lighting) == (
        False,
        False,
        True,
    )
    jitter = Randomization.parse("fovy_jitter=3,shadows")
    assert jitter.fovy_jitter == 3.0 and jitter.shadows
    assert Randomization.parse({"distractors": False}) == Randomization(distractors=False)
    assert not Randomization().shadows


@pytest.mark.parametrize("spec", ["textures", "no_light", {"colour": True}])
def test_unknown_randomization_factor_is_a_usage_error(spec: object) -> None:
    with pytest.raises(UsageError, match="unknown randomization factor") as info:
        Randomization.parse(spec)  # type: ignore[arg-type]
    assert "allowed: all, none, texture, distractors, lighting" in str(info.value)


def test_goal_and_noise_are_factors_that_all_and_none_switch() -> None:
    fixed_goal = Randomization.parse("no_goal")
    assert not fixed_goal.goal and fixed_goal.noise and fixed_goal.texture
    nothing = Randomization.none()
    assert not any([nothing.goal, nothing.noise, nothing.texture, nothing.lighting])
    assert Randomization.parse("none,noise") == Randomization(**{**vars(nothing), "noise": True})
    everything = Randomization.parse("none,all")
    assert everything.goal and everything.noise and not everything.shadows
