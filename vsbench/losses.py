"""Pose regression losses: Eq. 1 of the paper, the reference code's MSE form, Eq. 2.

Predictions and labels are ``(B, 6)``: translation ``c*t_c`` (m) then ``θu`` (rad).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

BETA = 0.2
LOSSES = ("mse", "eq1", "auto")


def split_pose(pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return pose[..., :3], pose[..., 3:6]


class MseLoss(nn.Module):
    """The reference code's loss: MSE(t) + β·MSE(θu), MSE averaged over components."""

    def __init__(self, beta: float = BETA) -> None:
        super().__init__()
        self.beta = beta

    def forward(self, prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        (t_hat, r_hat), (t, r) = split_pose(prediction), split_pose(label)
        return nn.functional.mse_loss(t_hat, t) + self.beta * nn.functional.mse_loss(r_hat, r)


class Eq1Loss(nn.Module):
    """Eq. 1: ‖t̂ − t‖₂ + β‖θ̂u − θu‖₂, averaged over the batch."""

    def __init__(self, beta: float = BETA) -> None:
        super().__init__()
        self.beta = beta

    def forward(self, prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        (t_hat, r_hat), (t, r) = split_pose(prediction), split_pose(label)
        distance = torch.linalg.vector_norm(t_hat - t, dim=-1)
        angle = torch.linalg.vector_norm(r_hat - r, dim=-1)
        return (distance + self.beta * angle).mean()


class AutoBalanceLoss(nn.Module):
    """Eq. 2 (Kendall & Cipolla): Σᵢ Lᵢ·exp(−ŝᵢ) + ŝᵢ over Eq. 1's two terms, L = (‖t̂ − t‖₂,
    ‖θ̂u − θu‖₂) averaged over the batch, with ŝ learned.

    ``log_vars`` is a trainable parameter: give this module's parameters to the optimizer
    (``PoseRegression`` does, without weight decay: a decay would pull each ŝᵢ towards 0, a
    weight of 1, which is a prior the paper does not state).
    """

    def __init__(self, initial: tuple[float, float] = (0.0, 0.0)) -> None:
        super().__init__()
        self.log_vars = nn.Parameter(torch.tensor(initial, dtype=torch.float32))

    def forward(self, prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        (t_hat, r_hat), (t, r) = split_pose(prediction), split_pose(label)
        terms = torch.stack(
            [
                torch.linalg.vector_norm(t_hat - t, dim=-1).mean(),
                torch.linalg.vector_norm(r_hat - r, dim=-1).mean(),
            ]
        )
        return (terms * torch.exp(-self.log_vars) + self.log_vars).sum()


def make_loss(name: str, **options: Any) -> nn.Module:
    """The loss called ``name``: ``mse`` (reference code, default), ``eq1`` or ``auto`` (Eq. 2)."""
    from vsbench.errors import UsageError

    if name == "mse":
        return MseLoss(**options)
    if name == "eq1":
        return Eq1Loss(**options)
    if name == "auto":
        return AutoBalanceLoss(**options)
    raise UsageError(f"unknown loss '{name}' (allowed: {', '.join(LOSSES)})")
