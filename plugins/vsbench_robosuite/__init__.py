"""Builtin plugin: scenes on robosuite's robot arms."""

from __future__ import annotations

from vsbench.api import Register, hookimpl


@hookimpl
def register_scenes(register: Register) -> None:
    # The scene module imports robosuite only when a scene is built, so this stays cheap.
    from vsbench_robosuite.ur5e import UR5eScene

    register("ur5e", UR5eScene)
