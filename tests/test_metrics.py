"""RL and the median errors, per-pair losses, the bootstrap interval and the derangement."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from vsbench.geometry import theta_u_to_matrix_torch
from vsbench.metrics import (
    bootstrap_mean_ci,
    constant_predictor_metrics,
    derangement,
    median,
    pair_losses,
    pose_metrics,
    regression_loss,
    rotation_errors,
)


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


def test_medians_of_an_even_count_are_the_mean_of_the_two_middle_values() -> None:
    # Four pairs: translation errors 0.1, 0.4, 0.2, 0.3 m along different axes, rotation
    # errors 0.1, 0.4, 0.2, 0.3 rad about different axes. Both medians are 0.25, not the
    # lower middle value 0.2 (docs/conventions.md).
    label = torch.zeros(4, 6)
    pred = torch.zeros(4, 6)
    pred[[0, 1, 2, 3], [0, 1, 2, 0]] = torch.tensor([0.1, 0.4, 0.2, -0.3])
    pred[[0, 1, 2, 3], [3, 4, 5, 3]] = torch.tensor([0.1, -0.4, 0.2, 0.3])
    metrics = pose_metrics(pred, label)
    assert metrics["median_t_m"] == pytest.approx(0.25, abs=1e-7)
    assert metrics["median_r_rad"] == pytest.approx(0.25, abs=1e-7)
    assert median([3.0, 1.0, 4.0, 2.0]) == 2.5 and median(torch.tensor([3.0, 1.0, 2.0])) == 2.0


def geodesic_angles(prediction: np.ndarray, label: np.ndarray) -> np.ndarray:
    """The angle of R̂ᵀR by scipy, an implementation independent of vsbench's."""
    predicted = Rotation.from_rotvec(prediction[:, 3:].astype(np.float64))
    true = Rotation.from_rotvec(label[:, 3:].astype(np.float64))
    return (predicted.inv() * true).magnitude()


def test_rotation_error_is_the_geodesic_angle_between_any_rotations() -> None:
    rng = np.random.default_rng(0)

    def rotation_vectors(angles: np.ndarray) -> np.ndarray:
        axes = rng.normal(size=(len(angles), 3))
        return axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]

    n = 300
    # Float32, as pose_metrics takes them; angles anywhere in [0, π] and within 1e-3 of π.
    far = rng.uniform(0.0, np.pi, n // 2)
    near_pi = np.pi - rng.uniform(0.0, 1e-3, n - n // 2)
    prediction = np.zeros((n, 6), dtype=np.float32)
    label = np.zeros((n, 6), dtype=np.float32)
    prediction[:, 3:] = rotation_vectors(np.concatenate([far, near_pi]))
    label[:, 3:] = rotation_vectors(rng.permutation(np.concatenate([far, near_pi])))
    expected = geodesic_angles(prediction, label)
    errors = rotation_errors(torch.from_numpy(prediction), torch.from_numpy(label)).numpy()
    np.testing.assert_allclose(errors, expected, atol=1e-7, rtol=0)
    assert pose_metrics(prediction, label)["median_r_rad"] == pytest.approx(
        np.median(expected), abs=1e-7
    )
    # The vector difference is no stand-in: it differs by far more than the tolerance.
    difference = np.linalg.norm(prediction[:, 3:] - label[:, 3:], axis=1)
    assert np.max(np.abs(difference - expected)) > 1.0


@pytest.mark.parametrize(
    ("prediction", "label", "angle"),
    [
        # About opposite axes, 1e-3 short of a half turn each: rotations 2e-3 apart.
        ([0.0, 0.0, np.pi - 1e-3], [0.0, 0.0, -(np.pi - 1e-3)], 2e-3),
        # The same axis both ways past π/2: 6 rad apart as vectors, 2π − 6 as rotations.
        ([3.0, 0.0, 0.0], [-3.0, 0.0, 0.0], 2 * np.pi - 6.0),
        # A half turn from the identity, about a tilted axis.
        ([np.pi / np.sqrt(2), 0.0, np.pi / np.sqrt(2)], [0.0, 0.0, 0.0], np.pi),
        # A quarter turn about x against a quarter turn about y: 2π/3 apart.
        ([np.pi / 2, 0.0, 0.0], [0.0, np.pi / 2, 0.0], 2 * np.pi / 3),
    ],
    ids=["opposite_axes_near_pi", "same_axis_wrapping", "half_turn", "quarter_turns"],
)
def test_rotation_error_by_hand(prediction: list[float], label: list[float], angle: float) -> None:
    prediction_row = np.array([[0.0, 0.0, 0.0, *prediction]], dtype=np.float32)
    label_row = np.array([[0.0, 0.0, 0.0, *label]], dtype=np.float32)
    error = pose_metrics(prediction_row, label_row)["median_r_rad"]
    assert error == pytest.approx(float(geodesic_angles(prediction_row, label_row)[0]), abs=1e-7)
    assert error == pytest.approx(angle, abs=1e-6)  # float32 inputs: ~1e-7 rad apart


def test_rotation_matrix_turns_x_into_y_about_z() -> None:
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


def test_rl_is_the_mean_of_the_pair_losses() -> None:
    rng = np.random.default_rng(4)
    prediction, label = rng.normal(size=(2, 37, 6))
    losses = pair_losses(prediction, label)
    assert losses.shape == (37,)
    assert losses.mean() == pytest.approx(
        regression_loss(torch.tensor(prediction), torch.tensor(label))
    )
    # One pair, by hand: translation errors 0.3 and rotation errors 0.6 in one component.
    pair = pair_losses([[0.3, 0, 0, 0, 0, 0.6]], [[0.0] * 6])
    assert pair[0] == pytest.approx((0.09 / 3 + 0.2 * 0.36 / 3) / 1.2)
    with pytest.raises(ValueError, match=r"expected \(N, 6\)"):
        pair_losses(np.zeros((2, 6)), np.zeros((3, 6)))


def test_pair_losses_take_read_only_arrays() -> None:
    label = np.zeros((4, 6), dtype=np.float32)
    label.flags.writeable = False  # as a memory-mapped dataset's labels are
    assert pair_losses(np.ones((4, 6), dtype=np.float32), label) == pytest.approx([1.0] * 4)


def test_bootstrap_interval_contains_the_mean_and_repeats_with_its_seed() -> None:
    values = np.random.default_rng(0).exponential(size=200)
    low, high = bootstrap_mean_ci(values)
    assert low < values.mean() < high
    assert bootstrap_mean_ci(values) == (low, high)
    assert bootstrap_mean_ci(values, seed=0) == (low, high)
    assert bootstrap_mean_ci(values, seed=1) != (low, high)
    wider = bootstrap_mean_ci(values, level=0.99)
    assert wider[0] < low and high < wider[1]


@pytest.mark.parametrize("n", [100, 10_000])
def test_bootstrap_width_is_the_normal_interval_of_the_mean(n: int) -> None:
    """For normal data the 95 % interval is about ``2 · 1.96 · s / √n`` wide (``s`` the
    sample's standard deviation, whose standard error the bootstrap estimates)."""
    values = np.random.default_rng(n).normal(2.0, 3.0, size=n)
    low, high = bootstrap_mean_ci(values)
    expected = 2 * 1.96 * values.std(ddof=1) / math.sqrt(n)
    assert high - low == pytest.approx(expected, rel=0.15)
    assert high - low == pytest.approx(2 * 1.96 * 3.0 / math.sqrt(n), rel=0.25)


def test_bootstrap_interval_narrows_with_more_samples() -> None:
    rng = np.random.default_rng(5)
    few = bootstrap_mean_ci(rng.normal(size=100))
    many = bootstrap_mean_ci(rng.normal(size=10_000))
    # Width goes as 1 / √n: a hundred times the samples, a tenth of the width.
    assert (few[1] - few[0]) / (many[1] - many[0]) == pytest.approx(10.0, rel=0.2)


def test_bootstrap_edge_cases() -> None:
    assert bootstrap_mean_ci([0.25]) == (0.25, 0.25)
    assert bootstrap_mean_ci(np.full(10, 3.0)) == (3.0, 3.0)
    assert all(math.isnan(bound) for bound in bootstrap_mean_ci([1.0, float("nan"), 2.0]))
    with pytest.raises(ValueError, match="at least one value"):
        bootstrap_mean_ci([])
    with pytest.raises(ValueError, match="level"):
        bootstrap_mean_ci([1.0, 2.0], level=95)


@pytest.mark.parametrize("n", [2, 3, 10, 1000])
def test_derangement_is_a_permutation_without_fixed_points(n: int) -> None:
    for seed in range(5):
        mapping = derangement(n, seed)
        assert sorted(mapping.tolist()) == list(range(n))
        assert not np.any(mapping == np.arange(n))
    assert np.array_equal(derangement(n, 3), derangement(n, 3))


def test_derangement_depends_on_its_seed_and_needs_two_elements() -> None:
    assert not np.array_equal(derangement(50, 0), derangement(50, 1))
    with pytest.raises(ValueError, match="at least 2"):
        derangement(1)
