"""The `vsbench data` commands: generate, verify, show, combine, and their bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vsbench.cli import main
from vsbench.data.dataset import load_dataset


def test_generate_verify_show(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "set"
    argv = ["data", "generate", "--scene", "tabletop", "--preset", "ssd", "--n", "3"]
    argv += ["--size", "32", "--seed", "4", "--workers", "1", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    assert str(out) in capsys.readouterr().out
    assert load_dataset(out).domains.tolist() == [1, 1, 1]
    assert main(argv) == 0  # the same dataset again: nothing to do
    assert main(["data", "verify", str(out)]) == 0
    assert "ok: 3 pairs in 1 shards, all checksums match" in capsys.readouterr().out
    grid = tmp_path / "grid.png"
    assert main(["data", "show", str(out), "--out", str(grid), "--n", "2"]) == 0
    assert grid.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_generate_with_ranges_and_randomization(tmp_path: Path) -> None:
    out = tmp_path / "custom"
    argv = ["data", "generate", "--range", "tx=-0.01:0.01", "--range", "rz=0.1:0.2", "--n", "2"]
    argv += ["--size", "32", "--randomization", "none,lighting", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["ranges"]["tx"] == [-0.01, 0.01] and manifest["ranges"]["tz"] == [0.0, 0.0]
    assert manifest["randomization"]["lighting"] and not manifest["randomization"]["texture"]
    labels = load_dataset(out).labels
    assert np.all(np.abs(labels[:, 0]) <= 0.01) and np.all(labels[:, 5] >= 0.1 - 1e-6)


def test_verify_fails_loudly_on_corruption(
    datasets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(datasets["lsd"], copy)
    labels = copy / "shard-00001" / "labels.npy"
    data = bytearray(labels.read_bytes())
    data[-1] ^= 0xFF
    labels.write_bytes(bytes(data))
    assert main(["data", "verify", str(copy)]) == 1
    captured = capsys.readouterr()
    assert "FAIL shard-00001: checksum mismatch in labels.npy" in captured.out
    assert "1 problem(s) found; the dataset is corrupt" in captured.err


def test_combine_lsd_and_ssd(datasets: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "both"
    assert (
        main(["data", "combine", str(datasets["lsd"]), str(datasets["ssd"]), "--out", str(out)])
        == 0
    )
    both = load_dataset(out)
    lsd, ssd = load_dataset(datasets["lsd"]), load_dataset(datasets["ssd"])
    assert len(both) == 14 and both.manifest["counts"] == {"pairs": 14, "lsd": 10, "ssd": 4}
    assert both.domains.tolist() == [0] * 10 + [1] * 4
    np.testing.assert_array_equal(both.labels, np.concatenate([lsd.labels, ssd.labels]))
    np.testing.assert_array_equal(both[12][0], ssd[2][0])
    assert main(["data", "verify", str(out)]) == 0
    assert [s["key"] for s in both.manifest["combined_from"]] == [
        lsd.manifest["key"],
        ssd.manifest["key"],
    ]


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("vsbench")
    return err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--n", "0"], "--n must be a positive integer, got '0'"),
        (["--n", "-5"], "--n must be a positive integer, got '-5'"),
        (["--size", "6.5"], "--size must be a positive integer, got '6.5'"),
        (["--size", "0"], "--size must be a positive integer, got '0'"),
        (["--preset", "lds"], "unknown offset preset 'lds'; did you mean lsd?"),
        (["--scene", "kitchen"], "unknown scene 'kitchen'"),
        (["--randomization", "no_textures"], "unknown randomization factor 'no_textures'"),
        (["--range", "tz=0.2:-0.2"], "range tz=0.2:-0.2: min 0.2 is above max -0.2"),
    ],
)
def test_bad_generate_input(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    argv = ["data", "generate", "--n", "2", "--size", "32", "--out", str(out), "--quiet"]
    assert main([*argv, *extra]) == 2
    assert message in _one_line_error(capsys)
    assert not out.exists()


def test_existing_different_dataset_is_not_overwritten(
    datasets: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    target = datasets["ssd"]
    before = (target / "manifest.json").read_bytes()
    argv = ["data", "generate", "--n", "2", "--size", "32", "--out", str(target), "--quiet"]
    assert main(argv) == 2
    assert "holds a different dataset" in _one_line_error(capsys)
    assert (target / "manifest.json").read_bytes() == before
    argv = ["data", "combine", str(target), str(target), "--out", str(datasets["lsd"])]
    assert main(argv) == 2
    assert "holds a different dataset" in _one_line_error(capsys)


def test_combine_rejects_different_sizes(
    datasets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other"
    argv = ["data", "generate", "--n", "1", "--size", "24", "--out", str(other), "--quiet"]
    assert main(argv) == 0
    out = tmp_path / "mixed"
    assert main(["data", "combine", str(datasets["lsd"]), str(other), "--out", str(out)]) == 2
    assert "cannot combine datasets of different image sizes" in _one_line_error(capsys)
    assert not out.exists()
