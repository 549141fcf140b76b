"""What ``meta_switch``'s ``fit`` trains, for the run's estimate (``vsbench.api.PlannedTraining``):
with ``warm_start_epochs``, the LSD regressor it starts from (shared, as lsd_only trains it
with those epochs), then its own meta-training over the LSD, SSD and classifier tasks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsbench.api import PlannedTraining, Profile, defaults_of


def meta_switch(
    settings: Mapping[str, Any], *, profile: Profile, seed: int
) -> list[PlannedTraining]:
    from vsbench_maml.method import MetaSwitch

    settings = dict(settings)
    # fit's own settings, with their defaults; the rest are fields of the training schedule.
    own = {k: v for k, v in defaults_of(MetaSwitch.fit).items() if k not in ("encoder", "seed")}
    chosen = {**own, **{k: v for k, v in settings.items() if k in own}}
    planned = []
    warm = chosen["warm_start_epochs"]
    if warm:
        regressor = {
            "loss": settings.get("loss", profile.training.loss),
            "swap_fraction": chosen["swap_fraction"],
            "zero_fraction": chosen["zero_fraction"],
            "epochs": warm,
        }
        planned.append(PlannedTraining("warm_start", "pose", ("lsd",), seed, regressor))
    planned.append(
        PlannedTraining(
            "meta", "maml", ("lsd", "ssd"), seed, settings, "warm_start" if warm else None
        )
    )
    return planned
