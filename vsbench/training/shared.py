"""Trainings done once and shared by every method that asks for the same one.

lsd_only, vanilla_switch and cnn_switch all train an LSD regressor with the same settings, and
meta_switch may start from it. A training is identified by everything its result depends on
(``identity``); its run folder is kept under ``VSBENCH_HOME/networks/<key>`` and copied into
each artifact that needs it, so an artifact stays self-contained and its size is measured on
its own files.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vsbench import __version__
from vsbench.data.cache import content_key, locked
from vsbench.data.cache import home as vsbench_home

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


def shared_pose_training(
    encoder: str,
    data: Path,
    out: Path,
    profile: Any,
    seed: int,
    init_from: tuple[Path, dict[str, Any]] | None = None,
    **settings: Any,
) -> dict[str, Any]:
    """Train (or reuse, see ``shared_training``) a pose regressor on dataset folder ``data``
    into run folder ``out``: ``vsbench.api.train`` with the profile's schedule and
    ``settings`` (its keyword arguments: ``loss``, ``epochs``, ``swap_fraction``, ...).

    ``init_from``: ``(run folder, its identity)`` of a regressor to start from. Returns the
    identity of this training, for a later one to start from it. Two calls with the same
    encoder, data, profile schedule, seed, settings and start share one training."""
    from vsbench.data.format import dataset_key

    identity = {
        "kind": "pose",
        "encoder": encoder,
        "data": dataset_key(data),
        "schedule": profile.training.to_dict(),
        "seed": seed,
        "settings": {k: str(v) if isinstance(v, Path) else v for k, v in settings.items()},
        "init_from": None if init_from is None else init_from[1],
    }
    start = None if init_from is None else init_from[0]

    def run(folder: Path) -> None:
        from vsbench.training.train import train

        train(
            encoder,
            data,
            folder,
            schedule=profile.training,
            seed=seed,
            progress=False,
            init_from=start,
            **settings,
        )

    shared_training(identity, out, run)
    return identity


def _replace_with_copy(source: Path, out: Path) -> None:
    """Copy ``source`` to ``out``, replacing what a previous fit left there; ``out`` holds
    either the old files or the whole new copy, never a mix."""
    out = Path(out)
    staged = out.with_name(out.name + ".partial")
    shutil.rmtree(staged, ignore_errors=True)
    shutil.copytree(source, staged)
    shutil.rmtree(out, ignore_errors=True)
    staged.rename(out)
