"""The perturbed tabletop: the tabletop's renders where no moment applies; the reference under
other light with the distractors elsewhere but the brick and goal unchanged; an occluder that
crosses part of the view; blur; the same bytes in any process."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from vsbench.scenes import Scene
from vsbench.servo.perturbation import REFERENCE, Moment

SIZE = 48
SEEDS = (3, 4, 5)


@pytest.fixture(scope="module")
def scenes() -> Iterator[tuple[Scene, Scene]]:
    from vsbench_mujoco.perturbed import PerturbedTabletopScene
    from vsbench_mujoco.tabletop import TabletopScene

    pair = (PerturbedTabletopScene(size=SIZE), TabletopScene(size=SIZE))
    yield pair
    for scene in pair:
        scene.close()


def render(
    scene: Scene, seed: int, moment: Moment | None = None, kind: str = "render"
) -> np.ndarray:
    scene.randomize(seed)
    if moment is not None:
        scene.perturb(moment)  # type: ignore[attr-defined]
    return getattr(scene, kind)(scene.reference_pose()[None])[0]


def test_it_is_registered_and_says_what_perturbs_it() -> None:
    from vsbench import plugins

    scene = plugins.get("scene", "tabletop_perturbed").obj
    assert scene.renders_depth and callable(scene.perturb)


@pytest.mark.parametrize("seed", SEEDS)
def test_without_a_moment_it_renders_the_tabletop(scenes: tuple[Scene, Scene], seed: int) -> None:
    perturbed, tabletop = scenes
    np.testing.assert_array_equal(render(perturbed, seed), render(tabletop, seed))
    np.testing.assert_array_equal(render(perturbed, seed, Moment()), render(tabletop, seed))


@pytest.mark.parametrize("seed", SEEDS)
def test_the_reference_changes_light_and_distractors_but_not_the_brick(
    scenes: tuple[Scene, Scene], seed: int
) -> None:
    perturbed, tabletop = scenes
    plain, reference = render(tabletop, seed), render(perturbed, seed, REFERENCE)
    assert np.abs(reference.astype(int) - plain).mean() > 3  # grey levels, of 255
    # The brick lies where it did, seen from the same goal, unhidden.
    np.testing.assert_array_equal(
        render(perturbed, seed, REFERENCE, "render_target_mask"),
        render(tabletop, seed, kind="render_target_mask"),
    )
    perturbed.randomize(seed)
    tabletop.randomize(seed)
    np.testing.assert_array_equal(perturbed.reference_pose(), tabletop.reference_pose())
    # The distractors moved: the depth map (which lighting does not change) differs.
    depth = render(perturbed, seed, REFERENCE, "render_depth")
    assert not np.allclose(depth, render(tabletop, seed, kind="render_depth"))


@pytest.mark.parametrize("seed", SEEDS)
def test_the_occluder_crosses_part_of_the_view(scenes: tuple[Scene, Scene], seed: int) -> None:
    perturbed, tabletop = scenes
    plain = render(tabletop, seed).astype(int)
    covered = [
        (np.abs(render(perturbed, seed, Moment(occluder=p)).astype(int) - plain).sum(-1) > 0).mean()
        for p in (0.3, 0.5, 0.7)
    ]
    assert all(0.02 < share < 0.3 for share in covered), covered
    # It is above the table, between the camera and the scene: it changes the depth map.
    depth = render(perturbed, seed, Moment(occluder=0.5), "render_depth")
    assert depth.min() < render(tabletop, seed, kind="render_depth").min() - 0.2


def test_blur_removes_detail(scenes: tuple[Scene, Scene]) -> None:
    perturbed, tabletop = scenes

    def detail(image: np.ndarray) -> float:
        return float(np.abs(np.diff(image.astype(float), axis=1)).mean())

    for seed in SEEDS:
        assert detail(render(perturbed, seed, Moment(blurred=True))) < 0.7 * detail(
            render(tabletop, seed)
        )


def test_a_new_scene_renders_the_same_bytes_for_the_same_seed_and_moment(
    scenes: tuple[Scene, Scene],
) -> None:
    from vsbench_mujoco.perturbed import PerturbedTabletopScene

    perturbed, _ = scenes
    moments = [REFERENCE, Moment(relit=True, occluder=0.4, blurred=True)]
    with PerturbedTabletopScene(seed=9, size=SIZE) as other:
        for moment in moments:
            np.testing.assert_array_equal(render(perturbed, 4, moment), render(other, 4, moment))
    # ... and other moments render otherwise.
    assert not np.array_equal(render(perturbed, 4, moments[0]), render(perturbed, 4, moments[1]))
