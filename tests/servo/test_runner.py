"""The batched runner: lock-step episodes, one policy call per step, drop-outs, NaN handling."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.methods import MODE_LSD, NO_MODE, Estimate, Observation, Policy
from vsbench.offsets import PRESETS
from vsbench.scenes import Motion, Scene
from vsbench.servo.control import ServoSettings
from vsbench.servo.runner import run_episodes, start_offsets

SIZE = 32


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    from vsbench_mujoco.tabletop import TabletopScene

    world = TabletopScene(size=SIZE)
    yield world
    world.close()


class Recording(Policy):
    """The true pose, except NaN for the episodes in ``broken`` from step ``at``; records the
    batch it was called with at every step."""

    def __init__(self, broken: tuple[int, ...] = (), at: int = 0) -> None:
        self.broken, self.at = broken, at
        self.calls: list[np.ndarray] = []
        self.started = 0

    def start(self, references: np.ndarray) -> None:
        self.started = len(references)

    def estimate(self, observation: Observation) -> Estimate:
        self.calls.append(observation.episodes.copy())
        assert observation.current.shape == (len(observation.episodes), SIZE, SIZE, 3)
        pose = observation.truth.copy()
        if observation.step >= self.at:
            pose[np.isin(observation.episodes, self.broken)] = np.nan
        return Estimate(pose, np.full(len(pose), NO_MODE))


def test_nan_predictions_mark_the_episode_diverged_and_the_run_goes_on(scene: Scene) -> None:
    policy = Recording(broken=(1,), at=2)
    run = run_episodes(scene, policy, "proximal", 3, ServoSettings(steps=6))
    assert policy.started == 3
    assert [len(c) for c in policy.calls] == [3, 3, 3, 2, 2, 2]  # one call per step
    broken = run.episodes[1]
    assert broken.diverged and "non-finite pose estimate at step 2" in broken.diverged_reason
    assert not broken.converged and broken.steps_run == 2 and len(broken.photometric) == 3
    assert np.isnan(broken.velocity[-1]) and np.isfinite(broken.final_pe)
    for healthy in (run.episodes[0], run.episodes[2]):
        assert not healthy.diverged and healthy.steps_run == 6
        assert healthy.final_pe < healthy.start_pe
    assert run.summary()["divergence_rate"] == pytest.approx(1 / 3)


def test_final_offsets_are_where_the_cameras_ended(scene: Scene) -> None:
    """The final offset is the true pose against the goal at the end: its norms are the final
    PE and RE, a camera that did not move ends at its start offset, and it is recorded."""

    class Still(Policy):
        def estimate(self, observation: Observation) -> Estimate:
            return Estimate(
                np.zeros_like(observation.truth), np.full(len(observation.truth), NO_MODE)
            )

    moved = run_episodes(scene, Recording(), "proximal", 3, ServoSettings(steps=5), seed=4)
    still = run_episodes(scene, Still(), "proximal", 3, ServoSettings(steps=5), seed=4)
    for episode in moved.episodes:
        final = np.asarray(episode.final_offset)
        assert np.linalg.norm(final[:3]) == pytest.approx(episode.final_pe, rel=1e-5)
        assert np.linalg.norm(final[3:]) == pytest.approx(episode.final_re, rel=1e-5, abs=1e-7)
        assert not np.allclose(final, episode.start_offset, atol=1e-3)
        assert episode.to_dict(traces=False)["final_offset"] == episode.final_offset
    for episode in still.episodes:
        np.testing.assert_allclose(episode.final_offset, episode.start_offset, atol=1e-5)


def test_converged_episodes_drop_out_when_asked(scene: Scene) -> None:
    settings = ServoSettings(gain=5.0, dt=0.1, steps=30, stop_at_convergence=True)
    policy = Recording()
    run = run_episodes(scene, policy, "proximal", 2, settings)
    sizes = [len(c) for c in policy.calls]
    assert sizes[0] == 2 and sizes == sorted(sizes, reverse=True) and len(sizes) < 30
    for episode in run.episodes:
        assert episode.converged and episode.steps_run == episode.steps_to_converge


def test_a_camera_far_from_the_goal_diverges(scene: Scene) -> None:
    class Away(Policy):
        def estimate(self, observation: Observation) -> Estimate:
            return Estimate(-20 * observation.truth, np.full(len(observation.truth), MODE_LSD))

    run = run_episodes(scene, Away(), "proximal", 2, ServoSettings(steps=20, diverge_pe=0.5))
    assert all(e.diverged and "from the goal" in e.diverged_reason for e in run.episodes)
    assert all(e.steps_run < 20 for e in run.episodes)


def test_episodes_start_at_scenario_offsets_from_the_seed(scene: Scene) -> None:
    run = run_episodes(scene, Recording(), "proximal", 4, ServoSettings(steps=1), seed=7)
    offsets = start_offsets("proximal", 4, 7)
    np.testing.assert_allclose([e.start_offset for e in run.episodes], offsets)
    np.testing.assert_allclose(
        [e.start_pe for e in run.episodes], np.linalg.norm(offsets[:, :3], axis=1), rtol=1e-6
    )
    assert np.all(np.abs(offsets[:, :2]) <= 0.15) and np.all(np.abs(offsets[:, 5]) <= 0.15)
    assert len({e.scene_seed for e in run.episodes}) == 4
    assert run.starts == "uniform" and run.to_dict()["starts"] == "uniform"
    first = run.episodes[0]
    assert first.photometric[0] > 0 and first.images["reference"].shape == (SIZE, SIZE, 3)


def test_custom_ranges_and_bad_input(scene: Scene) -> None:
    run = run_episodes(scene, Recording(), {"tx": (0.05, 0.05)}, 1, ServoSettings(steps=1))
    assert run.episodes[0].start_offset == pytest.approx([0.05, 0, 0, 0, 0, 0])
    with pytest.raises(UsageError, match="min 0.1 is above max -0.1"):
        run_episodes(scene, Recording(), {"tx": (0.1, -0.1)}, 1, ServoSettings(steps=1))
    with pytest.raises(UsageError, match="episodes must be a positive integer"):
        run_episodes(scene, Recording(), "proximal", 0, ServoSettings(steps=1))

    class Sized(Recording):
        image_size = 64

    with pytest.raises(UsageError, match="trained on 64² images; the scene renders 32²"):
        run_episodes(scene, Sized(), "proximal", 1, ServoSettings(steps=1))


def test_each_scenario_draws_its_own_offsets_and_scenes(scene: Scene) -> None:
    settings = ServoSettings(steps=1)
    proximal = run_episodes(scene, Recording(), "proximal", 6, settings, seed=3)
    distal = run_episodes(scene, Recording(), "distal", 6, settings, seed=3)
    near = np.array([e.start_offset for e in proximal.episodes])
    far = np.array([e.start_offset for e in distal.episodes])
    # Not the proximal offsets scaled by the ratio of the limits, and other scenes.
    ratio = PRESETS["distal"].array[:, 1] / PRESETS["proximal"].array[:, 1]
    assert not np.allclose(far, near * ratio, atol=1e-3)
    assert np.corrcoef(far.ravel(), (near * ratio).ravel())[0, 1] < 0.6
    assert not {e.scene_seed for e in proximal.episodes} & {e.scene_seed for e in distal.episodes}
    again = run_episodes(scene, Recording(), "distal", 6, settings, seed=3)
    np.testing.assert_array_equal([e.start_offset for e in again.episodes], far)


def test_mixture_starts_and_a_bad_start_distribution(scene: Scene) -> None:
    settings = ServoSettings(steps=1)
    run = run_episodes(scene, Recording(), "proximal", 4, settings, seed=7, starts="mixture")
    np.testing.assert_allclose(
        [e.start_offset for e in run.episodes], start_offsets("proximal", 4, 7, "mixture")
    )
    assert not np.allclose(
        start_offsets("proximal", 4, 7, "mixture"), start_offsets("proximal", 4, 7)
    )
    with pytest.raises(UsageError, match="unknown start distribution 'normal'"):
        run_episodes(scene, Recording(), "proximal", 1, settings, starts="normal")


def test_an_episode_the_scene_blocks_ends_with_the_reason_and_the_run_goes_on() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    class Fenced(TabletopScene):
        """A camera that cannot start episode 2 and stops episode 0 at its third move."""

        moves = 0

        def start_episodes(self, poses: np.ndarray) -> Motion:
            return Motion(poses, ["", "", "pose out of reach"])

        def move_episodes(self, episodes: np.ndarray, targets: np.ndarray, dt: float) -> Motion:
            self.moves += 1
            blocked = [
                "joint elbow at its limit" if e == 0 and self.moves == 3 else "" for e in episodes
            ]
            return Motion(targets, blocked)

    policy = Recording()
    with Fenced(size=SIZE) as fenced:
        run = run_episodes(fenced, policy, "proximal", 3, ServoSettings(steps=5))
    assert [list(c) for c in policy.calls] == [[0, 1]] * 3 + [[1]] * 2
    first, second, third = run.episodes
    assert first.blocked_reason == "joint elbow at its limit at step 2" and first.steps_run == 3
    assert third.blocked_reason == "at the start: pose out of reach" and third.steps_run == 0
    assert not second.blocked and second.steps_run == 5
    assert not first.converged and not third.converged
    summary = run.summary()
    assert summary["blocked_rate"] == pytest.approx(2 / 3) and summary["divergence_rate"] == 0
    assert run.to_dict()["episodes"][0]["blocked_reason"] == "joint elbow at its limit at step 2"
