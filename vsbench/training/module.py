"""The Lightning module that trains a pose regressor, and the callbacks of its schedule."""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Any

import pytorch_lightning as pl
import torch

from vsbench.losses import BETA, make_loss
from vsbench.metrics import pose_metrics
from vsbench.models.modules import images_to_input


class PoseRegression(pl.LightningModule):
    """Trains ``model``'s pose head ``head`` on (current, reference, label, domain) batches.

    Logs ``train_loss`` per epoch and, after each validation pass, ``val_rl``,
    ``val_median_t_m`` and ``val_median_r_rad`` over the whole validation set (gathered
    across processes under DDP).

    ``warmup_steps``: ramp the rate linearly up to ``lr`` over the first that many optimizer
    steps (``linear_warmup``; 0: none). ``train`` sets it to the schedule's ``warmup_steps``
    for a training that starts from trained weights and to 0 otherwise.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        *,
        loss: str = "mse",
        beta: float = BETA,
        lr: float = 1e-4,
        weight_decay: float = 4e-5,
        head: str = "pose",
        warmup_steps: int = 0,
    ) -> None:
        super().__init__()
        self.model = model
        self.loss_name = loss
        self.loss_fn = make_loss(loss) if loss == "auto" else make_loss(loss, beta=beta)
        self.beta = beta
        self.lr = lr
        self.weight_decay = weight_decay
        self.head = head
        self.warmup_steps = warmup_steps
        self._val_predictions: list[torch.Tensor] = []
        self._val_labels: list[torch.Tensor] = []

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        return self.model(images_to_input(current), images_to_input(reference))[self.head]

    def training_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> torch.Tensor:
        current, reference, label = batch[0], batch[1], batch[2]
        prediction = self(current, reference).float()
        loss = self.loss_fn(prediction, label)
        self.log(
            "train_loss",
            loss,
            on_step=False,
            on_epoch=True,
            prog_bar=True,
            batch_size=label.shape[0],
            sync_dist=True,
        )
        return loss

    def validation_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> None:
        current, reference, label = batch[0], batch[1], batch[2]
        self._val_predictions.append(self(current, reference).float().detach())
        self._val_labels.append(label.detach())

    def on_validation_epoch_end(self) -> None:
        if not self._val_predictions:
            return
        prediction = torch.cat(self._val_predictions)
        label = torch.cat(self._val_labels)
        self._val_predictions.clear()
        self._val_labels.clear()
        if self.trainer.world_size > 1:
            prediction = self.all_gather(prediction).reshape(-1, 6)
            label = self.all_gather(label).reshape(-1, 6)
        metrics = pose_metrics(prediction, label, self.beta)
        for name in ("rl", "median_t_m", "median_r_rad"):
            # Every process holds the same gathered values, so no further reduction is needed.
            self.log(f"val_{name}", metrics[name], prog_bar=name == "rl", rank_zero_only=False)

    def configure_optimizers(self) -> torch.optim.Optimizer | dict[str, Any]:
        network = [p for p in self.model.parameters() if p.requires_grad]
        # The loss's own parameters (Eq. 2's ŝᵢ) take no weight decay: see AutoBalanceLoss.
        balance = [p for p in self.loss_fn.parameters() if p.requires_grad]
        groups = [{"params": network}]
        if balance:
            groups.append({"params": balance, "weight_decay": 0.0})
        optimizer = make_adam(groups, lr=self.lr, weight_decay=self.weight_decay)
        if not self.warmup_steps:
            return optimizer  # no scheduler at all: a training from scratch runs as before
        warmup = linear_warmup(optimizer, self.warmup_steps)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": warmup, "interval": "step"}}


def linear_warmup(
    optimizer: torch.optim.Optimizer, steps: int
) -> torch.optim.lr_scheduler.LambdaLR:
    """Scales every group's rate by ``(k + 1) / steps`` at optimizer step ``k`` (from 0), and
    by 1 from step ``steps - 1`` on; step it after every optimizer step.

    Adam's first steps move every weight by about the rate whatever its gradient, which
    undoes much of what trained weights know; at a fraction of the rate they move little while
    Adam's moment estimates fill in.
    """
    if steps < 1:
        raise ValueError(f"a warm-up needs at least 1 step (got {steps})")
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: min(1.0, (step + 1) / steps))


def make_adam(parameters: Any, lr: float, weight_decay: float) -> torch.optim.Optimizer:
    """Adam, fused into one kernel where torch offers it for the parameters' device.

    On a 2-core CPU the unfused step of VGG16's 134 M parameters took longer than its
    forward pass; fused, about a tenth of that.
    """
    parameters = list(parameters)
    try:
        return torch.optim.Adam(parameters, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(parameters, lr=lr, weight_decay=weight_decay)


class BestAndFinetune(pl.Callback):
    """Keeps the weights with the lowest validation RL (in memory, and on disk on rank 0), and
    at epoch ``finetune_from`` restarts Adam at ``finetune_lr`` from those weights (a warm-up's
    scheduler, too, takes ``finetune_lr`` as its base rate)."""

    def __init__(self, save: Any, finetune_from: int, finetune_lr: float) -> None:
        self.save = save  # save(model, epoch, metrics): writes the checkpoint
        self.finetune_from = finetune_from
        self.finetune_lr = finetune_lr
        self.best_rl = float("inf")
        self.best_epoch = -1
        self.best_metrics: dict[str, float] = {}
        self.best_state: dict[str, torch.Tensor] | None = None
        self.history: list[dict[str, float]] = []

    def on_validation_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if trainer.sanity_checking or "val_rl" not in trainer.callback_metrics:
            return
        metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
        epoch = trainer.current_epoch
        self.history.append({"epoch": epoch, **metrics})
        if metrics["val_rl"] < self.best_rl:
            self.best_rl = metrics["val_rl"]
            self.best_epoch = epoch
            self.best_metrics = metrics
            self.best_state = {k: v.detach().clone() for k, v in module.state_dict().items()}
            if trainer.is_global_zero:
                self.save(module.model, epoch, metrics)

    def on_train_epoch_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if trainer.current_epoch != self.finetune_from or self.finetune_from <= 0:
            return
        if self.best_state is not None:
            module.load_state_dict(self.best_state)
        for optimizer in trainer.optimizers:
            optimizer.state = defaultdict(dict)
            for group in optimizer.param_groups:
                group["lr"] = self.finetune_lr
        for config in trainer.lr_scheduler_configs:
            # A warm-up sets each rate to its base times the step's factor at every step: on
            # stage 1's base it would put stage 1's rate back at the next step. A warm-up not
            # over yet goes on at the stage-2 rate.
            scheduler = config.scheduler
            scheduler.base_lrs = [self.finetune_lr] * len(scheduler.base_lrs)
            if isinstance(scheduler, torch.optim.lr_scheduler.LambdaLR):
                for group, factor in zip(
                    scheduler.optimizer.param_groups, scheduler.lr_lambdas, strict=True
                ):
                    group["lr"] = self.finetune_lr * factor(scheduler.last_epoch)


class Throughput(pl.Callback):
    """Training samples per second: wall time between the ends of consecutive training
    batches (data loading included), after ``warmup`` batches; validation is not counted."""

    def __init__(self, warmup: int = 2) -> None:
        self.warmup = warmup
        self.seen_batches = 0
        self.samples = 0
        self.seconds = 0.0
        self._last: float | None = None

    def on_train_epoch_start(self, trainer: pl.Trainer, module: Any) -> None:
        self._last = None

    def on_train_batch_end(
        self, trainer: pl.Trainer, module: Any, outputs: Any, batch: Any, idx: int
    ) -> None:
        now = time.perf_counter()
        self.seen_batches += 1
        if self._last is not None and self.seen_batches > self.warmup:
            self.seconds += now - self._last
            self.samples += int(batch[2].shape[0])
        self._last = now

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else float("nan")


class ReportProgress(pl.Callback):
    """Calls ``report(TrainProgress)`` as training batches finish, at most every ``every_s``
    seconds (and at the end of each epoch, and once when training ends), on rank 0 only.

    The ETA counts the training batches left at the speed so far and the validation passes
    left at the duration of the last one; before a pass has run, a validation batch is taken
    as a third of a training batch (a forward pass without backward and optimizer step).
    """

    def __init__(
        self, report: Any, epochs: int, batches: int, val_batches: int, every_s: float = 0.5
    ) -> None:
        self.report = report
        self.epochs = epochs
        self.batches = batches
        self.val_batches = val_batches
        self.every_s = every_s
        self.train_seconds = 0.0  # over the timed batches (the first of the fit is not)
        self.timed_batches = 0
        self.timed_samples = 0
        self.val_pass_s: float | None = None
        self.val_passes = 0
        self._last: float | None = None
        self._val_started = 0.0
        self._reported = 0.0
        self._position = (1, 0)

    def on_train_epoch_start(self, trainer: pl.Trainer, module: Any) -> None:
        self._last = time.perf_counter()

    def on_train_batch_end(
        self, trainer: pl.Trainer, module: Any, outputs: Any, batch: Any, idx: int
    ) -> None:
        now = time.perf_counter()
        first = trainer.current_epoch == 0 and idx == 0
        if self._last is not None and not first:  # the first batch pays one-off set-up costs
            self.train_seconds += now - self._last
            self.timed_batches += 1
            self.timed_samples += int(batch[2].shape[0])
        self._last = now
        self._position = (trainer.current_epoch + 1, idx + 1)
        if now - self._reported >= self.every_s or idx + 1 == self.batches:
            self._send(trainer, now)

    def on_validation_epoch_start(self, trainer: pl.Trainer, module: Any) -> None:
        self._val_started = time.perf_counter()

    def on_validation_epoch_end(self, trainer: pl.Trainer, module: Any) -> None:
        if not trainer.sanity_checking:
            self.val_pass_s = time.perf_counter() - self._val_started
            self.val_passes += 1

    def on_train_end(self, trainer: pl.Trainer, module: Any) -> None:
        self._send(trainer, time.perf_counter(), done=True)

    def eta_s(self, epoch: int, batch: int) -> float | None:
        """Seconds of training left after batch ``batch`` of epoch ``epoch``."""
        if not self.timed_batches:
            return None
        per_batch = self.train_seconds / self.timed_batches
        batches_left = (self.epochs - epoch) * self.batches + (self.batches - batch)
        val_pass = self.val_pass_s
        if val_pass is None:
            val_pass = self.val_batches * per_batch / 3
        return batches_left * per_batch + max(self.epochs - self.val_passes, 0) * val_pass

    def _send(self, trainer: pl.Trainer, now: float, done: bool = False) -> None:
        self._reported = now
        if not trainer.is_global_zero:
            return
        from vsbench.training.progress import TrainProgress

        epoch, batch = self._position
        speed = self.timed_samples / self.train_seconds if self.train_seconds > 0 else None
        self.report(
            TrainProgress(
                epoch=epoch,
                epochs=self.epochs,
                batch=batch,
                batches=self.batches,
                samples_per_s=speed,
                eta_s=0.0 if done else self.eta_s(epoch, batch),
                done=done,
            )
        )
