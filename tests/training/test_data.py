from __future__ import annotations

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.geometry import inverse_label
from vsbench.training.data import SwappedAndZeroPairs, SyntheticPairs


def test_swapped_and_zero_pairs_serve_each_kind_at_its_share() -> None:
    base = SyntheticPairs(40, 16, seed=0)
    base.labels[:, 3:] = np.random.default_rng(1).uniform(-0.3, 0.3, (40, 3))
    augmented = SwappedAndZeroPairs(base, swap=0.3, zero=0.2, seed=0)
    kinds = {"plain": 0, "swapped": 0, "zero": 0}
    for _ in range(25):
        for i in range(len(augmented)):
            current, reference, label, _ = augmented[i]
            original = base[i]
            if np.array_equal(current, reference) and not label.any():
                kinds["zero"] += 1
                assert np.array_equal(current, original[1])
            elif np.array_equal(current, original[1]):
                kinds["swapped"] += 1
                assert np.array_equal(reference, original[0])
                np.testing.assert_allclose(label, inverse_label(original[2]), atol=1e-6)
            else:
                kinds["plain"] += 1
                assert np.array_equal(label, original[2])
    total = sum(kinds.values())
    assert kinds["zero"] / total == pytest.approx(0.2, abs=0.03)
    assert kinds["swapped"] / total == pytest.approx(0.3, abs=0.03)
    assert augmented.labels is base.labels and len(augmented) == len(base)


def test_the_same_seed_serves_the_same_pairs() -> None:
    base = SyntheticPairs(8, 16, seed=0)
    first = SwappedAndZeroPairs(base, 0.5, 0.25, seed=3)
    second = SwappedAndZeroPairs(base, 0.5, 0.25, seed=3)
    for i in range(8):
        assert np.array_equal(first[i][2], second[i][2])


@pytest.mark.parametrize(
    ("swap", "zero", "message"),
    [
        (1.5, 0.0, r"swap_fraction must be in \[0, 1\], got 1.5"),
        (0.0, -0.1, r"zero_fraction must be in \[0, 1\], got -0.1"),
        (0.7, 0.5, r"swap_fraction \+ zero_fraction must be <= 1, got 1.2"),
    ],
)
def test_bad_shares_are_usage_errors(swap: float, zero: float, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        SwappedAndZeroPairs(SyntheticPairs(4, 16), swap, zero, seed=0)


def test_subsample_picks_a_seeded_subset_of_the_split() -> None:
    from vsbench.training.data import PairSubset, subsample

    pairs = PairSubset(SyntheticPairs(20, 16, seed=0), np.arange(2, 20))
    picked = subsample(pairs, 5, seed=0)
    assert len(picked) == 5 and set(picked.indices) <= set(pairs.indices)
    assert np.array_equal(picked.indices, subsample(pairs, 5, seed=0).indices)
    assert not np.array_equal(picked.indices, subsample(pairs, 5, seed=1).indices)
    assert subsample(pairs, 100, seed=0) is pairs
    with pytest.raises(UsageError, match="max_train_pairs must be a positive integer, got 0"):
        subsample(pairs, 0, seed=0)
