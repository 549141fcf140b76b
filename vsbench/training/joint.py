"""Training a model whose heads include a domain classifier (``mode``: 0 = lsd, 1 = ssd).

``vsbench.training.train`` fits a pose head by default; a switching method may also need a
classifier, alone (cnn_switch) or beside the pose head (implicit_switch). This is that path:
``train`` with these heads and a Lightning module that adds the cross-entropy, so a run folder
looks the same: ``best.safetensors`` + ``best.json`` and ``train.json``. Plugins reach it as
``vsbench.api.shared_joint_training`` (trained once per identity, as pose regressors are).

A custom Lightning module (``train(..., make_module=...)``) follows ``JointRegression``: its
``training_step`` returns the loss, and validation must log ``val_rl``, the score (lower is
better) by which the best checkpoint is kept.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from vsbench.models.modules import images_to_input
from vsbench.profiles import Profile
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
    profile: Profile,
    seed: int = 0,
    **overrides: Any,
) -> None:
    """Train ``encoder`` with a ``mode`` classifier head (and a ``pose`` head when
    ``with_pose``) on dataset folder ``data``; write the run folder ``out``. ``overrides``
    replace fields of the profile's training schedule, as in ``train``."""
    heads = {MODE_HEAD: "classifier", **({POSE_HEAD: "pose"} if with_pose else {})}

    def make_module(model: torch.nn.Module, settings: Any) -> JointRegression:
        return JointRegression(
            model,
            with_pose=with_pose,
            classifier_weight=classifier_weight,
            loss=settings.loss,
            lr=settings.lr,
            weight_decay=settings.weight_decay,
        )

    from vsbench.training.train import train

    train(
        encoder,
        data,
        out,
        schedule=profile.training,
        seed=seed,
        devices=1,
        progress=False,
        heads=heads,
        make_module=make_module,
        **overrides,
    )
