"""cnn_dvs: lsd_only's network (shared, not retrained) while far, DVS near, latched; it servos
in closed loop and says why when its options are wrong."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vsbench import plugins
from vsbench.api import MODE_LSD, MODE_SSD, Observation, UsageError, get_profile, pbvs_velocity
from vsbench.data.generate import generate_dataset, make_spec
from vsbench.servo.control import ServoSettings
from vsbench.servo.runner import run_episodes
from vsbench.training.shared import networks_dir, recording

SIZE = 32
FAST = {"epochs": 1, "finetune_epochs": 0, "batch_size": 8, "pretrained": False}


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("VSBENCH_HOME", str(tmp_path_factory.mktemp("home")))
        lsd = generate_dataset(make_spec(preset="lsd", n=16, size=SIZE, seed=0), progress=False)
        root = tmp_path_factory.mktemp("artifacts")
        smoke = get_profile("smoke")
        out = {}
        for method in ("cnn_dvs", "lsd_only"):
            fit = plugins.get("method", method).obj().fit
            with recording() as used:
                out[method] = fit({"lsd": lsd}, root / method, profile=smoke, seed=0, **FAST)
            out[f"{method} used"] = used
        out["networks"] = networks_dir()
        yield out


def test_the_far_expert_is_lsd_only_s_network(fitted: dict[str, Path]) -> None:
    """One shared training: the same identity and the same weights, trained once."""
    import torch

    from vsbench.api import load_weights_file

    ours, theirs = (fitted[m] / "lsd" for m in ("cnn_dvs", "lsd_only"))
    assert len(list(fitted["networks"].iterdir())) == 1
    a, b = (load_weights_file(run / "best.safetensors") for run in (ours, theirs))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_its_training_plan_is_lsd_only_s(fitted: dict[str, Any]) -> None:
    """What the run's estimate prices: one training, lsd_only's, as the fits used."""
    from vsbench.plans import training_signatures

    def planned(method: str) -> dict[str, str]:
        plan = plugins.training_plan(method)(dict(FAST), profile=get_profile("smoke"), seed=0)
        return training_signatures(plan, {"lsd": "L"}, "ours_resnet18")

    assert planned("cnn_dvs") == planned("lsd_only") and len(planned("cnn_dvs")) == 1
    assert fitted["cnn_dvs used"] == fitted["lsd_only used"] and len(fitted["cnn_dvs used"]) == 1
    assert plugins.training_plan("dvs")({}, profile=get_profile("smoke"), seed=0) == []


def observation(references: np.ndarray, photometric: list[float], scene: Any) -> Observation:
    n = len(photometric)
    return Observation(
        references[:n][::-1].copy(),  # another episode's reference: far from this one's
        references[:n],
        np.arange(n),
        np.asarray(photometric),
        0,
        np.zeros((n, 6)),
        intrinsics=np.stack([scene.intrinsics()] * n),
        reference_depth=np.ones((n, SIZE, SIZE), dtype=np.float32),
    )


def test_far_rows_follow_the_cnn_near_rows_dvs_and_near_latches(fitted: dict[str, Path]) -> None:
    method = plugins.get("method", "cnn_dvs").obj()
    policy = method.policy(fitted["cnn_dvs"], rule="photometric", near_photometric=0.5)
    with plugins.get("scene", "tabletop").obj(size=SIZE) as scene:
        scene.randomize(1)
        references = scene.render(np.stack([scene.reference_pose()] * 2))
        policy.start(references)
        first = policy.estimate(observation(references, [0.1, 0.9], scene))
        assert first.mode.tolist() == [MODE_SSD, MODE_LSD]
        # The far row's velocity is the PBVS law on the CNN's estimate, for a gain of 1.
        far = observation(references, [0.1, 0.9], scene)
        v, w = pbvs_velocity(policy.pose("lsd", far, np.array([1])), 1.0)
        assert np.allclose(first.velocity[1], np.concatenate([v, w], axis=1)[0], atol=1e-6)
        # Episode 0 went near: it stays with DVS though its error now reads far.
        again = policy.estimate(observation(references, [0.9, 0.9], scene))
        assert again.mode.tolist() == [MODE_SSD, MODE_LSD]

        unlatched = method.policy(
            fitted["cnn_dvs"], rule="photometric", near_photometric=0.5, latch=False
        )
        unlatched.start(references)
        unlatched.estimate(observation(references, [0.1, 0.9], scene))
        later = unlatched.estimate(observation(references, [0.9, 0.9], scene))
        assert later.mode.tolist() == [MODE_LSD, MODE_LSD]


def test_cnn_dvs_servos_in_closed_loop(fitted: dict[str, Path]) -> None:
    policy = plugins.get("method", "cnn_dvs").obj().policy(fitted["cnn_dvs"], near_t=10.0)
    with plugins.get("scene", "tabletop").obj(size=SIZE) as scene:
        run = run_episodes(scene, policy, "proximal", 2, ServoSettings(steps=5), method="cnn_dvs")
    assert run.commands == ["velocity"] and run.policy["rule"] == "pose"
    for episode in run.episodes:
        assert episode.steps_run == 5 and not episode.failed, episode.failed_reason
        # Within 10 m of the goal by the CNN's estimate: DVS leads from the first step.
        assert set(episode.mode) == {MODE_SSD}


def test_a_larger_render_is_dvs_s_while_the_cnn_sees_its_own_size(
    fitted: dict[str, Path],
) -> None:
    """With ``render_size``, episodes render at that side; DVS servos on the full image and the
    CNN gets each image area-averaged to the size it was trained at."""
    import cv2

    method = plugins.get("method", "cnn_dvs").obj()
    policy = method.policy(fitted["cnn_dvs"], render_size=2 * SIZE)
    assert (policy.image_size, policy.network_size) == (2 * SIZE, SIZE)
    seen: list[tuple[int, ...]] = []
    network = policy.networks["lsd"]
    outputs = network.outputs

    def spy(current: np.ndarray, *args: Any, **kwargs: Any) -> dict[str, np.ndarray]:
        seen.append(current.shape)
        return outputs(current, *args, **kwargs)

    network.outputs = spy  # type: ignore[method-assign]
    with plugins.get("scene", "tabletop").obj(size=2 * SIZE) as scene:
        run = run_episodes(scene, policy, "proximal", 2, ServoSettings(steps=3), method="cnn_dvs")
        assert run.policy["render_size"] == 2 * SIZE
        assert seen and all(shape[1:3] == (SIZE, SIZE) for shape in seen)
        assert policy.dvs.references.shape[1:] == (2 * SIZE, 2 * SIZE)
        # The CNN's estimate from a shrunk render is its estimate on that image.
        scene.randomize(1)
        big = scene.render(np.stack([scene.reference_pose()] * 2))
    small = np.stack([cv2.resize(i, (SIZE, SIZE), interpolation=cv2.INTER_AREA) for i in big])
    # The CNN leads every row (uncalibrated, its estimate on two like images is not zero).
    far = {"near_t": 1e-9, "near_r": 1e-9, "calibrate_bias": False}
    plain = method.policy(fitted["cnn_dvs"], **far)
    shrinking = method.policy(fitted["cnn_dvs"], render_size=2 * SIZE, **far)
    shrinking.start(big)
    plain.start(small)
    n = len(big)
    photometric, truth = np.ones(n), np.zeros((n, 6))
    large = shrinking.estimate(
        Observation(big[::-1].copy(), big, np.arange(n), photometric, 0, truth)
    )
    alone = plain.estimate(
        Observation(small[::-1].copy(), small, np.arange(n), photometric, 0, truth)
    )
    assert np.allclose(large.velocity, alone.velocity, atol=1e-6)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"rule": "distance"}, "rule must be one of pose, photometric"),
        ({"near_t": 0}, "near_t must be a number > 0"),
        ({"levels": 0}, "levels must be an integer >= 1"),
        ({"render_size": 8}, "render_size must be an integer >= 16"),
        ({"render_size": 16}, "render_size must be at least the CNN's 32"),
    ],
)
def test_bad_options_are_one_line(
    fitted: dict[str, Path], options: dict[str, Any], message: str
) -> None:
    with pytest.raises(UsageError, match=message):
        plugins.get("method", "cnn_dvs").obj().policy(fitted["cnn_dvs"], **options)
