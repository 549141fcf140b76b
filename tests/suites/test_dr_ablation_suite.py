"""The dr_ablation suite: one randomization factor off per row, a transfer to the UR10e, and a
servo on the arm; the transfer param's checks."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from vsbench.suites.spec import CellSpec, load_spec

SUITES = Path(__file__).parents[2] / "suites"


def test_each_row_turns_one_factor_off_and_nothing_else() -> None:
    from vsbench.suites.servo_task import _params, check_servo

    spec = load_spec(SUITES / "dr_ablation.yaml")
    cells = {cell.id: cell for cell in spec.all_cells()}
    assert list(cells) == ["full", "no_texture", "no_distractors", "no_lighting", "full_cnn_dvs"]
    assert all(check_servo(cell) == [] for cell in cells.values())
    cells.pop("full_cnn_dvs")  # its own test, below
    # Model, recipe, schedule and the arm's side are the same in every row.
    settings = {
        json.dumps([c.encoder, c.recipe, c.seed, _params(c, "quick")], sort_keys=True)
        for c in cells.values()
    }
    assert len(settings) == 1
    params = _params(cells["full"], "quick")
    assert params["transfer"]["scene"] == "ur10e" and params["scenarios"] == ["real"]
    assert "randomization" not in params["transfer"]  # the arm's world fully randomized
    off = {
        cell_id: {k for k, v in spec.datasets[cell.train].randomization.items() if v is False}
        for cell_id, cell in cells.items()
    }
    assert off == {
        "full": set(),
        "no_texture": {"texture"},
        "no_distractors": {"distractors"},
        "no_lighting": {"lighting"},
    }
    others = {
        json.dumps({**spec.datasets[c.train].model_dump(), "randomization": None}, sort_keys=True)
        for c in cells.values()
    }
    assert len(others) == 1  # the same scene, preset and seed


def test_the_hybrid_row_is_full_with_another_method() -> None:
    """full_cnn_dvs servos with full's training set, fit settings and arm pairs: the shared
    training and the fine-tune are full's, only the method differs."""
    from vsbench.suites.servo_task import _params

    spec = load_spec(SUITES / "dr_ablation.yaml")
    cells = {cell.id: cell for cell in spec.all_cells()}
    full, hybrid = _params(cells["full"], "quick"), _params(cells["full_cnn_dvs"], "quick")
    assert (full["method"], hybrid["method"]) == ("lsd_only", "cnn_dvs")
    assert {**hybrid, "method": "lsd_only"} == full
    assert cells["full_cnn_dvs"].train == cells["full"].train
    assert cells["full_cnn_dvs"].encoder == cells["full"].encoder


@pytest.mark.parametrize(
    ("transfer", "message"),
    [
        ({"preset": "real"}, r"params\.transfer needs a scene"),
        ({"scene": "ur10e", "pairs": 100}, r"unknown transfer param 'pairs' \(allowed: scene,"),
        ({"scene": "ur11"}, r"unknown scene 'ur11'"),
        ({"scene": "ur10e", "randomization": "fovy_jitter=2"}, r"fovy_jitter"),
    ],
)
def test_a_bad_transfer_is_one_line_naming_it(transfer: dict, message: str) -> None:
    import re

    from vsbench.suites.servo_task import check_servo

    cell = CellSpec(
        id="arm", task="servo", train="lsd", val=None, test=None,
        params={"method": "lsd_only", "transfer": transfer},
    )  # fmt: skip
    problems = check_servo(cell)
    assert len(problems) == 1 and re.search(message, problems[0]), problems


def test_a_row_fine_tunes_on_arm_pairs_and_servos_the_arm(
    prepare_servo_cell: Callable[[str, str], Any], tmp_path: Path
) -> None:
    import dataclasses

    from vsbench.suites.servo_task import _params, run_servo

    prepared = prepare_servo_cell("dr_ablation", "no_texture")
    params = _params(prepared.cell, "smoke")
    assert params["transfer"]["n"] == 100
    assert params["episodes"] == 10  # the paper's count outside the quick profile
    # The row as it stands, with shorter trainings, fewer arm pairs and fewer episodes: what is
    # checked below is where each stage takes its counts and scene from, not how well the arm
    # servos. 20 pairs leave one batch of 16 after the validation split; 3 episodes are not
    # the smoke profile's 2, so the count seen is the cell's.
    params["fit"] = {"epochs": 1, "finetune_epochs": 0}
    params["transfer"] = {**params["transfer"], "n": 20, "epochs": 2}
    params["episodes"] = 3
    # Its profile_params stay: were the quick profile's laid over smoke's, 50 episodes would run.
    cell = prepared.cell.model_copy(update={"params": params})
    stages: list[str] = []
    metrics, provenance = run_servo(dataclasses.replace(prepared, cell=cell), stages.append)
    assert stages == ["train", "transfer", "servo real"]
    assert provenance["scene"] == {"name": "ur10e", "randomization": {}}
    assert provenance["transfer"]["pairs"] == 20 and provenance["transfer"]["fine_tuned"] == ["lsd"]
    assert provenance["transfer"]["settings"]["epochs"] == 2
    tuned = json.loads((tmp_path / "transferred" / "lsd" / "train.json").read_text())
    assert tuned["provenance"]["heads_only"] is True
    run = json.loads((tmp_path / "servo-real.json").read_text())
    assert run["scene"]["arm"] == "ur10e" and run["scenario"] == "real"
    assert run["scene"]["randomization"]["texture"] is True  # the arm's world, not the training's
    assert len(run["episodes"]) == 3
    assert 0.0 <= metrics["real_blocked"].value <= 1.0 and metrics["real_blocked"].n == 3
