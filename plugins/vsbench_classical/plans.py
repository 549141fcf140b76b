"""What ``cnn_dvs``'s ``fit`` trains, for the run's estimate (``vsbench.api.PlannedTraining``):
its far expert, the LSD regressor as lsd_only trains it (one shared training); dvs and
pbvs_features train nothing."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsbench.api import PlannedTraining, Profile, with_recipe


def cnn_dvs(settings: Mapping[str, Any], *, profile: Profile, seed: int) -> list[PlannedTraining]:
    return [PlannedTraining("lsd", "pose", ("lsd",), seed, with_recipe(dict(settings)))]


def trains_nothing(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    return []
