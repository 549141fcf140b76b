"""Training profiles: the paper's schedule, scaled to the machine at hand."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from vsbench.errors import UsageError


@dataclass(frozen=True)
class TrainingProfile:
    """How long and how to train. Stage 1: ``epochs`` at ``lr``; stage 2: from the best
    checkpoint so far, ``finetune_epochs`` more at ``finetune_lr`` (the paper: 50 + 20)."""

    name: str
    epochs: int
    finetune_epochs: int
    batch_size: int
    lr: float = 1e-4
    finetune_lr: float = 1e-5
    weight_decay: float = 4e-5
    loss: str = "mse"
    pretrained: bool = True
    allow_random_init: bool = False
    val_fraction: float = 0.1
    norm_samples: int = 2048  # pairs used to estimate the per-channel mean and std
    num_workers: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_overrides(self, **overrides: Any) -> TrainingProfile:
        """A copy with the non-None ``overrides`` applied."""
        return replace(self, **{k: v for k, v in overrides.items() if v is not None})


PROFILES: dict[str, TrainingProfile] = {
    # Tests: seconds on a laptop CPU, random init, a higher learning rate to learn at all.
    "smoke": TrainingProfile(
        "smoke",
        epochs=4,
        finetune_epochs=1,
        batch_size=16,
        lr=3e-4,
        finetune_lr=3e-5,
        pretrained=False,
        allow_random_init=True,
    ),
    # A 2-core laptop CPU, the whole cnn_design suite in under an hour at 64². Measured on
    # 16,000 LSD pairs, one epoch of ours_resnet18 from random init reached test RL 0.58× the
    # constant predictor's at lr 1e-4, 0.65× at 3e-4, 1.04× at 1e-3, and 0.75× at batch 16.
    "quick": TrainingProfile(
        "quick",
        epochs=2,
        finetune_epochs=0,
        batch_size=32,
        pretrained=True,
        allow_random_init=True,
    ),
    # The paper: Adam 1e-4 (weight decay 4e-5) for 50 epochs, then 20 at 1e-5; batch 50 as in
    # the reference code; ImageNet weights are required.
    "paper": TrainingProfile(
        "paper",
        epochs=50,
        finetune_epochs=20,
        batch_size=50,
        pretrained=True,
        allow_random_init=False,
    ),
}


def get_profile(name: str) -> TrainingProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise UsageError(
            f"unknown training profile '{name}' (allowed: {', '.join(PROFILES)})"
        ) from None
