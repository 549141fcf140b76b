"""The run-time half of ``meta_switch``: one network, its classifier head picks the pose head.

Each step runs the shared encoder once on the active episodes' pairs (I, I*), or, with the
symmetric estimate, once on one batch holding both orders (I, I*) and (I*, I). All three heads
read those features: the classifier's answer on (I, I*) says which pose head's output is used.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np

from vsbench.api import (
    MODE_LSD,
    MODE_SSD,
    Estimate,
    Observation,
    Policy,
    UsageError,
    inverse_label,
    load_checkpoint,
    notice,
    resolve_precision,
)

POSE_HEADS = ("lsd", "ssd")
CLASSIFIER = "mode"


def run_precision(precision: str, fast: bool) -> str:
    """The precision the policy runs in: ``auto`` is bf16 where the CPU has a native bf16 path,
    else fp32; on the fast path, ``bf16-mixed`` asked on a CPU without one falls back to fp32
    with a one-line notice (bf16 weights would be slow there)."""
    resolved = resolve_precision(precision, "cpu")
    if fast and resolved == "bf16-mixed" and resolve_precision("auto", "cpu") != "bf16-mixed":
        notice(
            "this CPU has no native bf16 (AMX / AVX-512 BF16): the meta_switch policy runs in "
            "fp32 instead of bf16"
        )
        return "32-true"
    return resolved


class MetaSwitchPolicy(Policy):
    """The policy of a meta_switch run folder ``run``.

    ``latch``: an episode whose classifier once chose SSD stays on the SSD head.
    ``calibrate_bias``: at the start of each episode, each pose head's answer on (I*, I*) is
    stored, and the active head's is subtracted from its estimates. ``symmetric``: the estimate
    is the mean of the active head's answer on (I, I*) and the inverse of its answer on (I*, I),
    both bias-corrected. ``fast``: references encoded once per episode (where the encoder's
    fusion allows), bf16 weights where the precision is bf16; otherwise full forwards, with
    autocast for bf16.
    """

    def __init__(
        self,
        run: Path,
        *,
        latch: bool,
        calibrate_bias: bool,
        symmetric: bool,
        precision: str,
        fast: bool,
    ) -> None:
        import torch

        self.run = Path(run)
        if not (self.run / "best.json").is_file():
            raise UsageError(f"checkpoint {self.run} holds no trained model (no best.json)")
        self.model, self.meta = load_checkpoint(self.run)
        missing = [h for h in (CLASSIFIER, *POSE_HEADS) if h not in self.meta["heads"]]
        if missing:
            raise UsageError(
                f"checkpoint {self.run} has heads {sorted(self.meta['heads'])}; meta_switch "
                f"needs {', '.join(missing)} too"
            )
        self.model = self.model.to(memory_format=torch.channels_last).eval()
        self.fast = bool(fast)
        self.precision = run_precision(precision, self.fast)
        if self.fast and self.precision == "bf16-mixed":
            self.model.encoder.to(torch.bfloat16)
            self.model.heads.to(torch.bfloat16)
        self.image_size = self.meta.get("image_size")
        self.latch = bool(latch)
        self.calibrate_bias = bool(calibrate_bias)
        self.symmetric = bool(symmetric)
        self.encoded: Any = None
        self.bias: dict[str, np.ndarray] = {}
        self.switched = np.zeros(0, dtype=bool)

    def _tensor(self, images: np.ndarray) -> Any:
        """uint8 ``(B, H, W, 3)`` images as the model's float input."""
        import torch

        from vsbench.api import images_to_input

        return images_to_input(torch.from_numpy(np.ascontiguousarray(images)))

    def outputs(
        self,
        current: np.ndarray,
        reference: np.ndarray,
        episodes: np.ndarray | None,
        both_orders: bool,
    ) -> dict[str, np.ndarray]:
        """Every head's output on the pairs (current, reference), from one pass of the encoder;
        with ``both_orders`` ``2B`` rows: the pairs, then the swapped pairs. ``episodes``: the
        pairs' episodes in the last ``start``, whose cached reference features are reused."""
        import torch

        encoded = None
        if self.encoded is not None and episodes is not None:
            encoded = self.encoded[torch.from_numpy(np.asarray(episodes, dtype=np.int64))]
        cast = (
            torch.autocast("cpu", dtype=torch.bfloat16)
            if self.precision == "bf16-mixed" and not self.fast
            else contextlib.nullcontext()
        )
        with torch.inference_mode(), cast:
            result = self.model.forward_with_reference(
                self._tensor(current),
                None if encoded is not None else self._tensor(reference),
                encoded,
                both_orders,
            )
        return {name: value.float().numpy().astype(np.float64) for name, value in result.items()}

    def start(self, references: np.ndarray) -> None:
        import torch

        self.encoded = None
        if self.fast:
            with torch.inference_mode():
                self.encoded = self.model.encode_reference(self._tensor(references))
        self.switched = np.zeros(len(references), dtype=bool)
        self.bias = {}
        if self.calibrate_bias:
            episodes = np.arange(len(references))
            goal = self.outputs(references, references, episodes, both_orders=False)
            self.bias = {head: goal[head] for head in POSE_HEADS}

    def estimate(self, observation: Observation) -> Estimate:
        episodes = observation.episodes
        n = len(episodes)
        out = self.outputs(
            observation.current, observation.reference, episodes, both_orders=self.symmetric
        )
        use_ssd = out[CLASSIFIER][:n].argmax(axis=1) == MODE_SSD
        if self.latch:
            use_ssd = use_ssd | self.switched[episodes]
            self.switched[episodes] = use_ssd
        pick = use_ssd[:, None]
        pose = np.where(pick, out["ssd"][:n], out["lsd"][:n])
        bias = 0.0
        if self.bias:
            bias = np.where(pick, self.bias["ssd"][episodes], self.bias["lsd"][episodes])
        pose = pose - bias
        if self.symmetric:
            swapped = np.where(pick, out["ssd"][n:], out["lsd"][n:]) - bias
            pose = 0.5 * (pose + inverse_label(swapped))
        return Estimate(pose, np.where(use_ssd, MODE_SSD, MODE_LSD))

    def describe(self) -> dict[str, Any]:
        return {
            "network": str(self.run),
            "latch": self.latch,
            "calibrate_bias": self.calibrate_bias,
            "symmetric": self.symmetric,
            "fast": self.fast,
            "precision": [self.precision],
        }
