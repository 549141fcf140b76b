"""meta_switch as a servo suite cell: its SSD data through the cache, its recipe, its scores."""

from __future__ import annotations

from pathlib import Path

from vsbench.suites.spec import CellSpec

ENCODER = "ours_mamltiny"


def test_meta_switch_cell_fits_from_the_recipe_and_servos_with_intervals(
    data: dict[str, Path], tmp_path: Path
) -> None:
    from vsbench.api import weights_bytes
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.servo_task import run_servo

    cell = CellSpec(
        id="meta_switch",
        task="servo",
        encoder=ENCODER,
        recipe="paper",
        params={
            "method": "meta_switch",
            "data": {"ssd": {"preset": "ssd", "seed": 1}},
            "scenarios": ["proximal"],
            "episodes": 3,
            "fit": {"meta_steps": 2, "batch_size": 4, "head_epochs": 0},
        },
    )
    prepared = PreparedCell(
        "switching", 2, get_profile("smoke"), cell, "k", tmp_path, {"train": data["lsd"]}, {}
    )
    metrics, provenance = run_servo(prepared, lambda stage: None)
    artifact = tmp_path / "artifact"
    assert metrics["size_mb"].value == weights_bytes(artifact) / 2**20 > 0
    pe = metrics["proximal_pe"]
    assert pe.n == 3 and pe.ci_low <= pe.value <= pe.ci_high
    # The paper recipe: second order, Eq. 1, no run-time corrections; the cell's fit on top.
    recipe = provenance["recipe"]
    assert recipe["name"] == "paper" and recipe["fit"]["first_order"] is False
    assert recipe["fit"]["loss"] == "eq1" and recipe["fit"]["meta_steps"] == 2
    assert recipe["policy"] == {"calibrate_bias": False, "symmetric": False}
    assert (artifact / "meta" / "best.safetensors").is_file()
