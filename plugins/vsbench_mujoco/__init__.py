"""Builtin plugin: MuJoCo scenes (the free-flying tabletop camera, its perturbed variant, and the UR10e arm)."""

from __future__ import annotations

from vsbench.api import Register, hookimpl


@hookimpl
def register_scenes(register: Register) -> None:
    # The scene module imports MuJoCo only when a scene is built, so this stays cheap.
    from vsbench_mujoco.perturbed import PerturbedTabletopScene
    from vsbench_mujoco.tabletop import TabletopScene
    from vsbench_mujoco.ur10e import UR10eScene

    register("tabletop", TabletopScene)
    register("tabletop_perturbed", PerturbedTabletopScene)
    register("ur10e", UR10eScene)
