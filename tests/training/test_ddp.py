"""Lightning's DDP strategy across two CPU processes (gloo) goes straight through ``train``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from vsbench.training.results import TrainResult

SCRIPT = """
import sys
from vsbench.profiles import get_profile
from vsbench.training.data import SyntheticPairs
from vsbench.training.train import train

train(
    "ours_resnet18", SyntheticPairs(64, 32, seed=1), sys.argv[1],
    schedule=get_profile("smoke").training,
    epochs=1, finetune_epochs=1, batch_size=8, progress=False, precision="32-true",
    accelerator="cpu", devices=2, strategy="ddp",
)
"""


def test_ddp_on_two_cpu_processes(tmp_path: Path) -> None:
    script = tmp_path / "train_ddp.py"
    script.write_text(SCRIPT)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    summary = TrainResult.read(tmp_path / "run")
    lightning = summary.provenance["lightning"]
    assert lightning["strategy"] == "ddp" and lightning["devices"] == 2
    assert [row["epoch"] for row in summary.history] == [0, 1]
    assert (tmp_path / "run" / "best.safetensors").is_file()
    # Lightning's banner goes to the run's library log, not the terminal.
    log = (tmp_path / "run" / "logs" / "lightning.log").read_text()
    assert "distributed_backend=gloo" in log and "Starting with 2 processes" in log
    assert "distributed_backend" not in done.stderr + done.stdout
