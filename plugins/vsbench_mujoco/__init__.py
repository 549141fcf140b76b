"""Builtin plugin: MuJoCo scenes."""

from __future__ import annotations

from vsbench.api import Register, hookimpl


@hookimpl
def register_scenes(register: Register) -> None:
    # The scene module imports MuJoCo only when a scene is built, so this stays cheap.
    from vsbench_mujoco.tabletop import TabletopScene

    register("tabletop", TabletopScene)
