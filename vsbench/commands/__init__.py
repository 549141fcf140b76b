"""The command groups of the ``vsbench`` command line, one module each.

Each module has ``add_commands(subparsers)``, which only declares arguments (cheap), and
handlers that import what they run when they run.
"""
