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
