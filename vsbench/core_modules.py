"""Which core modules decide results and which only present or orchestrate.

A cached cell, dataset or shared network is keyed by the code that computed it
(``vsbench.code_identity``). The core modules in ``COMPUTING`` are part of every identity whose
import closure reaches them; those in ``ORCHESTRATING`` are not, and their imports are not
followed, so that a change to a command, a table, the live display or the run estimate
recomputes nothing. docs/architecture.md lists both; a test fails when a core module is in
neither list, or in both.
"""

from __future__ import annotations

# Modules whose code decides a number on a board: a change here recomputes what uses them.
COMPUTING: frozenset[str] = frozenset(
    {
        "vsbench.data",
        "vsbench.data.combine",
        "vsbench.data.dataset",
        "vsbench.data.format",
        "vsbench.data.generate",
        "vsbench.geometry",
        "vsbench.hardware",
        "vsbench.losses",
        "vsbench.methods",
        "vsbench.metrics",
        "vsbench.models",
        "vsbench.models.backbone",
        "vsbench.models.checkpoint",
        "vsbench.models.factory",
        "vsbench.models.freeze",
        "vsbench.models.fusion",
        "vsbench.models.head",
        "vsbench.models.modules",
        "vsbench.network_policy",
        "vsbench.offsets",
        "vsbench.recipes",
        "vsbench.rendering",
        "vsbench.scene_randomization",
        "vsbench.scenes",
        "vsbench.servo",
        "vsbench.servo.control",
        "vsbench.servo.metrics",
        "vsbench.servo.perturbation",
        "vsbench.servo.render_pool",
        "vsbench.servo.runner",
        "vsbench.suites.constant_task",
        "vsbench.suites.datasets",
        "vsbench.suites.regression_task",
        "vsbench.suites.servo_task",
        "vsbench.training",
        "vsbench.training.data",
        "vsbench.training.joint",
        "vsbench.training.maml",
        "vsbench.training.meta_module",
        "vsbench.training.module",
        "vsbench.training.pair_scores",
        "vsbench.training.pose_recipes",
        "vsbench.training.precision",
        "vsbench.training.shared",
        "vsbench.training.train",
        "vsbench.training.transfer",
        "vsbench.weights",
    }
)

# Modules that present results or orchestrate the run: never part of an identity. Each
# decides no number: profiles and suite specs enter keys as data (their values, presentation
# fields left out, see ``vsbench.suites.keys``), not as code.
ORCHESTRATING: frozenset[str] = frozenset(
    {
        "vsbench",
        "vsbench.allocator",
        "vsbench.api",  # re-exports only: the modules it names are followed instead
        "vsbench.atomic",
        "vsbench.cli",
        "vsbench.code_identity",
        "vsbench.commands",
        "vsbench.commands.arguments",
        "vsbench.commands.cache",
        "vsbench.commands.data",
        "vsbench.commands.doctor",
        "vsbench.commands.fit",
        "vsbench.commands.leaderboard",
        "vsbench.commands.models",
        "vsbench.commands.plugins",
        "vsbench.commands.servo",
        "vsbench.commands.suites",
        "vsbench.commands.training",
        "vsbench.commands.transfer",
        "vsbench.commands.weights",
        "vsbench.core_modules",
        "vsbench.data.cache",
        "vsbench.data.show",
        "vsbench.doctor",
        "vsbench.errors",
        "vsbench.hookspecs",
        "vsbench.interrupts",
        "vsbench.leaderboard",
        "vsbench.leaderboard.bins",
        "vsbench.leaderboard.orderings",
        "vsbench.leaderboard.publish",
        "vsbench.leaderboard.render",
        "vsbench.leaderboard.seeds",
        "vsbench.leaderboard.stats",
        "vsbench.leaderboard.success",
        "vsbench.leaderboard.table",
        "vsbench.notices",
        "vsbench.plans",  # what a fit will train, declared for the estimate
        "vsbench.plugins",
        "vsbench.profiles",
        "vsbench.provenance",
        "vsbench.quiet",
        "vsbench.registry",
        "vsbench.servo.plots",
        "vsbench.servo.video",
        "vsbench.suites",
        "vsbench.suites.cache",
        "vsbench.suites.cache_store",
        "vsbench.suites.display",
        "vsbench.suites.estimate",
        "vsbench.suites.executors",
        "vsbench.suites.keys",
        "vsbench.suites.results",
        "vsbench.suites.runner",
        "vsbench.suites.spec",
        "vsbench.suites.tasks",
        "vsbench.suites.work",
        "vsbench.training.progress",
        "vsbench.training.results",
    }
)

# Where a task's code starts: the root of a cell's core identity, by task.
TASK_MODULES: dict[str, str] = {
    "regression": "vsbench.suites.regression_task",
    "constant": "vsbench.suites.constant_task",
    "servo": "vsbench.suites.servo_task",
}
