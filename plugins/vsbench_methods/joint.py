"""Training a model whose heads include a domain classifier (``mode``: 0 = lsd, 1 = ssd).

``vsbench.training.train`` fits a pose head alone; the switching methods also need a
classifier, alone (cnn_switch) or beside the pose head (implicit_switch). This is that path,
built from the same parts as ``train`` (profiles, splits, normalization, checkpoints, the
best-and-fine-tune schedule) so a run folder looks the same: ``best.safetensors`` +
``best.json`` and ``train.json``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import torch

from vsbench.training.module import PoseRegression

MODE_HEAD = "mode"
POSE_HEAD = "pose"


class JointRegression(PoseRegression):
    """Cross-entropy of the ``mode`` head against the pair's domain, times
    ``classifier_weight``, plus (with a pose head) the pose loss.

    Validation logs ``val_ce`` and ``val_accuracy`` and, as ``val_rl`` (the score the best
    checkpoint is chosen by), the pose RL with a pose head or the cross-entropy without one.
    """

    def __init__(
        self, model: torch.nn.Module, *, with_pose: bool, classifier_weight: float, **kw: Any
    ) -> None:
        super().__init__(model, **kw)
        self.with_pose = with_pose
        self.classifier_weight = classifier_weight
        self._val_logits: list[torch.Tensor] = []
        self._val_domains: list[torch.Tensor] = []

    def _outputs(self, current: torch.Tensor, reference: torch.Tensor) -> dict[str, torch.Tensor]:
        from vsbench.models.modules import images_to_input

        return self.model(images_to_input(current), images_to_input(reference))

    def training_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> torch.Tensor:
        current, reference, label, domain = batch
        outputs = self._outputs(current, reference)
        loss = self.classifier_weight * torch.nn.functional.cross_entropy(
            outputs[MODE_HEAD].float(), domain
        )
        if self.with_pose:
            loss = loss + self.loss_fn(outputs[POSE_HEAD].float(), label)
        self.log("train_loss", loss, on_step=False, on_epoch=True, batch_size=label.shape[0])
        return loss

    def validation_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> None:
        current, reference, label, domain = batch
        outputs = self._outputs(current, reference)
        self._val_logits.append(outputs[MODE_HEAD].float().detach())
        self._val_domains.append(domain.detach())
        if self.with_pose:
            self._val_predictions.append(outputs[POSE_HEAD].float().detach())
            self._val_labels.append(label.detach())

    def on_validation_epoch_end(self) -> None:
        if not self._val_logits:
            return
        logits, domains = torch.cat(self._val_logits), torch.cat(self._val_domains)
        self._val_logits.clear()
        self._val_domains.clear()
        ce = float(torch.nn.functional.cross_entropy(logits, domains))
        accuracy = float((logits.argmax(1) == domains).float().mean())
        self.log("val_ce", ce)
        self.log("val_accuracy", accuracy)
        if self.with_pose:
            super().on_validation_epoch_end()  # logs val_rl and the median errors
        else:
            self.log("val_rl", ce)


def train_joint(
    encoder: str,
    data: str | Path,
    out: str | Path,
    *,
    with_pose: bool,
    classifier_weight: float = 1.0,
    profile: Any = "quick",
    seed: int = 0,
    **overrides: Any,
) -> dict[str, Any]:
    """Train ``encoder`` with a ``mode`` classifier head (and a ``pose`` head when
    ``with_pose``) on dataset folder ``data``; write the run folder ``out``. ``overrides``
    replace training-profile fields, as in ``train``. Returns the content of ``train.json``."""
    import numpy as np
    import pytorch_lightning as pl

    from vsbench import hardware
    from vsbench.errors import UsageError
    from vsbench.models.checkpoint import save_checkpoint
    from vsbench.models.factory import create_model
    from vsbench.provenance import git_commit, versions, write_json_atomic
    from vsbench.training.data import (
        channel_stats,
        image_size,
        load_pairs,
        make_loader,
        split_train_val,
    )
    from vsbench.training.module import BestAndFinetune
    from vsbench.training.precision import resolve_precision
    from vsbench.training.profiles import get_profile

    started = time.time()
    settings = get_profile(profile) if isinstance(profile, str) else profile
    unknown = sorted(set(overrides) - set(settings.to_dict()))
    if unknown:
        raise UsageError(f"unknown training setting '{unknown[0]}'")
    settings = settings.with_overrides(**overrides)
    precision = resolve_precision("auto", "auto")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pl.seed_everything(seed, workers=True, verbose=False)
    dataset = load_pairs(data)
    train_set, val_set = split_train_val(dataset, settings.val_fraction, seed)
    mean, std = channel_stats(train_set, settings.norm_samples, seed)
    label_mean = np.asarray(train_set.labels, dtype=np.float64).mean(0).tolist()
    heads = {MODE_HEAD: "classifier", **({POSE_HEAD: "pose"} if with_pose else {})}
    model = create_model(
        encoder,
        heads,
        pretrained=settings.pretrained,
        allow_random_init=settings.allow_random_init,
    )
    model.set_normalization(mean, std)
    model = model.to(memory_format=torch.channels_last)
    module = JointRegression(
        model,
        with_pose=with_pose,
        classifier_weight=classifier_weight,
        loss=settings.loss,
        lr=settings.lr,
        weight_decay=settings.weight_decay,
    )
    provenance = {
        "model": model.provenance,
        "precision": precision,
        "seed": seed,
        "profile": settings.to_dict(),
        "data": str(data),
        "heads": heads,
        "classifier_weight": classifier_weight,
        "image_size": image_size(train_set),
        "train_pairs": len(train_set),
        "val_pairs": len(val_set),
        "versions": versions(),
        "git_commit": git_commit(),
        "hardware": hardware.summary(),
    }

    def save(trained: torch.nn.Module, epoch: int, metrics: dict[str, float]) -> None:
        save_checkpoint(
            trained,
            out / "best",
            {
                "epoch": epoch,
                "val": {k: v for k, v in metrics.items() if k.startswith("val_")},
                "label_mean": label_mean,
                "image_size": provenance["image_size"],
                "stem_frozen": model.encoder.stem_frozen,
                "provenance": provenance,
            },
        )

    best = BestAndFinetune(
        save, settings.epochs if settings.finetune_epochs else 0, settings.finetune_lr
    )
    trainer = pl.Trainer(
        max_epochs=settings.epochs + settings.finetune_epochs,
        accelerator="auto",
        devices=1,
        precision=precision,
        logger=False,
        callbacks=[best],
        num_sanity_val_steps=0,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=str(out),
    )
    loader = make_loader(train_set, settings.batch_size, shuffle=True, seed=seed)
    val_loader = make_loader(val_set, settings.batch_size, shuffle=False, seed=seed)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*does not have many workers.*")
        trainer.fit(module, loader, val_loader)
    summary = {
        "encoder": encoder,
        "heads": heads,
        "checkpoint": "best.safetensors",
        "best_epoch": best.best_epoch,
        "best": best.best_metrics,
        "history": best.history,
        "wall_s": time.time() - started,
        "provenance": provenance,
    }
    write_json_atomic(out / "train.json", summary)
    return summary
