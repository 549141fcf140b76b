"""Shared trainings: one training per identity, copied into every caller's folder; a copy
replaces what an earlier fit left; a killed training counts as not done."""

from __future__ import annotations

from pathlib import Path

import pytest

from vsbench.training.shared import networks_dir, shared_training


@pytest.fixture(autouse=True)
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def test_a_shared_training_runs_once(tmp_path: Path) -> None:
    calls = []

    def train(folder: Path) -> None:
        calls.append(folder)
        folder.mkdir(parents=True)
        (folder / "best.json").write_text("{}")

    identity = {"kind": "test", "n": len(list(tmp_path.iterdir()))}
    assert shared_training(identity, tmp_path / "a", train) is True
    assert shared_training(identity, tmp_path / "b", train) is False
    assert len(calls) == 1 and (tmp_path / "b" / "best.json").is_file()


def test_a_shared_training_replaces_a_previous_copy(tmp_path: Path) -> None:
    def train(folder: Path) -> None:
        folder.mkdir(parents=True)
        (folder / "best.json").write_text("{}")

    stale = tmp_path / "a"
    stale.mkdir()
    (stale / "stale.txt").write_text("from an earlier fit")
    shared_training({"kind": "test-refit"}, stale, train)
    assert sorted(p.name for p in stale.iterdir()) == ["best.json"]
    assert not (tmp_path / "a.partial").exists()


def test_a_killed_shared_training_is_redone(tmp_path: Path) -> None:
    def killed(folder: Path) -> None:
        folder.mkdir(parents=True)
        raise KeyboardInterrupt

    identity = {"kind": "test-killed"}
    with pytest.raises(KeyboardInterrupt):
        shared_training(identity, tmp_path / "a", killed)
    trained = shared_training(
        identity, tmp_path / "b", lambda folder: (folder.mkdir(), (folder / "best.json").touch())
    )
    assert trained and (tmp_path / "b" / "best.json").is_file()


def test_trainings_live_under_the_home(tmp_path: Path, home: Path) -> None:
    shared_training(
        {"kind": "test-home"}, tmp_path / "a", lambda f: (f.mkdir(), (f / "best.json").touch())
    )
    assert networks_dir() == home / "networks"
    assert [p.name for p in (home / "networks").iterdir() if (p / "run" / "best.json").is_file()]


def test_a_joint_training_through_the_api_is_trained_once_and_learns_its_heads(
    tmp_path: Path, home: Path, datasets: dict[str, Path]
) -> None:
    import json

    from vsbench.api import combine_datasets, get_profile, load_checkpoint, shared_joint_training

    pairs = combine_datasets([datasets["lsd"], datasets["ssd"]], tmp_path / "both")
    settings = {"epochs": 1, "finetune_epochs": 0, "batch_size": 8}
    smoke = get_profile("smoke")
    first = shared_joint_training(
        "ours_resnet18", pairs, tmp_path / "a", smoke, 0, with_pose=True, **settings
    )
    trained = sorted(networks_dir().iterdir())
    second = shared_joint_training(
        "ours_resnet18", pairs, tmp_path / "b", smoke, 0, with_pose=True, **settings
    )
    assert first == second and sorted(networks_dir().iterdir()) == trained  # reused
    model, meta = load_checkpoint(tmp_path / "b")
    assert set(model.heads) == {"mode", "pose"}
    assert {"val_ce", "val_accuracy", "val_rl"} <= set(
        json.loads((tmp_path / "b" / "best.json").read_text())["val"]
    )
    # Another training (the classifier alone) is another network.
    shared_joint_training(
        "ours_resnet18", pairs, tmp_path / "c", smoke, 0, with_pose=False, **settings
    )
    assert len(list(networks_dir().iterdir())) == len(trained) + 1
