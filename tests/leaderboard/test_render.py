import csv
import io
import json
import shutil
import subprocess

import pytest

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
    for needle in [r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}{lrrr}"]:
        assert needle in text
    assert r"ours\_net & 0.0061 $\pm$ 0.0006 & 0.0007 & 70.0 \\" in text
    assert r"RL $\downarrow$" in text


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
