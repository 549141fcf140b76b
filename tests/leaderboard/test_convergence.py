"""A servo board's convergence-domain figures: drawn from stored results, never a live run."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from vsbench.cli import main
from vsbench.errors import UsageError
from vsbench.leaderboard import table
from vsbench.leaderboard.render import convergence_domains, convergence_runs, publish
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import SuiteSpec

SPEC = SuiteSpec.model_validate(
    {
        "name": "servo_toy",
        "description": "A toy servo suite.",
        "primary_metric": "proximal_pe",
        "datasets": {"lsd": {"preset": "lsd"}},
        "cells": [
            {
                "id": cell,
                "task": "servo",
                "train": "lsd",
                "val": None,
                "test": None,
                "params": {"method": method},
            }
            for cell, method in (("oracle", "oracle"), ("noisy", "oracle"), ("broken", "oracle"))
        ],
        "metrics": {"proximal_pe": {"label": "proximal PE", "unit": "m"}},
        "columns": ["proximal_pe"],
    }
)


def columns(pe: list[float], converged: list[bool]) -> dict[str, list]:
    return {"start_pe": pe, "start_re": [p * 2 for p in pe], "converged": converged}


def servo_result(cell: str, episodes: dict | None, status: str = "ok") -> CellResult:
    provenance = {"method": "oracle", "runs": {}}
    if episodes is not None:
        provenance["episodes"] = episodes
    return CellResult(
        suite="servo_toy",
        suite_version=1,
        cell=cell,
        profile="smoke",
        status=status,
        error=None if status == "ok" else "RuntimeError: out of memory",
        metrics={"proximal_pe": MetricValue(value=0.01, n=4)} if status == "ok" else {},
        provenance=provenance,
        git_commit="0123456789abcdef",
        versions={"vsbench": "0.1.0"},
        cache_key=f"key-{cell}",
    )


STARTS = [0.02, 0.05, 0.08, 0.11]


@pytest.fixture
def board() -> table.Leaderboard:
    results = [
        servo_result(
            "oracle",
            {
                "proximal": columns(STARTS, [True, True, True, True]),
                "distal": columns([0.1, 0.2, 0.3, 0.4], [True, True, False, False]),
            },
        ),
        servo_result(
            "noisy",
            {
                "proximal": columns(STARTS, [True, True, False, False]),
                "distal": columns([0.1, 0.2, 0.3, 0.4], [False, False, False, False]),
            },
        ),
        # A failed row's leftovers are no result: it gets no line.
        servo_result("broken", {"proximal": columns([0.5], [False])}, status="failed"),
    ]
    return table.build(SPEC, "smoke", results)


def png_width(path: Path) -> int:
    """The width of a PNG (0 for a file that is not one)."""
    data = path.read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return 0
    return struct.unpack(">I", data[16:20])[0]


def test_every_finished_servo_row_is_a_line_of_its_scenarios(board) -> None:
    runs = convergence_runs(board)
    assert list(runs) == ["proximal", "distal"]
    assert list(runs["proximal"]) == ["oracle", "noisy"]  # board order, no failed row
    domains = convergence_domains(board)
    proximal = domains["proximal"].translation
    assert proximal.counts == {"oracle": pytest.approx([2, 2]), "noisy": pytest.approx([2, 2])}
    assert proximal.shares["oracle"].tolist() == [1.0, 1.0]
    assert proximal.shares["noisy"].tolist() == [1.0, 0.0]
    assert domains["distal"].totals == {"oracle": (4, 2), "noisy": (4, 0)}


def test_publish_png_writes_a_figure_per_scenario(board, tmp_path: Path) -> None:
    written = publish(board, tmp_path, ["md", "png"])
    names = [path.name for path in written]
    assert names == [
        "servo_toy.md",
        "servo_toy.png",
        "servo_toy-convergence-proximal.png",
        "servo_toy-convergence-distal.png",
    ]
    assert png_width(tmp_path / "servo_toy.png") > 0
    for name in names[2:]:
        assert png_width(tmp_path / name) > 800, name  # two panels side by side
        assert (tmp_path / name).stat().st_size > 20_000
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_board_without_stored_episodes_publishes_its_bar_chart_alone(tmp_path: Path) -> None:
    """Servo results stored before cells kept their episodes, and rows of other tasks."""
    board = table.build(SPEC, "smoke", [servo_result("oracle", None)])
    assert [p.name for p in publish(board, tmp_path, ["png"])] == ["servo_toy.png"]


def test_render_draws_them_from_the_published_json_alone(board, tmp_path: Path, capsys) -> None:
    publish(board, tmp_path / "published", ["json"])
    source = tmp_path / "published" / "servo_toy.json"
    stored = json.loads(source.read_text())
    assert stored["rows"][0]["provenance"]["weights"]["episodes"]["proximal"]["start_pe"] == STARTS
    argv = ["leaderboard", "render", str(source), "--formats", "png"]
    assert main([*argv, "--out", str(tmp_path / "again")]) == 0
    printed = capsys.readouterr().out.split()
    again = tmp_path / "again"
    assert printed == [
        str(again / "servo_toy.png"),
        str(again / "servo_toy-convergence-proximal.png"),
        str(again / "servo_toy-convergence-distal.png"),
    ]
    assert all(png_width(Path(path)) > 0 for path in printed)


def test_malformed_stored_episodes_are_one_line_and_write_nothing(tmp_path: Path) -> None:
    bad = columns(STARTS, [True, True, True, True])
    bad["converged"] = ["yes", "no", "no", "no"]
    board = table.build(SPEC, "smoke", [servo_result("oracle", {"proximal": bad})])
    with pytest.raises(UsageError) as caught:
        publish(board, tmp_path / "out", ["md", "png"])
    message = str(caught.value)
    assert message.startswith("row oracle: the stored episodes of scenario proximal")
    assert "\n" not in message
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_a_servo_cell_stores_what_the_board_draws(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A real oracle cell: its result's provenance holds each episode's start errors and
    outcome, as its full run file has them, and a board of that result draws the figure."""
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import CellSpec

    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "home"))
    cell = CellSpec(
        id="oracle",
        task="servo",
        params={"method": "oracle", "scenarios": ["proximal"], "episodes": 3},
    )
    folder = tmp_path / "cell"
    prepared = PreparedCell("servo_toy", 1, get_profile("smoke"), cell, "key", folder, {}, {})
    metrics, provenance = run_servo(prepared, lambda stage: None)
    run = json.loads((folder / "servo-proximal.json").read_text())
    stored = provenance["episodes"]["proximal"]
    for key in ("start_pe", "start_re", "final_pe", "final_re", "converged", "failed"):
        assert stored[key] == [episode[key] for episode in run["episodes"]], key
    result = servo_result("oracle", None).model_copy(
        update={"provenance": provenance, "metrics": metrics}
    )
    # Through the file a result is stored in, as a board reads it.
    result = CellResult.model_validate_json(result.model_dump_json())
    board = table.build(SPEC, "smoke", [result])
    written = publish(board, tmp_path / "board", ["png"])
    assert [p.name for p in written] == [
        "servo_toy.png",
        "servo_toy-convergence-proximal.png",
        "servo_toy-difficulty-proximal.png",  # the final errors are stored too
    ]
    assert png_width(written[1]) > 800 and png_width(written[2]) > 800
