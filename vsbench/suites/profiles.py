"""Profiles: how big a suite runs. A profile scales sizes and schedules, never the methods."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict

from vsbench.errors import UsageError


class Profile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    description: str
    image_size: int
    pairs: dict[Literal["train", "val", "test"], int]
    epochs: int
    finetune_epochs: int
    batch_size: int
    lr: float = 1e-4
    finetune_lr: float = 1e-5
    weight_decay: float = 4e-5
    precision: Literal["auto", "bf16", "fp32"] = "auto"
    pretrained: bool = True
    allow_random_init: bool = True
    data_workers: int = 2
    episodes: int = 100
    steps: int = 200


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        description="seconds: tiny images and sets, for tests of the machinery",
        image_size=32,
        pairs={"train": 64, "val": 16, "test": 32},
        epochs=1,
        finetune_epochs=0,
        batch_size=16,
        data_workers=1,
        episodes=2,
        steps=10,
    ),
    "quick": Profile(
        name="quick",
        description="the default: a 2-core laptop CPU, a suite in under an hour",
        image_size=64,
        pairs={"train": 16000, "val": 1000, "test": 2000},
        epochs=2,
        finetune_epochs=1,
        batch_size=32,
        episodes=20,
        steps=100,
    ),
    "paper": Profile(
        name="paper",
        description="the paper's scale: 224x224, 50 + 20 epochs, 100 x 200-step episodes; GPUs",
        image_size=224,
        pairs={"train": 20000, "val": 2000, "test": 2000},
        epochs=50,
        finetune_epochs=20,
        batch_size=50,
        allow_random_init=False,
        episodes=100,
        steps=200,
    ),
}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise UsageError(f"unknown profile '{name}' (allowed: {', '.join(PROFILES)})")
    return PROFILES[name]
