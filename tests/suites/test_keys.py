"""What a cell's key holds: every setting a result depends on, the code it runs, and no
presentation (``vsbench.suites.keys``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from vsbench.profiles import get_profile
from vsbench.suites import keys
from vsbench.suites.spec import SuiteSpec, load_spec
from vsbench.suites.work import cell_identities

SUITES = Path(__file__).parents[2] / "suites"
DATA = {"train": "a" * 20, "val": "b" * 20, "test": "c" * 20}


def spec_of(name: str) -> SuiteSpec:
    return load_spec(SUITES / f"{name}.yaml")


def all_keys(spec: SuiteSpec, profile: Any, data: dict[str, str] | None = None) -> dict[str, str]:
    identities = cell_identities(spec, profile)
    return {
        cell.id: keys.cell_key(
            identities[cell.id],
            {r: (data or DATA)[r] for r in ("train", "val", "test") if getattr(cell, r)},
        )
        for cell in spec.all_cells()
    }


def edited(spec: SuiteSpec, **changes: Any) -> SuiteSpec:
    return SuiteSpec.model_validate({**spec.model_dump(), **changes})


# One changed value per presentation field of a suite.
SUITE_PRESENTATION = {
    "description": "another description",
    "primary_metric": "median_t",
    "columns": ["rl", "rl_shuffled", "median_r", "median_t", "params"],
    "paper": {"ours_resnet18": {"rl": 1.0}},
    "paper_source": "another table",
    "latex_columns": ["rl"],
    "latex_spread": False,
    "success_rules": ["vsbench", "cns"],
    "bins": {"proximal": {"translation": [0.0, 0.1, 0.2]}},
}


def test_presentation_lists_each_field_a_test_changes() -> None:
    assert set(SUITE_PRESENTATION) | {"metrics"} == set(keys.PRESENTATION["suite"])
    assert keys.PRESENTATION["profile"] == ("description",)


@pytest.mark.parametrize("field", sorted(SUITE_PRESENTATION))
def test_no_presentation_field_of_a_suite_changes_a_key(field: str) -> None:
    spec = spec_of("cnn_design")
    quick = get_profile("quick")
    assert all_keys(edited(spec, **{field: SUITE_PRESENTATION[field]}), quick) == all_keys(
        spec, quick
    )


@pytest.mark.parametrize(
    "part", ["label", "direction", "format", "scale", "unit", "group", "short"]
)
def test_no_metric_label_group_or_short_name_changes_a_key(part: str) -> None:
    spec = spec_of("cnn_design")
    quick = get_profile("quick")
    metrics = spec.model_dump()["metrics"]
    value = {"direction": "up", "scale": 2.0}.get(part, "changed")
    metrics["rl"] = {**metrics["rl"], part: value}
    assert all_keys(edited(spec, metrics=metrics), quick) == all_keys(spec, quick)


def test_a_profile_description_changes_no_key() -> None:
    spec = spec_of("switching")
    quick = get_profile("quick")
    corrected = replace(quick, description="the default: a 2-core laptop CPU")
    assert all_keys(spec, corrected) == all_keys(spec, quick)


def test_every_setting_a_result_depends_on_changes_the_keys_of_the_cells_it_touches() -> None:
    spec = spec_of("smoke")
    quick = get_profile("quick")
    before = all_keys(spec, quick)
    data = spec.model_dump()
    cells = data["cells"]

    def cells_with(**change: Any) -> list[dict[str, Any]]:
        return [{**cells[0], **change}, *cells[1:]]

    changed = {
        "suite version": (edited(spec, version=spec.version + 1), quick),
        "suite name": (edited(spec, name="another"), quick),
        "profile schedule": (
            spec,
            replace(quick, training=quick.training.with_overrides(lr=5e-4)),
        ),
        "profile size": (spec, replace(quick, image_size=32)),
        "dataset spec": (
            edited(
                spec,
                datasets={**data["datasets"], "train": {**data["datasets"]["train"], "seed": 9}},
            ),
            quick,
        ),
    }
    for what, (other_spec, profile) in changed.items():
        after = all_keys(other_spec, profile)
        assert all(after[c] != before[c] for c in before), what
    # The data's bytes, role by role.
    assert all_keys(spec, quick, {**DATA, "test": "d" * 20}) != before
    # A cell's own settings change its key alone.
    for change in ({"seed": 1}, {"params": {"epochs": 2}}):
        constant = spec.all_cells()[0].id
        after = all_keys(edited(spec, cells=cells_with(**change)), quick)
        assert after[constant] != before[constant], change
        assert [after[c] == before[c] for c in before if c != constant] == [True], change


def test_a_servo_cells_key_takes_its_recipe_and_only_its_own_profiles_params() -> None:
    spec = spec_of("switching")
    quick = get_profile("quick")
    before = all_keys(spec, quick)
    data = spec.model_dump()
    lsd_only = next(c for c in data["cells"] if c["id"] == "lsd_only")
    paper_only = {
        **lsd_only,
        "profile_params": {**lsd_only["profile_params"], "paper": {"episodes": 7}},
    }
    recipe = {**lsd_only, "recipe": "paper"}
    for change, same in ((paper_only, True), (recipe, False)):
        cells = [change if c["id"] == "lsd_only" else c for c in data["cells"]]
        after = all_keys(edited(spec, cells=cells), quick)
        assert (after["lsd_only"] == before["lsd_only"]) is same
        assert {c: after[c] for c in after if c != "lsd_only"} == {
            c: before[c] for c in before if c != "lsd_only"
        }


def test_a_servo_cell_runs_its_method_its_scenes_and_the_encoder_its_fit_uses() -> None:
    spec = spec_of("switching")
    quick = get_profile("quick")
    cells = {cell.id: cell for cell in spec.all_cells()}
    oracle = keys.part_modules(spec, quick, cells["oracle"])
    assert "vsbench_builtin.oracle" in oracle
    assert "vsbench_mujoco.tabletop" in oracle
    assert "vsbench.suites.servo_task" in oracle
    assert not {"vsbench_backbones.resnet", "vsbench_builtin.fusion_designs"} & set(oracle)
    # meta_switch names no encoder in the suite: its fit's default (ours_resnet18) counts.
    meta = keys.part_modules(spec, quick, cells["meta_switch"])
    assert {
        "vsbench_maml.method",
        "vsbench_backbones.resnet",
        "vsbench_builtin.fusion_designs",
    } <= set(meta)
    dr = spec_of("dr_ablation")
    full = next(c for c in dr.all_cells() if c.id == "full")
    assert "vsbench_mujoco.ur10e" in keys.part_modules(dr, quick, full)  # the transfer scene


def test_a_regression_cell_runs_its_encoders_parts_and_no_method() -> None:
    spec = spec_of("cnn_design")
    quick = get_profile("quick")
    cells = {cell.id: cell for cell in spec.all_cells()}
    modules = keys.part_modules(spec, quick, cells["single_vgg16"])
    assert {
        "vsbench.suites.regression_task",
        "vsbench_backbones.vgg",
        "vsbench_builtin.fusion_designs",
    } <= set(modules)
    assert not [m for m in modules if m.startswith(("vsbench_methods", "vsbench_maml"))]
    assert "vsbench_backbones.resnet" not in modules


def test_a_training_seed_is_its_own_key_and_none_leaves_the_key_as_it_was() -> None:
    spec = spec_of("switching")
    quick = get_profile("quick")
    cell = next(c for c in spec.all_cells() if c.id == "lsd_only")
    # A cell without a training seed is dumped as before the field existed.
    assert "training_seed" not in keys.cell_as_run(cell, quick)
    retrained = cell.model_copy(update={"training_seed": 1})
    reseeded = cell.model_copy(update={"seed": 1})
    as_run = {c.seed: keys.cell_as_run(c, quick) for c in (cell, reseeded)}
    assert keys.cell_as_run(retrained, quick) == {**as_run[0], "training_seed": 1}
    configs = [keys.content_key(keys.cell_config(spec, quick, c)) for c in (cell, retrained)]
    assert len({*configs, keys.content_key(keys.cell_config(spec, quick, reseeded))}) == 3
