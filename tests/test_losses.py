"""Eq. 1, the reference code's MSE loss and Eq. 2 (learned balance)."""

from __future__ import annotations

import pytest
import torch

from vsbench.errors import UsageError
from vsbench.losses import AutoBalanceLoss, Eq1Loss, MseLoss, make_loss

LABEL = torch.zeros(2, 6)
PRED = torch.tensor([[3.0, 4.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])


def test_mse_loss_is_mse_t_plus_beta_mse_r() -> None:
    # MSE(t) = 25 / 6, MSE(θu) = 1 / 6
    assert MseLoss()(PRED, LABEL).item() == pytest.approx(25 / 6 + 0.2 / 6)


def test_eq1_is_norms_weighted_by_beta() -> None:
    # per pair ‖t‖ + 0.2‖θu‖ = 5.2 and 0, averaged
    assert Eq1Loss()(PRED, LABEL).item() == pytest.approx(2.6)
    assert Eq1Loss(beta=1.0)(PRED, LABEL).item() == pytest.approx(3.0)


def test_auto_balance_weighs_eq1_terms_and_learns_its_weights() -> None:
    loss = AutoBalanceLoss()
    value = loss(PRED, LABEL)
    # Eq. 1's terms averaged over the batch: ‖t‖ = (5 + 0) / 2, ‖θu‖ = (1 + 0) / 2; s = 0 adds
    # them as they are.
    assert value.item() == pytest.approx(2.5 + 0.5)
    value.backward()
    assert loss.log_vars.grad is not None
    # dL/ds = -L exp(-s) + 1: < 0 for L = 2.5 (s grows, down-weighting it), > 0 for L = 0.5.
    assert loss.log_vars.grad[0] < 0 < loss.log_vars.grad[1]
    shifted = AutoBalanceLoss(initial=(1.0, -1.0))(PRED, LABEL)
    expected = 2.5 * torch.exp(torch.tensor(-1.0)) + 1 + 0.5 * torch.exp(torch.tensor(1.0)) - 1
    assert shifted.item() == pytest.approx(expected.item(), rel=1e-5)


def test_learned_loss_weights_take_no_weight_decay() -> None:
    from vsbench.training.module import PoseRegression

    model = torch.nn.Linear(2, 6)
    module = PoseRegression(model, loss="auto", weight_decay=0.1)
    groups = module.configure_optimizers().param_groups
    decay = {id(p): g["weight_decay"] for g in groups for p in g["params"]}
    assert decay[id(module.loss_fn.log_vars)] == 0.0
    assert decay[id(model.weight)] == 0.1
    plain = PoseRegression(torch.nn.Linear(2, 6), loss="mse").configure_optimizers()
    assert len(plain.param_groups) == 1


def test_make_loss_names() -> None:
    assert isinstance(make_loss("mse"), MseLoss)
    assert isinstance(make_loss("eq1", beta=0.5), Eq1Loss)
    assert isinstance(make_loss("auto"), AutoBalanceLoss)
    with pytest.raises(UsageError, match="unknown loss 'l2' \\(allowed: mse, eq1, auto\\)"):
        make_loss("l2")
