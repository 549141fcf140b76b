"""dvs: the interaction matrix predicts how the image changes, the law converges in closed loop
to millimetres, and a blank image or a scene without depth is a named failure, not a crash."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from vsbench_classical.photometric import grey, interaction_matrix, valid_pixels

from vsbench import plugins
from vsbench.api import UsageError, integrate_twist
from vsbench.methods import NO_MODE, Estimate, Observation, Policy
from vsbench.scenes import Scene
from vsbench.servo.control import ServoSettings
from vsbench.servo.runner import run_episodes

SIZE = 64


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    with plugins.get("scene", "tabletop").obj(size=SIZE) as world:
        yield world


def dvs(**options: Any) -> Policy:
    return plugins.get("method", "dvs").obj().policy(None, **options)


def test_the_interaction_matrix_predicts_the_image_change() -> None:
    """İ ≈ L_I v: a small camera motion changes the intensities as the matrix says (renders
    without sensor noise, whose per-render draw would swamp a sub-pixel change)."""
    with plugins.get("scene", "tabletop").obj(size=128, randomization="no_noise") as scene:
        scene.randomize(5)
        goal = scene.reference_pose()
        image = grey(scene.render(goal[None]), blur=1.0)[0]
        depth = scene.render_depth(goal[None])[0]
        mask = valid_pixels(depth)
        matrix = interaction_matrix(image, depth, scene.intrinsics(), mask)
        for twist in ([0.005, 0, 0, 0, 0, 0], [0, 0, 0.02, 0, 0, 0], [0, 0, 0, 0, 0, 0.01]):
            twist = np.asarray(twist, dtype=np.float64)
            moved = integrate_twist(goal[None], twist[None, :3], twist[None, 3:], 1.0)
            change = (grey(scene.render(moved), blur=1.0)[0] - image)[mask]
            assert np.corrcoef(change, matrix @ twist)[0, 1] > 0.7, twist
            # The opposite motion is predicted with the opposite sign.
            assert np.corrcoef(change, matrix @ -twist)[0, 1] < -0.7, twist


def test_dvs_converges_to_millimetres_from_proximal_starts(scene: Scene) -> None:
    run = run_episodes(scene, dvs(), "proximal", 3, ServoSettings(steps=100), method="dvs")
    assert run.commands == ["velocity"]
    converged = [e for e in run.episodes if e.converged]
    assert len(converged) >= 2
    for episode in converged:
        assert episode.final_pe < 0.006 and episode.final_pe < episode.start_pe / 10
    assert run.policy["interaction"] == "reference"


def test_the_pyramid_and_other_interactions_run(scene: Scene) -> None:
    for options in ({"levels": 3}, {"interaction": "mean"}, {"interaction": "current"}):
        run = run_episodes(scene, dvs(**options), "proximal", 1, ServoSettings(steps=40))
        (episode,) = run.episodes
        assert not episode.failed, episode.failed_reason
        assert episode.final_pe < episode.start_pe, options


class Flat(Scene):
    """A scene without MuJoCo: a texture, or a blank image for odd seeds; depth 1 m."""

    renders_depth = True

    def __init__(self, size: int = 32) -> None:
        super().__init__(size=size)
        self.blank = False

    def intrinsics(self) -> np.ndarray:
        c = (self.size - 1) / 2
        return np.array([[self.size, 0.0, c], [0.0, self.size, c], [0.0, 0.0, 1.0]])

    def nominal_pose(self) -> np.ndarray:
        return np.eye(4)

    def randomize(self, seed: int) -> None:
        self.blank = seed % 2 == 1

    def render(self, poses: np.ndarray) -> np.ndarray:
        images = np.full((len(poses), self.size, self.size, 3), 128, dtype=np.uint8)
        if not self.blank:
            v, u = np.mgrid[0 : self.size, 0 : self.size].astype(np.float64)
            for i, pose in enumerate(poses):
                shift = 10 * pose[0, 3]  # the texture slides with the camera's x
                texture = np.sin(0.5 * u + shift) * np.cos(0.4 * v) + np.sin(0.01 * u * v)
                images[i] = np.clip(128 + 50 * texture, 0, 255).astype(np.uint8)[..., None]
        return images

    def render_depth(self, poses: np.ndarray) -> np.ndarray:
        return np.ones((len(poses), self.size, self.size), dtype=np.float32)


def test_a_blank_image_ends_its_episode_with_a_reason_and_the_others_go_on() -> None:
    from vsbench.servo.runner import episode_scene_seed

    seeds = [episode_scene_seed(0, e) for e in range(6)]
    assert {s % 2 for s in seeds} == {0, 1}  # both kinds of episode among the six
    run = run_episodes(Flat(), dvs(), "proximal", 6, ServoSettings(steps=3))
    for seed, episode in zip(seeds, run.episodes, strict=True):
        if seed % 2:
            assert episode.failed and "no image gradient" in episode.failed_reason
            assert episode.steps_run == 0 and not episode.converged
        else:
            assert not episode.failed and episode.steps_run == 3
    assert 0 < run.summary()["failure_rate"] < 1


class NoDepth(Flat):
    renders_depth = False


def test_a_scene_without_depth_is_refused_before_the_run() -> None:
    with pytest.raises(UsageError, match="needs the reference image's depth; scene NoDepth"):
        run_episodes(NoDepth(), dvs(), "proximal", 2, ServoSettings(steps=3), method="dvs")


class WrongIntrinsics(Flat):
    def intrinsics(self) -> np.ndarray:
        return np.array([[32.0, 0.0, 111.5], [0.0, 32.0, 111.5], [0.0, 0.0, 1.0]])


def test_intrinsics_of_another_image_size_are_one_line() -> None:
    with pytest.raises(UsageError, match=r"cx=111.5, cy=111.5 do not fit its 32² images"):
        run_episodes(WrongIntrinsics(), dvs(), "proximal", 1, ServoSettings(steps=1))


class Backwards(Policy):
    """Commands a velocity, or is lost on the first row."""

    def estimate(self, observation: Observation) -> Estimate:
        b = len(observation.episodes)
        velocity = np.tile([0.01, 0, 0, 0, 0, 0.0], (b, 1))
        lost = ["no features"] + [""] * (b - 1)
        return Estimate(np.zeros((b, 6)), np.full(b, NO_MODE), velocity=velocity, lost=lost)


def test_velocities_are_applied_with_the_gain_and_lost_steps_hold_still() -> None:
    settings = ServoSettings(steps=2, gain=2.0, dt=0.1)
    run = run_episodes(Flat(), Backwards(), "proximal", 2, settings)
    assert run.commands == ["velocity"]
    first, second = run.episodes
    assert first.lost_steps == 2 and first.lost_reason.startswith("no features")
    assert first.velocity == [0.0, 0.0] and first.pe[-1] == pytest.approx(first.pe[0])
    assert second.lost_steps == 0 and second.velocity == pytest.approx([0.02, 0.02])


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"interaction": "middle"}, "interaction must be one of reference, current, mean"),
        ({"mu": -1}, "mu must be a number >= 0"),
        ({"levels": 0}, "levels must be an integer >= 1"),
        ({"level_ratio": 1.5}, r"level_ratio must be in \(0, 1\)"),
    ],
)
def test_bad_options_are_one_line(options: dict[str, Any], message: str) -> None:
    with pytest.raises(UsageError, match=message):
        dvs(**options)
