"""RL and the median errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vsbench.geometry import theta_u_to_matrix_torch
from vsbench.metrics import constant_predictor_metrics, pose_metrics, regression_loss


def test_rl_is_the_reference_codes_normalised_mse() -> None:
    label = torch.zeros(1, 6)
    pred = torch.tensor([[0.3, 0.0, 0.0, 0.0, 0.0, 0.6]])
    mse_t, mse_r = 0.09 / 3, 0.36 / 3
    assert regression_loss(pred, label) == pytest.approx((mse_t + 0.2 * mse_r) / 1.2)


def test_median_errors_in_metres_and_radians() -> None:
    label = torch.zeros(3, 6)
    pred = torch.zeros(3, 6)
    pred[:, 0] = torch.tensor([0.1, 0.2, 0.5])
    pred[:, 5] = torch.tensor([0.05, 0.3, 0.1])
    metrics = pose_metrics(pred, label)
    assert metrics["median_t_m"] == pytest.approx(0.2)
    assert metrics["median_r_rad"] == pytest.approx(0.1, abs=1e-6)
    assert metrics["n"] == 3


def test_rotation_error_is_the_geodesic_angle() -> None:
    # Two rotations about the same axis differ by the difference of their angles.
    label = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.4]])
    pred = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.1]])
    assert pose_metrics(pred, label)["median_r_rad"] == pytest.approx(0.3, abs=1e-6)
    rotation = theta_u_to_matrix_torch(
        torch.tensor([[0.0, 0.0, math.pi / 2]], dtype=torch.float64)
    )[0]
    assert torch.allclose(
        rotation @ torch.tensor([1.0, 0, 0], dtype=torch.float64),
        torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64),
        atol=1e-12,
    )


def test_constant_predictor_uses_the_training_mean() -> None:
    rng = np.random.default_rng(0)
    labels = rng.normal(size=(50, 6)).astype(np.float32)
    mean = labels.mean(0)
    metrics = constant_predictor_metrics(mean, labels)
    variance = labels.var(0)
    expected = (variance[:3].mean() + 0.2 * variance[3:].mean()) / 1.2
    assert metrics["rl"] == pytest.approx(float(expected), rel=1e-4)


def test_shape_mismatch_is_refused() -> None:
    with pytest.raises(ValueError, match=r"expected \(N, 6\)"):
        pose_metrics(torch.zeros(2, 6), torch.zeros(2, 5))
