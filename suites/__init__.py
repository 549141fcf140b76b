"""Builtin plugin: the suite specs in this folder (cnn_design, smoke, ...)."""

from pathlib import Path

from vsbench.hookspecs import Register, hookimpl


@hookimpl
def register_suite_paths(register: Register) -> None:
    register(Path(__file__).parent)
