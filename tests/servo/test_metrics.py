"""Episode metrics: photometric error, convergence, steps to converge, switches, aggregates."""

from __future__ import annotations

import numpy as np
import pytest

from vsbench.methods import MODE_LSD, MODE_SSD, NO_MODE
from vsbench.servo.metrics import Episode, photometric_error, summarize


def test_photometric_error_is_the_mean_squared_intensity_difference() -> None:
    a = np.zeros((2, 4, 4, 3), dtype=np.uint8)
    b = a.copy()
    b[1] = 255
    b[0, :2] = 51  # half the pixels differ by 0.2
    np.testing.assert_allclose(photometric_error(a, b), [0.5 * 0.04, 1.0], rtol=1e-6)


def _episode(pe: list[float], re: list[float], mode: list[int] | None = None) -> Episode:
    steps = len(pe) - 1
    return Episode(
        0,
        0,
        [0.0] * 6,
        pe=pe,
        re=re,
        photometric=[0.0] * steps,
        velocity=[0.0] * steps,
        mode=mode if mode is not None else [NO_MODE] * steps,
    )


def test_steps_to_converge_is_where_it_stays_converged() -> None:
    episode = _episode([0.1, 0.005, 0.02, 0.004, 0.003], [0.01, 0.001, 0.001, 0.001, 0.001])
    episode.finish(converge_pe=0.01, converge_re=0.0175)
    assert episode.converged and episode.steps_to_converge == 3
    assert episode.switch_step is None


def test_not_converged_when_the_rotation_is_off() -> None:
    episode = _episode([0.1, 0.001], [0.1, 0.05])
    episode.finish(converge_pe=0.01, converge_re=0.0175)
    assert not episode.converged and episode.steps_to_converge is None


def test_switch_step_is_the_first_mode_change() -> None:
    episode = _episode([0.1] * 5, [0.1] * 5, [MODE_LSD, MODE_LSD, MODE_SSD, MODE_SSD])
    episode.finish(0.01, 0.0175)
    assert episode.switch_step == 2
    assert episode.to_dict(traces=False)["final_mode"] == "ssd"


def test_summary_aggregates() -> None:
    episodes = [_episode([0.1, 0.001], [0.1, 0.001]), _episode([0.1, 0.3], [0.1, 0.2])]
    episodes[1].diverged = True
    for episode in episodes:
        episode.finish(0.01, 0.0175)
    summary = summarize(episodes)
    assert summary["n"] == 2
    assert summary["final_pe"]["mean"] == pytest.approx(0.1505)
    assert summary["final_pe"]["std"] == pytest.approx(0.1495)
    assert summary["final_pe"]["median"] == pytest.approx(0.1505)
    assert summary["convergence_rate"] == 0.5 and summary["divergence_rate"] == 0.5
    assert summary["closer_rate"] == 0.5 and summary["median_steps_to_converge"] == 1.0


def test_summary_bootstraps_the_mean_pe_and_the_convergence_rate_with_a_fixed_seed() -> None:
    rng = np.random.default_rng(5)
    episodes = []
    for final in rng.uniform(0.0, 0.04, size=60):
        episode = _episode([0.1, float(final)], [0.1, 0.001])
        episode.finish(0.01, 0.0175)
        episodes.append(episode)
    summary = summarize(episodes)
    finals = np.array([e.final_pe for e in episodes])
    low, high = summary["final_pe_ci"]
    # The interval brackets the mean, is about ±1.96 standard errors wide, and repeats.
    assert low < finals.mean() < high
    standard_error = finals.std(ddof=1) / np.sqrt(len(finals))
    assert high - low == pytest.approx(2 * 1.96 * standard_error, rel=0.2)
    assert summarize(episodes)["final_pe_ci"] == [low, high]
    rate = summary["convergence_rate"]
    rate_low, rate_high = summary["convergence_rate_ci"]
    assert 0.0 < rate < 1.0 and rate_low < rate < rate_high
    binomial_error = np.sqrt(rate * (1 - rate) / len(finals))
    assert rate_high - rate_low == pytest.approx(2 * 1.96 * binomial_error, rel=0.25)


def test_summary_medians_of_an_even_count_are_the_mean_of_the_two_middle_values() -> None:
    # Four converged episodes (docs/conventions.md): final PEs 4, 1, 3, 2 mm, inside from
    # steps 1, 2, 3 and 5; two switch LSD → SSD, at steps 1 and 4. Every median is the mean
    # of the two middle values, not the lower one.
    finals = [0.004, 0.001, 0.003, 0.002]
    steps = [1, 2, 3, 5]
    modes = [
        [MODE_LSD],
        [MODE_LSD] * 2,
        [MODE_LSD, MODE_SSD, MODE_SSD],
        [MODE_LSD] * 4 + [MODE_SSD],
    ]
    episodes = []
    for final, step, mode in zip(finals, steps, modes, strict=True):
        episode = _episode([0.1] * step + [final], [0.001] * (step + 1), mode)
        episode.finish(0.01, 0.0175)
        episodes.append(episode)
    summary = summarize(episodes)
    assert [e.steps_to_converge for e in episodes] == steps
    assert [e.switch_step for e in episodes] == [None, None, 1, 4]
    assert summary["final_pe"]["median"] == pytest.approx(0.0025)
    assert summary["median_steps_to_converge"] == 2.5
    assert summary["median_switch_step"] == 2.5
    assert summary["start_pe"]["median"] == pytest.approx(0.1)
