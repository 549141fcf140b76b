"""The trainings each builtin method's ``fit`` does, for the run's estimate (see
``vsbench.api.PlannedTraining``). Each plan mirrors its ``fit``: the settings a network's
shared training receives, its seed and what it starts from; the methods' tests check that the
trainings ``fit`` uses are the ones planned here."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsbench.api import PlannedTraining, Profile, plan_switch_networks, with_recipe


def lsd_only(settings: Mapping[str, Any], *, profile: Profile, seed: int) -> list[PlannedTraining]:
    return [PlannedTraining("lsd", "pose", ("lsd",), seed, with_recipe(dict(settings)))]


def comb(settings: Mapping[str, Any], *, profile: Profile, seed: int) -> list[PlannedTraining]:
    return [PlannedTraining("comb", "pose", ("lsd", "ssd"), seed, with_recipe(dict(settings)))]


def implicit_switch(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    settings = dict(settings)
    weight = settings.pop("classifier_weight", 0.1)
    joint = {**with_recipe(settings), "classifier_weight": weight}
    return [PlannedTraining("joint", "joint", ("lsd", "ssd"), seed, joint)]


def vanilla_switch(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    return plan_switch_networks(settings, seed=seed, classifier=False)


def cnn_switch(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    return plan_switch_networks(settings, seed=seed, classifier=True)
