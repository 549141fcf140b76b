"""Model-agnostic meta-learning (MAML, Finn et al. 2017) on a parameter dict.

``MAML`` wraps any ``nn.Module`` and a list of ``MetaTask``: each task names its loss, the
model output it reads and how its batches split into model inputs and a target. One meta
step (``MAML.forward``) takes, per task, a support batch and a query batch and returns

    Σᵢ Lᵢ(query, θ'ᵢ)·exp(−sᵢ) + sᵢ,    θ'ᵢ = k plain SGD steps of size α from θ on support

with one learned ``sᵢ`` per task (``MAML.log_vars``, the homoscedastic weighting of Eq. 2).

The inner loop never copies the module: it keeps the adapted weights in a dict
``{parameter name: tensor}`` and runs the model on it through ``torch.func.functional_call``.
Only parameters with ``requires_grad`` take part: frozen ones keep the module's own tensors
in every pass. Second order by default (the inner gradients are part of the graph, so the
meta-gradient holds the Hessian-vector terms); ``first_order=True`` detaches them (FOMAML:
the meta-gradient is the query gradient at θ'ᵢ).

BatchNorm (any buffer a forward pass updates in place):

- every pass normalizes as the module's mode says: in training mode the support and the
  query passes both use the statistics of their own batch, so that adaptation and its
  evaluation see the same normalization (that of ordinary training); in eval mode both use
  the running statistics and nothing is updated;
- the running statistics are updated only by each task's first support pass, the one that
  runs with θ itself; the later inner passes and the query pass run on throwaway copies of
  the buffers. The stored weights are θ, not any θ'ᵢ: after meta-training it is θ that is
  fine-tuned and deployed (with eval-mode BatchNorm), so the running statistics must
  describe θ's activations. This also makes one update per task per meta step, whatever k.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.func import functional_call

from vsbench.errors import UsageError, unknown_choice

Params = dict[str, torch.Tensor]


def inputs_and_target(batch: Sequence[Any]) -> tuple[tuple[Any, ...], Any]:
    """The default ``MetaTask.split``: a batch ``(input, ..., input, target)`` gives the model
    inputs ``(input, ..., input)`` and the target."""
    return tuple(batch[:-1]), batch[-1]


@dataclass(frozen=True)
class MetaTask:
    """One task of the meta-objective.

    ``loss(prediction, target)`` returns a scalar; it must have no trainable parameters of its
    own (the task weighting is ``sᵢ``). ``output``: the entry of the model's output dict the
    task predicts with (None: the model's output as it is). ``split(batch)`` returns
    ``(model inputs, target)``. ``initial_log_var``: the starting ``sᵢ`` (0: weight 1).
    """

    name: str
    loss: Callable[[Any, Any], torch.Tensor]
    output: str | None = None
    initial_log_var: float = 0.0
    split: Callable[[Any], tuple[tuple[Any, ...], Any]] = inputs_and_target


@dataclass
class MetaStep:
    """What one meta step computed: the objective to backpropagate, and per task the query
    loss after adaptation and the support loss before it (both detached)."""

    objective: torch.Tensor
    query_losses: dict[str, torch.Tensor]
    support_losses: dict[str, torch.Tensor]


def check_alpha(alpha: Any) -> float:
    """``alpha`` as a float, or a UsageError unless it is a finite number > 0."""
    valid = isinstance(alpha, (int, float)) and not isinstance(alpha, bool)
    if not valid or not math.isfinite(alpha) or alpha <= 0:
        raise UsageError(f"alpha (the inner step size) must be a number > 0, got {alpha!r}")
    return float(alpha)


def check_steps(steps: Any) -> int:
    """``steps`` as an int, or a UsageError unless it is an integer >= 1."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise UsageError(f"steps (inner steps per task) must be an integer >= 1, got {steps!r}")
    return int(steps)


def split_halves(
    samples: int | Sequence[int] | np.ndarray,
    seed: int | Sequence[int],
    *,
    min_half: int = 1,
    name: str = "task",
) -> tuple[np.ndarray, np.ndarray]:
    """Two disjoint seeded random halves ``(support, query)`` of equal size, each sorted.

    ``samples``: a task's dataset size (indices ``0 .. n-1``) or its indices. Of an odd
    number, one sample is in neither half. UsageError where a half would hold fewer than
    ``min_half`` samples (``name`` names the task in the message).
    """
    if isinstance(samples, (int, np.integer)):
        indices = np.arange(int(samples))
    else:
        indices = np.asarray(samples)
    half = len(indices) // 2
    if half < max(min_half, 1):
        need = max(min_half, 1)
        raise UsageError(
            f"task '{name}' has {len(indices)} samples; its support and query halves need "
            f"{need} each, so at least {2 * need} samples"
        )
    order = np.random.default_rng(seed).permutation(len(indices))
    return np.sort(indices[order[:half]]), np.sort(indices[order[half : 2 * half]])


class MAML(nn.Module):
    """MAML over ``tasks`` for ``model``: ``steps`` inner SGD steps of size ``alpha`` on each
    task's support batch, then the weighted query losses (see the module docstring).

    ``log_vars`` (one ``sᵢ`` per task, in the order of ``tasks``) is a parameter of this
    module; ``model``'s parameters are too, as ``model.*``. Give both to the meta optimizer.
    """

    def __init__(
        self,
        model: nn.Module,
        tasks: Sequence[MetaTask],
        *,
        alpha: float,
        steps: int,
        first_order: bool = False,
    ) -> None:
        super().__init__()
        tasks = list(tasks)
        if not tasks:
            raise UsageError("MAML needs at least one task, got none")
        names = [task.name for task in tasks]
        duplicates = sorted({name for name in names if names.count(name) > 1})
        if duplicates:
            raise UsageError(f"task names must be unique, got {', '.join(duplicates)} twice")
        for task in tasks:
            if isinstance(task.loss, nn.Module) and any(
                p.requires_grad for p in task.loss.parameters()
            ):
                raise UsageError(
                    f"the loss of task '{task.name}' has trainable parameters; MAML weights "
                    "tasks with its own sᵢ, so give each task a loss without parameters"
                )
            if not math.isfinite(task.initial_log_var):
                raise UsageError(
                    f"initial_log_var of task '{task.name}' must be finite, "
                    f"got {task.initial_log_var!r}"
                )
        self.model = model
        self.tasks = tasks
        self.alpha = check_alpha(alpha)
        self.steps = check_steps(steps)
        self.first_order = bool(first_order)
        self.log_vars = nn.Parameter(torch.tensor([task.initial_log_var for task in tasks]))

    def task(self, task: MetaTask | str) -> MetaTask:
        """The task called ``task`` (or ``task`` itself)."""
        if isinstance(task, MetaTask):
            return task
        for candidate in self.tasks:
            if candidate.name == task:
                return candidate
        raise unknown_choice("task", str(task), [t.name for t in self.tasks])

    def adaptable_parameters(self) -> Params:
        """The model's parameters that the inner loop adapts: those with ``requires_grad``."""
        return {name: p for name, p in self.model.named_parameters() if p.requires_grad}

    def task_loss(
        self,
        task: MetaTask | str,
        batch: Any,
        params: Params | None = None,
        buffers: Params | None = None,
    ) -> torch.Tensor:
        """``task``'s loss on ``batch`` with the model's weights replaced by ``params`` and its
        buffers by ``buffers`` where given (the module's own tensors elsewhere)."""
        task = self.task(task)
        inputs, target = task.split(batch)
        if params is None and buffers is None:
            outputs = self.model(*inputs)
        else:
            outputs = functional_call(self.model, (params or {}, buffers or {}), tuple(inputs))
        if task.output is not None:
            if not isinstance(outputs, Mapping) or task.output not in outputs:
                returned = ", ".join(outputs) if isinstance(outputs, Mapping) else "one tensor"
                raise UsageError(
                    f"task '{task.name}' reads output '{task.output}', which the model does "
                    f"not return (it returns: {returned})"
                )
            outputs = outputs[task.output]
        return task.loss(outputs, target)

    def adapt(
        self, task: MetaTask | str, support: Any, steps: int | None = None
    ) -> tuple[Params, torch.Tensor]:
        """``θ'``: ``steps`` (default ``self.steps``) inner steps on ``support`` from the
        model's weights; returns the adapted parameters and the support loss before them."""
        params, before, _ = self._adapt(self.task(task), support, steps)
        return params, before

    def _adapt(
        self, task: MetaTask, support: Any, steps: int | None
    ) -> tuple[Params, torch.Tensor, Params]:
        """``adapt``, plus the throwaway buffers that every pass after the first one used."""
        steps = self.steps if steps is None else check_steps(steps)
        params = self.adaptable_parameters()
        names = list(params)
        # Adaptation needs gradients even where the caller evaluates under no_grad.
        with torch.enable_grad():
            # The first pass runs with θ on the module's own buffers: it alone moves the
            # running statistics (see the module docstring).
            loss = before = self.task_loss(task, support, params)
            scratch = {name: b.clone() for name, b in self.model.named_buffers()}
            for step in range(steps):
                if step:
                    loss = self.task_loss(task, support, params, scratch)
                if not names:
                    break
                grads = torch.autograd.grad(
                    loss,
                    [params[name] for name in names],
                    create_graph=not self.first_order,
                    allow_unused=True,  # e.g. the heads of the other tasks
                )
                params = {
                    name: params[name] if grad is None else params[name] - self.alpha * grad
                    for name, grad in zip(names, grads, strict=True)
                }
        return params, before, scratch

    def forward(self, batches: Mapping[str, tuple[Any, Any]]) -> MetaStep:
        """One meta step on ``batches``: ``{task name: (support batch, query batch)}``, one
        entry for every task."""
        expected = [task.name for task in self.tasks]
        if sorted(batches) != sorted(expected):
            raise UsageError(
                f"a meta batch needs one (support, query) entry per task ({', '.join(expected)}),"
                f" got {', '.join(map(str, batches)) or 'none'}"
            )
        terms = []
        query_losses: dict[str, torch.Tensor] = {}
        support_losses: dict[str, torch.Tensor] = {}
        for index, task in enumerate(self.tasks):
            support, query = batches[task.name]
            params, before, scratch = self._adapt(task, support, None)
            loss = self.task_loss(task, query, params, scratch)
            log_var = self.log_vars[index]
            terms.append(loss * torch.exp(-log_var) + log_var)
            query_losses[task.name] = loss.detach()
            support_losses[task.name] = before.detach()
        return MetaStep(torch.stack(terms).sum(), query_losses, support_losses)
