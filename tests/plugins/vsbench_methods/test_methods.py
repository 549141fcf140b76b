"""The switching methods: registration, each recipe's artifact, each policy in closed loop,
checkpoints that do not match, the vanilla switch threshold."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vsbench.errors import UsageError
from vsbench.methods import MODE_LSD, MODE_SSD, NO_MODE, weights_bytes
from vsbench.servo.control import ServoSettings

SIZE = 32
ENCODER = "ours_tiny"
FAST = {"epochs": 1, "finetune_epochs": 0, "batch_size": 8}
NETWORKS = {
    "lsd_only": ["lsd"],
    "comb": ["comb"],
    "vanilla_switch": ["lsd", "ssd"],
    "cnn_switch": ["lsd", "ssd", "classifier"],
    "implicit_switch": ["joint"],
}


def _method(name: str):  # noqa: ANN202
    from vsbench import plugins

    return plugins.get("method", name).obj()


@pytest.fixture(scope="module")
def artifacts(
    data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, Path]]:
    root = tmp_path_factory.mktemp("artifacts")
    yield {
        name: _method(name).fit(data, root / name, encoder=ENCODER, profile="smoke", seed=0, **FAST)
        for name in NETWORKS
    }


def test_registered_and_plugin_import_is_light() -> None:
    from vsbench import plugins

    assert set(NETWORKS) <= set(plugins.registries()["method"].names())
    code = "import sys, vsbench_methods; print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "False"


@pytest.mark.parametrize("name", list(NETWORKS))
def test_fit_writes_its_networks_and_method_json(name: str, artifacts: dict[str, Path]) -> None:
    artifact = artifacts[name]
    contents = json.loads((artifact / "method.json").read_text())
    assert contents["method"] == name and contents["networks"] == NETWORKS[name]
    for network in NETWORKS[name]:
        meta = json.loads((artifact / network / "best.json").read_text())
        assert meta["encoder"] == ENCODER and meta["image_size"] == SIZE
    assert weights_bytes(artifact) > 0


def test_heads_of_the_classifier_networks(artifacts: dict[str, Path]) -> None:
    joint = json.loads((artifacts["implicit_switch"] / "joint" / "best.json").read_text())
    assert set(joint["heads"]) == {"pose", "mode"}
    assert joint["heads"]["mode"]["head"] == "classifier"
    classifier = json.loads((artifacts["cnn_switch"] / "classifier" / "best.json").read_text())
    assert set(classifier["heads"]) == {"mode"}
    # Vanilla-switch holds two networks, implicit-switch one with a 2-way head beside it.
    sizes = {name: weights_bytes(path) for name, path in artifacts.items()}
    assert sizes["vanilla_switch"] == pytest.approx(2 * sizes["lsd_only"], rel=0.01)
    assert sizes["implicit_switch"] > sizes["comb"]


@pytest.mark.parametrize("name", list(NETWORKS))
def test_policy_servos_in_closed_loop(name: str, artifacts: dict[str, Path]) -> None:
    from vsbench.servo.runner import servo

    run = servo(
        method=name,
        checkpoint=artifacts[name],
        scenario="proximal",
        episodes=2,
        settings=ServoSettings(steps=3),
    )
    assert run.scene["size"] == SIZE  # the size the networks were trained at
    for episode in run.episodes:
        assert episode.steps_run == 3 or episode.diverged
        assert len(episode.mode) == len(episode.photometric) >= 1
        allowed = {NO_MODE} if name in ("lsd_only", "comb") else {MODE_LSD, MODE_SSD}
        assert set(episode.mode) <= allowed


def test_a_checkpoint_of_another_method_is_refused(artifacts: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="was trained for method 'comb', not 'lsd_only'"):
        _method("lsd_only").policy(artifacts["comb"])
    with pytest.raises(UsageError, match="is not a cnn_switch artifact"):
        _method("cnn_switch").policy(artifacts["lsd_only"] / "lsd")
    with pytest.raises(UsageError, match="needs --checkpoint"):
        _method("comb").policy(None)


def test_cli_refuses_a_mismatched_checkpoint_with_exit_2(
    artifacts: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.cli import Parser
    from vsbench.errors import VsbenchError
    from vsbench.servo.cli import add_commands

    parser = Parser(prog="vsbench")
    add_commands(parser.add_subparsers(dest="command", required=True))
    argv = ["servo", "--method", "vanilla_switch", "--checkpoint", str(artifacts["comb"])]
    args = parser.parse_args([*argv, "--episodes", "1", "--steps", "1"])
    with pytest.raises(VsbenchError) as caught:
        args.handler(args)
    assert caught.value.exit_code == 2
    assert "trained for method 'comb', not 'vanilla_switch'" in str(caught.value)


def test_vanilla_switch_switches_below_the_threshold_and_latches(
    artifacts: dict[str, Path],
) -> None:
    from vsbench.methods import Observation

    policy = _method("vanilla_switch").policy(artifacts["vanilla_switch"], threshold=0.01)
    images = np.zeros((3, SIZE, SIZE, 3), dtype=np.uint8)
    policy.start(images)

    def step(photometric: list[float]) -> list[int]:
        observation = Observation(
            images, images, np.arange(3), np.asarray(photometric), 0, np.zeros((3, 6))
        )
        return policy.estimate(observation).mode.tolist()

    assert step([0.1, 0.001, 0.1]) == [MODE_LSD, MODE_SSD, MODE_LSD]
    assert step([0.1, 0.1, 0.001]) == [MODE_LSD, MODE_SSD, MODE_SSD]  # episode 1 stays
    with pytest.raises(UsageError, match="threshold must be a positive number"):
        _method("vanilla_switch").policy(artifacts["vanilla_switch"], threshold=-1)


def test_threshold_calibration_separates_the_training_sets(
    data: dict[str, Path], artifacts: dict[str, Path]
) -> None:
    from vsbench_methods.methods import calibrate_threshold

    calibration = calibrate_threshold(data["lsd"], data["ssd"])
    assert calibration["median_ssd"] < calibration["threshold"] < calibration["median_lsd"]
    assert calibration["balanced_accuracy"] > 0.6
    stored = json.loads((artifacts["vanilla_switch"] / "method.json").read_text())
    assert stored["calibration"] == pytest.approx(calibration)
    policy = _method("vanilla_switch").policy(artifacts["vanilla_switch"])
    assert policy.describe()["threshold"] == pytest.approx(calibration["threshold"])


def test_bias_calibration_zeroes_the_estimate_at_the_goal(artifacts: dict[str, Path]) -> None:
    from vsbench.methods import Observation

    policy = _method("lsd_only").policy(artifacts["lsd_only"], calibrate_bias=True)
    rng = np.random.default_rng(0)
    references = rng.integers(0, 255, (2, SIZE, SIZE, 3), dtype=np.uint8)
    policy.start(references)
    observation = Observation(
        references, references, np.arange(2), np.zeros(2), 0, np.zeros((2, 6))
    )
    np.testing.assert_allclose(policy.estimate(observation).pose, 0.0, atol=1e-6)


def test_missing_training_data_is_named(tmp_path: Path, data: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="method comb trains on lsd, ssd data; missing: ssd"):
        _method("comb").fit({"lsd": data["lsd"]}, tmp_path / "comb", encoder=ENCODER)
