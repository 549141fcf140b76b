"""Pose networks trained once and shared by every method whose recipe asks for the same one.

lsd_only, vanilla_switch and cnn_switch all train an LSD regressor with the same settings (and
the two switches the same SSD one). A training is identified by everything its result depends
on; its run folder is kept under ``VSBENCH_HOME/networks/<key>`` and copied into each artifact
that needs it, so an artifact stays self-contained and its size is measured on its own files.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vsbench.api import __version__, content_key, locked, vsbench_home

RUN = "run"


def networks_dir() -> Path:
    """The folder of shared trainings, one per content key."""
    return vsbench_home() / "networks"


def shared_training(identity: dict[str, Any], out: Path, train: Callable[[Path], Any]) -> bool:
    """Copy the run of ``identity`` into ``out``, calling ``train(folder)`` first if no run
    has it yet. Returns whether it trained. Concurrent callers wait for one another; a killed
    training leaves nothing that counts as done."""
    folder = networks_dir() / content_key({**identity, "vsbench": __version__})
    folder.mkdir(parents=True, exist_ok=True)
    done = folder / RUN
    trained = False
    with locked(folder):
        if not (done / "best.json").is_file():
            partial = folder / "partial"
            shutil.rmtree(partial, ignore_errors=True)
            train(partial)
            shutil.rmtree(done, ignore_errors=True)
            partial.rename(done)
            trained = True
    _replace_with_copy(done, out)
    return trained


def _replace_with_copy(source: Path, out: Path) -> None:
    """Copy ``source`` to ``out``, replacing what a previous fit left there; ``out`` holds
    either the old files or the whole new copy, never a mix."""
    out = Path(out)
    staged = out.with_name(out.name + ".partial")
    shutil.rmtree(staged, ignore_errors=True)
    shutil.copytree(source, staged)
    shutil.rmtree(out, ignore_errors=True)
    staged.rename(out)
