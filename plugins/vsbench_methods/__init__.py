"""Builtin plugin: the switching methods of the paper (lsd_only, comb, vanilla_switch, cnn_switch, implicit_switch)."""
