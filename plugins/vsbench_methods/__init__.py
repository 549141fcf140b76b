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
    from functools import partial

    from vsbench.api import plan_lsd_regressor, plan_switch_networks
    from vsbench_methods.plans import comb, implicit_switch

    register("lsd_only", plan_lsd_regressor)
    register("comb", comb)
    register("vanilla_switch", plan_switch_networks)
    register("cnn_switch", partial(plan_switch_networks, classifier=True))
    register("implicit_switch", implicit_switch)
