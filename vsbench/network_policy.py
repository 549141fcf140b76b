"""The network policy: trained networks run on the episodes' images along the optimized path.

``Network`` is a trained model loaded from a run folder; ``NetworkPolicy`` turns one or more of
them into pose estimates with the run-time corrections (bias calibration, the symmetric
estimate). Every builtin learned method's policy is built on them, and a plugin's can be
(``vsbench.api``): subclass ``NetworkPolicy`` and write ``estimate``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError
from vsbench.methods import Estimate, Observation, Policy
from vsbench.notices import notice

if TYPE_CHECKING:
    import numpy as np

# A domain classifier's classes: MODE_LSD (0) and MODE_SSD (1).
MODE_CLASSES = 2


def fast_precision(precision: str) -> str:
    """The precision the optimized path runs for ``precision``: ``auto`` is bf16 where the CPU
    has a native bf16 path (AMX / AVX-512 BF16), else fp32; ``bf16-mixed`` asked on a CPU
    without one falls back to fp32 with a one-line notice."""
    from vsbench.training.precision import resolve_precision

    resolved = resolve_precision(precision, "cpu")
    if resolved == "bf16-mixed" and resolve_precision("auto", "cpu") != "bf16-mixed":
        notice(
            "this CPU has no native bf16 (AMX / AVX-512 BF16): the CNN policy runs in fp32 "
            "instead of bf16"
        )
        return "32-true"
    return resolved


class Network:
    """A trained model loaded from a run folder, run on uint8 image batches.

    ``outputs(current, reference)`` returns every head's output as float64 numpy arrays.

    With ``fast`` (the optimized inference path) the model runs under ``inference_mode`` in
    channels-last, in bf16 weights where the precision resolves to bf16 (``fast_precision``);
    ``start(references)`` encodes an episode's reference images once (where the encoder's
    fusion allows: ``PairEncoder.encode_reference``) and ``outputs(..., episodes=...)`` reuses
    them; ``both_orders`` returns the pairs and the swapped pairs from one batch. Without
    ``fast`` it is the plain path: full forwards, autocast for ``bf16-mixed``.
    """

    def __init__(self, run: Path, precision: str = "32-true", fast: bool = False) -> None:
        import torch

        from vsbench.models.checkpoint import load_checkpoint
        from vsbench.training.precision import resolve_precision

        self.run = Path(run)
        if not (self.run / "best.json").is_file():
            raise UsageError(f"checkpoint {self.run} holds no trained model (no best.json)")
        self.model, self.meta = load_checkpoint(self.run)
        self.model = self.model.to(memory_format=torch.channels_last).eval()
        self.fast = bool(fast)
        self.precision = fast_precision(precision) if fast else resolve_precision(precision, "cpu")
        if self.fast and self.precision == "bf16-mixed":
            # bf16 weights: the same bf16 products as autocast without its per-op casts; the
            # input normalization buffers stay float32.
            self.model.encoder.to(torch.bfloat16)
            self.model.heads.to(torch.bfloat16)
        self.image_size = self.meta.get("image_size")
        self.heads = set(self.meta["heads"])
        self.encoded: Any = None  # the reference features of the episodes started
        self._buffers: dict[tuple[int, ...], Any] = {}

    def mode_classes(self) -> int | None:
        """The number of classes of the ``mode`` head, None without one (or unrecorded)."""
        head = self.meta["heads"].get("mode") if isinstance(self.meta["heads"], dict) else None
        if not isinstance(head, dict):
            return None
        classes = head.get("options", {}).get("classes")
        return int(classes) if classes is not None else None

    def require(self, head: str, role: str) -> None:
        if head not in self.heads:
            raise UsageError(
                f"checkpoint {self.run} has heads {sorted(self.heads)}; the {role} needs '{head}'"
            )

    def _input(self, images: np.ndarray, slot: int) -> Any:
        """uint8 ``(B, H, W, 3)`` images as float ``(B, 3, H, W)`` in [0, 1], channels-last,
        in a buffer kept per shape and slot (no new image tensor each step)."""
        import numpy as np
        import torch

        key = (slot, *images.shape)
        buffer = self._buffers.get(key)
        if buffer is None:
            # A (B, H, W, 3) tensor seen as (B, 3, H, W) is the channels-last layout.
            buffer = torch.empty(images.shape, dtype=torch.float32).permute(0, 3, 1, 2)
            self._buffers[key] = buffer
        buffer.copy_(torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2))
        return buffer.mul_(1.0 / 255.0)

    def start(self, references: np.ndarray) -> None:
        """Encode the reference images of the episodes about to run (fast path only)."""
        import torch

        self.encoded = None
        if self.fast:
            with torch.inference_mode():
                self.encoded = self.model.encode_reference(self._input(references, 2))

    def outputs(
        self,
        current: np.ndarray,
        reference: np.ndarray,
        episodes: np.ndarray | None = None,
        both_orders: bool = False,
    ) -> dict[str, np.ndarray]:
        """Every head's output on the pairs (current, reference); with ``both_orders`` (fast
        path only) ``2B`` rows: the pairs, then the swapped pairs. ``episodes``: the indices of
        the pairs' episodes in the last ``start``, whose reference features the fast path then
        reuses (``reference`` must be those episodes' reference images)."""
        import numpy as np
        import torch

        if not self.fast:
            if both_orders:
                raise ValueError("both_orders needs the fast path")
            return self._plain_outputs(current, reference)
        encoded = None
        if episodes is not None and self.encoded is not None:
            encoded = self.encoded
            if len(episodes) != len(encoded) or np.any(episodes != np.arange(len(encoded))):
                encoded = encoded[torch.from_numpy(np.asarray(episodes, dtype=np.int64))]
        with torch.inference_mode():
            result = self.model.forward_with_reference(
                self._input(current, 0),
                None if encoded is not None else self._input(reference, 1),
                encoded,
                both_orders,
            )
        return {name: value.float().numpy().astype(np.float64) for name, value in result.items()}

    def _plain_outputs(self, current: np.ndarray, reference: np.ndarray) -> dict[str, np.ndarray]:
        import contextlib

        import numpy as np
        import torch

        from vsbench.models.modules import images_to_input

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


def load_networks(
    artifact: Path, names: list[str], precision: str, fast: bool
) -> dict[str, Network]:
    """The run folders ``names`` of an artifact as networks."""
    return {name: Network(Path(artifact) / name, precision, fast) for name in names}


class NetworkPolicy(Policy):
    """A policy over named networks, with two optional corrections of their pose estimates.

    ``calibrate_bias``: each network's prediction on the pair (I*, I*) of an episode (the goal
    itself, whose true pose is zero) is subtracted from its predictions in that episode.
    ``symmetric``: each estimate is the mean of the network's answer on (I, I*) and the
    inverse of its answer on (I*, I) (two forwards a step); meant for networks trained with
    swapped pairs (``swap_fraction``), it halves the part of the error that does not flip with
    the pair's order.

    Networks built with ``fast`` take the optimized path (``Network``): the references are
    encoded once in ``start`` and both orders of the symmetric estimate run as one batch.
    ``auxiliary`` networks (a switch's classifier) are started with the episodes too but get
    no correction.
    """

    def __init__(
        self,
        networks: dict[str, Network],
        calibrate_bias: bool = False,
        symmetric: bool = False,
        auxiliary: dict[str, Network] | None = None,
        **described: Any,
    ) -> None:
        every = [*networks.values(), *(auxiliary or {}).values()]
        sizes = {net.image_size for net in every}
        if len(sizes) > 1:
            raise UsageError(f"the method's networks were trained at different sizes {sizes}")
        for net in every:
            classes = net.mode_classes()
            if classes is not None and classes != MODE_CLASSES:
                raise UsageError(
                    f"checkpoint {net.run}: its mode head has {classes} classes; a domain "
                    f"classifier has {MODE_CLASSES} (lsd, ssd)"
                )
        self.networks = networks
        self.auxiliary = dict(auxiliary or {})
        self.image_size = sizes.pop() if sizes else None
        self.calibrate_bias = bool(calibrate_bias)
        self.symmetric = bool(symmetric)
        self.bias: dict[str, np.ndarray] = {}
        self.described = described  # what describe() adds: a subclass's settings

    def start(self, references: np.ndarray) -> None:
        import numpy as np

        for net in [*self.networks.values(), *self.auxiliary.values()]:
            net.start(references)
        self.bias = {}
        if self.calibrate_bias:
            episodes = np.arange(len(references))
            for name, net in self.networks.items():
                if "pose" in net.heads:
                    self.bias[name] = net.outputs(references, references, episodes)["pose"]

    def outputs(
        self, name: str, observation: Observation, rows: np.ndarray | None = None
    ) -> dict[str, Any]:
        """Every head of network ``name`` on the active episodes at ``rows`` (default: all of
        them), the pose head corrected as the policy's settings say."""
        import numpy as np

        from vsbench.geometry import inverse_label

        if rows is None:
            rows = np.arange(len(observation.episodes))
        net = self.networks[name]
        current, reference = observation.current[rows], observation.reference[rows]
        episodes = observation.episodes[rows]
        if net.fast:
            # One batch for both orders; the reference's features come from start().
            both = self.symmetric and "pose" in net.heads
            result = net.outputs(current, reference, episodes, both_orders=both)
            if both:
                n = len(rows)
                swapped = result["pose"][n:]
                result = {head: value[:n] for head, value in result.items()}
        else:
            result = net.outputs(current, reference)
        if "pose" not in result:
            return result
        bias = self.bias.get(name)
        bias = 0.0 if bias is None else bias[episodes]
        pose = result["pose"] - bias
        if self.symmetric:
            if not net.fast:
                swapped = net.outputs(reference, current)["pose"]
            pose = 0.5 * (pose + inverse_label(swapped - bias))
        return {**result, "pose": pose}

    def pose(
        self, name: str, observation: Observation, rows: np.ndarray | None = None
    ) -> np.ndarray:
        """Pose estimates of network ``name`` for the active episodes at ``rows`` (default:
        all of them)."""
        return self.outputs(name, observation, rows)["pose"]

    def probabilities(self, name: str, observation: Observation) -> np.ndarray:
        """``(b, classes)``: the softmax of network ``name``'s ``mode`` head for every active
        episode; column ``MODE_SSD`` is a domain classifier's probability of SSD."""
        import numpy as np

        logits = self.outputs(name, observation)["mode"]
        odds = np.exp(logits - logits.max(axis=1, keepdims=True))
        return odds / odds.sum(axis=1, keepdims=True)

    def blend(self, observation: Observation, weights: dict[str, np.ndarray]) -> np.ndarray:
        """``(b, 6)``: the sum over networks of ``weights[name][:, None]`` times that network's
        pose estimate. Each network runs only on the rows where its weight is not zero: a
        switch's weights of 0 and 1 run one network per episode."""
        import numpy as np

        pose = np.zeros((len(observation.episodes), 6))
        for name, weight in weights.items():
            weight = np.asarray(weight, dtype=np.float64)
            rows = np.nonzero(weight)[0]
            if rows.size:
                pose[rows] += weight[rows, None] * self.pose(name, observation, rows)
        return pose

    def describe(self) -> dict[str, Any]:
        return {
            "networks": {name: str(net.run) for name, net in self.networks.items()},
            "calibrate_bias": self.calibrate_bias,
            "symmetric": self.symmetric,
            "fast": all(net.fast for net in self.networks.values()),
            "precision": sorted({net.precision for net in self.networks.values()}),
            **self.described,
        }

    def estimate(self, observation: Observation) -> Estimate:
        raise NotImplementedError(f"{type(self).__name__}.estimate")
