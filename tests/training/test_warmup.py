"""The learning-rate warm-up of a training that starts from trained weights."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import torch

from vsbench.errors import UsageError
from vsbench.profiles import get_profile
from vsbench.training import module as lightning_module
from vsbench.training.data import SyntheticPairs
from vsbench.training.results import TrainResult
from vsbench.training.train import train

SIZE = 32
PAIRS = 32  # 29 training pairs: 4 optimizer steps an epoch at batch 8
STEPS_PER_EPOCH = 4


class Recording(lightning_module.PoseRegression):
    """``PoseRegression`` that notes the rate of every optimizer step and how far the first
    step moved the trainable weights (L2 norm of the change)."""

    records: list[dict[str, Any]] = []

    def __init__(self, model: torch.nn.Module, **kw: Any) -> None:
        super().__init__(model, **kw)
        self.record: dict[str, Any] = {"lrs": [], "first_move": None}
        Recording.records.append(self.record)

    def on_train_start(self) -> None:
        self._start = [p.detach().clone() for p in self.model.parameters() if p.requires_grad]

    def on_train_batch_start(self, batch: Any, batch_idx: int) -> None:
        # The scheduler steps after the optimizer: this is the rate the coming step uses.
        self.record["lrs"].append(self.trainer.optimizers[0].param_groups[0]["lr"])

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        if self.record["first_move"] is None:
            now = [p.detach() for p in self.model.parameters() if p.requires_grad]
            squared = sum(
                float(((a - b) ** 2).sum()) for a, b in zip(now, self._start, strict=True)
            )
            self.record["first_move"] = math.sqrt(squared)


def recorded_train(out: Path, **kw: Any) -> tuple[TrainResult, dict[str, Any]]:
    """``train`` on the test's pairs with its default module replaced by ``Recording``."""
    settings = {
        "schedule": get_profile("smoke").training,
        "batch_size": 8,
        "finetune_epochs": 0,
        "precision": "32-true",
        "accelerator": "cpu",
        "devices": 1,
        "progress": False,
        **kw,
    }
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(lightning_module, "PoseRegression", Recording)
        result = train("ours_resnet18", SyntheticPairs(PAIRS, SIZE, seed=1), out, **settings)
    return result, Recording.records[-1]


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, dict[str, Any]]]:
    """A regressor trained from random init (3 epochs at the smoke profile's lr 3e-4)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("VSBENCH_HOME", str(tmp_path_factory.mktemp("home")))
        out = tmp_path_factory.mktemp("scratch")
        _, record = recorded_train(out, epochs=3)
        yield out, record


def test_training_from_scratch_has_no_warmup(scratch: tuple[Path, dict[str, Any]]) -> None:
    out, record = scratch
    assert record["lrs"] == [3e-4] * 3 * STEPS_PER_EPOCH
    provenance = json.loads((out / "train.json").read_text())["provenance"]
    assert provenance["warmup_steps"] == 0 and provenance["schedule"]["warmup_steps"] == 100


def test_a_fine_tune_ramps_up_and_its_first_step_moves_the_weights_little(
    scratch: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    start, _ = scratch
    # A rate far too high for trained weights: at full rate, Adam's first step moves every
    # weight by about 1e-2.
    warm, warm_record = recorded_train(tmp_path / "warm", init_from=start, epochs=1, lr=1e-2)
    cold, cold_record = recorded_train(
        tmp_path / "cold", init_from=start, epochs=1, lr=1e-2, warmup_steps=0
    )
    # The default 100 steps: lr/100, 2·lr/100, ... over this epoch's 4 steps.
    expected = [1e-2 * (k + 1) / 100 for k in range(STEPS_PER_EPOCH)]
    assert warm_record["lrs"] == pytest.approx(expected, rel=1e-9)
    assert cold_record["lrs"] == [1e-2] * STEPS_PER_EPOCH
    assert warm_record["first_move"] < 0.05 * cold_record["first_move"]
    assert 10 * warm.val_rl < cold.val_rl  # at full rate, the first steps wreck it
    assert warm.provenance["warmup_steps"] == 100 and cold.provenance["warmup_steps"] == 0


def test_the_warmup_reaches_the_full_rate_and_the_fine_tune_stage_keeps_its_own(
    scratch: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    start, _ = scratch
    result, record = recorded_train(
        tmp_path / "heads",
        init_from=start,
        heads_only=True,
        epochs=1,
        finetune_epochs=1,
        lr=1e-3,
        finetune_lr=1e-5,
        warmup_steps=3,
    )
    stage1 = [1e-3 / 3, 2e-3 / 3, 1e-3, 1e-3]
    assert record["lrs"] == pytest.approx(stage1 + [1e-5] * STEPS_PER_EPOCH, rel=1e-9)
    assert result.provenance["warmup_steps"] == 3 and result.provenance["heads_only"]


def test_a_negative_warmup_is_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"^warmup_steps must be an integer >= 0 \(got -1\)$"):
        train("ours_resnet18", SyntheticPairs(8, SIZE), tmp_path, warmup_steps=-1)
