"""Transfer of a method to another scene: fine-tune its pose networks' heads on a few pairs.

The paper trained its CNN in simulation, then fine-tuned only the FC layers on 100 real pairs
before servoing its real UR10. ``transfer_heads`` does the same to a method artifact (the
folder a method's ``fit`` wrote): every network in it with a pose head is trained again from
its own weights on the transfer set, its encoder frozen; other networks (a domain classifier)
are copied as they are. The result is an artifact of the same method, which servos like any
other, plus a ``transfer`` record in its ``method.json``.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsbench.errors import UsageError

TRANSFER_EPOCHS = 20
TRANSFER_BATCH_SIZE = 16
TRANSFER_LR = 1e-4
# The heads start trained: their rate ramps up over these first optimizer steps, as every
# training from trained weights does (``TrainingSchedule.warmup_steps``).
TRANSFER_WARMUP_STEPS = 100


@dataclass(frozen=True)
class TransferSettings:
    """How the heads are fine-tuned: epochs over the transfer set, batch size, learning rate
    (no second, lower-rate stage) and the optimizer steps of its linear warm-up (0: none)."""

    epochs: int = TRANSFER_EPOCHS
    batch_size: int = TRANSFER_BATCH_SIZE
    lr: float = TRANSFER_LR
    warmup_steps: int = TRANSFER_WARMUP_STEPS

    def to_dict(self) -> dict[str, Any]:
        return {
            "epochs": self.epochs,
            "batch_size": self.batch_size,
            "lr": self.lr,
            "warmup_steps": self.warmup_steps,
        }


def minimum_pairs(batch_size: int, val_fraction: float) -> int:
    """The fewest pairs that leave one full training batch and one validation pair."""
    return math.ceil(batch_size / (1.0 - val_fraction)) + 1


def _artifact(artifact: Path) -> dict[str, Any]:
    from vsbench.methods import ARTIFACT_FILE

    path = artifact / ARTIFACT_FILE
    if not path.is_file():
        raise UsageError(f"{artifact} is not a method artifact (no {ARTIFACT_FILE} in it)")
    try:
        contents = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path} is corrupted: {exc}") from None
    if not isinstance(contents, dict) or not isinstance(contents.get("networks"), list):
        raise UsageError(f"{path} lists no networks: nothing to fine-tune")
    return contents


def transfer_heads(
    artifact: str | Path,
    data: str | Path,
    out: str | Path,
    *,
    settings: TransferSettings | None = None,
    seed: int = 0,
    precision: str = "auto",
    progress: bool = False,
) -> dict[str, Any]:
    """Fine-tune the pose heads of the networks in ``artifact`` on the pairs in ``data``;
    write the new artifact to ``out`` and return its ``transfer`` record."""
    from vsbench.atomic import write_json_atomic
    from vsbench.data.dataset import load_dataset
    from vsbench.data.format import dataset_key
    from vsbench.methods import ARTIFACT_FILE
    from vsbench.models.checkpoint import read_metadata
    from vsbench.profiles import get_profile
    from vsbench.training.train import train

    settings = settings or TransferSettings()
    artifact, data, out = Path(artifact), Path(data), Path(out)
    contents = _artifact(artifact)
    if out.resolve() == artifact.resolve():
        raise UsageError(f"--out {out} is the artifact itself: name a new folder")
    pairs = load_dataset(data)
    schedule = get_profile("quick").training
    needed = minimum_pairs(settings.batch_size, schedule.val_fraction)
    if len(pairs) < needed:
        raise UsageError(
            f"transfer set {data} holds {len(pairs)} pairs; fine-tuning the heads needs at least "
            f"{needed} (one batch of {settings.batch_size} after the "
            f"{schedule.val_fraction:.0%} validation split)"
        )
    size = pairs.size
    tuned, copied = [], []
    out.mkdir(parents=True, exist_ok=True)
    for network in contents["networks"]:
        source = artifact / network
        meta = read_metadata(source)
        if set(meta["heads"]) != {"pose"}:
            shutil.copytree(source, out / network, dirs_exist_ok=True)
            copied.append(network)
            continue
        trained_at = meta.get("image_size")
        if trained_at is not None and int(trained_at) != size:
            raise UsageError(
                f"transfer set {data} has {size}² images; network {network} of {artifact} was "
                f"trained on {trained_at}² (generate the pairs with --size {trained_at})"
            )
        loss = (meta.get("provenance") or {}).get("schedule", {}).get("loss", schedule.loss)
        train(
            meta["encoder"],
            data,
            out / network,
            schedule=schedule,
            seed=seed,
            pretrained=False,
            allow_random_init=True,
            precision=precision,
            progress=progress,
            init_from=source,
            heads_only=True,
            epochs=settings.epochs,
            finetune_epochs=0,
            batch_size=settings.batch_size,
            lr=settings.lr,
            warmup_steps=settings.warmup_steps,
            loss=loss,
        )
        tuned.append(network)
    record = {
        "from": str(artifact),
        "data": str(data),
        "data_key": dataset_key(data),
        "pairs": len(pairs),
        "fine_tuned": tuned,
        "copied": copied,
        "settings": settings.to_dict(),
        "seed": seed,
    }
    write_json_atomic(out / ARTIFACT_FILE, {**contents, "transfer": record})
    return record
