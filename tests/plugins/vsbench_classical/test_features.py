"""pbvs_features: PnP on ORB matches against the reference depth, on rendered tabletop pairs.

The thresholds come from measurements (OpenCV 5.1, MuJoCo tabletop, the default options): on
24 pairs at 224² with 3 cm and 3° offsets the translation error had median 0.92 cm (90 % under
3.1 cm, worst 10.5 cm) and the rotation error median 0.42° (90 % under 1.6°, worst 5.5°); the
six pairs below measured medians 0.54 cm and 0.22°, worst 1.2 cm and 0.58°. The sensor noise
of a render depends on the exact camera pose, so the same offsets drawn another way give
other errors of that size.
"""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from vsbench_classical.features import DETECTORS, FeaturePolicy, PbvsFeatures, implausible_pose

from vsbench import plugins
from vsbench.api import Observation, UsageError, offset_pose, relative_pose_label
from vsbench.recipes import resolve

OFFSET_T = 0.03  # m
OFFSET_R = np.radians(3.0)


def render_pairs(size: int, scenes: int, seed: int = 7) -> dict[str, np.ndarray]:
    """Reference and current images, depths, K and true labels of ``scenes`` tabletop scenes,
    each current camera 3 cm and 3° away from its goal in a random direction."""
    rng = np.random.default_rng(seed)
    out: dict[str, list] = {k: [] for k in ("reference", "current", "depth", "K", "label")}
    with plugins.get("scene", "tabletop").obj(size=size) as scene:
        for s in range(scenes):
            scene.randomize(s)
            goal = scene.reference_pose()
            axis_t, axis_r = rng.normal(size=3), rng.normal(size=3)
            offset = np.concatenate(
                [
                    OFFSET_T * axis_t / np.linalg.norm(axis_t),
                    OFFSET_R * axis_r / np.linalg.norm(axis_r),
                ]
            )
            current = offset_pose(goal, offset)
            out["reference"].append(scene.render(goal[None])[0])
            out["depth"].append(scene.render_depth(goal[None])[0])
            out["K"].append(np.asarray(scene.intrinsics(), dtype=np.float64))
            out["current"].append(scene.render(current[None])[0])
            out["label"].append(relative_pose_label(goal, current).astype(np.float64))
    return {k: np.stack(v) for k, v in out.items()}


def observe(pairs: dict[str, np.ndarray], current: np.ndarray | None = None) -> Observation:
    n = len(pairs["reference"])
    return Observation(
        pairs["current"] if current is None else current,
        pairs["reference"],
        np.arange(n),
        np.zeros(n),
        0,
        pairs["label"],
        intrinsics=pairs["K"],
        reference_depth=pairs["depth"],
    )


def errors(pose: np.ndarray, label: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation error (m) and rotation-vector error (deg) per row."""
    t = np.linalg.norm(pose[:, :3] - label[:, :3], axis=1)
    r = np.degrees(np.linalg.norm(pose[:, 3:] - label[:, 3:], axis=1))
    return t, r


@pytest.fixture(scope="module")
def pairs224() -> dict[str, np.ndarray]:
    return render_pairs(224, 6)


def test_estimate_is_close_to_the_true_label(pairs224: dict[str, np.ndarray]) -> None:
    policy = PbvsFeatures().policy()
    policy.start(pairs224["reference"])
    estimate = policy.estimate(observe(pairs224))
    assert list(estimate.lost) == [""] * 6
    assert estimate.pose.shape == (6, 6) and estimate.pose.dtype == np.float64
    assert (np.asarray(estimate.mode) == -1).all()
    t, r = errors(estimate.pose, pairs224["label"])
    assert np.median(t) < 0.01 and np.median(r) < 0.6, (t, r)
    # Every pair better than answering "at the goal", whose error is the offset itself.
    assert t.max() < OFFSET_T and r.max() < 1.5, (t, r)


def test_the_same_image_gives_the_goal(pairs224: dict[str, np.ndarray]) -> None:
    policy = PbvsFeatures().policy()
    policy.start(pairs224["reference"])
    estimate = policy.estimate(observe(pairs224, current=pairs224["reference"]))
    assert list(estimate.lost) == [""] * 6
    t, r = errors(estimate.pose, np.zeros((6, 6)))
    assert t.max() < 1e-3 and r.max() < 0.05, (t, r)


def test_a_blank_image_is_a_lost_row_and_the_others_go_on(
    pairs224: dict[str, np.ndarray],
) -> None:
    policy = PbvsFeatures().policy()
    policy.start(pairs224["reference"])
    current = pairs224["current"].copy()
    current[2] = 128  # a uniform image: no keypoints at all
    estimate = policy.estimate(observe(pairs224, current=current))
    lost = list(estimate.lost)
    assert lost[2] == "no keypoints in the current image"
    assert (estimate.pose[2] == 0).all()
    others = [i for i in range(6) if i != 2]
    assert [lost[i] for i in others] == [""] * 5
    t, _ = errors(estimate.pose[others], pairs224["label"][others])
    assert t.max() < OFFSET_T


def test_too_few_matches_is_a_lost_row_with_the_counts(pairs224: dict[str, np.ndarray]) -> None:
    policy = PbvsFeatures().policy(min_matches=100_000)
    policy.start(pairs224["reference"][:1])
    pairs = {k: v[:1] for k, v in pairs224.items()}
    estimate = policy.estimate(observe(pairs))
    assert estimate.lost[0].startswith("too few matches (") and "< 100000)" in estimate.lost[0]
    assert (estimate.pose == 0).all()


def test_bunched_inliers_are_a_lost_row(pairs224: dict[str, np.ndarray]) -> None:
    """No point set spreads over a whole image side: min_spread=1 loses every row."""
    policy = PbvsFeatures().policy(min_spread=1.0)
    policy.start(pairs224["reference"])
    estimate = policy.estimate(observe(pairs224))
    assert all(reason.startswith("inliers too clustered (spread ") for reason in estimate.lost)
    assert (estimate.pose == 0).all()


def test_a_pose_farther_than_max_offset_is_a_lost_row(pairs224: dict[str, np.ndarray]) -> None:
    """The pairs are 3 cm apart at about 1 m depth: a limit of 1 mm loses every row."""
    policy = PbvsFeatures().policy(max_offset=0.001)
    policy.start(pairs224["reference"])
    estimate = policy.estimate(observe(pairs224))
    assert all(reason.startswith("implausible pose (offset ") for reason in estimate.lost)
    assert (estimate.pose == 0).all()
    # The default limit (the inliers' median depth) keeps them all.
    default = PbvsFeatures().policy()
    default.start(pairs224["reference"])
    assert list(default.estimate(observe(pairs224)).lost) == [""] * 6


def test_implausible_pose_rejects_points_behind_and_far_cameras() -> None:
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.4, 0.4, (20, 2)), rng.uniform(0.9, 1.1, 20)])
    identity = np.eye(3)
    assert implausible_pose(identity, np.array([0.02, -0.01, 0.03]), points, 1.0) == ""
    # Moved 2 m forward along the optical axis, the camera has every point behind it.
    behind = implausible_pose(identity, np.array([0.0, 0.0, -2.0]), points, 1.0)
    assert behind == "implausible pose (20 inliers behind the camera)"
    # A degenerate RANSAC fit kilometres away: lost, unless the limit is off.
    far = np.array([3000.0, 0.0, 0.0])
    assert implausible_pose(identity, far, points, 1.0).startswith(
        "implausible pose (offset 3e+03 m > "
    )
    assert implausible_pose(identity, far, points, 0.0) == ""


def test_the_episodes_index_the_references_of_start(pairs224: dict[str, np.ndarray]) -> None:
    """Rows shift as episodes drop out: row i belongs to episode episodes[i]."""
    policy = PbvsFeatures().policy()
    policy.start(pairs224["reference"])
    rows = np.array([4, 1])
    observation = Observation(
        pairs224["current"][rows],
        pairs224["reference"][rows],
        rows,
        np.zeros(2),
        3,
        pairs224["label"][rows],
        intrinsics=pairs224["K"][rows],
        reference_depth=pairs224["depth"][rows],
    )
    t, _ = errors(policy.estimate(observation).pose, pairs224["label"][rows])
    assert t.max() < OFFSET_T


SMALL_OFFSETS = {"tx": (-0.06, 0.06), "ty": (-0.06, 0.06), "tz": (-0.04, 0.04), "rz": (-0.1, 0.1)}


def servo_128(seed: int, **options: object) -> list:
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.runner import run_episodes

    with plugins.get("scene", "tabletop").obj(size=128) as scene:
        run = run_episodes(
            scene,
            PbvsFeatures().policy(**options),
            SMALL_OFFSETS,
            episodes=3,
            settings=ServoSettings(steps=30),
            seed=seed,
        )
    assert run.commands == ["pose"]
    assert run.policy == PbvsFeatures().policy(**options).describe()
    for episode in run.episodes:
        assert not episode.failed_reason and not episode.diverged, episode
        assert len(episode.pe) == 31
    return run.episodes


def test_a_closed_loop_at_128_ends_nearer_the_goal() -> None:
    episodes = servo_128(seed=1)
    for episode in episodes:
        assert episode.lost_steps == 0, episode.lost_reason
        assert episode.pe[-1] < episode.pe[0], episode.pe
    # Measured: 12.5 cm of start errors in all down to 4.7 cm after 30 steps.
    assert sum(e.pe[-1] for e in episodes) < 0.6 * sum(e.pe[0] for e in episodes)


def test_a_lost_camera_holds_still_in_the_loop() -> None:
    """Episode 2 of seed 0 is a blurred, almost bare table: its inliers bunch on two small
    objects (spread 0.023 of the image), where PnP is ill-conditioned and, left to it, drives
    the camera from 2.6 cm to 12 cm away. With min_spread every step there is lost and the
    camera holds still; the other two episodes approach the goal."""
    episodes = servo_128(seed=0, min_spread=0.04)
    bare, tracked = episodes[2], episodes[:2]
    assert bare.lost_steps == 30
    assert bare.lost_reason.startswith("inliers too clustered"), bare.lost_reason
    assert max(bare.pe) - min(bare.pe) < 1e-9
    for episode in tracked:
        assert episode.lost_steps == 0, episode.lost_reason
        assert episode.pe[-1] < 0.5 * episode.pe[0], episode.pe


def test_an_unknown_detector_is_a_one_line_usage_error() -> None:
    with pytest.raises(UsageError) as error:
        PbvsFeatures().policy(detector="surf")
    message = str(error.value)
    assert "\n" not in message
    assert "detector" in message and "surf" in message
    assert all(name in message for name in DETECTORS)


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("features", 0),
        ("ratio", 1.5),
        ("ransac_px", -1.0),
        ("min_matches", 2.5),
        ("contrast", "gamma"),
        ("upscale", 0.5),
        ("max_offset", -1.0),
        ("refine", "yes"),
    ],
)
def test_bad_option_values_name_the_option(option: str, value: object) -> None:
    with pytest.raises(UsageError, match=option) as error:
        PbvsFeatures().policy(**{option: value})
    assert "\n" not in str(error.value)


def test_the_options_are_keyword_only_and_documented() -> None:
    parameters = list(inspect.signature(PbvsFeatures.policy).parameters.values())
    assert [p.name for p in parameters[:2]] == ["self", "artifact"]
    options = parameters[2:]
    assert options and all(p.kind is p.KEYWORD_ONLY for p in options)
    doc = inspect.getdoc(PbvsFeatures.policy) or ""
    for p in options:
        assert f"``{p.name}``" in doc, p.name
    assert inspect.getdoc(PbvsFeatures) and inspect.getdoc(PbvsFeatures.fit)
    # describe() records every option, JSON-ready.
    described = PbvsFeatures().policy().describe()
    assert set(described) == {p.name for p in options}
    assert json.loads(json.dumps(described)) == described


def test_the_method_trains_nothing_and_has_both_recipes(tmp_path: Path) -> None:
    method = PbvsFeatures()
    assert method.name == "pbvs_features" and method.datasets == ()
    assert {"vsbench", "paper"} <= set(PbvsFeatures.recipes)
    for recipe in ("vsbench", "paper"):
        resolve(PbvsFeatures, recipe, None, {"detector": "sift"})  # the options are accepted
    out = method.fit({}, tmp_path / "art")
    assert json.loads((out / "method.json").read_text()) == {
        "method": "pbvs_features",
        "models": {},
    }
    assert isinstance(method.policy(out), FeaturePolicy)
    assert PbvsFeatures.needs_depth is True  # a suite refuses a scene without depth early
    assert FeaturePolicy.needs_depth is True and FeaturePolicy.image_size is None
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "method.json").write_text('{"method": "oracle", "models": {}}')
    with pytest.raises(UsageError, match="oracle"):
        method.policy(tmp_path / "other")


def test_importing_the_module_imports_no_numpy_or_cv2() -> None:
    code = (
        "import sys, vsbench_classical.features; "
        "print(any(m in sys.modules for m in ('numpy', 'cv2', 'torch')))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"
