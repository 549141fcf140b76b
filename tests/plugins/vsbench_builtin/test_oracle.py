"""The oracle method: exact poses servo to the goal; noise of a known size sets the error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.profiles import get_profile
from vsbench.servo.control import ServoSettings

SIZE = 32


def _servo(episodes: int, steps: int, seed: int = 0, **options: float):
    from vsbench.servo.runner import servo

    settings = ServoSettings(gain=1.0, dt=0.1, steps=steps)  # λ·dt = 0.1
    return servo(
        method="oracle",
        scenario="proximal",
        episodes=episodes,
        settings=settings,
        size=SIZE,
        seed=seed,
        options=options,
    )


def test_registered_as_a_method() -> None:
    from vsbench_builtin.oracle import OracleMethod

    from vsbench import plugins

    entry = plugins.get("method", "oracle")
    assert entry.obj is OracleMethod
    assert "Ground-truth" in entry.description


def test_exact_poses_shrink_monotonically_below_1e_4_within_200_steps() -> None:
    run = _servo(episodes=3, steps=200)
    for episode in run.episodes:
        pe, re = np.asarray(episode.pe), np.asarray(episode.re)
        assert len(pe) == 201 and pe[0] > 1e-3
        assert np.all(np.diff(pe) < 0) and np.all(np.diff(re) < 0)
        assert pe[-1] < 1e-4 and re[-1] < 1e-4
        assert episode.converged and not episode.diverged
        # Both errors fall by the factor 1 − λ·dt per step (exactly for θu: same axis).
        # Where θu is down to ~1e-10 rad, the float64 rounding of composing poses with a
        # tilted goal shows in the ratio: check it while θu is above 1e-8.
        big = re[:-1] > 1e-8
        np.testing.assert_allclose((re[1:] / re[:-1])[big], 0.9, rtol=1e-6)
    summary = run.summary()
    assert summary["convergence_rate"] == 1.0 and summary["closer_rate"] == 1.0


def test_noise_of_a_known_size_gives_final_errors_of_that_order() -> None:
    # With estimate noise σ per component and α = λ·dt, each error component settles to a
    # standard deviation of σ·sqrt(α / (2 − α)) ≈ 0.23 σ, so ‖error‖ is about 0.37 σ.
    small = _servo(episodes=3, steps=80, noise_t=0.002, noise_r=0.002)
    large = _servo(episodes=3, steps=80, noise_t=0.02, noise_r=0.02)
    for run, sigma in ((small, 0.002), (large, 0.02)):
        pe = np.array([e.final_pe for e in run.episodes])
        re = np.array([e.final_re for e in run.episodes])
        assert np.all(pe > 0.05 * sigma) and np.all(pe < 1.5 * sigma)
        assert np.all(re > 0.05 * sigma) and np.all(re < 1.5 * sigma)
    ratio = large.summary()["final_pe"]["mean"] / small.summary()["final_pe"]["mean"]
    assert 3 < ratio < 30


def test_same_seed_same_run() -> None:
    first = _servo(episodes=2, steps=5, noise_t=0.01)
    again = _servo(episodes=2, steps=5, noise_t=0.01)
    assert [e.pe for e in first.episodes] == [e.pe for e in again.episodes]
    other = _servo(episodes=2, steps=5, seed=1, noise_t=0.01)
    assert [e.pe for e in first.episodes] != [e.pe for e in other.episodes]


def test_artifact_of_another_method_is_refused(tmp_path: Path) -> None:
    from vsbench_builtin.oracle import OracleMethod

    from vsbench.methods import Method

    class Other(Method):
        name = "lsd_only"

    folder = Other().write_artifact(tmp_path / "other", {"models": {}})
    with pytest.raises(UsageError, match="trained for method 'lsd_only', not 'oracle'"):
        OracleMethod().policy(folder)
    own = OracleMethod().fit({}, tmp_path / "own", profile=get_profile("smoke"))
    assert OracleMethod().policy(own).noise_t == 0.0


def test_negative_noise_is_refused() -> None:
    from vsbench_builtin.oracle import OracleMethod

    with pytest.raises(UsageError, match="noise_t must be a number >= 0"):
        OracleMethod().policy(None, noise_t=-1.0)
