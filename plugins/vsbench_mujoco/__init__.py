"""Builtin plugin: MuJoCo scenes."""
