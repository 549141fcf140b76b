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
    from vsbench.profiles import Profile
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
    """Every problem with the names and settings a cell uses, without running anything."""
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
        for name in [None, *cell.profile_params]:
            params = cell.params if name is None else cell.params_for(name)
            problems += regression_param_problems(params)
    if cell.recipe is not None and cell.task != "servo":
        problems.append(
            f"recipe: only a servo cell's method has recipes (task {cell.task} uses the cell's "
            "loss and params)"
        )
    if cell.task == "servo":
        from vsbench.suites.servo_task import check_servo

        problems += check_servo(cell)
    return problems


def trained_encoder(cell: CellSpec, profile: Profile) -> str | None:
    """The encoder a (checked) cell trains from ImageNet weights under ``profile``, or None
    (it trains none, or its settings start it otherwise)."""
    params = cell.params_for(profile.name)
    settings = params.get("fit", {}) if cell.task == "servo" else params
    if settings.get("pretrained", True) is not True or settings.get("allow_random_init"):
        return None
    if cell.task == "regression":
        return cell.encoder
    if cell.task == "servo":
        from vsbench.suites.servo_task import servo_encoder

        return servo_encoder(cell, profile)
    return None


# A regression cell's own params beside train()'s keyword arguments.
REGRESSION_PARAMS = ("train_pairs",)
# train()'s arguments that the regression task sets itself.
SET_BY_THE_TASK = ("schedule", "val_data", "seed", "loss", "progress")


def regression_param_problems(params: dict[str, Any]) -> list[str]:
    """The params a regression cell may not pass on to ``train`` (a misspelt setting)."""
    import inspect

    from vsbench.errors import did_you_mean
    from vsbench.profiles import TrainingSchedule
    from vsbench.training.train import train

    keywords = [
        p.name
        for p in inspect.signature(train).parameters.values()
        if p.kind is p.KEYWORD_ONLY and p.name not in SET_BY_THE_TASK
    ]
    allowed = sorted(
        {*keywords, *TrainingSchedule.__dataclass_fields__, *REGRESSION_PARAMS}
        - set(SET_BY_THE_TASK)
    )
    return [
        f"unknown regression param '{name}'{did_you_mean(name, allowed)} "
        f"(allowed: {', '.join(allowed)})"
        for name in params
        if name not in allowed
    ]


def missing_weights(cells: list[CellSpec], profile: Profile) -> list[str]:
    """Where ``profile`` trains from ImageNet weights and allows no random init: one problem
    per backbone without local weights, naming the cells that need them (else the run would
    stop at its first training, after rendering every dataset)."""
    from vsbench import plugins
    from vsbench.models.backbone import parse_weights_source

    schedule = profile.training
    if not schedule.pretrained or schedule.allow_random_init:
        return []
    needing: dict[str, list[str]] = {}
    for cell in cells:
        encoder = trained_encoder(cell, profile)
        if encoder is None:
            continue
        backbone = plugins.get("encoder", encoder).backbone
        if backbone.obj.find_local_weights() is None:
            needing.setdefault(backbone.name, []).append(cell.id)
    if not needing:
        return []
    listed = ", ".join(f"{name} (cells {', '.join(ids)})" for name, ids in needing.items())
    fetchable = [
        name
        for name in needing
        if parse_weights_source(plugins.get("backbone", name).obj.weights_source) is not None
    ]
    how = f"fetch them first with: vsbench weights fetch {' '.join(fetchable)}" if fetchable else ""
    others = [name for name in needing if name not in fetchable]
    if others:
        how += f"{'; ' if how else ''}pass a weights file for {', '.join(others)} (no source)"
    problems = [
        f"profile {profile.name} trains from ImageNet weights and allows no random init, but "
        f"there are no local weights for backbone {listed}; {how}"
    ]
    return problems


def run(prepared: PreparedCell, stage: Stage) -> Outcome:
    return TASKS[prepared.cell.task](prepared, stage)
