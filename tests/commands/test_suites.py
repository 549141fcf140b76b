from pathlib import Path

import pytest

from vsbench.commands.suites import shown_path


def test_a_folder_under_home_is_shown_from_tilde(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path / "me"))
    assert shown_path(tmp_path / "me" / ".cache" / "vsbench") == "~/.cache/vsbench"


def test_a_folder_elsewhere_is_shown_as_it_is(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path / "me"))
    assert shown_path(tmp_path / "results") == str(tmp_path / "results")


@pytest.mark.parametrize("relative", ["results", "a/b"])
def test_a_relative_folder_under_home_is_shown_from_tilde(
    tmp_path: Path, monkeypatch, relative: str
) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    assert shown_path(Path(relative)) == f"~/{relative}"
