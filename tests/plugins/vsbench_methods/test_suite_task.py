"""A learned method's servo suite cell: its extra training data through the cache, its size."""

from __future__ import annotations

from pathlib import Path

from vsbench.suites.spec import CellSpec

ENCODER = "ours_tiny"


def test_comb_cell_trains_on_lsd_and_generated_ssd_then_servos(
    data: dict[str, Path], tmp_path: Path
) -> None:
    from vsbench.api import weights_bytes
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.servo_task import run_servo

    cell = CellSpec(
        id="comb",
        task="servo",
        encoder=ENCODER,
        params={
            "method": "comb",
            "data": {"ssd": {"preset": "ssd", "seed": 1}},
            "scenarios": ["proximal"],
            "fit": {"epochs": 1, "finetune_epochs": 0},
            "servo": {"gain": 0.5},
        },
    )
    prepared = PreparedCell(
        "switching", 1, get_profile("smoke"), cell, "k", tmp_path, {"train": data["lsd"]}, {}
    )
    metrics, provenance = run_servo(prepared, lambda stage: None)
    artifact = tmp_path / "artifact"
    assert metrics["size_mb"].value == weights_bytes(artifact) / 2**20 > 0
    assert metrics["proximal_pe"].n == 2 and "distal_pe" not in metrics
    assert provenance["servo"]["gain"] == 0.5
    assert (artifact / "comb" / "best.json").is_file()
