"""Offset presets and sampling, and offset poses."""

from __future__ import annotations

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.geometry import relative_pose_label
from vsbench.offsets import (
    AXES,
    PRESETS,
    OffsetRanges,
    offset_pose,
    parse_range,
    resolve_ranges,
    sample_offsets,
    sample_start_offsets,
)

# The paper's tables: (X,Y translation, Z translation, X,Y rotation, Z rotation) upper limits.
PAPER = {
    "lsd": (0.30, 0.20, 0.15, 0.40),
    "ssd": (0.05, 0.04, 0.05, 0.10),
    "proximal": (0.15, 0.10, 0.07, 0.15),
    "distal": (0.30, 0.20, 0.15, 0.40),
    "real": (0.20, 0.15, 0.08, 0.15),
}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_presets_are_the_paper_limits(name: str) -> None:
    txy, tz, rxy, rz = PAPER[name]
    limits = PRESETS[name].array
    np.testing.assert_allclose(limits[:, 1], [txy, txy, tz, rxy, rxy, rz])
    np.testing.assert_allclose(limits[:, 0], -limits[:, 1])


def test_samples_stay_in_range_and_repeat_with_the_seed() -> None:
    a = sample_offsets("lsd", 2000, np.random.default_rng(3))
    b = sample_offsets("lsd", 2000, np.random.default_rng(3))
    c = sample_offsets("lsd", 2000, np.random.default_rng(4))
    assert a.shape == (2000, 6) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    limits = PRESETS["lsd"].array
    assert np.all(a >= limits[:, 0]) and np.all(a <= limits[:, 1])


def test_half_the_samples_are_gaussian_around_zero() -> None:
    offsets = sample_offsets("lsd", 20000, np.random.default_rng(0))
    high = PRESETS["lsd"].array[:, 1]
    central = np.mean(np.abs(offsets) < 0.1 * high, axis=0)
    # Uniform alone puts 10 % within a tenth of the limit; the Gaussian half puts far more.
    assert np.all(central > 0.2) and np.all(central < 0.45)
    # Gaussian std never exceeds a third of the limit, so clipping is rare: the uniform half
    # alone fills the outer 10 % of the range with about 5 % of all samples.
    outer = np.mean(np.abs(offsets) > 0.9 * high, axis=0)
    assert np.all(outer > 0.04) and np.all(outer < 0.07)


def test_user_ranges_asymmetric_and_fixed_axes() -> None:
    ranges = {"tz": (0.1, 0.2), "rz": (-0.3, -0.1)}
    offsets = sample_offsets(ranges, 1000, np.random.default_rng(1))
    assert np.all(offsets[:, [0, 1, 3, 4]] == 0)
    assert offsets[:, 2].min() >= 0.1 and offsets[:, 2].max() <= 0.2
    assert offsets[:, 5].min() >= -0.3 and offsets[:, 5].max() <= -0.1
    # Gaussian samples sit at the centre of an asymmetric range.
    assert abs(np.median(offsets[:, 2]) - 0.15) < 0.01


def test_ranges_from_an_array_and_overrides() -> None:
    limits = np.array([[-1, 1]] * 6) * 0.1
    assert resolve_ranges(limits).to_dict()["ty"] == [-0.1, 0.1]
    narrowed = PRESETS["lsd"].with_ranges({"tz": (-0.05, 0.05)})
    assert narrowed.to_dict()["tz"] == [-0.05, 0.05]
    assert narrowed.to_dict()["tx"] == [-0.3, 0.3]
    assert parse_range("rz=-0.2:0.1") == ("rz", (-0.2, 0.1))


def test_offset_pose_label_is_the_offset() -> None:
    nominal = np.eye(4)
    nominal[:3, :3] = np.diag([1.0, -1.0, -1.0])
    nominal[:3, 3] = (0.1, -0.2, 1.0)
    offsets = sample_offsets("lsd", 50, np.random.default_rng(2))
    poses = offset_pose(nominal, offsets)
    assert poses.shape == (50, 4, 4)
    labels = relative_pose_label(np.broadcast_to(nominal, poses.shape), poses)
    np.testing.assert_allclose(labels, offsets, atol=1e-6)
    # The offset is in the reference camera's frame: tz > 0 moves along its optical axis (down).
    forward = offset_pose(nominal, np.array([0, 0, 0.1, 0, 0, 0]))
    np.testing.assert_allclose(forward[:3, 3], (0.1, -0.2, 0.9))


def test_range_with_min_above_max_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match=r"range tz=0\.2:-0\.1: min 0\.2 is above max -0\.1"):
        parse_range("tz=0.2:-0.1")
    with pytest.raises(UsageError, match="min 1 is above max 0"):
        OffsetRanges((1.0, 0, 0, 0, 0, 0), (0.0,) * 6)
    with pytest.raises(UsageError, match="unknown axis 'tw'"):
        parse_range("tw=0:1")
    with pytest.raises(UsageError, match="write AXIS=MIN:MAX"):
        parse_range("tz=0.1")


def test_unknown_preset_names_the_allowed_ones() -> None:
    with pytest.raises(UsageError) as info:
        sample_offsets("lsdd", 3, np.random.default_rng(0))
    message = str(info.value)
    assert "unknown offset preset 'lsdd'" in message and "did you mean lsd?" in message
    assert "lsd, ssd, proximal, distal, real" in message


def test_axes_order() -> None:
    assert AXES == ("tx", "ty", "tz", "rx", "ry", "rz")


def test_uniform_starts_fill_the_limits_and_the_mixture_sits_nearer_the_goal() -> None:
    uniform = sample_start_offsets("proximal", 20000, np.random.default_rng(0))
    mixture = sample_start_offsets("proximal", 20000, np.random.default_rng(0), "mixture")
    high = PRESETS["proximal"].array[:, 1]
    for offsets in (uniform, mixture):
        assert np.all(np.abs(offsets) <= high)
    # Uniform in [-h, h]: a quarter of the draws beyond h/2 on each side, per component.
    np.testing.assert_allclose((uniform > high / 2).mean(axis=0), 0.25, atol=0.01)
    np.testing.assert_allclose(np.abs(uniform).mean(axis=0), high / 2, rtol=0.02)
    # Half of the mixture is Gaussian with std at most h/3: its starts are about half as far.
    uniform_pe = np.median(np.linalg.norm(uniform[:, :3], axis=1))
    mixture_pe = np.median(np.linalg.norm(mixture[:, :3], axis=1))
    assert 0.45 < mixture_pe / uniform_pe < 0.65


def test_an_unknown_start_distribution_names_the_allowed_ones() -> None:
    with pytest.raises(
        UsageError, match=r"unknown start distribution 'gauss' \(allowed: uniform, mixture\)"
    ):
        sample_start_offsets("proximal", 3, np.random.default_rng(0), "gauss")
