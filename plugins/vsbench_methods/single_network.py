"""Methods with one pose network in charge throughout: ``lsd_only`` and ``comb``.

Both are ``SingleNetworkMethod``; a variant says which training sets the network sees
(LSD alone, or LSD and SSD joined) and the name of its run folder in the artifact.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.api import (
    DEFAULT_ENCODER,
    POSE_RECIPES,
    Method,
    Profile,
    combined,
    with_recipe,
)

if TYPE_CHECKING:
    from vsbench_methods.policies import SinglePolicy


class SingleNetworkMethod(Method):
    """One CNN trained on the training sets in ``datasets`` (joined when there are two); its
    estimates drive the servo with no switch. Variants set ``name``, ``datasets`` and
    ``network`` (the run folder in the artifact)."""

    network = ""
    recipes = POSE_RECIPES

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile,
        encoder: str = DEFAULT_ENCODER,
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        self.require_data(data)
        out = Path(out)
        pairs = data["lsd"] if self.datasets == ("lsd",) else combined(data["lsd"], data["ssd"])
        from vsbench.api import shared_pose_training

        network = out / self.network
        shared_pose_training(encoder, pairs, network, profile, seed, **with_recipe(settings))
        return self.write_artifact(out, {"encoder": encoder, "networks": [self.network]})

    def policy(
        self,
        artifact: Path | None,
        *,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "auto",
        fast: bool = True,
    ) -> SinglePolicy:
        """``calibrate_bias``: subtract the network's answer on (I*, I*) in each episode;
        ``symmetric``: average the estimate on (I, I*) with the inverse of that on (I*, I);
        ``precision``: ``32-true``, ``bf16-mixed`` or ``auto`` (bf16 where the CPU has a native
        bf16 path, else fp32); ``fast``: the optimized inference path (reference encoded once
        an episode, both orders in one batch, bf16 weights); False runs full forwards."""
        from vsbench.api import load_networks
        from vsbench_methods.policies import SinglePolicy

        self.read_artifact(artifact)
        nets = load_networks(Path(artifact), [self.network], precision, fast)
        nets[self.network].require("pose", "pose regressor")
        return SinglePolicy(nets, calibrate_bias, symmetric)


class LsdOnly(SingleNetworkMethod):
    """One CNN trained on LSD pairs (the paper's "LSD only")."""

    name, datasets, network = "lsd_only", ("lsd",), "lsd"


class Comb(SingleNetworkMethod):
    """One CNN trained on LSD and SSD pairs together (the paper's "Comb")."""

    name, datasets, network = "comb", ("lsd", "ssd"), "comb"
