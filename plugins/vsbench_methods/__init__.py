"""Builtin plugin: the paper's switching methods (lsd_only, comb, vanilla_switch, cnn_switch,
implicit_switch). It imports only ``vsbench.api``."""

from vsbench.api import Register, hookimpl


@hookimpl
def register_methods(register: Register) -> None:
    from vsbench_methods.single_network import Comb, LsdOnly
    from vsbench_methods.switches import CnnSwitch, ImplicitSwitch, VanillaSwitch

    for method in (LsdOnly, Comb, VanillaSwitch, CnnSwitch, ImplicitSwitch):
        register(method.name, method)


@hookimpl
def register_training_plans(register: Register) -> None:
    from vsbench_methods import plans

    for name in ("lsd_only", "comb", "vanilla_switch", "cnn_switch", "implicit_switch"):
        register(name, getattr(plans, name))
