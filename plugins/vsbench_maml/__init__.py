"""Builtin plugin: ``meta_switch``, the paper's Meta-switch (one encoder, a classifier head and
two pose heads, meta-trained with MAML). It imports only ``vsbench.api``."""

from vsbench.api import Register, hookimpl


@hookimpl
def register_methods(register: Register) -> None:
    from vsbench_maml.method import MetaSwitch

    register(MetaSwitch.name, MetaSwitch)
