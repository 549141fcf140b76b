"""Trainings done once and shared by every method that asks for the same one.

lsd_only, vanilla_switch and cnn_switch all train an LSD regressor with the same settings, and
meta_switch may start from it. A training is identified by everything its result depends on
(``identity``); its run folder is kept under ``VSBENCH_HOME/networks/<key>`` and copied into
each artifact that needs it, so an artifact stays self-contained and its size is measured on
its own files.
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from vsbench.atomic import write_json_atomic
from vsbench.code_identity import code_identity, module_of
from vsbench.data.cache import content_key, in_use, locked
from vsbench.data.cache import home as vsbench_home

RUN = "run"
IDENTITY_FILE = "identity.json"

# The keys of the shared trainings used since ``recording()`` began, in order (a suite cell
# records the networks it used, so that ``vsbench cache`` knows what reaches them).
_used: list[str] | None = None


def networks_dir() -> Path:
    """The folder of shared trainings, one per content key."""
    return vsbench_home() / "networks"


@contextlib.contextmanager
def recording() -> Iterator[list[str]]:
    """Collect the keys of the shared trainings used inside (reused or trained)."""
    global _used
    previous, _used = _used, []
    try:
        yield _used
    finally:
        _used = previous


def _code_roots(value: Any) -> set[str]:
    """The modules of the callables and classes inside ``value`` (settings, identities)."""
    if isinstance(value, dict):
        return set().union(*(_code_roots(v) for v in value.values()))
    if isinstance(value, (list, tuple)):
        return set().union(*(_code_roots(v) for v in value))
    if callable(value):
        return {module_of(value)}
    return set()


def _jsonable(value: Any) -> Any:
    """``value`` with paths as text and callables by their qualified name."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if callable(value):
        target = getattr(value, "func", value)
        return f"{module_of(value)}.{getattr(target, '__qualname__', type(target).__qualname__)}"
    return value


def training_key(
    identity: dict[str, Any], train: Callable[[Path], Any], code_modules: Iterable[str] = ()
) -> tuple[str, dict[str, Any]]:
    """The content key of a shared training and what it hashes (see ``shared_training``)."""
    roots = {module_of(train), *_code_roots(identity), *code_modules}
    full = {**_jsonable(identity), "code": code_identity(roots)}
    return content_key(full), full


def shared_training(
    identity: dict[str, Any],
    out: Path,
    train: Callable[[Path], Any],
    code_modules: Iterable[str] = (),
) -> bool:
    """Copy the run of ``identity`` into ``out``, calling ``train(folder)`` first if no run
    has it yet. Returns whether it trained. Concurrent callers wait for one another; a killed
    training leaves nothing that counts as done.

    The training is keyed by ``identity`` and the code identity of what it runs: the module
    that defines ``train`` (the calling plugin's, for a function of its own), the modules of
    any callable in ``identity``, and ``code_modules``, each with its import closure
    (``vsbench.code_identity``). So an edit to what runs retrains; a comment does not."""
    key, full = training_key(identity, train, code_modules)
    folder = networks_dir() / key
    trained = False
    with in_use():
        folder.mkdir(parents=True, exist_ok=True)
        done = folder / RUN
        with locked(folder):
            if not (done / "best.json").is_file():
                partial = folder / "partial"
                shutil.rmtree(partial, ignore_errors=True)
                train(partial)
                shutil.rmtree(done, ignore_errors=True)
                write_json_atomic(folder / IDENTITY_FILE, full)
                partial.rename(done)
                trained = True
        _replace_with_copy(done, out)
    if _used is not None:
        _used.append(key)
    return trained


def encoder_modules(encoder: str, heads: Iterable[str] = ("pose",)) -> list[str]:
    """The modules that build encoder ``encoder`` (its fusion design and backbone) and the
    heads called ``heads``."""
    from vsbench import plugins

    found = plugins.registries()
    entry = found["encoder"].get(encoder)
    modules = {module_of(entry.fusion.obj), module_of(entry.backbone.obj)}
    modules |= {module_of(found["head"].get(name).obj) for name in heads}
    return sorted(modules)


def pose_training_identity(
    encoder: str,
    data: Path,
    profile: Any,
    seed: int,
    init_from: tuple[Path, dict[str, Any]] | None,
    settings: dict[str, Any],
) -> dict[str, Any]:
    """What ``shared_pose_training`` keys its training by, the trainer's code aside (that is
    added by ``shared_training``): the encoder's parts and any callable in ``settings`` are
    here, with their code identity."""
    from vsbench.data.format import dataset_key

    heads = settings.get("heads", ("pose",))
    heads = [heads] if isinstance(heads, str) else list(heads)
    parts = encoder_modules(encoder, [h for h in heads if isinstance(h, str)])
    return {
        "kind": "pose",
        "encoder": encoder,
        "data": dataset_key(data),
        "schedule": profile.training.to_dict(),
        "seed": seed,
        "settings": _jsonable(settings),
        "init_from": None if init_from is None else init_from[1],
        "parts": code_identity([*parts, *_code_roots(settings)]),
    }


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
    encoder, data, profile schedule, seed, settings, start and code share one training: the
    trainer, the loss, the Lightning module and the encoder's parts are in its code identity,
    and so is the module of a callable passed in ``settings`` (a ``make_module``, say)."""
    identity = pose_training_identity(encoder, data, profile, seed, init_from, settings)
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


def shared_joint_training(
    encoder: str,
    data: Path,
    out: Path,
    profile: Any,
    seed: int,
    *,
    with_pose: bool,
    classifier_weight: float = 1.0,
    **settings: Any,
) -> dict[str, Any]:
    """Train (or reuse, see ``shared_training``) ``encoder`` with a ``mode`` classifier head
    (LSD 0 / SSD 1), and a ``pose`` head beside it when ``with_pose``, on dataset folder
    ``data`` into run folder ``out`` (``vsbench.training.joint.train_joint``). ``settings``
    replace fields of the profile's schedule or are train's options, as for
    ``shared_pose_training``. Returns the training's identity."""
    from vsbench.data.format import dataset_key

    heads = ["mode", "pose"] if with_pose else ["mode"]
    identity = {
        "kind": "joint" if with_pose else "classifier",
        "encoder": encoder,
        "data": dataset_key(data),
        "schedule": profile.training.to_dict(),
        "seed": seed,
        "classifier_weight": classifier_weight,
        "settings": _jsonable(settings),
        "parts": code_identity([*encoder_modules(encoder, []), *_head_modules(heads)]),
    }

    def run(folder: Path) -> None:
        from vsbench.training.joint import train_joint

        train_joint(
            encoder,
            data,
            folder,
            with_pose=with_pose,
            classifier_weight=classifier_weight,
            profile=profile,
            seed=seed,
            **settings,
        )

    shared_training(identity, out, run)
    return identity


def _head_modules(kinds: list[str]) -> list[str]:
    """The modules of the registered heads a joint training builds (``mode`` is the
    ``classifier`` head, ``pose`` the ``pose`` head)."""
    from vsbench import plugins

    names = {"mode": "classifier", "pose": "pose"}
    return sorted({module_of(plugins.get("head", names[k]).obj) for k in kinds})


def pose_training_key(
    encoder: str,
    data: Path,
    profile: Any,
    seed: int,
    init_from: tuple[Path, dict[str, Any]] | None = None,
    **settings: Any,
) -> str:
    """The key ``shared_pose_training`` would store this training under, without training."""
    identity = pose_training_identity(encoder, data, profile, seed, init_from, settings)
    return training_key(identity, shared_pose_training)[0]
