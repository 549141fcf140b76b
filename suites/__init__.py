"""The builtin suite specs (YAML data); the ``vsbench_builtin`` plugin registers this folder."""
