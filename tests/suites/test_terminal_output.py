"""The terminal shows vsbench's own lines, not Lightning's chatter; the run's log keeps it."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

SUITE = """
include: SMOKE
name: chatter
cells:
  - {id: constant, task: constant}
  - {id: ours_resnet18, encoder: ours_resnet18, params: {epochs: 1, finetune_epochs: 0}}
matrix: null
"""

# What Lightning, torch and their warnings print during a training, unless kept out.
CHATTER = (
    "GPU available",
    "TPU available",
    "LeafSpec",
    "litlogger",
    "UserWarning",
    "DeprecationWarning",
    "FutureWarning",
    "Received SIGTERM",
    "`Trainer",
)


def vsbench(*args: str, home: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "vsbench.cli", *args],
        env={**os.environ, "VSBENCH_HOME": str(home)},
        capture_output=True,
        text=True,
    )


def assert_no_chatter(output: str) -> None:
    found = [text for text in CHATTER if text.lower() in output.lower()]
    assert not found, f"library chatter {found} in:\n{output}"


def test_suite_run_prints_only_vsbench_lines(tmp_path):
    smoke = Path(__file__).parents[2] / "suites" / "smoke.yaml"
    suite = tmp_path / "chatter.yaml"
    suite.write_text(SUITE.replace("SMOKE", str(smoke)))
    home = tmp_path / "home"
    done = vsbench("suite", "run", str(suite), "--profile", "smoke", home=home)
    assert done.returncode == 0, done.stderr
    assert_no_chatter(done.stdout + done.stderr)
    lines = done.stderr.splitlines()
    # The run's estimate comes first, before any dataset or cell.
    assert lines[0].startswith("vsbench: estimated "), done.stderr
    assert "for 2 cells (0 cached) and 3 datasets to render; measured in " in lines[0]
    assert "1 design train at " in lines[0] and "rendering " in lines[0]
    assert "[ours_resnet18] train" in lines
    # The training's own progress, at least once it ended: 64 pairs in batches of 16.
    assert "[ours_resnet18] train epoch 1/1 batch 4/4 " in done.stderr
    assert "[ours_resnet18] ok in" in done.stderr and ", estimated " in done.stderr
    assert "2 cells (2 ran, 0 cached)" in done.stdout
    # Kept in the run folder instead of dropped.
    (log,) = home.glob("cells/*/run/logs/lightning.log")
    kept = log.read_text()
    assert "GPU available" in kept and "LeafSpec" in kept

    # Everything cached: nothing to time, and the estimate says so.
    again = vsbench("suite", "run", str(suite), "--profile", "smoke", home=home)
    assert again.returncode == 0, again.stderr
    assert again.stderr.splitlines()[0] == "vsbench: estimated 0 s: all 2 cells cached"
    assert "2 cells (0 ran, 2 cached)" in again.stdout
    quiet = vsbench("suite", "run", str(suite), "--profile", "smoke", "--no-estimate", home=home)
    assert quiet.returncode == 0 and "estimated" not in quiet.stderr


def test_train_keeps_its_progress_bar_but_no_chatter(tmp_path, datasets):
    out = tmp_path / "run"
    done = vsbench(
        "train",
        "--encoder",
        "ours_resnet18",
        "--data",
        str(datasets["lsd"]),
        "--out",
        str(out),
        "--profile",
        "smoke",
        "--epochs",
        "1",
        "--finetune-epochs",
        "0",
        home=tmp_path / "home",
    )
    assert done.returncode == 0, done.stderr
    assert_no_chatter(done.stdout + done.stderr)
    assert "ours_resnet18: best epoch 0" in done.stdout
    assert "Epoch" in done.stdout + done.stderr  # the progress bar
    assert "GPU available" in (out / "logs" / "lightning.log").read_text()


@pytest.mark.parametrize("harmless", [False, True])
def test_only_known_harmless_warnings_stay_out_of_the_terminal(tmp_path, harmless):
    import warnings

    from vsbench.quiet import library_output

    message = "`isinstance(treespec, LeafSpec)` is deprecated" if harmless else "a real problem"
    log = tmp_path / "lightning.log"
    shown = []
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = lambda message, *args, **kwargs: shown.append(str(message))
        with library_output(log):
            warnings.warn(message, UserWarning, stacklevel=1)
        assert (shown == [message]) is not harmless
    assert message in log.read_text()  # the log has every warning


def test_library_info_goes_to_the_log_and_errors_to_the_terminal(tmp_path, capsys):
    import logging

    from vsbench.quiet import library_output

    log = tmp_path / "lightning.log"
    with library_output(log):
        logging.getLogger("pytorch_lightning.trainer").info("GPU available: False")
        logging.getLogger("lightning_fabric").error("a real error")
    terminal = capsys.readouterr().err
    assert "GPU available" not in terminal and "a real error" in terminal
    assert "GPU available" in log.read_text() and "a real error" in log.read_text()
