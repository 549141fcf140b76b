"""What a suite cell's cache key is made of, and what is presentation and never part of it.

A cell's identity is its config (the suite's name and version, the cell as it runs under the
profile, the profile's settings, its datasets' specs), the content keys of its datasets (which
hold the code that renders them), and the code identity of everything it runs: its task's core
modules and the modules of its registered parts (fusion, backbone, heads, method, scenes) with
their import closures (``vsbench.code_identity``). Its key adds the hash of its data's bytes.

Everything a suite file or a profile holds is part of the identity unless ``PRESENTATION``
names it: a field added later changes keys until it is listed there.
"""

from __future__ import annotations

import inspect
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from vsbench.data.cache import content_key

if TYPE_CHECKING:
    from vsbench.profiles import Profile
    from vsbench.suites.spec import CellSpec, SuiteSpec

# The one list of what only presents a result: changing any of these recomputes nothing.
PRESENTATION: dict[str, tuple[str, ...]] = {
    # Profile fields.
    "profile": ("description",),
    # SuiteSpec fields: the board's text, its columns and their labels, groups and short names
    # (all in ``metrics``), LaTeX settings and the paper's figures.
    "suite": (
        "description",
        "primary_metric",
        "metrics",
        "columns",
        "paper",
        "paper_source",
        "latex_columns",
        "latex_spread",
        "success_rules",
        "bins",
    ),
}

# SuiteSpec fields that reach a key through each cell rather than as the suite's own.
PER_CELL = ("cells", "matrix", "datasets")
# How many trainings of a row run, which is not what one of them computes: seed 0 of a row
# keeps its key whatever the count (each other seed's ``training_seed`` is in its own key).
COUNTS = ("seeds",)

ROLES = ("train", "val", "test")


def profile_identity(profile: Profile) -> dict[str, Any]:
    """The profile's settings: everything but its presentation fields."""
    fields = asdict(profile)
    for name in PRESENTATION["profile"]:
        fields.pop(name)
    return fields


def suite_identity(spec: SuiteSpec) -> dict[str, Any]:
    """The suite's own fields that a cell's result depends on (its name and version)."""
    fields = spec.model_dump(mode="json")
    for name in (*PRESENTATION["suite"], *PER_CELL, *COUNTS):
        fields.pop(name)
    return fields


def cell_as_run(cell: CellSpec, profile: Profile) -> dict[str, Any]:
    """The cell as it runs under ``profile``: its params with that profile's laid over them, and
    no other profile's (a change to the paper profile's params leaves quick cells alone)."""
    fields = cell.model_dump(mode="json")
    fields.pop("profile_params")
    for name in COUNTS:
        fields.pop(name)
    if fields["training_seed"] is None:  # the keys of cells from before the field
        fields.pop("training_seed")
    fields["params"] = cell.params_for(profile.name)
    return fields


def cell_config(spec: SuiteSpec, profile: Profile, cell: CellSpec) -> dict[str, Any]:
    """What a cell's result depends on as settings (no code, no data bytes)."""
    roles = {role: getattr(cell, role) for role in ROLES}
    return {
        "suite": suite_identity(spec),
        "cell": cell_as_run(cell, profile),
        "profile": profile_identity(profile),
        "datasets": {
            role: spec.datasets[name].model_dump(mode="json")
            for role, name in roles.items()
            if name
        },
    }


def part_modules(spec: SuiteSpec, profile: Profile, cell: CellSpec) -> list[str]:
    """The modules of the registered parts a cell runs: its task's core module, its encoder's
    fusion and backbone, every head (trainings pick heads by name), the scenes of its data and
    of its servo episodes, and a servo cell's method with the encoder its fit will use."""
    from vsbench import plugins
    from vsbench.code_identity import module_of
    from vsbench.core_modules import TASK_MODULES

    found = plugins.registries()
    modules = {TASK_MODULES[cell.task]}
    modules |= {module_of(entry.obj) for entry in found["head"]}
    scenes = {spec.datasets[getattr(cell, r)].scene for r in ROLES if getattr(cell, r)}
    encoder = cell.encoder
    if cell.task == "servo":
        from vsbench.suites.servo_task import SERVO_SCENE

        params = cell.params_for(profile.name)
        method = found["method"].get(params["method"]).obj
        modules.add(module_of(method))
        scenes.add(SERVO_SCENE)
        for extra in [*params.get("data", {}).values(), params.get("transfer") or {}]:
            scenes.add(extra.get("scene", "tabletop"))
        encoder = encoder or fit_encoder(method, cell, params)
    modules |= {module_of(found["scene"].get(name).obj) for name in scenes}
    if encoder:
        entry = found["encoder"].get(encoder)
        modules |= {module_of(entry.fusion.obj), module_of(entry.backbone.obj)}
    return sorted(modules)


def fit_encoder(method: Any, cell: CellSpec, params: dict[str, Any]) -> str | None:
    """The encoder a method's fit trains for this cell: the cell's fit settings', its recipe's,
    or the default of ``fit``'s ``encoder`` argument (None for a method that trains none)."""
    from vsbench import recipes

    settings, _ = recipes.resolve(method, cell.recipe, params.get("fit"), params.get("options"))
    if settings.get("encoder"):
        return str(settings["encoder"])
    parameter = inspect.signature(method.fit).parameters.get("encoder")
    if parameter is None or parameter.default is inspect.Parameter.empty:
        return None
    return parameter.default


def cell_identity(
    spec: SuiteSpec, profile: Profile, cell: CellSpec, dataset_keys: dict[str, str]
) -> dict[str, Any]:
    """Everything a cell's key holds but its data's bytes: config, dataset keys, code."""
    from vsbench.code_identity import code_identity

    return {
        "config": cell_config(spec, profile, cell),
        "datasets": dataset_keys,
        "code": code_identity(part_modules(spec, profile, cell)),
    }


def cell_key(identity: dict[str, Any], data_hashes: dict[str, str]) -> str:
    """The content key a cell's result is stored under: its identity and, per dataset role, a
    hash of that dataset's bytes."""
    return content_key({**identity, "data": data_hashes})
