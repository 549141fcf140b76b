import csv
import io
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from vsbench.cli import main
from vsbench.leaderboard import table
from vsbench.leaderboard.render import (
    publish,
    to_csv,
    to_html,
    to_json,
    to_latex,
    to_markdown,
)
from vsbench.suites.results import CellResult, MetricValue, read_result, write_result
from vsbench.suites.spec import SuiteSpec

PUBLISHED = Path(__file__).resolve().parents[2] / "leaderboards"

SPEC = SuiteSpec.model_validate(
    {
        "name": "toy",
        "description": "A toy suite.",
        "primary_metric": "rl",
        "datasets": {"train": {}, "val": {"role": "val"}, "test": {"role": "test"}},
        "cells": [{"id": "constant", "task": "constant"}],
        "matrix": {"encoder": ["ours_net", "single_net", "broken_net"]},
        "metrics": {
            "rl": {"label": "RL", "format": ".4f"},
            "acc": {"label": "acc", "direction": "up", "format": ".1f", "scale": 100, "unit": "%"},
        },
        "columns": ["rl", "acc"],
        "paper": {"ours_net": {"rl": 0.0007}},
        "paper_source": "a paper",
    }
)


def result(cell: str, rl: float | None, acc: float = 0.5, status: str = "ok") -> CellResult:
    metrics = (
        {}
        if rl is None
        else {
            "rl": MetricValue(value=rl, spread=rl / 10, n=100),
            "acc": MetricValue(value=acc, n=100),
        }
    )
    return CellResult(
        suite="toy",
        suite_version=1,
        cell=cell,
        profile="smoke",
        status=status,
        error=None if status == "ok" else "RuntimeError: out of memory",
        metrics=metrics,
        git_commit="0123456789abcdef",
        versions={"vsbench": "0.1.0"},
        cache_key=f"key-{cell}",
    )


@pytest.fixture
def board() -> table.Leaderboard:
    results = [
        result("constant", 0.0123, 0.1),
        result("single_net", 0.0080, 0.6),
        result("ours_net", 0.0061, 0.7),
        result("broken_net", None, status="failed"),
    ]
    return table.build(SPEC, "smoke", results)


def test_rows_follow_spec_order_and_best_is_by_direction(board):
    assert [row.cell for row in board.rows] == ["constant", "ours_net", "single_net", "broken_net"]
    assert board.best_row("rl") == "ours_net"
    assert board.best_row("acc") == "ours_net"
    assert board.header("rl") == "RL ↓" and board.header("acc") == "acc (%) ↑"


def test_markdown_shows_direction_spread_paper_and_failures(board):
    text = to_markdown(board)
    assert "| cell | RL ↓ | RL (paper) | acc (%) ↑ |" in text
    assert "| ours_net | 0.0061 ± 0.0006 | 0.0007 | 70.0 |" in text
    assert "| constant | 0.0123 ± 0.0012 | — | 10.0 |" in text
    assert "| broken_net | failed | — | failed |" in text
    assert "`broken_net` failed: RuntimeError: out of memory" in text
    assert "commit 0123456789ab" in text


def test_csv_keeps_raw_values(board):
    rows = list(csv.DictReader(io.StringIO(to_csv(board))))
    ours = next(r for r in rows if r["cell"] == "ours_net")
    assert float(ours["rl"]) == 0.0061 and float(ours["rl_paper"]) == 0.0007
    assert ours["rl_n"] == "100" and ours["acc_spread"] == ""


def test_json_keeps_provenance_of_every_row(board):
    data = json.loads(to_json(board))
    assert [r["cell"] for r in data["rows"]] == [r.cell for r in board.rows]
    for row in data["rows"]:
        assert row["provenance"]["cache_key"] == f"key-{row['cell']}"
        assert row["provenance"]["git_commit"] == "0123456789abcdef"
    assert data["metrics"]["acc"]["direction"] == "up"


def test_latex_is_a_booktabs_table(board):
    text = to_latex(board)
    for needle in [r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}{lrr}"]:
        assert needle in text
    assert "Cell & RL & acc \\\\\n & $\\downarrow$ & (\\%) $\\uparrow$ \\\\\n" in text
    assert r"ours\_net & 0.0061 $\pm$ 0.0006 & 70.0 \\" in text
    assert r"broken\_net & failed & failed \\" in text
    # The paper's figures: rows of their own under a marked rule, in the same columns.
    paper = r"\midrule" + "\n" + r"\multicolumn{3}{l}{\emph{Paper}} \\" + "\n"
    assert paper + r"ours\_net & 0.0007 & --- \\" + "\n" + r"\bottomrule" in text
    assert "a paper" in text.split(r"\caption{")[1].split("\n")[0]
    assert text.isascii()


def test_latex_without_spread_shows_means(board):
    board.latex_spread = False
    assert r"ours\_net & 0.0061 & 70.0 \\" in to_latex(board)


def test_results_round_trip_through_files(tmp_path):
    original = result("ours_net", 0.0061)
    write_result(tmp_path / "ours_net.json", original)
    assert read_result(tmp_path / "ours_net.json") == original
    assert not list(tmp_path.glob(".*.tmp"))


def test_publish_writes_every_format(board, tmp_path):
    written = publish(board, tmp_path, ["md", "csv", "json", "tex", "html", "png"])
    assert sorted(p.name for p in written) == sorted(
        f"toy.{ext}" for ext in ["md", "csv", "json", "tex", "html", "png"]
    )
    assert (tmp_path / "toy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))


def test_html_is_self_contained(board):
    page = to_html(board)
    assert "<script src" not in page and "<link" not in page
    assert 'src="http' not in page and 'href="http' not in page
    assert "<svg" in page


def test_render_rebuilds_every_format_from_the_published_json(board, tmp_path, capsys):
    formats = ["md", "csv", "json", "tex", "html", "png"]
    publish(board, tmp_path / "published", formats)
    source = tmp_path / "published" / "toy.json"
    argv = ["leaderboard", "render", str(source), "--out", str(tmp_path / "again")]
    assert main([*argv, "--formats", ",".join(formats)]) == 0
    output = capsys.readouterr()
    assert output.out.split() == [str(tmp_path / "again" / f"toy.{fmt}") for fmt in formats]
    assert output.err == ""  # the JSON carries every field rendering needs
    for fmt in ["md", "csv", "json", "tex", "html"]:
        again = (tmp_path / "again" / f"toy.{fmt}").read_text()
        assert again == (tmp_path / "published" / f"toy.{fmt}").read_text(), fmt
    assert (tmp_path / "again" / "toy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_writes_beside_the_json_and_takes_the_latex_columns(board, tmp_path):
    publish(board, tmp_path, ["json"])
    argv = ["leaderboard", "render", str(tmp_path / "toy.json"), "--formats", "tex"]
    assert main([*argv, "--latex-columns", "all"]) == 0
    assert r"\begin{table*}[t]" in (tmp_path / "toy.tex").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["toy.json", "toy.tex"]


@pytest.mark.parametrize("name", ["cnn_design", "switching"])
def test_published_boards_render_again_from_their_json(name, tmp_path, capsys):
    """The published Markdown, CSV and HTML are what ``render`` makes from the published
    JSON: nothing in them was typed. A JSON that predates the LaTeX presentation fields gets
    them from the suite spec, and render says so."""
    published = PUBLISHED / f"{name}.json"
    predates = "latex_columns" not in json.loads(published.read_text())
    argv = ["leaderboard", "render", str(published), "--out", str(tmp_path)]
    assert main([*argv, "--formats", "md,csv,html,json"]) == 0
    noted = f"taken from the suite spec {name}.yaml" in capsys.readouterr().err
    assert noted == predates
    for fmt in ["md", "csv", "html"]:
        assert (tmp_path / f"{name}.{fmt}").read_text() == (PUBLISHED / f"{name}.{fmt}").read_text()
    again = json.loads((tmp_path / f"{name}.json").read_text())
    original = json.loads(published.read_text())
    assert again["rows"] == original["rows"]  # values, paper figures and provenance
    for key in original:
        if key != "metrics":
            assert again[key] == original[key], key
    for key, metric in original["metrics"].items():
        assert {k: again["metrics"][key][k] for k in metric} == metric


def test_render_names_a_file_that_is_not_a_board(tmp_path, capsys):
    (tmp_path / "toy.json").write_text(json.dumps({"name": "toy", "rows": []}))
    assert main(["leaderboard", "render", str(tmp_path / "toy.json")]) == 2
    error = capsys.readouterr().err.strip()
    assert error == (
        f"vsbench: error: {tmp_path / 'toy.json'}: field 'profile' is missing; "
        "is it a NAME.json of vsbench leaderboard publish?"
    )


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def rendered_dom(url: str, tmp_path) -> str:
    done = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=2000",
            "--dump-dom",
            url,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def table_cells(dom: str) -> list[list[str]]:
    from html.parser import HTMLParser

    class Cells(HTMLParser):
        def __init__(self):
            super().__init__()
            self.rows, self.in_body, self.in_cell = [], False, False

        def handle_starttag(self, tag, attrs):
            if tag == "tbody":
                self.in_body = True
            elif tag == "tr" and self.in_body:
                self.rows.append([])
            elif tag == "td" and self.in_body:
                self.in_cell = True
                self.rows[-1].append("")

        def handle_endtag(self, tag):
            self.in_body = self.in_body and tag != "tbody"
            self.in_cell = self.in_cell and tag != "td"

        def handle_data(self, data):
            if self.in_cell:
                self.rows[-1][-1] += data

    parser = Cells()
    parser.feed(dom)
    return parser.rows


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_html_table_renders_and_sorts_in_headless_chromium(board, tmp_path):
    page = tmp_path / "toy.html"
    page.write_text(to_html(board))
    rows = table_cells(rendered_dom(page.as_uri(), tmp_path))
    assert [r[0] for r in rows] == ["constant", "ours_net", "single_net", "broken_net"]
    assert rows[1][1] == "0.0061 ± 0.0006"
    by_rl = table_cells(rendered_dom(page.as_uri() + "#sort=rl", tmp_path))
    # The page's own script sorted by RL ascending; the failed row has no value and goes last.
    assert [r[0] for r in by_rl] == ["ours_net", "single_net", "constant", "broken_net"]
