"""``vsbench fit``: a method's artifact from the command line, sharing the cache's networks."""

from __future__ import annotations

from pathlib import Path

import pytest

from vsbench.cli import main

SMOKE_FIT = ["--profile", "smoke", "--param", "epochs=1", "--param", "finetune_epochs=0"]


def test_fit_writes_an_artifact_that_servo_runs_and_a_refit_trains_nothing(
    private_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.servo.runner import load_policy

    out = tmp_path / "artifact"
    assert main(["fit", "--method", "lsd_only", *SMOKE_FIT, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"servo it with: vsbench servo --method lsd_only --checkpoint {out}" in printed
    assert (out / "method.json").is_file() and (out / "lsd" / "best.safetensors").is_file()
    networks = sorted((private_home / "networks").iterdir())
    assert len(networks) == 1
    load_policy("lsd_only", out)  # the artifact is what servo takes
    again = tmp_path / "again"
    assert main(["fit", "--method", "lsd_only", *SMOKE_FIT, "--out", str(again)]) == 0
    assert sorted((private_home / "networks").iterdir()) == networks  # reused, not retrained
    assert (again / "lsd" / "best.safetensors").read_bytes() == (
        out / "lsd" / "best.safetensors"
    ).read_bytes()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--method", "lsd_onyl"], "unknown method 'lsd_onyl'; did you mean lsd_only?"),
        (["--method", "lsd_only", "--profile", "quik"], "unknown profile 'quik'; did you mean"),
        (["--method", "lsd_only", "--param", "epoch=2"], "takes no fit setting 'epoch'; did you"),
        (["--method", "lsd_only", "--param", "epochs"], "--param 'epochs': write KEY=VALUE"),
        (["--method", "lsd_only", "--encoder", "ours_resnet81"], "did you mean ours_resnet18"),
    ],
)
def test_bad_input_is_one_line_before_anything_renders(
    argv: list[str], message: str, private_home: Path, tmp_path: Path, capsys
) -> None:
    assert main(["fit", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (private_home / "datasets").exists()


def test_servo_without_a_checkpoint_says_how_to_make_one(capsys) -> None:
    assert main(["servo", "--method", "lsd_only", "--episodes", "1", "--steps", "1"]) == 2
    err = capsys.readouterr().err
    assert "make one with: vsbench fit --method lsd_only --out DIR" in err
