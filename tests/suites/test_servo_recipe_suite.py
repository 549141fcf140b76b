"""The servo_recipe suite: the paper's recipe, then one of vsbench's changes added per row."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vsbench.suites.spec import load_spec

SUITES = Path(__file__).parents[2] / "suites"


def test_each_row_adds_one_change_to_the_paper_recipe() -> None:
    from vsbench import plugins, recipes
    from vsbench.suites.servo_task import _params, check_servo

    spec = load_spec(SUITES / "servo_recipe.yaml")
    cells = spec.all_cells()
    assert all(check_servo(cell) == [] for cell in cells)
    method = plugins.get("method", "lsd_only").obj
    resolved = []
    for cell in cells:
        params = _params(cell, "quick")
        assert params["episodes"] == 100 and params["scenarios"] == ["proximal"]
        resolved.append(
            recipes.resolve(method, cell.recipe, params.get("fit"), params.get("options"))
        )
    changes = []
    for (fit_before, options_before), (fit, options) in zip(resolved, resolved[1:], strict=False):
        changed = {
            k: v
            for k, v in {**fit, **options}.items()
            if {**fit_before, **options_before}.get(k) != v
        }
        changes.append(changed)
    assert changes == [
        {"calibrate_bias": True},
        {"symmetric": True},
        {"swap_fraction": 0.4, "zero_fraction": 0.1},
        {"epochs": 4},
        {"loss": "mse"},  # the last row is the vsbench recipe
    ]
    assert resolved[0] == (
        {"loss": "eq1", "swap_fraction": 0.0, "zero_fraction": 0.0},
        {"calibrate_bias": False, "symmetric": False},
    )
    # The paper's setting: a fixed goal.
    assert spec.datasets["lsd"].randomization == {"goal": False}


def test_paper_row_trains_and_servos_as_the_paper_says(
    prepare_servo_cell: Callable[[str, str], Any], tmp_path: Path
) -> None:
    from vsbench.profiles import get_profile
    from vsbench.suites.servo_task import run_servo

    profile = get_profile("smoke")
    prepared = prepare_servo_cell("servo_recipe", "paper")
    metrics, provenance = run_servo(prepared, lambda stage: None)
    assert provenance["recipe"]["name"] == "paper"
    assert provenance["policy"]["calibrate_bias"] is False
    assert provenance["policy"]["symmetric"] is False
    trained = json.loads((tmp_path / "artifact" / "lsd" / "train.json").read_text())
    # The fractions train() was given: with both 0 its batches hold no swapped or zero pair
    # (test_training_batches_hold_swapped_and_zero_pairs_in_their_shares).
    assert trained["provenance"]["augmentation"] == {"swap_fraction": 0.0, "zero_fraction": 0.0}
    assert trained["schedule"]["loss"] == "eq1"
    run = json.loads((tmp_path / "servo-proximal.json").read_text())
    assert run["scene"]["randomization"]["goal"] is False  # servoed in its training scene
    assert len(run["episodes"]) == profile.episodes
    assert metrics["proximal_pe"].n == profile.episodes
