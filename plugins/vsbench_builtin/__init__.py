"""Builtin plugin: the fusion designs, heads, executors, the oracle method and the builtin
suite folder. It loads through the ``vsbench`` entry-point group like any other plugin and
imports only ``vsbench.api``."""

from __future__ import annotations

from pathlib import Path

from vsbench.api import Register, hookimpl


@hookimpl
def register_fusions(register: Register) -> None:
    from vsbench_builtin.fusion_designs import OursFusion, SiameseFusion, SingleFusion

    register("single", SingleFusion)
    register("siamese", SiameseFusion)
    register("ours", OursFusion)


@hookimpl
def register_heads(register: Register) -> None:
    from vsbench_builtin.heads import ClassifierHead, PoseHead

    register("pose", PoseHead)
    register("classifier", ClassifierHead)


@hookimpl
def register_methods(register: Register) -> None:
    from vsbench_builtin.oracle import OracleMethod

    register("oracle", OracleMethod)


@hookimpl
def register_executors(register: Register) -> None:
    from vsbench_builtin.executors import LocalExecutor, RayExecutor

    register("local", LocalExecutor)
    register("ray", RayExecutor)


@hookimpl
def register_suite_paths(register: Register) -> None:
    import vsbench_suites

    register(Path(vsbench_suites.__file__).parent)
