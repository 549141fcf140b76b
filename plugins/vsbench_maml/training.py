"""How ``meta_switch`` trains its one network: MAML over three tasks, then each head alone.

The network is one ``PairModel`` with three heads on one encoder: ``mode`` (the LSD / SSD
classifier, 2 logits), ``lsd`` and ``ssd`` (pose regressors). The tasks are named after the
heads they train:

- ``lsd``: the pose loss of head ``lsd`` on LSD pairs;
- ``ssd``: the pose loss of head ``ssd`` on SSD pairs;
- ``mode``: the cross-entropy of head ``mode`` (its logits, no softmax before it) against the
  pair's domain, on the LSD and SSD pairs together.

``meta_train`` runs the meta-training through Lightning (``MetaLearning``: precision, seed and
CSV logs as in ``vsbench train``), then fine-tunes each head with everything else frozen
(``freeze_all_but``), each stage a Lightning fit of its own, and saves the network as a run
folder (``best.safetensors`` + ``best.json``) with a ``meta.json`` record beside it.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import signal
import time
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vsbench.api import MODE_SSD, Interrupted, Profile, UsageError, write_json_atomic

if TYPE_CHECKING:
    import torch

HEADS = {"mode": "classifier", "lsd": "pose", "ssd": "pose"}
POSE_TASKS = ("lsd", "ssd")
TASKS = ("lsd", "ssd", "mode")
# The reference code's starting sᵢ. Only the ``reference`` choice of ``initial_s`` uses them.
REFERENCE_S = {"lsd": -6.0, "ssd": -12.0, "mode": 0.0}
INITIAL_S = ("gradients", "balanced", "reference", "zero")
META_FILE = "meta.json"


@dataclass(frozen=True)
class MetaSettings:
    """The settings of one meta_switch fit (``MetaSwitch.fit`` documents each)."""

    meta_steps: int | None
    batch_size: int
    alpha: float
    inner_steps: int
    first_order: bool
    lr: float
    weight_decay: float
    head_epochs: int
    head_lr: float
    loss: str
    initial_s: str
    swap_fraction: float
    zero_fraction: float
    max_train_pairs: int | None
    precision: str


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_settings(settings: MetaSettings) -> None:
    """A one-line UsageError for the first setting that cannot work."""
    alpha = settings.alpha
    if not isinstance(alpha, (int, float)) or isinstance(alpha, bool) or not alpha > 0:
        raise UsageError(f"meta_switch: alpha (the inner step size) must be > 0, got {alpha!r}")
    if not math.isfinite(alpha):
        raise UsageError(f"meta_switch: alpha (the inner step size) must be finite, got {alpha!r}")
    for name, least in (("inner_steps", 1), ("meta_steps", 1), ("batch_size", 1)):
        value = getattr(settings, name)
        if name == "meta_steps" and value is None:
            continue  # the default: derived from the schedule and the data
        if not _is_int(value) or value < least:
            raise UsageError(f"meta_switch: {name} must be an integer >= {least}, got {value!r}")
    if not _is_int(settings.head_epochs) or settings.head_epochs < 0:
        raise UsageError(
            f"meta_switch: head_epochs must be an integer >= 0, got {settings.head_epochs!r}"
        )
    if settings.initial_s not in INITIAL_S:
        raise UsageError(
            f"meta_switch: unknown initial_s '{settings.initial_s}' "
            f"(allowed: {', '.join(INITIAL_S)})"
        )
    if settings.loss == "auto":
        # The task weighting is MAML's own sᵢ; a loss with learned weights of its own would
        # weight twice (and MAML refuses losses with parameters).
        raise UsageError("meta_switch: loss 'auto' has learned weights; use 'mse' or 'eq1'")


class Pairs:
    """Pairs ``indices`` of ``dataset``, with their ``labels`` and ``domains``."""

    def __init__(self, dataset: Any, indices: np.ndarray) -> None:
        self.dataset = dataset
        self.indices = np.asarray(indices, dtype=np.int64)
        self.labels = np.asarray(dataset.labels, dtype=np.float32)[self.indices]
        self.domains = np.asarray(dataset.domains)[self.indices]

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> Any:
        return self.dataset[int(self.indices[i])]


class Joined:
    """Datasets end to end: the classifier task's pairs of both domains."""

    def __init__(self, *parts: Any) -> None:
        self.parts = parts
        self.starts = np.cumsum([0, *(len(part) for part in parts)])
        self.labels = np.concatenate([np.asarray(part.labels) for part in parts])
        self.domains = np.concatenate([np.asarray(part.domains) for part in parts])

    def __len__(self) -> int:
        return int(self.starts[-1])

    def __getitem__(self, i: int) -> Any:
        part = int(np.searchsorted(self.starts, i, side="right")) - 1
        return self.parts[part][int(i - self.starts[part])]


def _pairs(path: Path, max_pairs: int | None, seed: int, role: str) -> Pairs:
    """The training pairs of dataset folder ``path``; a seeded ``max_pairs`` of them."""
    from vsbench.api import load_dataset

    dataset = load_dataset(path)
    indices = np.arange(len(dataset))
    if max_pairs is not None:
        if not _is_int(max_pairs) or max_pairs < 1:
            raise UsageError(f"max_train_pairs must be a positive integer, got {max_pairs!r}")
        if max_pairs < len(indices):
            rng = np.random.default_rng(np.random.SeedSequence([seed, 8]))
            indices = np.sort(rng.choice(indices, max_pairs, replace=False))
    pairs = Pairs(dataset, indices)
    if len(pairs) < 2:
        raise UsageError(f"meta_switch needs at least 2 {role} pairs, got {len(pairs)}")
    return pairs


def _pose_split(batch: Any) -> tuple[tuple[Any, ...], Any]:
    from vsbench.api import images_to_input

    current, reference, label, _ = batch
    return (images_to_input(current), images_to_input(reference)), label


def _domain_split(batch: Any) -> tuple[tuple[Any, ...], Any]:
    from vsbench.api import images_to_input

    current, reference, _, domain = batch
    return (images_to_input(current), images_to_input(reference)), domain


class PoseLoss:
    """The pose loss called ``name`` on float32 predictions (autocast may give bf16)."""

    def __init__(self, name: str) -> None:
        from vsbench.api import make_loss

        self.loss = make_loss(name)

    def __call__(self, prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        return self.loss(prediction.float(), label.float())


def domain_loss(logits: torch.Tensor, domain: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the classifier's raw logits (it applies log-softmax itself)."""
    import torch

    return torch.nn.functional.cross_entropy(logits.float(), domain)


def initial_log_vars(
    choice: str,
    losses: dict[str, Any],
    labels: dict[str, np.ndarray],
    gradient_norms: dict[str, float] | None = None,
) -> dict:
    """The starting sᵢ per task: ``zero``; ``reference`` (the reference code's); ``balanced``:
    the log of the loss of an untrained task (the pose loss of the training mean label, the
    cross-entropy of equal logits, log 2), where sᵢ would settle for it, so that every
    weighted task starts at weight·loss = 1; ``gradients``: the log of the norm of each
    task's gradient on the encoder at the start (``gradient_norms``), so that every weighted
    task starts pulling on the shared encoder equally hard."""
    import torch

    if choice == "zero":
        return dict.fromkeys(TASKS, 0.0)
    if choice == "reference":
        return dict(REFERENCE_S)
    if choice == "gradients":
        if gradient_norms is None:
            raise ValueError("initial_s 'gradients' needs the tasks' gradient norms")
        return {task: math.log(max(gradient_norms[task], 1e-12)) for task in TASKS}
    start = {"mode": math.log(math.log(2.0))}
    for task in POSE_TASKS:
        label = torch.from_numpy(np.asarray(labels[task], dtype=np.float32))
        constant = label.mean(0, keepdim=True).expand_as(label)
        start[task] = math.log(max(float(losses[task](constant, label)), 1e-12))
    return start


def encoder_gradient_norms(
    model: Any, losses: dict[str, Any], splits: dict[str, Any], batches: dict[str, Any]
) -> dict[str, float]:
    """Per task, the norm of its loss's gradient on the encoder's trainable parameters, on
    its support batch of ``batches`` (a meta batch), in training mode; the BatchNorm
    statistics are put back as they were, so the measurement leaves no trace."""
    import torch

    saved = {name: buffer.clone() for name, buffer in model.named_buffers()}
    shared = [p for p in model.encoder.parameters() if p.requires_grad]
    norms = {}
    for task in TASKS:
        inputs, target = splits[task](batches[task][0])
        loss = losses[task](model(*inputs)[task], target)
        grads = torch.autograd.grad(loss, shared, allow_unused=True)
        norms[task] = math.sqrt(sum(float((g.float() ** 2).sum()) for g in grads if g is not None))
    with torch.no_grad():
        for name, buffer in model.named_buffers():
            buffer.copy_(saved[name])
    return norms


def check_warm_start(epochs: Any) -> None:
    """A one-line UsageError unless ``epochs`` is None, 0 or a positive integer."""
    if epochs is not None and (not _is_int(epochs) or epochs < 0):
        raise UsageError(
            f"meta_switch: warm_start_epochs must be an integer >= 1 (or 0: none), got {epochs!r}"
        )


@contextlib.contextmanager
def warm_start_regressor(
    encoder: str, lsd: Path, out: Path, profile: Profile, seed: int, settings: dict[str, Any]
) -> Iterator[tuple[Path, dict[str, Any]]]:
    """The LSD regressor to start from, trained (or reused) as lsd_only trains it with
    ``settings``: yields ``(its run folder, its identity)``, a copy beside the artifact that
    is removed afterwards (the artifact holds the meta network alone)."""
    from vsbench.api import shared_pose_training

    folder = Path(out) / "warm_start"
    try:
        identity = shared_pose_training(encoder, lsd, folder, profile, seed, **settings)
        yield folder, identity
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def warm_start(model: Any, encoder: str, run: Path) -> None:
    """Start ``model`` from the pose regressor in run folder ``run`` (same encoder, one
    ``pose`` head): its encoder and input normalization, and its pose head for both pose
    heads; the classifier head keeps its fresh weights."""
    from vsbench.api import load_checkpoint

    source, _ = load_checkpoint(run, encoder=encoder)
    if "pose" not in source.heads:
        raise UsageError(
            f"meta_switch: warm start {run} has heads {sorted(source.heads)}; it needs 'pose'"
        )
    model.encoder.load_state_dict(source.encoder.state_dict())
    for task in POSE_TASKS:
        model.heads[task].load_state_dict(source.heads["pose"].state_dict())
    model.input_mean.copy_(source.input_mean)
    model.input_std.copy_(source.input_std)


def _loggers(run: Path, stage: str) -> list[Any]:
    from pytorch_lightning.loggers import CSVLogger

    return [CSVLogger(str(run), name="logs", version=stage)]


def _trainer(run: Path, stage: str, epochs: int, precision: str) -> Any:
    import pytorch_lightning as pl

    return pl.Trainer(
        max_epochs=epochs,
        accelerator="auto",
        devices=1,
        precision=precision,
        logger=_loggers(run, stage),
        deterministic="warn",
        num_sanity_val_steps=0,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        log_every_n_steps=1,
        default_root_dir=str(run),
    )


def _fit(trainer: Any, module: Any, loader: Any) -> None:
    trainer.fit(module, loader)
    if trainer.received_sigterm:
        raise Interrupted(signal.SIGTERM)


def _head_module(model: Any, head: str, split: Any, loss: Any, lr: float, decay: float) -> Any:
    """A Lightning module that trains ``model``'s trainable parameters (one head, once the
    rest is frozen) on ``loss`` of output ``head``."""
    import pytorch_lightning as pl
    import torch

    class HeadFinetune(pl.LightningModule):
        def __init__(self) -> None:
            super().__init__()
            self.model = model

        def training_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
            inputs, target = split(batch)
            value = loss(self.model(*inputs)[head], target)
            self.log(f"finetune_loss_{head}", value.detach(), on_step=True, batch_size=len(target))
            return value

        def configure_optimizers(self) -> torch.optim.Optimizer:
            trainable = [p for p in self.model.parameters() if p.requires_grad]
            return torch.optim.Adam(trainable, lr=lr, weight_decay=decay)

    return HeadFinetune()


def meta_train(
    encoder: str,
    data: dict[str, Path],
    run: Path,
    profile: Profile,
    seed: int,
    settings: MetaSettings,
    schedule: Any,
    init_from: tuple[Path, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Meta-train, fine-tune each head and save the network into run folder ``run``; returns
    the record also written to ``run/meta.json``. ``init_from``: ``(run folder, identity)``
    of a pose regressor to start from (``warm_start``)."""
    import pytorch_lightning as pl
    import torch

    from vsbench.api import (
        MetaLearning,
        MetaTask,
        SwappedAndZeroPairs,
        channel_stats,
        collate_pairs,
        create_model,
        freeze_all_but,
        library_output,
        meta_loader,
        resolve_precision,
        save_checkpoint,
    )

    started = time.time()
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    precision = resolve_precision(settings.precision, "auto")
    pl.seed_everything(seed, workers=True, verbose=False)

    lsd = _pairs(data["lsd"], settings.max_train_pairs, seed, "lsd")
    ssd = _pairs(data["ssd"], settings.max_train_pairs, seed + 1, "ssd")
    raw = {"lsd": lsd, "ssd": ssd, "mode": Joined(lsd, ssd)}
    datasets: dict[str, Any] = dict(raw)
    if settings.swap_fraction or settings.zero_fraction:
        # Zero pairs come labelled SSD (the goal itself is the smallest offset there is).
        datasets = {
            name: SwappedAndZeroPairs(
                pairs, settings.swap_fraction, settings.zero_fraction, seed + k
            )
            for k, (name, pairs) in enumerate(raw.items())
        }
    image_size = int(np.asarray(lsd[0][0]).shape[0])

    # A warm start replaces the encoder's weights and its input normalization: no backbone
    # weights to look for and no channel statistics to measure.
    model = create_model(
        encoder,
        HEADS,
        pretrained=schedule.pretrained and init_from is None,
        allow_random_init=schedule.allow_random_init,
    )
    if init_from is None:
        model.set_normalization(*channel_stats(raw["mode"], schedule.norm_samples, seed))
    else:
        warm_start(model, encoder, init_from[0])
    model = model.to(memory_format=torch.channels_last)

    losses: dict[str, Any] = {task: PoseLoss(settings.loss) for task in POSE_TASKS}
    losses["mode"] = domain_loss
    labels = {task: raw[task].labels for task in POSE_TASKS}
    splits = {task: _domain_split if task == "mode" else _pose_split for task in TASKS}
    # Batch size per task: at most the half of the smallest task, so a tiny dataset still runs.
    smallest_half = min(len(datasets[task]) for task in TASKS) // 2
    batch_size = min(settings.batch_size, smallest_half)
    meta_steps = settings.meta_steps
    if meta_steps is None:
        meta_steps = schedule.epochs * math.ceil(smallest_half / batch_size)
    loader = meta_loader(
        {task: datasets[task] for task in TASKS},
        batch_size,
        meta_steps,
        seed=seed,
        collate=collate_pairs,
        num_workers=schedule.num_workers,
    )
    norms = None
    if settings.initial_s == "gradients":
        norms = encoder_gradient_norms(model, losses, splits, loader.dataset[0])
    start_s = initial_log_vars(settings.initial_s, losses, labels, norms)
    tasks = [
        MetaTask(
            task,
            losses[task],
            output=task,
            initial_log_var=start_s[task],
            split=splits[task],
        )
        for task in TASKS
    ]
    meta = MetaLearning(
        model,
        tasks,
        alpha=settings.alpha,
        steps=settings.inner_steps,
        first_order=settings.first_order,
        lr=settings.lr,
        weight_decay=settings.weight_decay,
    )
    with library_output(run / "logs" / "lightning.log"):
        _fit(_trainer(run, "meta", 1, precision), meta, loader)
        learned_s = dict(zip(TASKS, meta.maml.log_vars.detach().tolist(), strict=True))

        generator = torch.Generator().manual_seed(seed)
        for k, task in enumerate(TASKS if settings.head_epochs else ()):
            freeze_all_but(model, heads=[task])
            pairs = torch.utils.data.DataLoader(
                datasets[task],
                batch_size=batch_size,
                shuffle=True,
                collate_fn=collate_pairs,
                generator=generator,
            )
            pl.seed_everything(seed + 10 + k, workers=True, verbose=False)
            head = _head_module(
                model,
                task,
                tasks[k].split,
                losses[task],
                settings.head_lr,
                settings.weight_decay,
            )
            with warnings.catch_warnings():
                # The frozen rest of the network is held in eval mode on purpose.
                warnings.filterwarnings("ignore", message=r".*module\(s\) in eval mode")
                trainer = _trainer(run, f"finetune_{task}", settings.head_epochs, precision)
                _fit(trainer, head, pairs)

    record = {
        "encoder": encoder,
        "heads": HEADS,
        "image_size": image_size,
        "precision": precision,
        "seed": seed,
        "profile": profile.name,
        "settings": {**asdict(settings), "batch_size": batch_size, "meta_steps": meta_steps},
        "initial_s": start_s,
        "initial_gradient_norms": norms,
        "learned_s": learned_s,
        "train_pairs": {task: len(raw[task]) for task in TASKS},
        "warm_start": None if init_from is None else init_from[1],
        "label_mean": {
            task: np.asarray(raw[task].labels, dtype=np.float64).mean(0).tolist()
            for task in POSE_TASKS
        },
        "mode_ssd": MODE_SSD,
        "wall_s": time.time() - started,
    }
    save_checkpoint(model, run / "best", {"image_size": image_size, "meta_switch": record})
    write_json_atomic(run / META_FILE, record)
    return record
