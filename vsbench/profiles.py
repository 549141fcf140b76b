"""Profiles: how big a run is. The one registry that suites, ``vsbench train``, the methods and
the command-line help all read.

A profile scales data sizes, the training schedule and the servo lengths; it never changes
what a method does. This module imports nothing heavy, so the help text can list the names.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from vsbench.errors import unknown_choice

ROLES = ("train", "val", "test")


@dataclass(frozen=True)
class TrainingSchedule:
    """How long and how to train. Stage 1: ``epochs`` at ``lr``; stage 2: from the best
    checkpoint so far, ``finetune_epochs`` more at ``finetune_lr`` (the paper: 50 + 20).

    A training that starts from trained weights ramps stage 1's rate up over its first
    ``warmup_steps`` optimizer steps."""

    epochs: int
    finetune_epochs: int
    batch_size: int
    lr: float = 1e-4
    finetune_lr: float = 1e-5
    # Only for a training that starts from trained weights (train's init_from, which
    # heads_only needs): the rate rises linearly from lr/N to lr over the first N optimizer
    # steps. Trainings from scratch or ImageNet weights take none; 0 turns it off. Why: one
    # Adam step at lr 1e-4 took a trained LSD regressor's validation RL from 0.0051 to 0.076,
    # a 100-step warm-up kept it at most 0.0055.
    warmup_steps: int = 100
    weight_decay: float = 4e-5
    loss: str = "mse"
    pretrained: bool = True
    allow_random_init: bool = False
    val_fraction: float = 0.1
    norm_samples: int = 2048  # pairs used to estimate the per-channel mean and std
    num_workers: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_overrides(self, **overrides: Any) -> TrainingSchedule:
        """A copy with the non-None ``overrides`` applied; an unknown field is a UsageError."""
        known = list(self.to_dict())
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            raise unknown_choice("training setting", unknown[0], known)
        return replace(self, **{k: v for k, v in overrides.items() if v is not None})


@dataclass(frozen=True)
class Profile:
    """One profile: data sizes (``pairs`` per dataset role at ``image_size``²), the training
    schedule, and the servo episodes and their steps."""

    name: str
    description: str
    image_size: int
    pairs: dict[str, int]
    training: TrainingSchedule
    data_workers: int = 2
    episodes: int = 100
    steps: int = 200

    def identity(self) -> dict[str, Any]:
        """Everything a result depends on, the training schedule included: every field but
        the presentation ones (``vsbench.suites.keys.PRESENTATION``)."""
        from vsbench.suites.keys import profile_identity

        return profile_identity(self)

    def summary(self) -> str:
        """One line for help texts and ``suite show``."""
        t = self.training
        return (
            f"images {self.image_size}², pairs {self.pairs}, epochs {t.epochs} + "
            f"{t.finetune_epochs} fine-tune, batch {t.batch_size}, "
            f"{self.episodes} episodes × {self.steps} steps"
        )


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        description="seconds: tiny images and sets, for tests of the machinery",
        image_size=32,
        pairs={"train": 64, "val": 16, "test": 32},
        # Random init and a higher learning rate, so that something is learnt in seconds.
        training=TrainingSchedule(
            epochs=4,
            finetune_epochs=1,
            batch_size=16,
            lr=3e-4,
            finetune_lr=3e-5,
            pretrained=False,
            allow_random_init=True,
        ),
        data_workers=1,
        episodes=2,
        steps=10,
    ),
    "quick": Profile(
        name="quick",
        description="the default: a 2-core laptop CPU, a suite in under an hour",
        image_size=64,
        pairs={"train": 12000, "val": 500, "test": 1000},
        # The paper's two stages at CPU scale: one epoch at lr 1e-4, then one more from the best
        # checkpoint at 1e-5. On cnn_design's 12,000 LSD pairs (tabletop v2, goals varying),
        # ours_resnet18 from random init reached test RL 0.49× the constant predictor's; two
        # epochs at 1e-4 (the same 24,000 samples) 0.54×, and 2 + 1 0.40× at 1.5× the cost.
        # Earlier, on 16,000 pairs, one epoch reached 0.58× at lr 1e-4, 0.65× at 3e-4, 1.04×
        # at 1e-3, and 0.75× at batch 16.
        training=TrainingSchedule(
            epochs=1, finetune_epochs=1, batch_size=32, pretrained=True, allow_random_init=True
        ),
        episodes=20,
        steps=100,
    ),
    "paper": Profile(
        name="paper",
        description="the paper's scale: 224², 50 + 20 epochs, 100 × 200-step episodes; GPUs",
        image_size=224,
        pairs={"train": 20000, "val": 2000, "test": 2000},
        # Adam 1e-4 (weight decay 4e-5) for 50 epochs, then 20 at 1e-5; batch 50 as in the
        # reference code; ImageNet weights are required.
        training=TrainingSchedule(
            epochs=50, finetune_epochs=20, batch_size=50, pretrained=True, allow_random_init=False
        ),
        episodes=100,
        steps=200,
    ),
}

DEFAULT_PROFILE = "quick"


def profile_names() -> list[str]:
    return list(PROFILES)


def profile_help() -> str:
    """The profile names for a ``--profile`` help text, the default marked."""
    names = [f"{n} (default)" if n == DEFAULT_PROFILE else n for n in PROFILES]
    return f"{', '.join(names[:-1])} or {names[-1]}" if len(names) > 1 else names[0]


def get_profile(name: str) -> Profile:
    """The profile called ``name``; an unknown name is a one-line UsageError."""
    try:
        return PROFILES[name]
    except KeyError:
        raise unknown_choice("profile", name, list(PROFILES)) from None
