"""Builtin plugin: ``meta_switch``, the paper's Meta-switch (one encoder, a classifier head and
two pose heads, meta-trained with MAML). It imports only ``vsbench.api``."""

from vsbench.api import Register, hookimpl


@hookimpl
def register_methods(register: Register) -> None:
    from vsbench_maml.method import MetaSwitch

    register(MetaSwitch.name, MetaSwitch)


@hookimpl
def register_training_plans(register: Register) -> None:
    from vsbench_maml.plans import meta_switch

    register("meta_switch", meta_switch)
