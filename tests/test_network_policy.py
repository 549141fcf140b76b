"""The network policy of ``vsbench.api``, used as a plugin would: trained networks loaded from an
artifact, the optimized path against the plain one, the corrections, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vsbench.api import (
    NO_MODE,
    Estimate,
    NetworkPolicy,
    Observation,
    UsageError,
    create_model,
    inverse_label,
    load_networks,
    save_checkpoint,
)

SIZE = 32


class FirstNetwork(NetworkPolicy):
    """A policy of a plugin: the first network's estimate, no modes."""

    def estimate(self, observation: Observation) -> Estimate:
        pose = self.pose(next(iter(self.networks)), observation)
        return Estimate(pose, np.full(len(observation.episodes), NO_MODE))


def write_network(folder: Path, size: int = SIZE, seed: int = 0, heads: dict | None = None) -> Path:
    import torch

    torch.manual_seed(seed)
    model = create_model("ours_resnet18", heads or {"pose": "pose"}, pretrained=False)
    save_checkpoint(model, folder / "best", {"image_size": size})
    return folder


@pytest.fixture(scope="module")
def artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("artifact")
    write_network(root / "lsd")
    write_network(root / "big", size=64, seed=1)
    write_network(root / "other", seed=2)
    write_network(
        root / "three_way", heads={"mode": {"head": "classifier", "options": {"classes": 3}}}
    )
    write_network(root / "classifier", heads={"mode": "classifier"})
    return root


def observation(references: np.ndarray, rng: np.random.Generator) -> Observation:
    active = np.array([0, 2])
    current = rng.integers(0, 256, size=(len(active), SIZE, SIZE, 3), dtype=np.uint8)
    return Observation(
        current, references[active], active, np.zeros(len(active)), 0, np.zeros((2, 6))
    )


@pytest.mark.parametrize("corrections", [(False, False), (True, False), (True, True)])
def test_the_fast_path_gives_the_plain_paths_estimates(artifact: Path, corrections) -> None:
    rng = np.random.default_rng(0)
    references = rng.integers(0, 256, size=(3, SIZE, SIZE, 3), dtype=np.uint8)
    obs = observation(references, rng)
    found = {}
    for fast in (False, True):
        policy = FirstNetwork(load_networks(artifact, ["lsd"], "32-true", fast), *corrections)
        policy.start(references)
        found[fast] = policy.estimate(obs).pose
    assert found[True].shape == (2, 6)
    np.testing.assert_allclose(found[True], found[False], rtol=1e-5, atol=1e-6)


def test_the_corrections_are_what_they_say(artifact: Path) -> None:
    rng = np.random.default_rng(1)
    references = rng.integers(0, 256, size=(3, SIZE, SIZE, 3), dtype=np.uint8)
    obs = observation(references, rng)
    net = load_networks(artifact, ["lsd"], "32-true", False)["lsd"]
    raw = net.outputs(obs.current, obs.reference)["pose"]
    swapped = net.outputs(obs.reference, obs.current)["pose"]
    bias = net.outputs(obs.reference, obs.reference)["pose"]
    policy = FirstNetwork({"lsd": net}, calibrate_bias=True, symmetric=True)
    policy.start(references)
    expected = 0.5 * ((raw - bias) + inverse_label(swapped - bias))
    np.testing.assert_allclose(policy.estimate(obs).pose, expected, rtol=1e-6, atol=1e-9)


def test_networks_of_different_sizes_are_refused_in_one_line(artifact: Path) -> None:
    with pytest.raises(UsageError, match=r"trained at different sizes \{32, 64\}"):
        FirstNetwork(load_networks(artifact, ["lsd", "big"], "32-true", True))


def test_a_folder_without_a_trained_network_is_refused_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="holds no trained model"):
        load_networks(tmp_path, ["lsd"], "32-true", True)


def test_a_classifier_with_the_wrong_number_of_classes_is_refused_in_one_line(
    artifact: Path,
) -> None:
    nets = load_networks(artifact, ["lsd", "three_way", "classifier"], "32-true", True)
    FirstNetwork({"lsd": nets["lsd"]}, auxiliary={"classifier": nets["classifier"]})
    with pytest.raises(UsageError, match=r"three_way: its mode head has 3 classes; a domain"):
        FirstNetwork({"lsd": nets["lsd"]}, auxiliary={"classifier": nets["three_way"]})


def test_rows_pick_the_observations_rows_and_default_to_all(artifact: Path) -> None:
    rng = np.random.default_rng(2)
    references = rng.integers(0, 256, size=(3, SIZE, SIZE, 3), dtype=np.uint8)
    obs = observation(references, rng)
    policy = FirstNetwork(load_networks(artifact, ["lsd"], "32-true", True), True, True)
    policy.start(references)
    every = policy.pose("lsd", obs)
    assert every.shape == (2, 6)
    np.testing.assert_allclose(policy.pose("lsd", obs, np.array([1])), every[1:], atol=1e-6)


def test_probabilities_are_the_softmax_of_the_mode_head(artifact: Path) -> None:
    rng = np.random.default_rng(3)
    references = rng.integers(0, 256, size=(3, SIZE, SIZE, 3), dtype=np.uint8)
    obs = observation(references, rng)
    nets = load_networks(artifact, ["classifier"], "32-true", True)
    policy = FirstNetwork(nets)
    policy.start(references)
    logits = nets["classifier"].outputs(obs.current, obs.reference)["mode"]
    expected = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(policy.probabilities("classifier", obs), expected, atol=1e-6)


def test_blend_weighs_the_estimates_and_runs_only_networks_with_weight(artifact: Path) -> None:
    rng = np.random.default_rng(4)
    references = rng.integers(0, 256, size=(3, SIZE, SIZE, 3), dtype=np.uint8)
    obs = observation(references, rng)
    nets = load_networks(artifact, ["lsd", "other"], "32-true", True)
    policy = FirstNetwork(nets, calibrate_bias=True)
    policy.start(references)
    lsd, other = policy.pose("lsd", obs), policy.pose("other", obs)
    assert not np.allclose(lsd, other)
    w = np.array([0.25, 1.0])
    blended = policy.blend(obs, {"lsd": 1 - w, "other": w})
    np.testing.assert_allclose(blended, (1 - w[:, None]) * lsd + w[:, None] * other, atol=1e-6)

    rows_seen = []
    original = nets["lsd"].outputs
    nets["lsd"].outputs = lambda current, *a, **k: (
        rows_seen.append(len(current)) or original(current, *a, **k)
    )
    switched = policy.blend(obs, {"lsd": np.array([True, False]), "other": np.array([False, True])})
    assert rows_seen == [1]  # the LSD network ran on its one row only
    np.testing.assert_allclose(switched, np.stack([lsd[0], other[1]]), atol=1e-6)
