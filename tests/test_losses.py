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


def test_auto_balance_learns_its_weights() -> None:
    loss = AutoBalanceLoss()
    value = loss(PRED, LABEL)
    assert value.item() == pytest.approx(25 / 6 + 1 / 6)  # s = 0: plain sum
    value.backward()
    assert loss.log_vars.grad is not None
    # dL/ds = -L exp(-s) + 1 < 0 for L > 1: s grows, down-weighting the larger term.
    assert loss.log_vars.grad[0] < 0
    shifted = AutoBalanceLoss(initial=(1.0, -1.0))(PRED, LABEL)
    expected = 25 / 6 * torch.exp(torch.tensor(-1.0)) + 1 + 1 / 6 * torch.exp(torch.tensor(1.0)) - 1
    assert shifted.item() == pytest.approx(expected.item(), rel=1e-5)


def test_make_loss_names() -> None:
    assert isinstance(make_loss("mse"), MseLoss)
    assert isinstance(make_loss("eq1", beta=0.5), Eq1Loss)
    assert isinstance(make_loss("auto"), AutoBalanceLoss)
    with pytest.raises(UsageError, match="unknown loss 'l2' \\(allowed: mse, eq1, auto\\)"):
        make_loss("l2")
