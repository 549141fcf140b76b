"""Offline pose metrics: the regression loss RL and median translation / rotation errors."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from vsbench.geometry import theta_u_to_matrix_torch
from vsbench.losses import BETA


def regression_loss(prediction: torch.Tensor, label: torch.Tensor, beta: float = BETA) -> float:
    """RL = (MSE(t) + β·MSE(θu)) / (1 + β), the paper's table metric (reference code)."""
    prediction, label = prediction.double(), label.double()
    mse_t = torch.mean((prediction[:, :3] - label[:, :3]) ** 2)
    mse_r = torch.mean((prediction[:, 3:6] - label[:, 3:6]) ** 2)
    return float((mse_t + beta * mse_r) / (1 + beta))


def rotation_errors(prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Geodesic angle (rad) between predicted and true rotations, per pair."""
    r_hat = theta_u_to_matrix_torch(prediction[:, 3:6].double())
    r = theta_u_to_matrix_torch(label[:, 3:6].double())
    cos = ((r_hat.transpose(1, 2) @ r).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2
    return torch.arccos(cos.clamp(-1.0, 1.0))


def translation_errors(prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Euclidean distance (m) between predicted and true translations, per pair."""
    return torch.linalg.vector_norm(prediction[:, :3].double() - label[:, :3].double(), dim=-1)


def pose_metrics(prediction: Any, label: Any, beta: float = BETA) -> dict[str, float]:
    """``rl``, ``median_t_m`` and ``median_r_rad`` of ``(N, 6)`` predictions against labels."""
    prediction = torch.as_tensor(prediction).detach().cpu().float()
    label = torch.as_tensor(label).detach().cpu().float()
    if prediction.shape != label.shape or prediction.ndim != 2 or prediction.shape[1] != 6:
        raise ValueError(
            f"expected (N, 6) predictions and labels, got {tuple(prediction.shape)} "
            f"and {tuple(label.shape)}"
        )
    return {
        "rl": regression_loss(prediction, label, beta),
        "median_t_m": float(translation_errors(prediction, label).median()),
        "median_r_rad": float(rotation_errors(prediction, label).median()),
        "n": int(label.shape[0]),
    }


def constant_predictor_metrics(train_mean: Any, label: Any, beta: float = BETA) -> dict[str, float]:
    """The metrics of always predicting ``train_mean`` (the training set's mean label)."""
    label = torch.tensor(np.asarray(label), dtype=torch.float32)  # a copy: labels may be mmapped
    prediction = torch.as_tensor(train_mean).float().view(1, 6).expand_as(label)
    return pose_metrics(prediction, label, beta)
