"""The plugin that ships with the vsbench core: its fusion designs, heads, methods, executors
and suite folders. It is found through the ``vsbench`` entry-point group like any other."""

from __future__ import annotations

from vsbench.hookspecs import Register, hookimpl


@hookimpl
def register_fusions(register: Register) -> None:
    from vsbench.models.fusions import OursFusion, SiameseFusion, SingleFusion

    register("single", SingleFusion)
    register("siamese", SiameseFusion)
    register("ours", OursFusion)


@hookimpl
def register_heads(register: Register) -> None:
    from vsbench.models.heads import ClassifierHead, PoseHead

    register("pose", PoseHead)
    register("classifier", ClassifierHead)


@hookimpl
def register_executors(register: Register) -> None:
    from vsbench.suites.executors import LocalExecutor, RayExecutor

    register("local", LocalExecutor)
    register("ray", RayExecutor)
