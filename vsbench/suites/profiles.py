"""Profiles: how big a suite runs. A profile scales sizes and schedules, never the methods.

Data sizes and servo lengths live here; the training schedule of the same name lives in
``vsbench.training.profiles``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from vsbench.errors import UsageError
from vsbench.training.profiles import TrainingProfile
from vsbench.training.profiles import get_profile as get_training_profile


class Profile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    description: str
    image_size: int
    pairs: dict[Literal["train", "val", "test"], int]
    data_workers: int = 2
    episodes: int = 100
    steps: int = 200

    @property
    def training(self) -> TrainingProfile:
        return get_training_profile(self.name)

    def identity(self) -> dict[str, Any]:
        """Everything a result depends on, the training schedule included."""
        return {**self.model_dump(), "training": self.training.to_dict()}


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        description="seconds: tiny images and sets, for tests of the machinery",
        image_size=32,
        pairs={"train": 64, "val": 16, "test": 32},
        data_workers=1,
        episodes=2,
        steps=10,
    ),
    "quick": Profile(
        name="quick",
        description="the default: a 2-core laptop CPU, a suite in under an hour",
        image_size=64,
        pairs={"train": 12000, "val": 500, "test": 1000},
        episodes=20,
        steps=100,
    ),
    "paper": Profile(
        name="paper",
        description="the paper's scale: 224², 50 + 20 epochs, 100 × 200-step episodes; GPUs",
        image_size=224,
        pairs={"train": 20000, "val": 2000, "test": 2000},
        episodes=100,
        steps=200,
    ),
}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise UsageError(f"unknown profile '{name}' (allowed: {', '.join(PROFILES)})")
    return PROFILES[name]
