"""The perturbed scenario's schedules and how the runner renders them: the same episodes as the
plain run, each image at its moment, the same run for any number of render workers."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.methods import NO_MODE, Estimate, Observation, Policy
from vsbench.scenes import Scene
from vsbench.servo.control import ServoSettings
from vsbench.servo.perturbation import (
    PERTURBED,
    REFERENCE,
    Moment,
    limits_of,
    perturbed_scene,
    schedule,
)
from vsbench.servo.runner import run_episodes

SIZE = 32


def test_a_schedule_comes_from_the_episode_seed_and_the_steps_alone() -> None:
    assert schedule(7, 100) == schedule(7, 100)
    drawn = {schedule(seed, 100) for seed in range(40)}
    assert len(drawn) > 30  # seeded per episode, not one schedule for all
    for plan in drawn:
        assert 20 <= plan.relight < 50
        assert 10 <= plan.occluder < 50 and plan.occluder_steps == 30
        assert 10 <= plan.blur < 70 and plan.blur_steps == 10
    # A run of a few steps still sees every event.
    short = schedule(3, 10)
    assert short.relight < 10 and short.occluder < 10 and short.blur < 10


def test_each_step_gets_the_events_that_cover_it() -> None:
    plan = schedule(11, 100)
    assert plan.at(plan.relight - 1).relit is False and plan.at(plan.relight).relit is True
    inside = [plan.at(step).occluder for step in range(100)]
    crossing = [p for p in inside if p is not None]
    assert len(crossing) == plan.occluder_steps
    assert crossing == sorted(crossing) and 0 < crossing[0] < crossing[-1] < 1
    assert inside[plan.occluder - 1] is None and inside[plan.occluder] is not None
    blurred = [step for step in range(100) if plan.at(step).blurred]
    assert blurred == list(range(plan.blur, plan.blur + plan.blur_steps))
    # The last image, after every event: relit, clear and sharp.
    assert plan.at(100) == Moment(relit=True)


def test_the_perturbed_scenario_starts_within_the_proximal_limits() -> None:
    assert limits_of(PERTURBED) == "proximal" and limits_of("distal") == "distal"


def test_only_a_scene_with_a_perturbed_variant_can_be_perturbed() -> None:
    from vsbench_mujoco.perturbed import PerturbedTabletopScene

    assert perturbed_scene("tabletop") is PerturbedTabletopScene
    with pytest.raises(UsageError, match="scene ur10e has no perturbed variant"):
        perturbed_scene("ur10e")


@pytest.fixture(scope="module")
def perturbed() -> Iterator[Scene]:
    from vsbench_mujoco.perturbed import PerturbedTabletopScene

    world = PerturbedTabletopScene(seed=3, size=SIZE)
    yield world
    world.close()


class Still(Policy):
    """Says the camera is at its goal: it never moves, so every image is taken at the start."""

    def estimate(self, observation: Observation) -> Estimate:
        n = len(observation.current)
        return Estimate(np.zeros((n, 6)), np.full(n, NO_MODE))


@pytest.mark.timeout(180)
def test_a_perturbed_run_renders_each_image_at_its_moment(perturbed: Scene) -> None:
    from vsbench.offsets import offset_pose
    from vsbench.servo.runner import episode_scene_seed

    steps = 10
    seen: dict[int, np.ndarray] = {}

    def keep(step: int, active: np.ndarray, images: np.ndarray) -> None:
        seen[step] = images[0].copy()

    settings = ServoSettings(steps=steps)
    run = run_episodes(
        perturbed, Still(), "proximal", 2, settings, seed=5, perturbed=True, on_step=keep
    )
    plain = run_episodes(perturbed, Still(), "proximal", 2, settings, seed=5)
    record = run.to_dict(traces=False)
    assert record["perturbed"] is True and plain.to_dict()["perturbed"] is False
    assert record["scenario"] == "proximal"
    # The same episodes: offsets and scenes.
    assert [e.start_offset for e in run.episodes] == [e.start_offset for e in plain.episodes]
    assert [e.scene_seed for e in run.episodes] == [e.scene_seed for e in plain.episodes]
    seed = episode_scene_seed(5, 0, "proximal")
    assert run.episodes[0].scene_seed == seed
    plan = schedule(seed, steps)
    assert record["perturbation"][0] == plan.to_dict()

    def rendered(pose: np.ndarray, moment: Moment) -> np.ndarray:
        perturbed.randomize(seed)
        perturbed.perturb(moment)
        return perturbed.render(pose[None])[0]

    perturbed.randomize(seed)
    goal = perturbed.reference_pose()
    start = offset_pose(goal[None], np.asarray(run.episodes[0].start_offset)[None])[0]
    reference = run.episodes[0].images["reference"]
    np.testing.assert_array_equal(reference, rendered(goal, REFERENCE))
    assert not np.array_equal(reference, plain.episodes[0].images["reference"])
    for step in range(steps):
        np.testing.assert_array_equal(seen[step], rendered(start, plan.at(step)))
    # The occluder, the blur and the new light each change what the camera sees.
    before = rendered(start, Moment())
    for step in (plan.occluder, plan.blur, plan.relight):
        assert not np.array_equal(seen[step], before), step


@pytest.mark.timeout(180)
def test_two_workers_give_the_perturbed_run_of_one(perturbed: Scene) -> None:
    settings = ServoSettings(steps=6)
    runs = [
        run_episodes(perturbed, Still(), "proximal", 3, settings, seed=2, workers=w, perturbed=True)
        for w in (1, 2)
    ]
    # The photometric errors of every step, among the rest, depend on the images.
    one, two = (run.to_dict(traces=True)["episodes"] for run in runs)
    assert one == two
    for a, b in zip(runs[0].episodes, runs[1].episodes, strict=True):
        for key in a.images:
            np.testing.assert_array_equal(a.images[key], b.images[key])


def test_a_scene_that_cannot_be_perturbed_is_refused_in_one_line() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    with TabletopScene(size=SIZE) as scene, pytest.raises(UsageError) as raised:
        run_episodes(scene, Still(), "proximal", 1, ServoSettings(steps=1), perturbed=True)
    assert "cannot be perturbed" in str(raised.value) and "\n" not in str(raised.value)
