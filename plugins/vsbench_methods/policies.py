"""The run-time policies of the learned methods: one network, a switch, or a joint network."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from vsbench.api import (
    MODE_LSD,
    MODE_SSD,
    NO_MODE,
    Estimate,
    Network,
    NetworkPolicy,
    Observation,
)


class SinglePolicy(NetworkPolicy):
    """One pose network in charge throughout (lsd_only, comb); no modes."""

    def estimate(self, observation: Observation) -> Estimate:
        name = next(iter(self.networks))
        return Estimate(self.pose(name, observation), np.full(len(observation.episodes), NO_MODE))


class SwitchPolicy(NetworkPolicy):
    """Networks ``lsd`` and ``ssd``; ``decide(observation)`` says per active episode whether
    the SSD one is in charge. With ``latch`` an episode that switched to SSD stays there."""

    def __init__(
        self,
        networks: dict[str, Network],
        decide: Callable[[Observation], np.ndarray],
        latch: bool,
        calibrate_bias: bool = False,
        symmetric: bool = False,
        auxiliary: dict[str, Network] | None = None,
        **described: Any,
    ) -> None:
        super().__init__(
            networks, calibrate_bias, symmetric, auxiliary=auxiliary, latch=latch, **described
        )
        self.decide = decide
        self.latch = latch
        self.switched = np.zeros(0, dtype=bool)

    def start(self, references: np.ndarray) -> None:
        super().start(references)
        self.switched = np.zeros(len(references), dtype=bool)

    def estimate(self, observation: Observation) -> Estimate:
        use_ssd = np.asarray(self.decide(observation), dtype=bool)
        if self.latch:
            use_ssd = use_ssd | self.switched[observation.episodes]
            self.switched[observation.episodes] = use_ssd
        pose = self.blend(observation, {"lsd": ~use_ssd, "ssd": use_ssd})
        return Estimate(pose, np.where(use_ssd, MODE_SSD, MODE_LSD))


class ImplicitPolicy(NetworkPolicy):
    """One network ``joint`` with a pose head and a domain head: the pose head acts, the
    domain head's answer is only reported as the mode."""

    def estimate(self, observation: Observation) -> Estimate:
        out = self.outputs("joint", observation)
        return Estimate(out["pose"], out["mode"].argmax(axis=1))
