"""``train``: fit a pose regressor with Lightning; ``evaluate``: score a trained run on a dataset.

A run folder (``out``) holds, once ``train`` returns:
- ``best.safetensors`` + ``best.json``: the weights with the lowest validation RL and what
  rebuilding them needs (encoder, heads, input normalization, the training mean label, the
  provenance);
- ``train.json``: settings, per-epoch validation history, best epoch and metrics, throughput,
  precision and provenance;
- ``logs/metrics.csv`` (and ``logs/tensorboard/`` where TensorBoard is installed);
- ``logs/lightning.log``: Lightning's log lines and the library warnings of the training,
  which stay out of the terminal (``vsbench.quiet``).

A training cut short by a signal raises ``vsbench.interrupts.Interrupted`` (SIGTERM always;
SIGINT inside ``raise_on_signals``, as on the command line): ``train`` neither returns nor
writes ``train.json`` for it.
"""

from __future__ import annotations

import contextlib
import gc
import importlib.util
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vsbench.atomic import write_json_atomic
from vsbench.errors import UsageError
from vsbench.interrupts import Interrupted
from vsbench.profiles import TrainingSchedule, get_profile
from vsbench.provenance import git_commit, versions
from vsbench.quiet import library_output
from vsbench.training.precision import resolve_precision
from vsbench.training.progress import TrainProgress
from vsbench.training.results import TRAIN_FILE, EvalResult, TrainResult


def _dataset(data: Any) -> tuple[Any, str]:
    from vsbench.training.data import load_pairs

    if isinstance(data, (str, Path)):
        return load_pairs(data), str(data)
    return data, type(data).__name__


def _loggers(out: Path) -> list[Any]:
    from pytorch_lightning.loggers import CSVLogger, TensorBoardLogger

    loggers: list[Any] = [CSVLogger(str(out), name="logs", version="")]
    if importlib.util.find_spec("tensorboard") is not None:
        loggers.append(TensorBoardLogger(str(out / "logs"), name="tensorboard", version=""))
    return loggers


def _fit(trainer: Any, module: Any, train_loader: Any, val_loader: Any) -> None:
    """``trainer.fit``, raising ``Interrupted`` where a SIGTERM cut it short."""
    try:
        from pytorch_lightning.utilities.exceptions import SIGTERMException
    except ImportError:  # an older Lightning: fit returns, and received_sigterm tells
        SIGTERMException = ()  # noqa: N806 (catches nothing)

    try:
        trainer.fit(module, train_loader, val_loader)
    except SIGTERMException:
        # Without vsbench's handler (``vsbench.interrupts``), Lightning answers SIGTERM by
        # stopping at the next batch with this SystemExit, whose exit status is 0.
        raise Interrupted(signal.SIGTERM) from None
    if trainer.received_sigterm:
        # Lightning let fit return after a SIGTERM (in the last batch, or an older version).
        raise Interrupted(signal.SIGTERM)


def train(
    encoder: str,
    data: str | Path | Any,
    out: str | Path,
    *,
    schedule: TrainingSchedule | None = None,
    val_data: str | Path | Any | None = None,
    seed: int = 0,
    pretrained: bool | str | Path | None = None,
    allow_random_init: bool | None = None,
    precision: str = "auto",
    accelerator: str = "auto",
    devices: int | str = "auto",
    strategy: str = "auto",
    num_nodes: int = 1,
    progress: bool | Callable[[TrainProgress], None] = True,
    heads: Any = ("pose",),
    make_module: Any = None,
    swap_fraction: float = 0.0,
    zero_fraction: float = 0.0,
    init_from: str | Path | None = None,
    max_train_pairs: int | None = None,
    heads_only: bool = False,
    **overrides: Any,
) -> TrainResult:
    """Train encoder ``encoder`` with a pose head on ``data``; write the run folder ``out``.

    ``swap_fraction`` / ``zero_fraction``: shares of training pairs served swapped (with the
    inverse label) and as (I*, I*) with label 0 (``SwappedAndZeroPairs``).

    ``max_train_pairs``: train on a seeded random subset of this many training pairs (where a
    profile cannot afford them all; validation is unchanged).

    ``init_from``: a run folder of the same encoder and heads whose weights (input
    normalization included) training starts from, e.g. an LSD regressor fine-tuned on SSD.
    Such a training ramps its rate up linearly over its first ``warmup_steps`` optimizer steps
    (a schedule field, 100 by default; 0: none); one from scratch or ImageNet weights does not.
    ``provenance.warmup_steps`` in ``train.json`` records the steps that ran (0: none).

    ``heads_only``: train the heads (a pose head's FC layers) and hold the encoder frozen, as
    the paper fine-tuned its simulation-trained network on 100 real pairs; with ``init_from``.

    ``heads`` and ``make_module(model, settings)`` (a Lightning module; by default
    ``PoseRegression``) let a method train other heads the same way, e.g. a domain classifier
    (``vsbench.training.joint``). The module's contract: ``training_step`` returns the loss;
    validation logs ``val_rl``, the score (lower is better) by which ``best.safetensors`` is
    kept (an epoch without it keeps nothing); the model is ``module.model``, the
    ``PairModel`` passed in, since that is what the checkpoint saves; its optimizers take
    the resolved schedule's ``lr`` and ``weight_decay`` from ``settings``, and the fine-tune
    stage restarts them at ``finetune_lr`` from the best weights. A module built on
    ``PoseRegression`` gets the warm-up: ``train`` sets its ``warmup_steps``. ``PoseRegression`` and
    ``JointRegression`` (both in ``vsbench.api``) are the models to follow.

    ``data`` / ``val_data``: dataset folders or dataset objects; without ``val_data`` the
    schedule's ``val_fraction`` of ``data`` (a seeded split) validates. ``schedule`` defaults
    to the quick profile's (``vsbench.profiles``); ``overrides`` replace its fields
    (``epochs``, ``finetune_epochs``, ``batch_size``, ``lr``, ``loss``, ...).
    ``pretrained`` / ``allow_random_init`` default to the schedule's. ``accelerator``,
    ``devices``, ``strategy`` and ``num_nodes`` go to Lightning as they are. Returns the
    record that is also written to ``train.json``.

    ``progress``: True shows Lightning's progress bar and model summary, False nothing; a
    callable is called with a ``TrainProgress`` (epoch, batch, samples/s, the training's own
    ETA) as batches finish, at most twice a second, and once more when training ends (the
    suite display shows these).
    """
    import pytorch_lightning as pl

    from vsbench import hardware
    from vsbench.metrics import constant_predictor_metrics
    from vsbench.models.checkpoint import save_checkpoint
    from vsbench.models.factory import create_model
    from vsbench.training.data import (
        PairSubset,
        SwappedAndZeroPairs,
        channel_stats,
        image_size,
        make_loader,
        split_train_val,
        subsample,
    )
    from vsbench.training.module import (
        BestAndFinetune,
        PoseRegression,
        ReportProgress,
        Throughput,
    )

    started = time.time()
    # Earlier trainings in this process (a method may train several networks) leave their
    # models in reference cycles with their trainers: free them before building another.
    gc.collect()
    base = schedule if schedule is not None else get_profile("quick").training
    settings = base.with_overrides(**overrides)
    if settings.epochs < 1 or settings.finetune_epochs < 0 or settings.batch_size < 1:
        raise UsageError(
            f"epochs must be >= 1, finetune_epochs >= 0 and batch_size >= 1 (got "
            f"{settings.epochs}, {settings.finetune_epochs}, {settings.batch_size})"
        )
    if not isinstance(settings.warmup_steps, int) or settings.warmup_steps < 0:
        raise UsageError(f"warmup_steps must be an integer >= 0 (got {settings.warmup_steps!r})")
    # Only trained weights have something for Adam's first full-rate steps to undo.
    warmup_steps = settings.warmup_steps if init_from is not None else 0
    pretrained = settings.pretrained if pretrained is None else pretrained
    allow_random_init = (
        settings.allow_random_init if allow_random_init is None else allow_random_init
    )
    precision = resolve_precision(precision, accelerator)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    pl.seed_everything(seed, workers=True, verbose=False)
    dataset, data_name = _dataset(data)
    if val_data is None:
        train_set, val_set = split_train_val(dataset, settings.val_fraction, seed)
        val_name = f"{data_name} (seeded {settings.val_fraction:g} split)"
    else:
        train_set = PairSubset(dataset, np.arange(len(dataset)))
        val_set, val_name = _dataset(val_data)
    if max_train_pairs is not None:
        train_set = subsample(train_set, max_train_pairs, seed)
    mean, std = channel_stats(train_set, settings.norm_samples, seed)
    label_mean = np.asarray(train_set.labels, dtype=np.float64).mean(0).tolist()
    if swap_fraction or zero_fraction:
        train_set = SwappedAndZeroPairs(train_set, swap_fraction, zero_fraction, seed)

    model = create_model(encoder, heads, pretrained=pretrained, allow_random_init=allow_random_init)
    model.set_normalization(mean, std)
    if init_from is not None:
        from vsbench.models.checkpoint import load_weights

        load_weights(model, init_from)
        mean = model.input_mean.flatten().tolist()
        std = model.input_std.flatten().tolist()
    if heads_only:
        from vsbench.models.freeze import freeze_all_but

        if init_from is None:
            raise UsageError("training the heads alone needs init_from (a trained run folder)")
        freeze_all_but(model, heads=list(model.heads))
    model = model.to(memory_format=torch.channels_last)
    if make_module is None:
        module = PoseRegression(
            model,
            loss=settings.loss,
            lr=settings.lr,
            weight_decay=settings.weight_decay,
            warmup_steps=warmup_steps,
        )
    else:
        module = make_module(model, settings)
        if isinstance(module, PoseRegression):
            module.warmup_steps = warmup_steps

    provenance: dict[str, Any] = {
        "model": model.provenance,
        "heads": heads if isinstance(heads, dict) else list(heads),
        "precision": precision,
        "seed": seed,
        "schedule": settings.to_dict(),
        "augmentation": {"swap_fraction": swap_fraction, "zero_fraction": zero_fraction},
        "max_train_pairs": max_train_pairs,
        "init_from": None if init_from is None else str(init_from),
        "heads_only": heads_only,
        "warmup_steps": warmup_steps,
        "data": data_name,
        "val_data": val_name,
        "image_size": image_size(train_set),
        "train_pairs": len(train_set),
        "val_pairs": len(val_set),
        "lightning": {
            "accelerator": accelerator,
            "devices": devices,
            "strategy": strategy,
            "num_nodes": num_nodes,
        },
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
    throughput = Throughput()
    train_loader = make_loader(
        train_set, settings.batch_size, shuffle=True, seed=seed, num_workers=settings.num_workers
    )
    val_loader = make_loader(
        val_set, settings.batch_size, shuffle=False, seed=seed, num_workers=settings.num_workers
    )
    callbacks: list[Any] = [best, throughput]
    if callable(progress):
        epochs = settings.epochs + settings.finetune_epochs
        callbacks.append(ReportProgress(progress, epochs, len(train_loader), len(val_loader)))
    show_bar = progress is True
    with library_output(out / "logs" / "lightning.log"):
        trainer = pl.Trainer(
            max_epochs=settings.epochs + settings.finetune_epochs,
            accelerator=accelerator,
            devices=devices,
            strategy=strategy,
            num_nodes=num_nodes,
            precision=precision,
            logger=_loggers(out),
            callbacks=callbacks,
            deterministic="warn",
            num_sanity_val_steps=0,
            enable_checkpointing=False,
            enable_progress_bar=show_bar,
            enable_model_summary=show_bar,
            log_every_n_steps=1,
            default_root_dir=str(out),
        )
        _fit(trainer, module, train_loader, val_loader)

    constant = constant_predictor_metrics(label_mean, val_set.labels)
    result = TrainResult(
        run=out,
        encoder=encoder,
        schedule=settings,
        precision=precision,
        best_epoch=best.best_epoch,
        best=best.best_metrics,
        history=best.history,
        constant_predictor_val=constant,
        train_pairs=len(train_set),
        val_pairs=len(val_set),
        train_samples_per_s=throughput.samples_per_s,
        wall_s=time.time() - started,
        input_mean=mean,
        input_std=std,
        label_mean=label_mean,
        model=model.provenance,
        provenance=provenance,
    )
    if trainer.is_global_zero:
        write_json_atomic(out / TRAIN_FILE, result.to_dict())
    return result


def _autocast(precision: str, device: torch.device) -> Any:
    if precision == "bf16-mixed":
        return torch.autocast(device.type, dtype=torch.bfloat16)
    if precision == "16-mixed":
        return torch.autocast(device.type, dtype=torch.float16)
    return contextlib.nullcontext()


class _ShuffledReferences:
    """``dataset`` with the reference image of pair ``i`` taken from pair ``mapping[i]``; the
    current image, label and domain stay pair ``i``'s. Reads pairs on demand (no copy)."""

    def __init__(self, dataset: Any, mapping: np.ndarray) -> None:
        self.dataset = dataset
        self.mapping = mapping

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int) -> tuple[Any, Any, Any, int]:
        current, _, label, domain = self.dataset[i]
        reference = self.dataset[int(self.mapping[i])][1]
        return current, reference, label, domain


def evaluate(
    run: str | Path,
    data: str | Path | Any,
    *,
    batch_size: int = 64,
    precision: str = "auto",
    device: str = "cpu",
    timing_pairs: int = 20,
    seed: int = 0,
) -> EvalResult:
    """RL, median errors and inference time of the checkpoint in ``run`` on ``data``.

    ``run``: a run folder written by ``train`` (its best checkpoint) or a checkpoint path.
    Also gives the constant predictor's metrics (the training mean label) as the baseline,
    a 95 % bootstrap interval of RL over the pairs, and RL with shuffled references: every
    pair scored again with the reference image of another pair (``seed`` draws both the
    derangement and the bootstrap resamples).
    """
    from vsbench.metrics import (
        bootstrap_mean_ci,
        constant_predictor_metrics,
        derangement,
        pair_losses,
        pose_metrics,
    )
    from vsbench.models.checkpoint import checkpoint_paths, load_checkpoint
    from vsbench.models.modules import images_to_input
    from vsbench.training.data import make_loader

    model, meta = load_checkpoint(run)
    dataset, data_name = _dataset(data)
    target = torch.device(device)
    precision = resolve_precision(precision, "cpu" if target.type == "cpu" else "gpu")
    model = model.to(target, memory_format=torch.channels_last).eval()

    def predict(current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        current = images_to_input(current.to(target))
        reference = images_to_input(reference.to(target))
        with _autocast(precision, target):
            return model(current, reference)["pose"].float()

    def predict_all(pairs: Any) -> tuple[torch.Tensor, torch.Tensor, float]:
        """Predictions and labels of every pair in order, and the seconds inference took."""
        predictions, labels = [], []
        seconds = 0.0
        for current, reference, label, _ in make_loader(pairs, batch_size, shuffle=False, seed=0):
            start = time.perf_counter()
            predictions.append(predict(current, reference).cpu())
            if target.type == "cuda":
                torch.cuda.synchronize()
            seconds += time.perf_counter() - start
            labels.append(label)
        return torch.cat(predictions), torch.cat(labels), seconds

    rl_shuffled: float | None = None
    rl_shuffled_ci: tuple[float, float] | None = None
    with library_output(), torch.inference_mode():
        prediction, label, seconds = predict_all(dataset)
        if len(dataset) >= 2:
            # No pair keeps its own reference: a model that reads I* cannot score as before.
            shuffled = _ShuffledReferences(dataset, derangement(len(dataset), seed))
            shuffled_prediction, _, _ = predict_all(shuffled)
            rl_shuffled = pose_metrics(shuffled_prediction, label)["rl"]
            rl_shuffled_ci = bootstrap_mean_ci(pair_losses(shuffled_prediction, label), seed=seed)
        single = []
        for i in range(min(timing_pairs, len(dataset)) + 1):
            current, reference = (
                torch.from_numpy(np.array(x))[None] for x in dataset[i % len(dataset)][:2]
            )
            start = time.perf_counter()
            predict(current, reference)
            if target.type == "cuda":
                torch.cuda.synchronize()
            if i:  # the first call pays one-off setup costs
                single.append(time.perf_counter() - start)
    metrics = pose_metrics(prediction, label)
    constant = constant_predictor_metrics(meta["label_mean"], label) if "label_mean" in meta else {}
    return EvalResult(
        encoder=meta["encoder"],
        checkpoint=str(checkpoint_paths(run)[0]),
        data=data_name,
        n=metrics["n"],
        rl=metrics["rl"],
        rl_ci=bootstrap_mean_ci(pair_losses(prediction, label), seed=seed),
        rl_shuffled=rl_shuffled,
        rl_shuffled_ci=rl_shuffled_ci,
        median_t_m=metrics["median_t_m"],
        median_r_rad=metrics["median_r_rad"],
        constant_rl=constant.get("rl"),
        constant_median_t_m=constant.get("median_t_m"),
        constant_median_r_rad=constant.get("median_r_rad"),
        ms_per_pair=1000 * seconds / max(len(label), 1),
        ms_per_pair_batch1=1000 * float(np.median(single)) if single else None,
        batch_size=batch_size,
        precision=precision,
        device=str(target),
        seed=seed,
    )
