"""What ``meta_switch``'s ``fit`` trains, for the run's estimate (``vsbench.api.PlannedTraining``):
with ``warm_start_epochs``, the LSD regressor it starts from (shared, as lsd_only trains it
with those epochs), then its own meta-training over the LSD, SSD and classifier tasks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsbench.api import PlannedTraining, Profile

# The fit's own settings, which are not fields of the training schedule.
META_SETTINGS = (
    "meta_steps",
    "alpha",
    "inner_steps",
    "first_order",
    "initial_s",
    "head_epochs",
    "head_lr",
    "swap_fraction",
    "zero_fraction",
    "max_train_pairs",
    "precision",
    "warm_start_epochs",
)


def meta_switch(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    settings = dict(settings)
    schedule = {k: v for k, v in settings.items() if k not in META_SETTINGS}
    planned = []
    warm = settings.get("warm_start_epochs")
    if warm:
        regressor = {
            "loss": schedule.get("loss", profile.training.loss),
            "swap_fraction": settings.get("swap_fraction", 0.4),
            "zero_fraction": settings.get("zero_fraction", 0.1),
            "epochs": warm,
        }
        planned.append(PlannedTraining("warm_start", "pose", ("lsd",), seed, regressor))
    planned.append(
        PlannedTraining(
            "meta", "maml", ("lsd", "ssd"), seed, settings, "warm_start" if warm else None
        )
    )
    return planned
