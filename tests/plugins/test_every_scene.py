"""Every registered scene: builds, renders what it says, repeats itself, and reaches its own
reference pose."""

from __future__ import annotations

import numpy as np
import pytest

from vsbench import plugins
from vsbench.geometry import relative_pose_label
from vsbench.offsets import offset_pose
from vsbench.scenes import Motion

SIZE = 32


def _scene_names() -> list[str]:
    return [entry.name for entry in plugins.registries()["scene"].entries()]


@pytest.mark.parametrize("name", _scene_names())
def test_the_scene_renders_repeats_and_reaches_its_reference(name: str) -> None:
    scene_cls = plugins.get("scene", name).obj
    with scene_cls(seed=3, size=SIZE) as scene:
        scene.randomize(3)
        reference = scene.reference_pose()
        assert reference.shape == (4, 4)
        np.testing.assert_allclose(reference[:3, :3] @ reference[:3, :3].T, np.eye(3), atol=1e-9)
        intrinsics = scene.intrinsics()
        assert intrinsics.shape == (3, 3) and intrinsics[0, 2] == intrinsics[1, 2] == (SIZE - 1) / 2
        near = offset_pose(reference[None], np.array([[0.02, -0.01, 0.01, 0.01, 0.0, 0.05]]))
        images = scene.render(np.concatenate([reference[None], near]))
        assert images.shape == (2, SIZE, SIZE, 3) and images.dtype == np.uint8
        assert images[0].std() > 1.0 and np.abs(images[0].astype(int) - images[1]).max() > 0
        # The same randomization renders the same bytes again.
        scene.randomize(3)
        np.testing.assert_array_equal(scene.render(near), images[1:])
        reached = scene.reach(near)
        assert np.abs(relative_pose_label(near, reached)).max() < 5e-3
        started = scene.start_episodes(near)
        assert isinstance(started, Motion) and started.blocked == [""]
        moved = scene.move_episodes(np.array([0]), reached, 0.1)
        assert (
            moved.blocked == [""] and np.abs(relative_pose_label(reached, moved.poses)).max() < 0.02
        )


@pytest.mark.parametrize("name", _scene_names())
def test_a_scene_that_renders_depth_gives_metres_along_the_optical_axis(name: str) -> None:
    scene_cls = plugins.get("scene", name).obj
    if not scene_cls.renders_depth:
        pytest.skip(f"scene {name} renders no depth (renders_depth is false)")
    with scene_cls(seed=3, size=SIZE) as scene:
        scene.randomize(3)
        reference = scene.reference_pose()
        closer = reference.copy()
        closer[:3, 3] += 0.1 * reference[:3, 2]  # 10 cm along the optical axis
        depth = scene.render_depth(np.stack([reference, closer]))
        assert depth.shape == (2, SIZE, SIZE) and depth.dtype == np.float32
        assert np.isfinite(depth).all() and (depth > 0).all()
        # The centre pixel sees the same surface from 10 cm nearer.
        centre = SIZE // 2
        assert depth[0, centre, centre] - depth[1, centre, centre] == pytest.approx(0.1, abs=0.01)
