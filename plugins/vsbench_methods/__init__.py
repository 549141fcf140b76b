"""Builtin plugin: the switching methods of the paper (lsd_only, comb, vanilla_switch, cnn_switch, implicit_switch)."""

from vsbench.hookspecs import Register, hookimpl


@hookimpl
def register_methods(register: Register) -> None:
    from vsbench_methods.methods import CnnSwitch, Comb, ImplicitSwitch, LsdOnly, VanillaSwitch

    for method in (LsdOnly, Comb, VanillaSwitch, CnnSwitch, ImplicitSwitch):
        register(method.name, method)
