"""The trainings each builtin method's ``fit`` does, for the run's estimate (see
``vsbench.api.PlannedTraining``). Each plan mirrors its ``fit``: the settings a network's
shared training receives, its seed and what it starts from, with ``fit``'s own defaults; the
methods' tests check that the trainings ``fit`` uses are the ones planned here. lsd_only's
plan is ``plan_lsd_regressor`` and the switches' ``plan_switch_networks``, both from
``vsbench.api``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsbench.api import PlannedTraining, Profile, defaults_of, with_recipe


def comb(settings: Mapping[str, Any], *, profile: Profile, seed: int) -> list[PlannedTraining]:
    return [PlannedTraining("comb", "pose", ("lsd", "ssd"), seed, with_recipe(dict(settings)))]


def implicit_switch(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    from vsbench_methods.switches import ImplicitSwitch

    settings = dict(settings)
    weight = settings.pop("classifier_weight", defaults_of(ImplicitSwitch.fit)["classifier_weight"])
    joint = {**with_recipe(settings), "classifier_weight": weight}
    return [PlannedTraining("joint", "joint", ("lsd", "ssd"), seed, joint)]
