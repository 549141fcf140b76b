"""The MAML core on problems whose answer is known, and its Lightning meta-training path.

Sinusoids y = A·sin(x + φ) (random amplitude and phase) with a tiny MLP show that the meta-
learned start adapts in k steps where a jointly trained one cannot; float64 finite
differences and the closed form of a linear model with a quadratic loss check the meta-
gradients; BatchNorm, the learned task weights, the meta batches and the bad inputs follow.
"""

from __future__ import annotations

import copy
import csv
import math
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from vsbench.errors import UsageError
from vsbench.models.freeze import freeze
from vsbench.training.maml import MAML, MetaTask, split_halves
from vsbench.training.meta_module import MetaBatches, MetaLearning, meta_loader

mse = nn.functional.mse_loss


def tiny_mlp(hidden: int = 20) -> nn.Module:
    return nn.Sequential(
        nn.Linear(1, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 1)
    )


class Sinusoids:
    """Draws sinusoid tasks (A in [0.5, 2], φ in [0, π]) and their points (x in [−π, π])."""

    def __init__(self, seed: int) -> None:
        self.generator = torch.Generator().manual_seed(seed)

    def task(self) -> tuple[float, float]:
        amplitude = 0.5 + 1.5 * torch.rand(1, generator=self.generator).item()
        phase = math.pi * torch.rand(1, generator=self.generator).item()
        return amplitude, phase

    def points(self, n: int, amplitude: float, phase: float) -> tuple[torch.Tensor, torch.Tensor]:
        x = (2 * torch.rand(n, 1, generator=self.generator) - 1) * math.pi
        return x, amplitude * torch.sin(x + phase)


K, ALPHA, SUPPORT, META_STEPS, TASKS_PER_STEP = 2, 0.1, 10, 400, 2


@pytest.fixture(scope="module")
def sine_learners() -> Iterator[dict[str, MAML]]:
    """A MAML-trained MLP and one trained jointly on the same points with the same budget
    (meta steps = optimizer steps, same Adam), both wrapped for adaptation."""
    # On one thread: a 20-unit MLP's operations are too small to share, and a second thread
    # only waits for the first (on 2 cores with another process busy, 400 steps took 26 s on
    # two threads and 3 s on one).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield train_sine_learners()
    finally:
        torch.set_num_threads(threads)


def train_sine_learners() -> dict[str, MAML]:
    torch.manual_seed(0)
    tasks = [MetaTask(f"sine{i}", mse) for i in range(TASKS_PER_STEP)]
    meta = MAML(tiny_mlp(), tasks, alpha=ALPHA, steps=K)
    joint = copy.deepcopy(meta.model)
    draws = Sinusoids(seed=1)
    meta_optimizer = torch.optim.Adam(meta.parameters(), lr=3e-3)
    joint_optimizer = torch.optim.Adam(joint.parameters(), lr=3e-3)
    for _ in range(META_STEPS):
        batches = {}
        for task in tasks:
            amplitude, phase = draws.task()
            batches[task.name] = (
                draws.points(SUPPORT, amplitude, phase),
                draws.points(SUPPORT, amplitude, phase),
            )
        meta_optimizer.zero_grad()
        meta(batches).objective.backward()
        meta_optimizer.step()
        # The joint baseline sees exactly the same points, pooled.
        x = torch.cat([part[0] for pair in batches.values() for part in pair])
        y = torch.cat([part[1] for pair in batches.values() for part in pair])
        joint_optimizer.zero_grad()
        mse(joint(x), y).backward()
        joint_optimizer.step()
    return {"maml": meta, "joint": MAML(joint, tasks, alpha=ALPHA, steps=K)}


def test_meta_training_adapts_in_k_steps_where_joint_training_cannot(
    sine_learners: dict[str, MAML],
) -> None:
    draws = Sinusoids(seed=99)  # sinusoids that neither learner has seen
    losses: dict[str, list[float]] = {"before": [], "maml": [], "joint": []}
    for _ in range(100):
        amplitude, phase = draws.task()
        support = draws.points(SUPPORT, amplitude, phase)
        query = draws.points(100, amplitude, phase)
        meta = sine_learners["maml"]
        losses["before"].append(meta.task_loss("sine0", query).item())
        for name, learner in sine_learners.items():
            adapted, _ = learner.adapt("sine0", support)
            losses[name].append(learner.task_loss("sine0", query, adapted).item())
    before, after, joint = (float(np.mean(losses[k])) for k in ("before", "maml", "joint"))
    assert after < 0.25 * before, (before, after)
    # The joint baseline, adapted by the same k steps, stays well above.
    assert after < 0.6 * joint, (after, joint)


def test_the_inner_loop_is_k_plain_sgd_steps_and_leaves_the_model_unchanged() -> None:
    torch.manual_seed(1)
    model = tiny_mlp(8)
    original = copy.deepcopy(model.state_dict())
    meta = MAML(model, [MetaTask("t", mse)], alpha=0.05, steps=3)
    support = (torch.randn(6, 1), torch.randn(6, 1))
    adapted, before = meta.adapt("t", support)

    reference = copy.deepcopy(model)
    sgd = torch.optim.SGD(reference.parameters(), lr=0.05)
    first = mse(reference(support[0]), support[1])
    for _ in range(3):
        sgd.zero_grad()
        mse(reference(support[0]), support[1]).backward()
        sgd.step()
    for name, parameter in reference.named_parameters():
        torch.testing.assert_close(adapted[name], parameter, rtol=1e-5, atol=1e-6)
    assert before.item() == pytest.approx(first.item())
    for name, value in model.state_dict().items():
        assert torch.equal(value, original[name]), name
    assert not any(adapted[name] is p for name, p in model.named_parameters())


class MultiHead(nn.Module):
    """A trunk with named heads, returning a dict as PairModel does."""

    def __init__(self, heads: dict[str, int], hidden: int = 6) -> None:
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(2, hidden), nn.Tanh())
        self.heads = nn.ModuleDict({name: nn.Linear(hidden, n) for name, n in heads.items()})

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        features = self.trunk(x)
        return {name: head(features) for name, head in self.heads.items()}


def mixed_tasks() -> list[MetaTask]:
    """Two regressions and a cross-entropy on logits (no softmax before it)."""
    return [
        MetaTask("lsd", mse, output="lsd", initial_log_var=-1.0),
        MetaTask("ssd", nn.functional.l1_loss, output="ssd", initial_log_var=0.5),
        MetaTask("mode", nn.functional.cross_entropy, output="mode"),
    ]


def mixed_batches(n: int = 8, seed: int = 0) -> dict[str, tuple]:
    g = torch.Generator().manual_seed(seed)

    def regression() -> tuple[torch.Tensor, torch.Tensor]:
        return torch.randn(n, 2, generator=g), torch.randn(n, 3, generator=g)

    def classification() -> tuple[torch.Tensor, torch.Tensor]:
        return torch.randn(n, 2, generator=g), torch.randint(0, 2, (n,), generator=g)

    return {
        "lsd": (regression(), regression()),
        "ssd": (regression(), regression()),
        "mode": (classification(), classification()),
    }


def test_the_objective_weights_each_task_loss_by_its_own_s() -> None:
    torch.manual_seed(2)
    meta = MAML(MultiHead({"lsd": 3, "ssd": 3, "mode": 2}), mixed_tasks(), alpha=0.1, steps=1)
    assert meta.log_vars.tolist() == [-1.0, 0.5, 0.0]
    batches = mixed_batches()
    step = meta(batches)
    expected = sum(
        step.query_losses[task.name] * math.exp(-s) + s
        for task, s in zip(meta.tasks, [-1.0, 0.5, 0.0], strict=True)
    )
    assert step.objective.item() == pytest.approx(float(expected), rel=1e-6)
    # Each query loss is the task's loss after its own adaptation: the other heads' losses
    # do not enter, so another task's head keeps the model's weights.
    adapted, _ = meta.adapt("mode", batches["mode"][0])
    assert torch.equal(adapted["heads.lsd.weight"], meta.model.heads.lsd.weight)
    assert not torch.equal(adapted["heads.mode.weight"], meta.model.heads.mode.weight)
    query = meta.task_loss("mode", batches["mode"][1], adapted)
    assert step.query_losses["mode"].item() == pytest.approx(query.item())
    step.objective.backward()
    assert meta.log_vars.grad is not None and torch.all(meta.log_vars.grad != 0)


def float64_problem(first_order: bool) -> tuple[MAML, dict[str, tuple]]:
    """Two tasks (a regression and a cross-entropy) on a tiny nonlinear model in float64."""
    torch.manual_seed(3)
    tasks = [
        MetaTask("a", mse, output="a", initial_log_var=0.3),
        MetaTask("b", nn.functional.cross_entropy, output="b", initial_log_var=-0.2),
    ]
    model = MultiHead({"a": 3, "b": 2}, hidden=3)
    meta = MAML(model, tasks, alpha=0.4, steps=2, first_order=first_order).double()
    g = torch.Generator().manual_seed(4)

    def inputs() -> torch.Tensor:
        return torch.randn(5, 2, generator=g, dtype=torch.float64)

    def regression() -> tuple[torch.Tensor, torch.Tensor]:
        return inputs(), torch.randn(5, 3, generator=g, dtype=torch.float64)

    def classification() -> tuple[torch.Tensor, torch.Tensor]:
        return inputs(), torch.randint(0, 2, (5,), generator=g)

    return meta, {"a": (regression(), regression()), "b": (classification(), classification())}


def finite_difference_gradient(meta: MAML, batches: dict[str, tuple]) -> list[torch.Tensor]:
    eps = 1e-6
    gradients = []
    with torch.no_grad():
        for parameter in meta.parameters():
            gradient = torch.zeros_like(parameter)
            for i in range(parameter.numel()):
                saved = parameter.view(-1)[i].item()
                parameter.view(-1)[i] = saved + eps
                up = meta(batches).objective.item()
                parameter.view(-1)[i] = saved - eps
                down = meta(batches).objective.item()
                parameter.view(-1)[i] = saved
                gradient.view(-1)[i] = (up - down) / (2 * eps)
            gradients.append(gradient)
    return gradients


def autograd_gradient(meta: MAML, batches: dict[str, tuple]) -> list[torch.Tensor]:
    meta.zero_grad()
    meta(batches).objective.backward()
    return [p.grad.clone() for p in meta.parameters()]


def test_the_second_order_meta_gradient_matches_finite_differences() -> None:
    meta, batches = float64_problem(first_order=False)
    exact = autograd_gradient(meta, batches)
    numeric = finite_difference_gradient(meta, batches)
    for (name, _), a, n in zip(meta.named_parameters(), exact, numeric, strict=True):
        torch.testing.assert_close(a, n, rtol=1e-5, atol=1e-7, msg=name)
    # First order drops the Hessian terms of this nonlinear model: it does not match.
    first, _ = float64_problem(first_order=True)
    approximate = autograd_gradient(first, batches)
    gaps = [(a - n).abs().max().item() for a, n in zip(approximate, numeric, strict=True)]
    assert max(gaps) > 1e-3
    # The sᵢ enter only outside the inner loop: both orders give them the same gradient.
    log_vars = [name for name, _ in meta.named_parameters()].index("log_vars")
    torch.testing.assert_close(approximate[log_vars], numeric[log_vars], rtol=1e-5, atol=1e-7)


def linear_quadratic(first_order: bool, loss: object = mse, steps: int = 3) -> dict:
    torch.manual_seed(5)
    model = nn.Linear(3, 1, bias=False).double()
    meta = MAML(model, [MetaTask("t", loss)], alpha=0.2, steps=steps, first_order=first_order)
    g = torch.Generator().manual_seed(6)
    xs, xq = (torch.randn(8, 3, generator=g, dtype=torch.float64) for _ in range(2))
    ys, yq = (torch.randn(8, 1, generator=g, dtype=torch.float64) for _ in range(2))
    meta({"t": ((xs, ys), (xq, yq))}).objective.backward()
    return {"meta": meta, "xs": xs, "ys": ys, "xq": xq, "yq": yq}


def test_first_and_second_order_follow_the_closed_form_of_a_quadratic_loss() -> None:
    # L(w) = mean((Xw − y)²): ∇L = (2/n)Xᵀ(Xw − y), a constant Hessian H = (2/n)XᵀX, so
    # k steps give dθ_k/dθ = (I − αH)^k: second order = (I − αH_s)^k ∇L_q(θ_k), first
    # order = ∇L_q(θ_k) (s = 0: weight 1).
    second = linear_quadratic(first_order=False)
    first = linear_quadratic(first_order=True)
    xs, ys, xq, yq = (second[k] for k in ("xs", "ys", "xq", "yq"))
    w = second["meta"].model.weight.detach().reshape(3, 1).clone()
    hessian = 2 / len(xs) * xs.T @ xs
    for _ in range(3):
        w = w - 0.2 * (2 / len(xs) * xs.T @ (xs @ w - ys))
    query_gradient = 2 / len(xq) * xq.T @ (xq @ w - yq)
    jacobian = torch.linalg.matrix_power(torch.eye(3, dtype=torch.float64) - 0.2 * hessian, 3)
    second_grad = second["meta"].model.weight.grad.reshape(3, 1)
    first_grad = first["meta"].model.weight.grad.reshape(3, 1)
    torch.testing.assert_close(second_grad, jacobian.T @ query_gradient)
    torch.testing.assert_close(first_grad, query_gradient)
    assert (second_grad - first_grad).norm() > 0.1 * first_grad.norm()


def test_first_and_second_order_agree_where_the_support_loss_is_linear_in_the_weights() -> None:
    # L(w) = mean(Xw · y) has zero Hessian: the inner gradient is constant, so its
    # derivative (all second order adds) is zero and both meta-gradients are equal.
    def linear_loss(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return (prediction * target).mean()

    second = linear_quadratic(first_order=False, loss=linear_loss)
    first = linear_quadratic(first_order=True, loss=linear_loss)
    grad = second["meta"].model.weight.grad
    torch.testing.assert_close(grad, first["meta"].model.weight.grad, rtol=1e-12, atol=1e-12)
    assert grad.abs().max() > 1e-3  # and it is not trivially zero


def test_a_task_with_a_larger_loss_learns_a_larger_s() -> None:
    # Two heads of one linear model on the same inputs; one target carries noise of std 2
    # (loss floor ≈ 4), the other of std 0.1 (≈ 0.01). Eq. 2's optimum is s = log L.
    torch.manual_seed(7)
    model = MultiHead({"noisy": 1, "clean": 1}, hidden=4)
    tasks = [MetaTask("noisy", mse, output="noisy"), MetaTask("clean", mse, output="clean")]
    meta = MAML(model, tasks, alpha=0.05, steps=1, first_order=True)
    optimizer = torch.optim.Adam(meta.parameters(), lr=0.05)
    g = torch.Generator().manual_seed(8)
    w = torch.tensor([[1.0], [-0.5]])

    def batch(noise: float) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.randn(32, 2, generator=g)
        return x, x @ w + noise * torch.randn(32, 1, generator=g)

    recent: dict[str, list[float]] = {"noisy": [], "clean": []}
    for step_index in range(150):
        batches = {"noisy": (batch(2.0), batch(2.0)), "clean": (batch(0.1), batch(0.1))}
        optimizer.zero_grad()
        step = meta(batches)
        step.objective.backward()
        optimizer.step()
        if step_index >= 100:
            for name in recent:
                recent[name].append(step.query_losses[name].item())
    s_noisy, s_clean = meta.log_vars.tolist()
    assert s_noisy > 0.5 > -0.5 > s_clean  # both moved from 0, each the way its loss says
    assert s_noisy - s_clean > 3
    assert s_noisy == pytest.approx(math.log(np.mean(recent["noisy"])), abs=0.5)


class NormFirst(nn.Module):
    """BatchNorm on the inputs, then a hidden layer with BatchNorm: the first one's batch
    statistics are those of the raw inputs whatever the weights, the second's depend on
    them."""

    def __init__(self) -> None:
        super().__init__()
        self.input_norm = nn.BatchNorm1d(1)
        self.hidden = nn.Linear(1, 4)
        self.hidden_norm = nn.BatchNorm1d(4)
        self.out = nn.Linear(4, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(torch.tanh(self.hidden_norm(self.hidden(self.input_norm(x)))))


def norm_batches(seed: int) -> dict[str, tuple]:
    g = torch.Generator().manual_seed(seed)
    support_x = 3 + torch.randn(16, 1, generator=g)
    query_x = -3 + 2 * torch.randn(16, 1, generator=g)
    return {
        "t": (
            (support_x, torch.sin(support_x)),
            (query_x, torch.sin(query_x)),
        )
    }


def test_running_statistics_move_only_with_the_first_support_pass() -> None:
    torch.manual_seed(9)
    meta = MAML(NormFirst(), [MetaTask("t", mse)], alpha=0.5, steps=3)
    reference = copy.deepcopy(meta.model).train()
    batches = norm_batches(0)
    meta.train()
    meta(batches)
    # One forward pass of θ itself on the support batch moves the statistics exactly as here;
    # the three later inner passes (adapted weights) and the query pass do not.
    reference(batches["t"][0][0])
    for name, buffer in reference.named_buffers():
        torch.testing.assert_close(dict(meta.model.named_buffers())[name], buffer, msg=name)
    assert meta.model.input_norm.num_batches_tracked.item() == 1


def test_training_mode_normalizes_with_batch_statistics_and_eval_mode_with_running_ones() -> None:
    torch.manual_seed(10)
    meta = MAML(NormFirst(), [MetaTask("t", mse)], alpha=0.5, steps=2)
    batches = norm_batches(1)
    (sx, sy), (qx, qy) = batches["t"]
    shifted = {"t": ((sx + 50, sy), (qx + 50, qy))}
    meta.train()
    # Batch statistics: shifting a whole batch's inputs changes nothing, in either pass.
    step, step_shifted = meta(batches), meta(shifted)
    torch.testing.assert_close(step.query_losses["t"], step_shifted.query_losses["t"])
    torch.testing.assert_close(step.support_losses["t"], step_shifted.support_losses["t"])
    # Eval mode: the running statistics normalize and no pass moves them.
    meta.eval()
    frozen_stats = {n: b.clone() for n, b in meta.model.named_buffers()}
    step, step_shifted = meta(batches), meta(shifted)
    assert abs(step.query_losses["t"] - step_shifted.query_losses["t"]) > 1.0
    for name, buffer in meta.model.named_buffers():
        assert torch.equal(buffer, frozen_stats[name]), name


def test_frozen_parameters_stay_out_of_the_inner_loop_and_frozen_statistics_stay() -> None:
    torch.manual_seed(11)
    model = NormFirst()
    freeze(model, prefixes=["input_norm", "hidden"])
    meta = MAML(model, [MetaTask("t", mse)], alpha=0.5, steps=2)
    assert sorted(meta.adaptable_parameters()) == [
        "hidden_norm.bias",
        "hidden_norm.weight",
        "out.bias",
        "out.weight",
    ]
    stats = model.input_norm.running_mean.clone()
    meta.train()
    meta(norm_batches(2)).objective.backward()
    assert model.hidden.weight.grad is None and model.input_norm.weight.grad is None
    assert model.out.weight.grad is not None
    assert torch.equal(model.input_norm.running_mean, stats)
    assert model.hidden_norm.num_batches_tracked.item() == 1


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"alpha": 0.0}, "alpha (the inner step size) must be a number > 0, got 0.0"),
        ({"alpha": -0.1}, "alpha (the inner step size) must be a number > 0, got -0.1"),
        ({"alpha": float("nan")}, "must be a number > 0, got nan"),
        ({"steps": 0}, "steps (inner steps per task) must be an integer >= 1, got 0"),
        ({"steps": 1.5}, "must be an integer >= 1, got 1.5"),
        ({"tasks": []}, "MAML needs at least one task, got none"),
        ({"tasks": [MetaTask("a", mse)] * 2}, "task names must be unique, got a twice"),
    ],
)
def test_bad_settings_are_one_line_usage_errors(settings: dict, message: str) -> None:
    arguments = {"tasks": [MetaTask("a", mse)], "alpha": 0.1, "steps": 1, **settings}
    with pytest.raises(UsageError, match=re.escape(message)) as caught:
        MAML(tiny_mlp(), arguments.pop("tasks"), **arguments)
    assert "\n" not in str(caught.value)


def test_a_task_too_small_for_its_halves_is_a_usage_error() -> None:
    with pytest.raises(
        UsageError, match=r"task 'ssd' has 7 samples; .* need 4 each, so at least 8"
    ):
        split_halves(7, seed=0, min_half=4, name="ssd")
    with pytest.raises(UsageError, match=r"task 't' has 1 samples"):
        split_halves([5], seed=0, name="t")
    datasets = {"lsd": list(range(40)), "ssd": list(range(15))}
    with pytest.raises(UsageError, match=r"task 'ssd' has 15 samples; .* need 8 each"):
        MetaBatches(datasets, batch_size=8, batches=2)
    with pytest.raises(
        UsageError, match=r"batch_size needs one entry per task \(lsd, ssd\), got lsd"
    ):
        MetaBatches(datasets, batch_size={"lsd": 2}, batches=2)
    meta = MAML(tiny_mlp(), [MetaTask("a", mse)], alpha=0.1, steps=1)
    with pytest.raises(UsageError, match=r"one \(support, query\) entry per task \(a\), got b"):
        meta({"b": ((), ())})
    with pytest.raises(UsageError, match="must be an integer >= 1, got 0"):
        meta.adapt("a", (torch.zeros(2, 1), torch.zeros(2, 1)), steps=0)


def test_halves_are_equal_disjoint_and_seeded() -> None:
    support, query = split_halves(11, seed=3)
    assert len(support) == len(query) == 5
    assert not set(support) & set(query)
    again = split_halves(11, seed=3)
    assert np.array_equal(again[0], support) and np.array_equal(again[1], query)
    assert not np.array_equal(split_halves(11, seed=4)[0], support)
    support, query = split_halves(np.arange(100, 120), seed=0)
    assert set(support) | set(query) == set(range(100, 120))


def test_meta_batches_draw_support_from_one_half_and_query_from_the_other() -> None:
    datasets = {
        "lsd": [(torch.tensor([float(i)]), torch.tensor([0.0])) for i in range(20)],
        "ssd": [(torch.tensor([float(i)]), torch.tensor([1.0])) for i in range(100, 112)],
    }
    batches = MetaBatches(datasets, batch_size={"lsd": 4, "ssd": 3}, batches=5, seed=1)
    assert len(batches) == 5
    for name, offset in (("lsd", 0), ("ssd", 100)):
        support_half, query_half = (set((half + offset).tolist()) for half in batches.halves[name])
        for index in range(5):
            (support_x, _), (query_x, _) = batches[index][name]
            assert len(support_x) == len(set(support_x.flatten().tolist()))
            assert set(support_x.flatten().int().tolist()) <= support_half
            assert set(query_x.flatten().int().tolist()) <= query_half
    assert torch.equal(batches[2]["lsd"][0][0], batches[2]["lsd"][0][0])
    assert not torch.equal(batches[2]["lsd"][0][0], batches[3]["lsd"][0][0])


def test_lightning_meta_training_runs_and_logs_each_task_to_csv(tmp_path: Path) -> None:
    import pytorch_lightning as pl
    from pytorch_lightning.loggers import CSVLogger

    pl.seed_everything(0, verbose=False)
    g = torch.Generator().manual_seed(0)
    datasets = {}
    for name in ("lsd", "ssd"):
        x = torch.randn(24, 2, generator=g)
        y = torch.randn(24, 3, generator=g)
        datasets[name] = list(zip(x, y, strict=True))
    x = torch.randn(24, 2, generator=g)
    datasets["mode"] = list(zip(x, (x[:, 0] > 0).long(), strict=True))
    model = MultiHead({"lsd": 3, "ssd": 3, "mode": 2})
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    module = MetaLearning(model, mixed_tasks(), alpha=0.1, steps=1, lr=1e-2)
    trainer = pl.Trainer(
        max_epochs=1,
        accelerator="cpu",
        devices=1,
        precision="32-true",
        logger=CSVLogger(str(tmp_path), name="logs", version=""),
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        log_every_n_steps=1,
    )
    trainer.fit(module, meta_loader(datasets, batch_size=4, batches=3, seed=0))
    assert trainer.global_step == 3
    with open(tmp_path / "logs" / "metrics.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 3
    for task in ("lsd", "ssd", "mode"):
        assert all(float(row[f"query_loss_{task}"]) > 0 for row in rows)
        assert all(row[f"support_loss_{task}"] for row in rows)
    assert [float(row["s_lsd"]) for row in rows][-1] != -1.0
    assert float(rows[-1]["s_mode"]) == pytest.approx(module.maml.log_vars[2].item())
    assert all(not torch.equal(p, before[n]) for n, p in module.model.named_parameters())
