"""Run-time parts shared by the learned methods: a loaded network and the CNN policy base."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vsbench.api import (
    Estimate,
    Observation,
    Policy,
    UsageError,
    images_to_input,
    inverse_label,
    load_checkpoint,
    resolve_precision,
)


class Network:
    """A trained model loaded from a run folder, run on uint8 image batches.

    ``outputs(current, reference)`` returns every head's output as float64 numpy arrays.
    """

    def __init__(self, run: Path, precision: str = "32-true") -> None:
        import torch

        self.run = Path(run)
        if not (self.run / "best.json").is_file():
            raise UsageError(f"checkpoint {self.run} holds no trained model (no best.json)")
        self.model, self.meta = load_checkpoint(self.run)
        self.model = self.model.to(memory_format=torch.channels_last).eval()
        self.precision = resolve_precision(precision, "cpu")
        self.image_size = self.meta.get("image_size")
        self.heads = set(self.meta["heads"])

    def require(self, head: str, role: str) -> None:
        if head not in self.heads:
            raise UsageError(
                f"checkpoint {self.run} has heads {sorted(self.heads)}; the {role} needs '{head}'"
            )

    def outputs(self, current: np.ndarray, reference: np.ndarray) -> dict[str, np.ndarray]:
        import contextlib

        import torch

        cast = (
            torch.autocast("cpu", dtype=torch.bfloat16)
            if self.precision == "bf16-mixed"
            else contextlib.nullcontext()
        )
        with torch.inference_mode(), cast:
            result = self.model(
                images_to_input(torch.from_numpy(np.ascontiguousarray(current))),
                images_to_input(torch.from_numpy(np.ascontiguousarray(reference))),
            )
        return {name: value.float().numpy().astype(np.float64) for name, value in result.items()}


class CnnPolicy(Policy):
    """A policy over named networks, with two optional corrections of their pose estimates.

    ``calibrate_bias``: each network's prediction on the pair (I*, I*) of an episode (the goal
    itself, whose true pose is zero) is subtracted from its predictions in that episode.
    ``symmetric``: each estimate is the mean of the network's answer on (I, I*) and the
    inverse of its answer on (I*, I) (two forwards a step); meant for networks trained with
    swapped pairs (``swap_fraction``), it halves the part of the error that does not flip with
    the pair's order.
    """

    def __init__(
        self,
        networks: dict[str, Network],
        calibrate_bias: bool = False,
        symmetric: bool = False,
        **described: Any,
    ) -> None:
        sizes = {net.image_size for net in networks.values()}
        if len(sizes) > 1:
            raise UsageError(f"the method's networks were trained at different sizes {sizes}")
        self.networks = networks
        self.image_size = sizes.pop() if sizes else None
        self.calibrate_bias = bool(calibrate_bias)
        self.symmetric = bool(symmetric)
        self.bias: dict[str, np.ndarray] = {}
        self._described = described

    def start(self, references: np.ndarray) -> None:
        self.bias = {}
        if self.calibrate_bias:
            for name, net in self.networks.items():
                if "pose" in net.heads:
                    self.bias[name] = net.outputs(references, references)["pose"]

    def outputs(self, name: str, observation: Observation, rows: np.ndarray) -> dict[str, Any]:
        """Every head of network ``name`` on the active episodes at ``rows``, the pose head
        corrected as the policy's settings say."""
        net = self.networks[name]
        current, reference = observation.current[rows], observation.reference[rows]
        result = net.outputs(current, reference)
        if "pose" not in result:
            return result
        bias = self.bias.get(name)
        bias = 0.0 if bias is None else bias[observation.episodes[rows]]
        pose = result["pose"] - bias
        if self.symmetric:
            swapped = net.outputs(reference, current)["pose"] - bias
            pose = 0.5 * (pose + inverse_label(swapped))
        return {**result, "pose": pose}

    def pose(self, name: str, observation: Observation, rows: np.ndarray) -> np.ndarray:
        """Pose estimates of network ``name`` for the active episodes at ``rows``."""
        return self.outputs(name, observation, rows)["pose"]

    def describe(self) -> dict[str, Any]:
        return {
            "networks": {name: str(net.run) for name, net in self.networks.items()},
            "calibrate_bias": self.calibrate_bias,
            "symmetric": self.symmetric,
            **self._described,
        }

    def estimate(self, observation: Observation) -> Estimate:
        raise NotImplementedError(f"{type(self).__name__}.estimate")
