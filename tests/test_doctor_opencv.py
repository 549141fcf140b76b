"""`vsbench doctor`'s opencv check, against stand-in cv2 packages that the probe imports."""

from __future__ import annotations

from pathlib import Path

import pytest

from vsbench import doctor


def _fake_cv2(folder: Path, monkeypatch: pytest.MonkeyPatch, body: str) -> None:
    package = folder / "cv2"
    package.mkdir()
    (package / "__init__.py").write_text(body)
    monkeypatch.setenv("PYTHONPATH", str(folder))  # the probe's child process imports it first


def _build(gui: str) -> str:
    return (
        "__version__ = '9.9.9'\n"
        "def getBuildInformation():\n"
        f"    return 'General configuration\\n  GUI:                           {gui}\\n'\n"
    )


def test_the_headless_build_alone_is_ok(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_cv2(tmp_path, monkeypatch, _build("NONE"))
    monkeypatch.setattr(doctor, "_installed", lambda name: name == "opencv-python-headless")
    check = doctor.check_opencv()
    assert (check.status, check.detail) == ("ok", "cv2 9.9.9 headless")


def test_the_qt_build_is_reported_with_the_fix(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _fake_cv2(tmp_path, monkeypatch, _build("QT5"))
    check = doctor.check_opencv()
    assert check.status == "warn"
    assert "QT5" in check.detail and doctor.OPENCV_FIX in check.detail


def test_headless_files_over_the_qt_package_are_ok_with_the_way_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _fake_cv2(tmp_path, monkeypatch, _build("NONE"))
    monkeypatch.setattr(doctor, "_installed", lambda name: True)
    check = doctor.check_opencv()
    assert check.status == "ok"
    assert check.detail.startswith("cv2 9.9.9 headless (over robosuite's opencv-python")
    assert doctor.OPENCV_FIX in check.detail


def test_a_cv2_that_does_not_import_fails_with_the_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _fake_cv2(tmp_path, monkeypatch, "raise ImportError('libGL.so.1: cannot open shared object')")
    check = doctor.check_opencv()
    assert check.status == "fail"
    assert "libGL.so.1" in check.detail and doctor.OPENCV_FIX in check.detail
