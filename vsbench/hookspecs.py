"""Every extension point of vsbench.

A plugin is a module (or object) with functions decorated by ``vsbench.api.hookimpl`` whose names
are the hooks below. Each hook receives ``register``, a callable owned by the core that checks
what it is given and records which plugin gave it. A plugin implements only the hooks it needs.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

hookspec = pluggy.HookspecMarker("vsbench")
hookimpl = pluggy.HookimplMarker("vsbench")

Register = Callable[..., None]


@hookspec
def register_backbones(register: Register) -> None:
    """Register image backbones.

    Call ``register(name, cls)`` once per backbone. ``name`` is lowercase snake case;
    ``cls`` is a subclass of ``vsbench.api.Backbone``. Every fusion design is
    combined with every backbone, so a backbone ``foo`` yields encoders ``single_foo``,
    ``siamese_foo`` and ``ours_foo``.
    """


@hookspec
def register_fusions(register: Register) -> None:
    """Register fusion designs, the ways of combining two images in one encoder.

    Call ``register(name, cls)`` with ``cls`` a subclass of ``vsbench.api.Fusion``.
    The name becomes the prefix of encoder names: fusion ``ours`` gives ``ours_<backbone>``.
    """


@hookspec
def register_heads(register: Register) -> None:
    """Register output heads that sit on an encoder's feature vector.

    Call ``register(name, cls)`` with ``cls`` a subclass of ``vsbench.api.Head``.
    """


@hookspec
def register_methods(register: Register) -> None:
    """Register methods: a training recipe plus its run-time switching policy.

    Call ``register(name, cls)`` with ``cls`` a subclass of ``vsbench.api.Method``.
    """


@hookspec
def register_training_plans(register: Register) -> None:
    """Register, for a method, the trainings its ``fit`` will do, so that a suite run's
    estimate prices each shared training once (optional: a method with no plan is priced as one
    network on all its training sets).

    Call ``register(method_name, plan)`` with ``plan(settings, *, profile, seed)`` returning a list of
    ``vsbench.api.PlannedTraining``; ``settings`` are the keyword arguments ``fit`` receives
    besides ``profile``, ``encoder`` and ``seed``.
    """


@hookspec
def register_scenes(register: Register) -> None:
    """Register simulated scenes that render image pairs at camera poses.

    Call ``register(name, cls)`` with ``cls`` a subclass of ``vsbench.api.Scene``.
    """


@hookspec
def register_executors(register: Register) -> None:
    """Register executors that run suite cells (in this process, in a pool, on a cluster).

    Call ``register(name, cls)`` with ``cls`` a subclass of
    ``vsbench.api.Executor``.
    """


@hookspec
def register_suite_paths(register: Register) -> None:
    """Register folders of suite specs.

    Call ``register(path)`` with a ``pathlib.Path`` to an existing folder; every ``*.yaml``
    in it is a suite named after its file stem.
    """


def hook_names() -> list[str]:
    """The names of all hooks, in the order they are documented above (the plugin manager
    checks a plugin's ``register_*`` functions against them)."""
    return [name for name in globals() if name.startswith("register_")]
