"""Confidence intervals in results and in every format of a leaderboard.

A value with an interval reads ``value [low, high]`` (Markdown, HTML, terminal, LaTeX) and
has ``<metric>_ci_low`` / ``<metric>_ci_high`` columns in the CSV; a board without intervals
renders exactly as before.
"""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
import subprocess

import pytest
from pydantic import ValidationError

from vsbench.leaderboard import table
from vsbench.leaderboard.publish import terminal_table
from vsbench.leaderboard.render import (
    publish,
    row_texts,
    to_csv,
    to_html,
    to_json,
    to_latex,
    to_markdown,
)
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import SuiteSpec

PDFLATEX = shutil.which("pdflatex")
# One column of a two-column paper (21pc), as tests/leaderboard/test_latex.py compiles.
DOCUMENT = r"""\documentclass[twocolumn]{article}
\usepackage[letterpaper,textwidth=43pc,columnsep=1pc,textheight=58pc]{geometry}
\usepackage{booktabs}
\begin{document}
\input{board}
\end{document}
"""

SPEC = SuiteSpec.model_validate(
    {
        "name": "toy",
        "primary_metric": "rl",
        "datasets": {"train": {}, "val": {"role": "val"}, "test": {"role": "test"}},
        "cells": [{"id": "constant", "task": "constant"}],
        "matrix": {"encoder": ["ours_net", "single_net"]},
        "metrics": {
            "rl": {"label": "RL", "format": ".4f"},
            "rl_shuffled": {"label": "RL shuffled I*", "direction": "up", "format": ".4f"},
            "acc": {"label": "acc", "direction": "up", "format": ".1f", "scale": 100},
        },
        "columns": ["rl", "rl_shuffled", "acc"],
    }
)


def result(cell: str, rl: float, shuffled: float, acc: float) -> CellResult:
    return CellResult(
        suite="toy",
        suite_version=1,
        cell=cell,
        profile="smoke",
        status="ok",
        metrics={
            "rl": MetricValue(value=rl, n=500, ci_low=0.9 * rl, ci_high=1.2 * rl),
            "rl_shuffled": MetricValue(
                value=shuffled, n=500, ci_low=shuffled - 0.001, ci_high=shuffled + 0.002
            ),
            "acc": MetricValue(value=acc, n=500),
        },
        git_commit="0123456789abcdef",
        versions={"vsbench": "0.1.0"},
    )


@pytest.fixture
def board() -> table.Leaderboard:
    return table.build(
        SPEC,
        "smoke",
        [
            result("constant", 0.0123, 0.0123, 0.1),
            result("single_net", 0.0080, 0.0090, 0.6),
            result("ours_net", 0.0060, 0.0250, 0.7),
        ],
    )


def test_metric_value_interval_is_optional_and_checked() -> None:
    assert MetricValue(value=1.0).interval is None
    assert MetricValue(value=1.0, ci_low=0.5, ci_high=1.5).interval == (0.5, 1.5)
    with pytest.raises(ValidationError, match="both ci_low and ci_high"):
        MetricValue(value=1.0, ci_low=0.5)
    with pytest.raises(ValidationError, match="is above ci_high"):
        MetricValue(value=1.0, ci_low=2.0, ci_high=1.0)
    with pytest.raises(ValidationError):  # extra fields stay forbidden
        MetricValue(value=1.0, ci=[0.5, 1.5])


def test_results_without_interval_read_and_write_as_before() -> None:
    """A result file written before intervals existed reads, and one without intervals
    writes the same JSON as then (no ``ci_`` keys)."""
    old = {"value": 0.01, "spread": None, "n": 1000}
    value = MetricValue.model_validate(old)
    assert value.interval is None
    assert value.model_dump() == old
    assert json.loads(value.model_dump_json()) == old
    with_ci = MetricValue(value=0.01, n=1000, ci_low=0.009, ci_high=0.012)
    assert with_ci.model_dump() == {**old, "ci_low": 0.009, "ci_high": 0.012}
    assert MetricValue.model_validate_json(with_ci.model_dump_json()) == with_ci


def test_markdown_shows_the_interval_after_the_value(board) -> None:
    text = to_markdown(board)
    assert "| cell | RL ↓ | RL shuffled I* ↑ | acc ↑ |" in text
    assert "| ours_net | 0.0060 [0.0054, 0.0072] | 0.0250 [0.0240, 0.0270] | 70.0 |" in text
    assert "| constant | 0.0123 [0.0111, 0.0148] | 0.0123 [0.0113, 0.0143] | 10.0 |" in text


def test_spread_and_interval_together() -> None:
    board = table.build(SPEC, "smoke", [result("ours_net", 0.006, 0.025, 0.7)])
    board.rows[0].values["rl"] = MetricValue(value=0.006, spread=0.001, ci_low=0.005, ci_high=0.007)
    assert row_texts(board, board.rows[0])[0] == "0.0060 ± 0.0010 [0.0050, 0.0070]"


def test_csv_has_interval_columns_beside_the_value(board) -> None:
    text = to_csv(board)
    header = text.splitlines()[0].split(",")
    assert header[:7] == ["cell", "status", "rl", "rl_spread", "rl_n", "rl_ci_low", "rl_ci_high"]
    assert "acc_ci_low" not in header  # no row has an interval of acc
    ours = next(r for r in csv.DictReader(io.StringIO(text)) if r["cell"] == "ours_net")
    assert float(ours["rl"]) == 0.006
    assert float(ours["rl_ci_low"]) == pytest.approx(0.0054)
    assert float(ours["rl_ci_high"]) == pytest.approx(0.0072)
    assert float(ours["rl_shuffled_ci_high"]) == pytest.approx(0.027)


def test_html_and_terminal_show_the_interval_and_sort_by_the_value(board) -> None:
    page = to_html(board)
    assert '<td data-value="0.006">0.0060 [0.0054, 0.0072]</td>' in page
    from rich.console import Console

    console = Console(width=200, record=True)
    console.print(terminal_table(board))
    lines = console.export_text().splitlines()
    # The terminal puts the interval on a line of its own, under its value.
    row = next(i for i, line in enumerate(lines) if "ours_net" in line)
    assert "0.0060" in lines[row] and "[0.0054, 0.0072]" not in lines[row]
    assert "[0.0054, 0.0072]" in lines[row + 1]


def test_ranking_follows_the_direction_not_the_interval(board) -> None:
    assert board.best_row("rl") == "ours_net"  # lowest RL
    assert board.best_row("rl_shuffled") == "ours_net"  # highest: the design reads I*
    assert board.header("rl") == "RL ↓" and board.header("rl_shuffled") == "RL shuffled I* ↑"


def test_latex_shows_the_interval_in_braced_brackets(board) -> None:
    tex = to_latex(board)
    assert r"ours\_net & 0.0060 {[}0.0054, 0.0072{]} & 0.0250 {[}0.0240, 0.0270{]} & 70.0 \\" in tex
    assert tex.isascii()
    board.latex_spread = False  # means only, as a table that must fit one column
    assert r"ours\_net & 0.0060 & 0.0250 & 70.0 \\" in to_latex(board)


def test_negative_bounds_are_typeset_minus_signs(board) -> None:
    board.rows[0].values["acc"] = MetricValue(value=0.001, ci_low=-0.002, ci_high=0.004)
    tex = to_latex(board)
    assert r"0.1 {[}$-$0.2, 0.4{]}" in tex


@pytest.mark.skipif(PDFLATEX is None, reason="needs pdflatex (texlive-latex-base)")
def test_latex_with_intervals_compiles_and_fits(board, tmp_path) -> None:
    (tmp_path / "board.tex").write_text(to_latex(board))
    (tmp_path / "paper.tex").write_text(DOCUMENT)
    done = subprocess.run(
        [PDFLATEX, "-interaction=nonstopmode", "-halt-on-error", "paper.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (tmp_path / "paper.log").read_text(errors="replace")
    assert done.returncode == 0, done.stdout[-2000:]
    assert not re.search(r"^Overfull \\hbox", log, re.M)
    if shutil.which("pdftotext"):  # the brackets print as brackets
        subprocess.run(["pdftotext", "paper.pdf"], cwd=tmp_path, check=True, timeout=60)
        assert "0.0060 [0.0054, 0.0072]" in (tmp_path / "paper.txt").read_text()


def test_the_published_json_keeps_the_interval(board, tmp_path) -> None:
    data = json.loads(to_json(board))
    ours = next(row for row in data["rows"] if row["cell"] == "ours_net")
    assert ours["metrics"]["rl"]["ci_low"] == pytest.approx(0.0054)
    assert "ci_low" not in ours["metrics"]["acc"]
    publish(board, tmp_path, ["json", "md", "png"])
    from vsbench.leaderboard.publish import load_published

    again, _ = load_published(tmp_path / "toy.json")
    assert to_markdown(again) == to_markdown(board)
    assert (tmp_path / "toy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
