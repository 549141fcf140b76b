"""What a suite cell does, by task: the table of tasks and the checks of a cell's names.

Each task lives in a module of its own (``regression_task``, ``constant_task``, ``servo_task``), which is where a
cell's core code identity starts (``vsbench.core_modules.TASK_MODULES``). A task returns the
cell's metrics (keys named in the suite's ``metrics:``) and the provenance of its weights.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError
from vsbench.suites.results import MetricValue

if TYPE_CHECKING:
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.spec import CellSpec

Stage = Callable[[str], None]
Outcome = tuple[dict[str, MetricValue], dict[str, Any]]


def run_regression(prepared: PreparedCell, stage: Stage) -> Outcome:
    """Train the cell's encoder with a pose head, then score it on the test set."""
    from vsbench.suites.regression_task import run_regression as run

    return run(prepared, stage)


def run_constant(prepared: PreparedCell, stage: Stage) -> Outcome:
    """Score the constant predictor: the training set's mean label."""
    from vsbench.suites.constant_task import run_constant as run

    return run(prepared, stage)


def run_servo(prepared: PreparedCell, stage: Stage) -> Outcome:
    """Fit the cell's method (where it learns), then servo episodes with it."""
    from vsbench.suites.servo_task import run_servo as run

    return run(prepared, stage)


TASKS: dict[str, Callable[[PreparedCell, Stage], Outcome]] = {
    "regression": run_regression,
    "constant": run_constant,
    "servo": run_servo,
}


def check(cell: CellSpec) -> list[str]:
    """Every problem with the names a cell uses."""
    from vsbench import plugins
    from vsbench.losses import LOSSES

    if cell.task not in TASKS:
        return [f"unknown task '{cell.task}' (allowed: {', '.join(TASKS)})"]
    problems = []
    if cell.task in ("regression", "constant") and cell.test is None:
        problems.append(f"task {cell.task} needs a test dataset")
    if cell.task == "regression":
        if not cell.encoder:
            problems.append("task regression needs an encoder")
        else:
            try:
                plugins.get("encoder", cell.encoder)
            except UsageError as exc:
                problems.append(str(exc))
        if cell.loss not in LOSSES:
            problems.append(f"unknown loss '{cell.loss}' (allowed: {', '.join(LOSSES)})")
    if cell.recipe is not None and cell.task != "servo":
        problems.append(
            f"recipe: only a servo cell's method has recipes (task {cell.task} uses the cell's "
            "loss and params)"
        )
    if cell.task == "servo":
        from vsbench.suites.servo_task import check_servo

        problems += check_servo(cell)
    return problems


def run(prepared: PreparedCell, stage: Stage) -> Outcome:
    return TASKS[prepared.cell.task](prepared, stage)
