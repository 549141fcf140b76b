"""Offline pose metrics: the regression loss RL and median translation / rotation errors, a
bootstrap confidence interval of a mean, and the derangement of the shuffled-reference check."""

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


def _double(values: Any) -> torch.Tensor:
    if isinstance(values, torch.Tensor):
        return values.detach().cpu().double()
    # A copy: numpy inputs may be read-only memory maps, which torch will not wrap.
    return torch.from_numpy(np.array(values, dtype=np.float64))


def pair_losses(prediction: Any, label: Any, beta: float = BETA) -> np.ndarray:
    """The loss of each pair, ``(mean(Δt²) + β·mean(Δθu²)) / (1 + β)`` over its 3 + 3
    components: RL is their mean (both MSEs average over pairs and components alike)."""
    prediction, label = _double(prediction), _double(label)
    if prediction.shape != label.shape or prediction.ndim != 2 or prediction.shape[1] != 6:
        raise ValueError(
            f"expected (N, 6) predictions and labels, got {tuple(prediction.shape)} "
            f"and {tuple(label.shape)}"
        )
    mse_t = torch.mean((prediction[:, :3] - label[:, :3]) ** 2, dim=1)
    mse_r = torch.mean((prediction[:, 3:6] - label[:, 3:6]) ** 2, dim=1)
    return ((mse_t + beta * mse_r) / (1 + beta)).numpy()


# Resampled means are computed this many values at a time, so that memory stays bounded
# (about 32 MB of indices) however large the test set.
_BOOTSTRAP_CHUNK = 4_000_000


def bootstrap_mean_ci(
    values: Any, *, level: float = 0.95, resamples: int = 1000, seed: int = 0
) -> tuple[float, float]:
    """A percentile bootstrap confidence interval ``(low, high)`` of the mean of ``values``.

    ``resamples`` samples of ``len(values)`` values, drawn with replacement from a generator
    seeded with ``seed`` (same values and seed, same interval); ``low`` and ``high`` are the
    ``(1 − level) / 2`` and ``(1 + level) / 2`` quantiles of their means. One value gives a
    zero-width interval; a NaN among the values gives ``(nan, nan)``.
    """
    values = np.asarray(values, dtype=np.float64).ravel()
    n = len(values)
    if n == 0:
        raise ValueError("bootstrap_mean_ci needs at least one value")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples!r}")
    rng = np.random.default_rng(seed)
    per_chunk = max(1, _BOOTSTRAP_CHUNK // n)
    means = np.empty(resamples)
    for start in range(0, resamples, per_chunk):
        stop = min(resamples, start + per_chunk)
        picks = rng.integers(0, n, size=(stop - start, n))
        means[start:stop] = values[picks].mean(axis=1)
    tail = (1.0 - level) / 2
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return float(low), float(high)


def derangement(n: int, seed: int = 0) -> np.ndarray:
    """A seeded permutation ``π`` of ``range(n)`` with no fixed point (``π[i] != i``).

    The pairs are put in a random order and each takes the index of the next one in it (the
    last takes the first): one cycle through all ``n``, so no index maps to itself. Needs
    ``n >= 2``.
    """
    if n < 2:
        raise ValueError(f"a derangement needs at least 2 elements, got {n}")
    order = np.random.default_rng(seed).permutation(n)
    mapping = np.empty(n, dtype=np.int64)
    mapping[order] = np.roll(order, -1)
    return mapping


def rotation_errors(prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Geodesic angle (rad) between predicted and true rotations, per pair."""
    r_hat = theta_u_to_matrix_torch(prediction[:, 3:6].double())
    r = theta_u_to_matrix_torch(label[:, 3:6].double())
    cos = ((r_hat.transpose(1, 2) @ r).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2
    return torch.arccos(cos.clamp(-1.0, 1.0))


def translation_errors(prediction: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Euclidean distance (m) between predicted and true translations, per pair."""
    return torch.linalg.vector_norm(prediction[:, :3].double() - label[:, :3].double(), dim=-1)


def median(values: Any) -> float:
    """The median as ``numpy.median`` takes it: the middle value of an odd count, the mean of
    the two middle values of an even one (``torch.median`` would take the lower one). The
    offline and the servo metrics both use this definition (``docs/conventions.md``)."""
    if isinstance(values, torch.Tensor):
        values = values.detach().cpu().numpy()
    return float(np.median(np.asarray(values, dtype=np.float64)))


def pose_metrics(prediction: Any, label: Any, beta: float = BETA) -> dict[str, float]:
    """``rl``, ``median_t_m`` and ``median_r_rad`` (``median``) of ``(N, 6)`` predictions
    against labels."""
    prediction = torch.as_tensor(prediction).detach().cpu().float()
    label = torch.as_tensor(label).detach().cpu().float()
    if prediction.shape != label.shape or prediction.ndim != 2 or prediction.shape[1] != 6:
        raise ValueError(
            f"expected (N, 6) predictions and labels, got {tuple(prediction.shape)} "
            f"and {tuple(label.shape)}"
        )
    return {
        "rl": regression_loss(prediction, label, beta),
        "median_t_m": median(translation_errors(prediction, label)),
        "median_r_rad": median(rotation_errors(prediction, label)),
        "n": int(label.shape[0]),
    }


def constant_predictor_metrics(train_mean: Any, label: Any, beta: float = BETA) -> dict[str, float]:
    """The metrics of always predicting ``train_mean`` (the training set's mean label)."""
    label = torch.tensor(np.asarray(label), dtype=torch.float32)  # a copy: labels may be mmapped
    prediction = torch.as_tensor(train_mean).float().view(1, 6).expand_as(label)
    return pose_metrics(prediction, label, beta)
