"""The servo suite task and the switching suite spec."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

SUITE = Path(__file__).parents[2] / "suites" / "switching.yaml"


def prepared_cell(cell, folder: Path, datasets: dict[str, Path], profile: str = "smoke"):  # noqa: ANN001, ANN201
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import PreparedCell

    return PreparedCell("switching", 1, get_profile(profile), cell, "key", folder, datasets, {})


def test_switching_spec_has_the_paper_rows_and_columns() -> None:
    from vsbench.suites.servo_task import check_servo
    from vsbench.suites.spec import load_spec

    spec = load_spec(SUITE)
    ids = [cell.id for cell in spec.all_cells()]
    assert ids == ["oracle", "lsd_only", "comb", "vanilla_switch", "cnn_switch", "implicit_switch"]
    assert all(cell.task == "servo" for cell in spec.all_cells())
    assert spec.paper["cnn_switch"] == {
        "size_mb": 177.46,
        "proximal_pe": 0.023,
        "proximal_re": 0.039,
        "distal_pe": 0.031,
        "distal_re": 0.053,
    }
    assert {"size_mb", "proximal_pe", "distal_re", "proximal_converged"} <= set(spec.columns)
    assert all(check_servo(cell) == [] for cell in spec.all_cells())
    comb = spec.all_cells()[2]
    assert comb.params["data"]["ssd"]["preset"] == "ssd" and comb.params["method"] == "comb"


def test_oracle_cell_runs_and_scores_both_scenarios(tmp_path: Path) -> None:
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import load_spec

    cell = load_spec(SUITE).all_cells()[0]
    stages: list[str] = []
    metrics, provenance = run_servo(prepared_cell(cell, tmp_path, {}), stages.append)
    assert stages == ["train", "servo proximal", "servo distal"]
    assert metrics["size_mb"].value == 0.0
    for scenario in ("proximal", "distal"):
        assert metrics[f"{scenario}_pe"].n == 2  # the smoke profile's episodes
        assert metrics[f"{scenario}_pe"].spread is not None
        assert 0.0 <= metrics[f"{scenario}_converged"].value <= 1.0
        run = json.loads((tmp_path / f"servo-{scenario}.json").read_text())
        assert run["settings"]["steps"] == 10 and len(run["episodes"]) == 2
        assert (tmp_path / "plots" / scenario / "episode-000.png").is_file()
    assert metrics["proximal_closer"].value == 1.0
    assert provenance["method"] == "oracle" and provenance["servo"]["steps"] == 10


def test_bad_servo_cells_are_named() -> None:
    from vsbench.suites.servo_task import check_servo
    from vsbench.suites.spec import CellSpec

    def problems(**params: object) -> list[str]:
        return check_servo(CellSpec(id="x", task="servo", params=params))

    assert "needs params.method" in problems()[0]
    assert "unknown servo param 'scenario'" in problems(method="oracle", scenario="x")[0]
    assert "unknown offset preset 'near'" in problems(method="oracle", scenarios=["near"])[0]
    assert "gain (λ) must be a positive number" in problems(method="oracle", servo={"gain": 0})[0]
    assert (
        "does not train on 'ssd'" in problems(method="oracle", data={"ssd": {"preset": "ssd"}})[0]
    )
    assert problems(method="vanilla_switch", options={"treshold": 0.1}) == [
        "method vanilla_switch has no option 'treshold'; did you mean threshold? (allowed: "
        "threshold, latch, calibrate_bias, symmetric, precision, fast)"
    ]
    assert problems(method="oracle", options={"noise_t": 0.01}) == []
    assert check_servo(CellSpec(id="x", task="servo", params={"method": "oracle"})) == []
    per_profile = CellSpec(
        id="x", task="servo", params={"method": "oracle"}, profile_params={"quick": {"fits": {}}}
    )
    assert "unknown servo param 'fits'" in check_servo(per_profile)[0]


def test_profile_params_reach_the_servo_cell(tmp_path: Path) -> None:
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import CellSpec

    cell = CellSpec(
        id="oracle",
        task="servo",
        params={"method": "oracle", "scenarios": ["proximal", "distal"]},
        profile_params={"smoke": {"scenarios": ["proximal"]}},
    )
    stages: list[str] = []
    run_servo(prepared_cell(cell, tmp_path, {}), stages.append)
    assert stages == ["train", "servo proximal"]


@pytest.mark.parametrize("metric", ["proximal_pe", "distal_re"])
def test_paper_values_are_numbers(metric: str) -> None:
    from vsbench.suites.spec import load_spec

    assert all(isinstance(row[metric], float) for row in load_spec(SUITE).paper.values())
