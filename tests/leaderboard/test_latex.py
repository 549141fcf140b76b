"""The LaTeX tables compile with pdflatex in a two-column paper and fit their column.

Every suite's table is rendered from its spec with synthetic results for every cell (so a new
suite is checked without a line here), with the columns a paper shows (``table``, one column)
and with all of them (``table*``, across both); every published ``leaderboards/*.tex`` is
compiled as it is. A LaTeX error fails, and so does an ``Overfull \\hbox``: a table wider
than its column.

The document has the page of an IEEE conference paper (two columns of 21pc, 1pc apart, 10pt
type). It is ``article`` with those sizes rather than ``IEEEtran``, which Debian ships in
texlive-publishers, not in the two packages the CI installs.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from vsbench.errors import UsageError
from vsbench.leaderboard import table
from vsbench.leaderboard.publish import load_published
from vsbench.leaderboard.render import LATEX_UNICODE, latex_text, publish, to_latex
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.runner import suite_files
from vsbench.suites.spec import SuiteSpec, load_spec

PDFLATEX = shutil.which("pdflatex")
needs_pdflatex = pytest.mark.skipif(
    PDFLATEX is None,
    reason="needs pdflatex: Debian's texlive-latex-base and texlive-latex-recommended "
    "(installed by .ci/run)",
)
PUBLISHED = Path(__file__).resolve().parents[2] / "leaderboards"
SUITES = sorted(suite_files())
# How much wider than its column a table may be: less than a digit of footnote-size type.
TOLERANCE_PT = 1.0
OVERFULL = re.compile(r"^Overfull \\hbox \((\d+(?:\.\d+)?)pt too wide\)(.*)$", re.M)

DOCUMENT = r"""\documentclass[twocolumn]{article}
\usepackage[letterpaper,textwidth=43pc,columnsep=1pc,textheight=58pc]{geometry}
\usepackage{booktabs}
\begin{document}
Some text of the paper.
\input{board}
\end{document}
"""

# A metric's value where the paper states no figure for it, in its displayed scale: one
# integer digit, as errors and losses have (8.889, 8.888889).
TYPICAL = 8.888888


def synthetic_value(spec: SuiteSpec, key: str) -> float:
    """The largest figure the paper states for metric ``key``, else ``TYPICAL``."""
    figures = [abs(row[key]) for row in spec.paper.values() if key in row]
    return max(figures) if figures else TYPICAL / spec.metrics[key].scale


def synthetic_board(name: str) -> table.Leaderboard:
    """The board of suite ``name`` with a result for every cell: each metric at its
    ``synthetic_value`` with a spread, the first cell without values, the last one failed."""
    spec = load_spec(suite_files()[name][0])
    cells = spec.all_cells()
    results = []
    for i, cell in enumerate(cells):
        metrics = {
            key: MetricValue(
                value=synthetic_value(spec, key), spread=synthetic_value(spec, key) / 10, n=20
            )
            for key in spec.columns
        }
        failed = i == len(cells) - 1 and len(cells) > 1
        results.append(
            CellResult(
                suite=spec.name,
                suite_version=spec.version,
                cell=cell.id,
                profile="quick",
                status="failed" if failed else "ok",
                error="RuntimeError: synthetic" if failed else None,
                metrics={} if i == 0 or failed else metrics,
                git_commit="0123456789abcdef",
                versions={"vsbench": "0.1.0"},
            )
        )
    return table.build(spec, "quick", results)


def pdflatex(tex: str, folder: Path) -> str:
    """Compile ``tex`` in the two-column document; the log. Fails on any LaTeX error."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "board.tex").write_text(tex, encoding="utf-8")
    (folder / "paper.tex").write_text(DOCUMENT)
    done = subprocess.run(
        [PDFLATEX, "-interaction=nonstopmode", "-halt-on-error", "paper.tex"],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (folder / "paper.log").read_text(encoding="utf-8", errors="replace")
    errors = [line for line in log.splitlines() if line.startswith("!")]
    assert done.returncode == 0 and not errors, "\n".join(errors) or done.stdout[-2000:]
    assert (folder / "paper.pdf").is_file()
    return log


def assert_fits(log: str) -> None:
    too_wide = [m.group(0) for m in OVERFULL.finditer(log) if float(m.group(1)) > TOLERANCE_PT]
    assert not too_wide, "\n".join(too_wide)


@needs_pdflatex
def test_the_document_reports_a_table_wider_than_its_column(tmp_path):
    """The check can fail: a table of nine wide columns overflows one column of the page."""
    row = " & ".join(["123.456789 $\\pm$ 12.345678"] * 9)
    tex = f"\\begin{{table}}\\begin{{tabular}}{{{'r' * 9}}}{row}\\end{{tabular}}\\end{{table}}"
    with pytest.raises(AssertionError, match="Overfull"):
        assert_fits(pdflatex(tex, tmp_path))


@needs_pdflatex
@pytest.mark.parametrize("columns", ["paper", "all"])
def test_a_table_of_intervals_is_set_smaller_and_still_fits(columns, tmp_path):
    """Value ± spread over its interval in every metric of servo_recipe's board: at
    \\footnotesize it overflowed a column by 15 pt; the estimate picks \\scriptsize. The
    plain board (56 characters) is set smaller in a column too, as the switching board of 55.5
    characters overflowed it by 2 pt, and across the page it stays in \\footnotesize."""
    board = synthetic_board("servo_recipe")
    plain = to_latex(board, columns)
    for row in board.rows:
        for key, value in row.values.items():
            if value is not None:
                bounds = {"ci_low": 0.9 * value.value, "ci_high": 1.1 * value.value}
                row.values[key] = value.model_copy(update=bounds)
    tex = to_latex(board, columns)
    assert ("\\scriptsize" in plain) == (columns == "paper")
    assert_fits(pdflatex(plain, tmp_path))
    assert "\\begin{tabular}[t]{@{}r@{}}" in tex
    # Across the page (table*) the same cells still fit in \\footnotesize.
    assert ("\\scriptsize" in tex) == (columns == "paper")
    assert_fits(pdflatex(tex, tmp_path))


@needs_pdflatex
@pytest.mark.parametrize("columns", ["paper", "all"])
@pytest.mark.parametrize("name", SUITES)
def test_every_suite_table_compiles_and_fits(name, columns, tmp_path):
    tex = to_latex(synthetic_board(name), columns)
    assert tex.isascii()
    assert_fits(pdflatex(tex, tmp_path))


@needs_pdflatex
@pytest.mark.parametrize("path", sorted(PUBLISHED.glob("*.tex")), ids=lambda p: p.name)
def test_every_published_table_compiles_and_fits(path, tmp_path):
    assert_fits(pdflatex(path.read_text(encoding="utf-8"), tmp_path))


@pytest.mark.parametrize("path", sorted(PUBLISHED.glob("*.tex")), ids=lambda p: p.name)
def test_published_tables_are_rendered_from_their_json(path):
    """Each published table is what ``vsbench leaderboard render NAME.json`` writes now."""
    board, _ = load_published(path.with_suffix(".json"))
    assert path.read_text(encoding="utf-8") == to_latex(board)
    assert path.read_text(encoding="utf-8").isascii()


def test_grouped_columns_share_a_header_over_their_short_labels():
    tex = to_latex(synthetic_board("switching"))
    assert r" &  & \multicolumn{2}{c}{proximal} & \multicolumn{2}{c}{distal} \\" in tex
    assert r"\cmidrule(lr){3-4}\cmidrule(lr){5-6}" in tex
    assert "\nCell & size & PE & RE & PE & RE \\\\\n" in tex
    assert (
        r" & (MiB) $\downarrow$ & (m) $\downarrow$ & (rad) $\downarrow$ & (m) $\downarrow$" in tex
    )
    assert r"\multicolumn{6}{l}{\emph{Paper}} \\" in tex
    assert r"\begin{table}[t]" in tex
    wide = to_latex(synthetic_board("switching"), "all")
    assert r"\begin{table*}[t]" in wide and r"\multicolumn{5}{c}{proximal}" in wide


@needs_pdflatex
def test_every_mapped_character_compiles(tmp_path):
    """What ``LATEX_UNICODE`` and the escapes write is LaTeX pdflatex typesets, every glyph."""
    text = " ".join([*LATEX_UNICODE, "θu", "é à ô ü ñ ç å č", *"\\_%&#${}~^<>|"])
    log = pdflatex(r"\tracinglostchars=2 " + latex_text(text, "test") + "\n", tmp_path)
    assert "Missing character" not in log


def test_non_ascii_text_is_mapped_or_named():
    assert latex_text("median θu error", "x") == r"median $\theta u$ error"
    assert latex_text("LSD→SSD, 5 µm², 50% of a_b", "x") == (
        r"LSD$\rightarrow$SSD, 5 $\mu$m$^2$, 50\% of a\_b"
    )
    assert latex_text("Müller", "x") == r"M\"{u}ller"
    with pytest.raises(UsageError) as error:
        latex_text("a ☃ b", "leaderboard toy, metrics.rl.label")
    assert str(error.value).startswith(
        "leaderboard toy, metrics.rl.label: character '☃' (U+2603 SNOWMAN) has no LaTeX form"
    )


def test_a_character_latex_lacks_fails_before_any_file_is_written(tmp_path):
    board = synthetic_board("cnn_design")
    board.metrics["rl"] = board.metrics["rl"].model_copy(update={"unit": "☃"})
    with pytest.raises(UsageError, match=r"metrics\.rl\.unit: character '☃'"):
        publish(board, tmp_path / "out", ["md", "tex"])
    assert not (tmp_path / "out").exists()


def spec_with(**fields: object) -> dict:
    spec = {
        "name": "toy",
        "primary_metric": "a",
        "datasets": {"train": {}},
        "cells": [{"id": "constant", "task": "constant", "val": None, "test": None}],
        "metrics": {
            "a": {"label": "A", "group": "near"},
            "b": {"label": "B"},
            "c": {"label": "C", "group": "near"},
        },
        "columns": ["a", "b", "c"],
    }
    spec.update(fields)
    return spec


def test_a_group_stands_side_by_side_and_latex_columns_are_columns(tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text(json.dumps(spec_with()))
    with pytest.raises(UsageError) as error:
        load_spec(path)
    assert str(error.value) == (
        f"{path}: field (top level): columns: the columns of group 'near' are not side by side "
        "(at 'c')"
    )
    path.write_text(json.dumps(spec_with(columns=["a", "c", "b"], latex_columns=["a", "d"])))
    with pytest.raises(UsageError, match=r"latex_columns: 'd' is not one of columns:"):
        load_spec(path)
    path.write_text(json.dumps(spec_with(columns=["a", "c", "b"], latex_columns=["b", "a"])))
    assert load_spec(path).latex_columns == ["b", "a"]


def test_a_board_takes_the_registered_suites_layout_of_the_same_version():
    from vsbench.leaderboard.publish import current_presentation
    from vsbench.suites.runner import suite_files

    registered = load_spec(suite_files()["cnn_design"][0])
    ran = registered.model_copy(update={"latex_columns": ["rl"]})
    assert current_presentation(ran).latex_columns == registered.latex_columns != ["rl"]
    # Results of another version keep their own layout.
    older = ran.model_copy(update={"version": registered.version + 1})
    assert current_presentation(older).latex_columns == ["rl"]
