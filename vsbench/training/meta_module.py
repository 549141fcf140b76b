"""Meta-training with Lightning: ``MetaLearning`` (a LightningModule around ``MAML``) and the
loader of its meta batches (``MetaBatches``, ``meta_loader``).

A meta batch is ``{task name: (support batch, query batch)}``. ``MetaBatches`` makes them from
one dataset per task: each dataset is split once into two equal seeded halves
(``split_halves``), support and query; meta batch ``i`` draws ``batch_size`` samples of each
half without replacement, from a generator seeded by ``(seed, i)``, and collates each with the
task's ``collate``. Item ``i`` is therefore the same whatever the worker or process that reads
it, and an epoch of ``batches`` items is seen again, in the same order, in the next epoch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pytorch_lightning as pl
import torch
from torch.utils.data import DataLoader, Dataset, default_collate

from vsbench.errors import UsageError
from vsbench.training.maml import MAML, MetaTask, split_halves
from vsbench.training.module import make_adam


class MetaBatches(Dataset):
    """``batches`` meta batches ``{task: (support batch, query batch)}`` drawn from the
    support and query halves of ``datasets`` (one map-style dataset per task).

    ``batch_size`` (one for all tasks or one per task) is the size of each of the two batches;
    ``collate`` (one for all or one per task) turns a list of samples into a batch. A task
    whose halves hold fewer than ``batch_size`` samples is a UsageError.
    """

    def __init__(
        self,
        datasets: Mapping[str, Any],
        batch_size: int | Mapping[str, int],
        batches: int,
        seed: int = 0,
        collate: Callable[[list[Any]], Any] | Mapping[str, Callable[[list[Any]], Any]] = (
            default_collate
        ),
    ) -> None:
        if not datasets:
            raise UsageError("meta batches need at least one task dataset, got none")
        if isinstance(batches, bool) or not isinstance(batches, int) or batches < 1:
            raise UsageError(f"batches (meta batches per epoch) must be >= 1, got {batches!r}")
        self.datasets = dict(datasets)
        self.batches = batches
        self.seed = seed
        self.batch_size: dict[str, int] = {}
        self.collate: dict[str, Callable[[list[Any]], Any]] = {}
        self.halves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for option, value in (("batch_size", batch_size), ("collate", collate)):
            if isinstance(value, Mapping) and set(value) != set(self.datasets):
                raise UsageError(
                    f"{option} needs one entry per task ({', '.join(self.datasets)}), "
                    f"got {', '.join(map(str, value)) or 'none'}"
                )
        for position, (name, dataset) in enumerate(self.datasets.items()):
            size = batch_size[name] if isinstance(batch_size, Mapping) else batch_size
            if isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise UsageError(f"batch_size of task '{name}' must be >= 1, got {size!r}")
            self.batch_size[name] = size
            self.collate[name] = collate[name] if isinstance(collate, Mapping) else collate
            self.halves[name] = split_halves(
                len(dataset), (seed, position), min_half=size, name=name
            )

    def __len__(self) -> int:
        return self.batches

    def __getitem__(self, index: int) -> dict[str, tuple[Any, Any]]:
        rng = np.random.default_rng((self.seed, index))
        batch = {}
        for name, dataset in self.datasets.items():
            size = self.batch_size[name]
            support, query = (
                [dataset[int(i)] for i in rng.choice(half, size, replace=False)]
                for half in self.halves[name]
            )
            batch[name] = (self.collate[name](support), self.collate[name](query))
        return batch


def _as_is(item: Any) -> Any:
    return item


def meta_loader(
    datasets: Mapping[str, Any],
    batch_size: int | Mapping[str, int],
    batches: int,
    *,
    seed: int = 0,
    collate: Callable[[list[Any]], Any] | Mapping[str, Callable[[list[Any]], Any]] = (
        default_collate
    ),
    num_workers: int = 0,
) -> DataLoader:
    """A DataLoader of ``MetaBatches(datasets, batch_size, batches, seed, collate)``: each
    item is one meta batch, as it is (the loader batches nothing itself)."""
    return DataLoader(
        MetaBatches(datasets, batch_size, batches, seed, collate),
        batch_size=None,
        shuffle=False,
        num_workers=num_workers,
        collate_fn=_as_is,
        persistent_workers=num_workers > 0,
    )


class MetaLearning(pl.LightningModule):
    """Meta-trains ``model`` on ``tasks`` with ``MAML`` (``alpha``, ``steps``,
    ``first_order``), one meta step per meta batch, with Adam at ``lr`` on the model's
    trainable parameters (``weight_decay``) and the ``sᵢ`` (no weight decay: a decay would
    pull each ``sᵢ`` towards 0, a prior the paper does not state).

    Optimizes by hand (``manual_backward``), so the Trainer's precision, devices and seed
    apply as usual but its gradient clipping and accumulation do not. Logs per step
    ``meta_loss``, and per task ``query_loss_<task>`` (after adaptation),
    ``support_loss_<task>`` (before it) and ``s_<task>``.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        tasks: Sequence[MetaTask],
        *,
        alpha: float,
        steps: int,
        first_order: bool = False,
        lr: float = 1e-4,
        weight_decay: float = 0.0,
    ) -> None:
        super().__init__()
        self.automatic_optimization = False
        self.maml = MAML(model, tasks, alpha=alpha, steps=steps, first_order=first_order)
        self.lr = lr
        self.weight_decay = weight_decay

    @property
    def model(self) -> torch.nn.Module:
        """The network being meta-trained."""
        return self.maml.model

    def training_step(self, batch: Mapping[str, tuple[Any, Any]], batch_idx: int) -> torch.Tensor:
        optimizer = self.optimizers()
        optimizer.zero_grad()
        step = self.maml(batch)
        self.manual_backward(step.objective)
        optimizer.step()
        # A meta batch counts as one sample: the losses are already means over their batches.
        self.log("meta_loss", step.objective.detach(), on_step=True, prog_bar=True, batch_size=1)
        for index, task in enumerate(self.maml.tasks):
            values = {
                f"query_loss_{task.name}": step.query_losses[task.name],
                f"support_loss_{task.name}": step.support_losses[task.name],
                f"s_{task.name}": self.maml.log_vars[index].detach(),
            }
            self.log_dict(values, on_step=True, batch_size=1)
        return step.objective.detach()

    def configure_optimizers(self) -> torch.optim.Optimizer:
        network = [p for p in self.model.parameters() if p.requires_grad]
        groups = [{"params": network}, {"params": [self.maml.log_vars], "weight_decay": 0.0}]
        return make_adam(groups, lr=self.lr, weight_decay=self.weight_decay)
