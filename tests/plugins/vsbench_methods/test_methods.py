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

from vsbench.api import MODE_LSD, MODE_SSD, NO_MODE, get_profile, weights_bytes
from vsbench.errors import UsageError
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
def fits(
    data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, tuple[Path, list[str]]]]:
    """Each method fitted: its artifact, and the keys of the shared trainings its fit used."""
    from vsbench.training.shared import recording

    root = tmp_path_factory.mktemp("artifacts")
    fitted = {}
    for name in NETWORKS:
        with recording() as used:
            artifact = _method(name).fit(
                data, root / name, encoder=ENCODER, profile=get_profile("smoke"), seed=0, **FAST
            )
        fitted[name] = (artifact, list(used))
    yield fitted


@pytest.fixture(scope="module")
def artifacts(fits: dict[str, tuple[Path, list[str]]]) -> dict[str, Path]:
    return {name: artifact for name, (artifact, _) in fits.items()}


def test_each_training_plan_lists_the_shared_trainings_its_fit_uses(
    fits: dict[str, tuple[Path, list[str]]],
) -> None:
    """The run's estimate prices the plans: each must name the networks its ``fit`` trains,
    one planned training per shared training used, the same between two methods exactly where
    the fits shared one."""
    from vsbench import plugins
    from vsbench.plans import training_signatures

    planned = {}
    for name in NETWORKS:
        plan = plugins.training_plan(name)(dict(FAST), profile=get_profile("smoke"), seed=0)
        planned[name] = set(training_signatures(plan, {"lsd": "L", "ssd": "S"}, ENCODER).values())
        used = fits[name][1]
        assert len(planned[name]) == len(set(used)) == len(used), name
    for a in NETWORKS:
        for b in NETWORKS:
            shared = set(fits[a][1]) & set(fits[b][1])
            assert len(planned[a] & planned[b]) == len(shared), (a, b)
    # What the check above rests on: the fits do share (the LSD regressor of three methods).
    assert len(set(fits["lsd_only"][1]) & set(fits["cnn_switch"][1])) == 1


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
        # Three steps of 0.1 s cannot take a camera from a proximal start (≤ 0.25 m) to the
        # 2 m divergence distance with the estimates of a network trained on LSD offsets:
        # every episode runs its three steps, recording the start and three states.
        assert not episode.diverged, episode.diverged_reason
        assert episode.steps_run == 3 and len(episode.pe) == len(episode.re) == 4
        assert len(episode.mode) == len(episode.photometric) == len(episode.velocity) == 3
        assert all(np.isfinite(episode.velocity)) and min(episode.velocity) > 0
        assert episode.pe[1] != episode.pe[0]  # the camera moved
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
    from vsbench.commands.servo import add_commands
    from vsbench.errors import VsbenchError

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
    from vsbench.api import Observation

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
    from vsbench_methods.switches import calibrate_threshold

    calibration = calibrate_threshold(data["lsd"], data["ssd"])
    assert calibration["median_ssd"] < calibration["threshold"] < calibration["median_lsd"]
    assert calibration["balanced_accuracy"] > 0.6
    stored = json.loads((artifacts["vanilla_switch"] / "method.json").read_text())
    assert stored["calibration"] == pytest.approx(calibration)
    policy = _method("vanilla_switch").policy(artifacts["vanilla_switch"])
    assert policy.describe()["threshold"] == pytest.approx(calibration["threshold"])


def test_missing_training_data_is_named(tmp_path: Path, data: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="method comb trains on lsd, ssd data; missing: ssd"):
        _method("comb").fit(
            {"lsd": data["lsd"]}, tmp_path / "comb", profile=get_profile("smoke"), encoder=ENCODER
        )


class FakeNetwork:
    """A stand-in for ``vsbench.api.Network`` whose answers are known: every image
    is one grey level, and the pose answer on a pair is ``answers[(current, reference)]``.
    ``fast`` takes the optimized path's interface (both orders in one batch)."""

    def __init__(self, answers: dict[tuple[int, int], list[float]], fast: bool) -> None:
        self.answers = answers
        self.fast = fast
        self.heads = {"pose"}
        self.image_size = SIZE
        self.run = Path("fake")
        self.precision = "32-true"

    def start(self, references: np.ndarray) -> None:
        pass

    def mode_classes(self) -> None:
        return None  # no mode head

    def _poses(self, current: np.ndarray, reference: np.ndarray) -> list[list[float]]:
        keys = zip(current[:, 0, 0, 0], reference[:, 0, 0, 0], strict=True)
        return [self.answers[(int(c), int(r))] for c, r in keys]

    def outputs(self, current, reference, episodes=None, both_orders=False):  # noqa: ANN001, ANN201
        poses = self._poses(current, reference)
        if both_orders:
            poses += self._poses(reference, current)
        return {"pose": np.array(poses, dtype=np.float64)}


def grey(*levels: int) -> np.ndarray:
    return np.stack([np.full((SIZE, SIZE, 3), level, dtype=np.uint8) for level in levels])


def fake_estimate(answers, calibrate_bias, symmetric, fast, current, reference, episodes):  # noqa: ANN001, ANN201
    """The SinglePolicy estimate for the active ``episodes`` of a batch whose references are
    ``reference`` (all episodes); ``current`` holds the active ones' current images."""
    from vsbench_methods.policies import SinglePolicy

    from vsbench.api import Observation

    policy = SinglePolicy({"lsd": FakeNetwork(answers, fast)}, calibrate_bias, symmetric)
    policy.start(reference)
    episodes = np.asarray(episodes)
    observation = Observation(
        current,
        reference[episodes],
        episodes,
        np.zeros(len(episodes)),
        0,
        np.zeros((len(episodes), 6)),
    )
    estimate = policy.estimate(observation)
    assert estimate.mode.tolist() == [NO_MODE] * len(episodes)
    return estimate.pose


# Episode 0: I* grey 10, I grey 11; episode 1: I* grey 20, I grey 21. The answers on (I, I*)
# and on the goal pair (I*, I*), whose true pose is zero.
CALIBRATION = {
    (11, 10): [0.1, 0.2, -0.05, 0.01, 0.02, 0.03],
    (10, 10): [0.01, -0.02, 0.03, 0.001, 0.002, -0.003],
    (21, 20): [-0.3, 0.0, 0.1, 0.0, -0.1, 0.05],
    (20, 20): [0.05, 0.05, 0.05, -0.01, -0.01, -0.01],
}


@pytest.mark.parametrize("fast", [False, True])
def test_bias_calibration_subtracts_each_episodes_goal_answer(fast: bool) -> None:
    references = grey(10, 20)
    both = fake_estimate(CALIBRATION, True, False, fast, grey(11, 21), references, [0, 1])
    np.testing.assert_allclose(
        both,
        [[0.09, 0.22, -0.08, 0.009, 0.018, 0.033], [-0.35, -0.05, 0.05, 0.01, -0.09, 0.06]],
        atol=1e-12,
    )
    # With episode 0 gone, episode 1 (now the only row) still gets its own bias.
    only = fake_estimate(CALIBRATION, True, False, fast, grey(21), references, [1])
    np.testing.assert_allclose(only, [[-0.35, -0.05, 0.05, 0.01, -0.09, 0.06]], atol=1e-12)
    # Without calibration the network's answer passes through.
    raw = fake_estimate(CALIBRATION, False, False, fast, grey(11, 21), references, [0, 1])
    np.testing.assert_allclose(raw, [CALIBRATION[(11, 10)], CALIBRATION[(21, 20)]], atol=1e-12)


@pytest.mark.parametrize("fast", [False, True])
def test_symmetric_estimate_of_an_exactly_antisymmetric_network_is_its_answer(fast: bool) -> None:
    # 0.1 m along c*'s x, turned 90° about the optical axis. The swapped pair's true label is
    # [−Rᵀ t, −θu] = [(0, 0.1, 0), (0, 0, −π/2)]: Rᵀ turns (0.1, 0, 0) into (0, −0.1, 0).
    answers = {
        (11, 10): [0.1, 0.0, 0.0, 0.0, 0.0, np.pi / 2],
        (10, 11): [0.0, 0.1, 0.0, 0.0, 0.0, -np.pi / 2],
    }
    symmetric = fake_estimate(answers, False, True, fast, grey(11), grey(10), [0])
    np.testing.assert_allclose(symmetric, [answers[(11, 10)]], atol=1e-12)


@pytest.mark.parametrize("fast", [False, True])
def test_symmetric_estimate_cancels_an_error_that_does_not_flip_with_the_order(
    fast: bool,
) -> None:
    # True poses: episode 0 the translation (0.1, −0.2, 0.05), episode 1 the rotation
    # θu = (0.05, −0.1, 0.2). The network adds the same error in both orders: (0.01, 0.02,
    # −0.03) m and (0.004, −0.002, 0.001) rad. The inverse of the swapped answer flips the sign
    # of the true part only, so the mean of the two is the true pose.
    answers = {
        (11, 10): [0.11, -0.18, 0.02, 0.0, 0.0, 0.0],
        (10, 11): [-0.09, 0.22, -0.08, 0.0, 0.0, 0.0],
        (21, 20): [0.0, 0.0, 0.0, 0.054, -0.102, 0.201],
        (20, 21): [0.0, 0.0, 0.0, -0.046, 0.098, -0.199],
    }
    symmetric = fake_estimate(answers, False, True, fast, grey(11, 21), grey(10, 20), [0, 1])
    np.testing.assert_allclose(
        symmetric, [[0.1, -0.2, 0.05, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.05, -0.1, 0.2]], atol=1e-12
    )
    one_order = fake_estimate(answers, False, False, fast, grey(11, 21), grey(10, 20), [0, 1])
    np.testing.assert_allclose(one_order, [answers[(11, 10)], answers[(21, 20)]], atol=1e-12)


def test_the_symmetric_setting_reaches_the_trained_policy(artifacts: dict[str, Path]) -> None:
    for symmetric in (False, True):
        policy = _method("lsd_only").policy(artifacts["lsd_only"], symmetric=symmetric)
        assert policy.symmetric is symmetric and policy.describe()["symmetric"] is symmetric


def test_learned_policies_calibrate_and_symmetrize_by_default(artifacts: dict[str, Path]) -> None:
    for name in NETWORKS:
        described = _method(name).policy(artifacts[name]).describe()
        assert described["calibrate_bias"] and described["symmetric"], name


def test_recipes_ask_training_for_swapped_and_zero_pairs(artifacts: dict[str, Path]) -> None:
    # Without a recipe named, fit trains as the vsbench recipe says. train.json records the
    # fractions train() was given; that its batches then hold swapped and zero pairs in those
    # shares is test_training_batches_hold_swapped_and_zero_pairs_in_their_shares
    # (tests/training/test_train.py).
    for name, networks in NETWORKS.items():
        for network in networks:
            train = json.loads((artifacts[name] / network / "train.json").read_text())
            augmentation = {"swap_fraction": 0.4, "zero_fraction": 0.1}
            assert train["provenance"]["augmentation"] == augmentation, (name, network)


def test_switches_share_the_regressors_and_fine_tune_ssd_from_lsd(
    artifacts: dict[str, Path], home: Path
) -> None:
    def weights(name: str, network: str) -> bytes:
        return (artifacts[name] / network / "best.safetensors").read_bytes()

    # One LSD training serves lsd_only and both switches; one SSD training both switches.
    assert weights("lsd_only", "lsd") == weights("vanilla_switch", "lsd")
    assert weights("vanilla_switch", "lsd") == weights("cnn_switch", "lsd")
    assert weights("vanilla_switch", "ssd") == weights("cnn_switch", "ssd")
    ssd = json.loads((artifacts["cnn_switch"] / "ssd" / "train.json").read_text())
    assert Path(ssd["provenance"]["init_from"]).name == "lsd"
    assert (home / "networks").is_dir()
    assert len([p for p in (home / "networks").iterdir() if (p / "run").is_dir()]) >= 3


def test_cnn_switch_trims_its_classifier_and_ssd_regressor(
    tmp_path: Path, data: dict[str, Path]
) -> None:
    artifact = _method("cnn_switch").fit(
        data,
        tmp_path / "cnn_switch",
        encoder=ENCODER,
        profile=get_profile("smoke"),
        seed=0,
        classifier_pairs=8,
        ssd_epochs=2,
        **FAST,
    )

    def provenance(network: str) -> dict:
        return json.loads((artifact / network / "train.json").read_text())

    assert provenance("classifier")["provenance"]["max_train_pairs"] == 8
    assert provenance("classifier")["provenance"]["train_pairs"] == 8
    assert len(provenance("ssd")["history"]) == 2 and len(provenance("lsd")["history"]) == 1
