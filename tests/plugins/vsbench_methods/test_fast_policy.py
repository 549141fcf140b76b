"""The optimized inference path of the CNN policies keeps the plain path's numbers.

Artifacts hold tiny freshly initialized networks (no training: the numbers compared do not
depend on what the weights are). Tolerances: fp32 fast vs plain 1e-5 relative (plus 1e-7
absolute) on every estimate; bf16 weights vs plain fp32 5e-2 of the raw answers' scale (seen:
1.8e-2 on this tiny network; the same as bf16 autocast gives); a closed
loop in fp32 ends at the plain loop's final PE / RE within 1e-5 m / 1e-5 rad.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vsbench.api import Observation, create_model, save_checkpoint
from vsbench.servo.control import ServoSettings

SIZE = 32
ENCODER = "ours_tiny"
HEADS = {
    "lsd": {"pose": "pose"},
    "ssd": {"pose": "pose"},
    "comb": {"pose": "pose"},
    "classifier": {"mode": "classifier"},
    "joint": {"pose": "pose", "mode": "classifier"},
}
NETWORKS = {
    "lsd_only": ["lsd"],
    "vanilla_switch": ["lsd", "ssd"],
    "cnn_switch": ["lsd", "ssd", "classifier"],
    "implicit_switch": ["joint"],
}
FP32_RTOL, FP32_ATOL = 1e-5, 1e-7
BF16_SCALE_TOL = 5e-2
LOOP_TOL = 1e-5


def _method(name: str):  # noqa: ANN202
    from vsbench import plugins

    return plugins.get("method", name).obj()


def write_fresh_artifact(method: str, out: Path, encoder: str, size: int, seed: int = 0) -> Path:
    """An artifact of ``method`` whose networks are freshly initialized ``encoder`` models."""
    import torch

    for i, network in enumerate(NETWORKS[method]):
        torch.manual_seed(seed + i)
        model = create_model(encoder, HEADS[network], pretrained=False)
        save_checkpoint(model, out / network / "best", {"image_size": size})
    contents = {"encoder": encoder, "networks": NETWORKS[method]}
    if method == "vanilla_switch":
        contents["calibration"] = {"threshold": 0.1}
    return _method(method).write_artifact(out, contents)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Path]]:
    root = tmp_path_factory.mktemp("fresh")
    yield {name: write_fresh_artifact(name, root / name, ENCODER, SIZE) for name in NETWORKS}


def _images(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.integers(0, 256, size=(n, SIZE, SIZE, 3), dtype=np.uint8)


def _estimates(policy, references: np.ndarray, steps: list[np.ndarray]) -> list[np.ndarray]:  # noqa: ANN001
    """Start ``policy`` on ``references``; per step the estimates for episodes 0, 2 and 3
    (a subset out of order of the started ones, as after some episodes dropped out)."""
    policy.start(references)
    active = np.array([0, 2, 3])
    out = []
    for step, current in enumerate(steps):
        photo = np.linspace(0.05, 0.2, len(active))
        truth = np.zeros((len(active), 6))
        obs = Observation(current, references[active], active, photo, step, truth)
        out.append(np.asarray(policy.estimate(obs).pose))
    return out


@pytest.mark.parametrize("name", ["lsd_only", "vanilla_switch", "cnn_switch", "implicit_switch"])
def test_fast_fp32_estimates_equal_the_plain_ones(name: str, artifacts: dict[str, Path]) -> None:
    rng = np.random.default_rng(0)
    references = _images(rng, 4)
    steps = [_images(rng, 3) for _ in range(3)]
    options = {"calibrate_bias": True, "symmetric": True, "precision": "32-true"}
    plain = _method(name).policy(artifacts[name], fast=False, **options)
    fast = _method(name).policy(artifacts[name], fast=True, **options)
    assert fast.describe()["fast"] and not plain.describe()["fast"]
    for want, got in zip(
        _estimates(plain, references, steps), _estimates(fast, references, steps), strict=True
    ):
        assert np.abs(want).max() > 0
        np.testing.assert_allclose(got, want, rtol=FP32_RTOL, atol=FP32_ATOL)


def test_fast_path_would_see_a_wrong_reference(artifacts: dict[str, Path]) -> None:
    """The cached reference features matter: starting on other references changes the answer
    (so the equality above is not trivially true)."""
    rng = np.random.default_rng(1)
    references = _images(rng, 4)
    steps = [_images(rng, 3)]
    policy = _method("lsd_only").policy(artifacts["lsd_only"], precision="32-true")
    right = _estimates(policy, references, steps)[0]
    policy.start(_images(rng, 4))
    obs = Observation(steps[0], references[[0, 2, 3]], np.array([0, 2, 3]), np.zeros(3), 0, None)
    wrong = np.asarray(policy.estimate(obs).pose)
    assert np.abs(wrong - right).max() > 1e-4


def test_bf16_estimates_are_close_to_fp32(
    artifacts: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    import vsbench.hardware

    # The bf16 path on every CPU: where bf16 is not native torch emulates it (slower, the same
    # numbers), so this checks the path the bf16 machines take wherever the suite runs.
    monkeypatch.setattr(vsbench.hardware, "cpu_has_fast_bf16", lambda: True)
    rng = np.random.default_rng(2)
    references = _images(rng, 4)
    steps = [_images(rng, 3) for _ in range(2)]
    options = {"calibrate_bias": True, "symmetric": True}
    plain = _method("lsd_only").policy(
        artifacts["lsd_only"], fast=False, precision="32-true", **options
    )
    bf16 = _method("lsd_only").policy(artifacts["lsd_only"], precision="bf16-mixed", **options)
    assert bf16.describe()["precision"] == ["bf16-mixed"]
    # The scale: the network's raw answers (the bias-calibrated estimates are differences of
    # two answers, much smaller than either).
    raw = _method("lsd_only").policy(
        artifacts["lsd_only"], fast=False, precision="32-true", calibrate_bias=False
    )
    scale = max(np.abs(e).max() for e in _estimates(raw, references, steps))
    for want, got in zip(
        _estimates(plain, references, steps), _estimates(bf16, references, steps), strict=True
    ):
        difference = np.abs(got - want).max()
        assert 0 < difference <= BF16_SCALE_TOL * scale, (difference, scale)


def test_bf16_on_a_cpu_without_it_falls_back_with_a_notice(
    artifacts: dict[str, Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import vsbench.hardware
    from vsbench import notices

    monkeypatch.setattr(vsbench.hardware, "cpu_has_fast_bf16", lambda: False)
    notices.forget()
    policy = _method("lsd_only").policy(artifacts["lsd_only"], precision="bf16-mixed")
    assert policy.describe()["precision"] == ["32-true"]
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "fp32" in lines[0] and "bf16" in lines[0]
    auto = _method("lsd_only").policy(artifacts["lsd_only"])
    assert auto.describe()["precision"] == ["32-true"]


@pytest.mark.parametrize("fusion", ["ours", "single", "siamese"])
def test_encoders_forward_with_reference_matches_forward(fusion: str) -> None:
    import torch

    from vsbench.models.factory import create_encoder

    torch.manual_seed(0)
    encoder = create_encoder(f"{fusion}_tiny").eval()
    current, reference = torch.rand(2, 3, SIZE, SIZE), torch.rand(2, 3, SIZE, SIZE)
    with torch.inference_mode():
        want = torch.cat([encoder(current, reference), encoder(reference, current)])
        encoded = encoder.encode_reference(reference)
        assert (encoded is None) == (fusion != "ours")
        got = encoder.forward_with_reference(current, reference, encoded, both_orders=True)
        one = encoder.forward_with_reference(
            current, None if encoded is not None else reference, encoded
        )
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(one, want[:2], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["lsd_only", "cnn_switch"])
def test_closed_loop_ends_where_the_plain_loop_ends(name: str, artifacts: dict[str, Path]) -> None:
    from vsbench_mujoco.tabletop import TabletopScene

    from vsbench.servo.runner import run_episodes

    options = {"calibrate_bias": True, "symmetric": True, "precision": "32-true"}
    finals = {}
    # Sensor noise is drawn per camera pose: the loops' float rounding (1e-7 m) would draw
    # other noise and so other estimates. Without it, both loops see the same images.
    with TabletopScene(size=SIZE, randomization="no_noise") as scene:
        for fast in (False, True):
            policy = _method(name).policy(artifacts[name], fast=fast, **options)
            run = run_episodes(scene, policy, "proximal", 3, ServoSettings(steps=4), seed=0)
            finals[fast] = np.array([[e.pe[-1], e.re[-1]] for e in run.episodes])
    # The camera moved (the estimates drive it), and both loops end at the same place.
    assert np.all(np.isfinite(finals[False]))
    np.testing.assert_allclose(finals[True], finals[False], rtol=0, atol=LOOP_TOL)
