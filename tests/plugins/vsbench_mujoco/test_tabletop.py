"""The tabletop scene: registration, conventions, the brick in view, labels and randomization."""

from __future__ import annotations

import itertools
import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest

from vsbench.offsets import PRESETS, offset_pose, sample_offsets
from vsbench.scenes import Scene

SIZE = 48


@pytest.fixture(scope="module")
def plain() -> Iterator[Scene]:
    """No randomization: the same scene for every seed."""
    from vsbench_mujoco.tabletop import TabletopScene

    scene = TabletopScene(size=SIZE, randomization="none")
    yield scene
    scene.close()


@pytest.fixture(scope="module")
def randomized() -> Iterator[Scene]:
    from vsbench_mujoco.tabletop import TabletopScene

    scene = TabletopScene(size=SIZE)
    yield scene
    scene.close()


def _project(scene: Scene, pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates ``(n, 2)`` (u right, v down) and depths of world points."""
    world_to_cam = np.linalg.inv(pose)
    cam = points @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    uv = cam @ scene.intrinsics().T
    return np.column_stack([uv[:, :2] / uv[:, 2:], cam[:, 2]])


def test_registered_and_plugin_import_is_light() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    from vsbench import plugins

    assert plugins.get("scene", "tabletop").obj is TabletopScene
    code = "import sys, vsbench_mujoco; print('mujoco' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "False"


def test_render_shape_and_repeatability(randomized: Scene) -> None:
    pose = randomized.nominal_pose()
    randomized.randomize(5)
    first = randomized.render(np.stack([pose, pose]))
    randomized.randomize(6)
    other = randomized.render(pose[None])
    randomized.randomize(5)
    again = randomized.render(pose[None])
    assert first.shape == (2, SIZE, SIZE, 3) and first.dtype == np.uint8
    np.testing.assert_array_equal(first[0], first[1])
    np.testing.assert_array_equal(first[0], again[0])
    assert not np.array_equal(first[0], other[0])


def test_nominal_pose_looks_straight_down_at_the_brick(plain: Scene) -> None:
    pose = plain.nominal_pose()
    np.testing.assert_allclose(pose[:3, :3], np.diag([1.0, -1.0, -1.0]))
    mask = plain.render_target_mask(pose[None])[0]
    rows, cols = np.nonzero(mask)
    centre = (SIZE - 1) / 2
    assert abs(rows.mean() - centre) < 1 and abs(cols.mean() - centre) < 1
    # The brick is 0.20 m along world x (image u) and 0.10 m along world y (image v).
    assert np.ptp(cols) > 1.6 * np.ptp(rows)


def test_image_axes_follow_opencv(plain: Scene) -> None:
    """Moving the camera right (+x) shifts the brick left; moving it down (+y) shifts it up."""
    nominal = plain.nominal_pose()
    centre = (SIZE - 1) / 2
    right = plain.render_target_mask(offset_pose(nominal, np.array([0.1, 0, 0, 0, 0, 0])))[0]
    down = plain.render_target_mask(offset_pose(nominal, np.array([0, 0.1, 0, 0, 0, 0])))[0]
    assert np.nonzero(right)[1].mean() < centre - 2
    assert np.nonzero(down)[0].mean() < centre - 2


def _lsd_extremes() -> np.ndarray:
    high = PRESETS["lsd"].array[:, 1]
    vertices = [np.array(s) * high for s in itertools.product((-1, 1), repeat=6)]
    sweeps = [
        np.array([*np.array(s[:5]) * high[:5], rz])
        for s in itertools.product((-1, 1), repeat=5)
        for rz in np.linspace(-high[5], high[5], 9)
    ]
    return np.array(vertices + sweeps)


def test_every_brick_corner_in_view_over_the_whole_lsd_range(plain: Scene) -> None:
    offsets = np.concatenate(
        [_lsd_extremes(), sample_offsets("lsd", 3000, np.random.default_rng(0))]
    )
    poses = offset_pose(plain.nominal_pose(), offsets)
    corners = plain.target_corners()
    for pose in poses:
        uv = _project(plain, pose, corners)
        assert np.all(uv[:, 2] > 0.3)
        assert np.all((uv[:, :2] >= -0.5) & (uv[:, :2] <= SIZE - 0.5)), pose


def test_brick_is_seen_at_extreme_lsd_poses(plain: Scene) -> None:
    offsets = _lsd_extremes()[:: len(_lsd_extremes()) // 8][:8]
    masks = plain.render_target_mask(offset_pose(plain.nominal_pose(), offsets))
    assert np.all(masks.sum(axis=(1, 2)) >= 4)


def test_projected_brick_points_land_on_brick_pixels() -> None:
    """Points on the brick's top face, projected with the scene's intrinsics at sampled poses,
    fall on the pixels that a segmentation render (unique colour per object) marks as brick."""
    from vsbench_mujoco.tabletop import TabletopScene

    # 96² puts a few pixels across the brick's short side; fixed distractors never occlude it.
    scene = TabletopScene(size=96, randomization="no_distractors", seed=3)
    corners = scene.target_corners()
    top = corners[corners[:, 2] > corners[:, 2].mean()]
    centre = top.mean(axis=0)
    inner = centre + 0.6 * (top - centre)
    points = np.vstack([centre, inner])
    offsets = sample_offsets("lsd", 24, np.random.default_rng(11))
    poses = offset_pose(scene.nominal_pose(), offsets)
    masks = scene.render_target_mask(poses)
    for pose, mask in zip(poses, masks, strict=True):
        uv = np.rint(_project(scene, pose, points)[:, :2]).astype(int)
        assert all(mask[v, u] for u, v in uv), (pose, uv)
    # The top face's corners themselves are within a pixel of brick pixels.
    for pose, mask in zip(poses, masks, strict=True):
        uv = np.rint(_project(scene, pose, top)[:, :2]).astype(int)
        for u, v in uv:
            window = mask[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
            assert window.any(), (pose, u, v)
    scene.close()


def test_each_factor_switches_alone() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    def state(spec: str, seed: int) -> dict[str, np.ndarray]:
        scene = TabletopScene(size=SIZE, randomization=spec, seed=seed)
        m, d = scene.model, scene.data
        found = {
            "texture": np.concatenate([m.mat_rgba.ravel(), m.mat_texid.ravel()]),
            "distractors": d.mocap_pos.copy(),
            "lighting": np.concatenate([m.light_pos.ravel(), m.light_diffuse.ravel()]),
        }
        scene.close()
        return found

    factors = ("texture", "distractors", "lighting")
    for factor in factors:
        a, b = state(f"none,{factor}", 1), state(f"none,{factor}", 2)
        for other in factors:
            changed = not np.array_equal(a[other], b[other])
            assert changed == (other == factor), (factor, other)
    # A factor switched off leaves the other factors' draws as they were.
    full, no_texture = state("all", 4), state("no_texture", 4)
    np.testing.assert_array_equal(full["distractors"], no_texture["distractors"])
    np.testing.assert_array_equal(full["lighting"], no_texture["lighting"])


def test_no_randomization_renders_the_same_for_every_seed(plain: Scene) -> None:
    pose = plain.nominal_pose()[None]
    plain.randomize(1)
    a = plain.render(pose)
    plain.randomize(2)
    np.testing.assert_array_equal(a, plain.render(pose))


def test_shadows_off_by_default_and_fovy_jitter() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    scene = TabletopScene(size=SIZE)
    assert not scene.model.light_castshadow.any()
    scene.randomize(1)
    k1 = scene.intrinsics()
    scene.randomize(2)
    np.testing.assert_array_equal(k1, scene.intrinsics())
    scene.close()
    jittered = TabletopScene(size=SIZE, randomization="fovy_jitter=4")
    fovys = []
    for seed in range(5):
        jittered.randomize(seed)
        fovys.append(jittered.current_fovy)
    jittered.close()
    assert len(set(fovys)) == 5 and all(86 <= f <= 94 for f in fovys)


def test_rendering_then_training_in_one_process_does_not_crash():
    """Mesa's llvmpipe and triton's LLVM crash a process that loads them in that order."""
    import subprocess
    import sys

    code = (
        "from vsbench import plugins\n"
        "scene = plugins.get('scene', 'tabletop').obj(seed=0, size=32)\n"
        "scene.render(scene.nominal_pose()[None])\n"
        "scene.close()\n"
        "import pytorch_lightning\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().endswith("ok")


def test_closing_a_scene_leaves_another_scenes_renders_as_they_were() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    with TabletopScene(size=SIZE) as first, TabletopScene(size=SIZE) as second:
        pose = second.nominal_pose()[None]
        first.render(pose)
        before = second.render(pose)  # the second scene's GL context is the current one
        first.close()
        np.testing.assert_array_equal(second.render(pose), before)


def test_goal_factor_moves_the_reference_camera_and_the_brick() -> None:
    from vsbench_mujoco.tabletop import GOAL_BRICK_SHIFT, GOAL_CAMERA_RANGES, TabletopScene

    from vsbench.geometry import relative_pose_label

    scene = TabletopScene(size=SIZE, randomization="none,goal")
    nominal = scene.nominal_pose()
    goals, bricks = [], []
    for seed in range(40):
        scene.randomize(seed)
        goals.append(relative_pose_label(nominal[None], scene.reference_pose()[None])[0])
        bricks.append(scene.target_corners().mean(axis=0))
        # The rendered brick is where target_corners says it is.
        mask = scene.render_target_mask(nominal[None])[0]
        rows, cols = np.nonzero(mask)
        uv = _project(scene, nominal, scene.target_corners())[:, :2]
        assert abs(cols.mean() - uv[:, 0].mean()) < 1.5 and abs(rows.mean() - uv[:, 1].mean()) < 1.5
    goals, bricks = np.array(goals), np.array(bricks)
    limits = np.array(GOAL_CAMERA_RANGES)
    assert np.all((goals >= limits[:, 0]) & (goals <= limits[:, 1]))
    # Every component varies over a good part of its range.
    assert np.all(np.ptp(goals, axis=0) > 0.5 * (limits[:, 1] - limits[:, 0]))
    assert np.all(np.abs(bricks[:, :2]) <= GOAL_BRICK_SHIFT) and np.ptp(bricks[:, 0]) > 0.05
    fixed = TabletopScene(size=SIZE, randomization="no_goal")
    for seed in range(3):
        fixed.randomize(seed)
        np.testing.assert_array_equal(fixed.reference_pose(), nominal)
    scene.close()
    fixed.close()


def test_the_brick_stays_in_view_over_the_lsd_range_from_any_goal() -> None:
    """From 100 goals, every corner at sampled LSD offsets; the centre at the range's corners
    (where all six components sit at their limits at once, a corner may leave the image)."""
    from vsbench_mujoco.tabletop import TabletopScene

    scene = TabletopScene(size=SIZE, randomization="none,goal")
    extremes = _lsd_extremes()
    rng = np.random.default_rng(0)
    for seed in range(100):
        scene.randomize(seed)
        corners = scene.target_corners()
        sampled = offset_pose(scene.reference_pose(), sample_offsets("lsd", 40, rng))
        for pose in sampled:
            uv = _project(scene, pose, corners)
            assert np.all((uv[:, :2] >= -0.5) & (uv[:, :2] <= SIZE - 0.5)), (seed, pose)
        for pose in offset_pose(scene.reference_pose(), extremes[seed::100]):
            uv = _project(scene, pose, corners.mean(axis=0, keepdims=True))
            assert np.all((uv[:, :2] >= 0) & (uv[:, :2] <= SIZE - 1)), (seed, pose)
    scene.close()


def test_noise_factor_degrades_each_image_the_same_way_for_the_same_pose() -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    noisy = TabletopScene(size=SIZE, randomization="none,noise")
    clean = TabletopScene(size=SIZE, randomization="none")
    pose = noisy.nominal_pose()
    moved = offset_pose(pose, np.array([0.01, 0, 0, 0, 0, 0]))
    noisy.randomize(7)
    first, again = noisy.render(pose[None])[0], noisy.render(pose[None])[0]
    other_pose = noisy.render(moved)[0]
    plain = clean.render(pose[None])[0].astype(float)
    np.testing.assert_array_equal(first, again)  # the same pose gives the same bytes
    difference = first.astype(float) - plain
    assert 0.5 < difference.std() < 12  # some noise, well below the image's own contrast
    assert not np.array_equal(first, other_pose)
    # Segmentation renders carry no noise.
    np.testing.assert_array_equal(
        noisy.render_target_mask(pose[None]), clean.render_target_mask(pose[None])
    )
    noisy.close()
    clean.close()
