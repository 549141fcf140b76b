"""Leaderboards rendered to Markdown, CSV, JSON, LaTeX (booktabs), HTML and PNG."""

from __future__ import annotations

import csv
import html
import io
import itertools
import json
import re
import unicodedata
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError
from vsbench.leaderboard import (
    FORMATS,  # noqa: F401 (the formats renderers exist for)
    bins,
    orderings,
)
from vsbench.leaderboard.table import ARROWS, Leaderboard, Row

if TYPE_CHECKING:
    from vsbench.servo.plots import ConvergenceDomain


def header_cells(board: Leaderboard) -> list[tuple[str, str, bool]]:
    """(metric key, title, is_paper_column) in display order."""
    cells = []
    for key in board.columns:
        cells.append((key, board.header(key), False))
        if board.has_paper(key):
            cells.append((key, f"{board.metrics[key].label} (paper)", True))
    return cells


def row_texts(board: Leaderboard, row: Row, plus_minus: str = "±") -> list[str]:
    texts = []
    for key, _, is_paper in header_cells(board):
        if is_paper:
            texts.append(board.number(key, row.paper.get(key)))
        else:
            texts.append(board.cell_text(row, key, plus_minus))
    return texts


def lead_columns(board: Leaderboard) -> list[str]:
    """The columns between a row's name and its metrics: its seed count where some row has
    several, its group where the board is ranked."""
    return [
        name for name, shown in (("seeds", board.most_seeds > 1), ("group", board.ranked)) if shown
    ]


def lead_texts(board: Leaderboard, row: Row) -> list[str]:
    texts = {"seeds": str(row.seeds), "group": row.group or "—"}
    return [texts[name] for name in lead_columns(board)]


def _short(commit: str) -> str:
    """A commit to 12 hex digits, keeping the mark of a tree with uncommitted edits."""
    return commit[:12] + ("-dirty" if commit.endswith("-dirty") else "")


def trainings(row: Row) -> list[dict[str, Any]]:
    """The provenance of each training a row's values come from that its board recorded (a
    board published before it kept each one has the first training's alone)."""
    return list(row.provenance.get("trainings") or [row.provenance])


def machine_name(hardware: dict[str, Any]) -> str:
    """A machine as a footer names it: "AMD EPYC (2 CPUs, no bf16)"."""
    parts = [f"{hardware.get('cpu_count', '?')} CPUs"]
    parts += [str(gpu) for gpu in hardware.get("gpus") or []]
    parts.append("bf16" if hardware.get("cpu_fast_bf16") else "no bf16")
    return f"{hardware.get('cpu') or 'unknown CPU'} ({', '.join(parts)})"


def machines_sentence(board: Leaderboard) -> str:
    """Which machines computed the board's runs (a run: one training seed of a row), and how
    many each."""
    counts: Counter[str] = Counter()
    unrecorded = 0
    for row in board.rows:
        recorded = [t for t in trainings(row) if t.get("hardware")]
        counts.update(machine_name(t["hardware"]) for t in recorded)
        unrecorded += row.seeds - len(recorded)
    if not counts:
        return ""
    named = [f"{name} for {n} run{'s' * (n != 1)}" for name, n in counts.most_common()]
    text = " Computed on " + (
        named[0] if len(named) == 1 else f"{', '.join(named[:-1])} and {named[-1]}"
    )
    if unrecorded:
        text += (
            f"; the machines of {unrecorded} other run{'s' * (unrecorded != 1)} are not recorded"
        )
    return text + "."


def footer(board: Leaderboard) -> str:
    """The line under a board: its profile, cells, versions and commits, the machines that
    computed it, what its intervals cover and how its rows were ranked."""
    commits = sorted({t.get("git_commit") or "unknown" for r in board.rows for t in trainings(r)})
    versions = sorted({str(r.provenance.get("versions", {}).get("vsbench")) for r in board.rows})
    source = f" Paper figures: {board.paper_source}." if board.paper_source else ""
    if board.most_seeds > 1:
        seeds = (
            " A row's value is the mean over its training seeds (the seeds column), its interval "
            "a two-level bootstrap over seeds and episodes (or test pairs)."
        )
    else:
        seeds = (
            " One training seed per row: the intervals cover the sampling of episodes or test "
            "pairs only, not the randomness of training."
        )
    ranking = "".join(f" {note}" for note in (board.rules_note, board.ranking_note) if note)
    return (
        f"Profile `{board.profile}`, {len(board.rows)} cell{'s' * (len(board.rows) != 1)}, "
        f"vsbench {', '.join(versions)}, "
        f"commit {', '.join(_short(c) for c in commits)}.{machines_sentence(board)}"
        f"{source}{seeds}{ranking}"
    )


def ordering_summary(board: Leaderboard) -> list[list[str]]:
    """Per metric with paper figures: its header, then how many of the pairs the paper orders
    the board reproduces, reverses and cannot resolve."""
    return [
        [board.header(metric), *(str(tally[v]) for v in orderings.VERDICTS)]
        for metric, tally in orderings.counts(board.orderings).items()
    ]


def ordering_details(board: Leaderboard) -> list[list[str]]:
    """The primary metric's pairs: the paper's order with its figures, the board's values of
    the same rows, the adjusted p-value and the verdict."""
    lines = []
    for ordering in board.orderings:
        if ordering.metric != board.primary_metric:
            continue
        sign = ">" if board.metrics[ordering.metric].direction == "up" else "<"
        paper = [board.number(ordering.metric, value) for value in ordering.paper]
        shown = [board.number(ordering.metric, value) for value in ordering.board]
        p = "by value" if ordering.by_value else "—"
        if ordering.adjusted_p is not None:
            p = f"{ordering.adjusted_p:.3f}"
        lines.append(
            [
                f"{ordering.better} {sign} {ordering.worse}",
                f"{paper[0]} {sign} {paper[1]}",
                f"{shown[0]} vs {shown[1]}",
                p,
                ordering.verdict,
            ]
        )
    return lines


ORDERING_HEADERS = ["paper's order", "paper", "board", "adjusted p", "verdict"]


def ordering_intro(board: Leaderboard) -> str:
    return (
        "Each pair of rows the paper puts in an order, against this board: reproduced where "
        "the board has the same order and the difference is significant, reversed where its "
        "order is the opposite and significant, not resolved otherwise (the board's two-level "
        "bootstrap, Holm-corrected over the pairs of the rows with paper figures, per metric, "
        f"α = {orderings.ALPHA:g}; a metric that does not vary, such as a size, by value)."
    )


def _markdown_orderings(board: Leaderboard) -> list[str]:
    if not board.orderings:
        return []
    lines = ["", "## The paper's orderings", "", ordering_intro(board), ""]
    lines += ["| metric | " + " | ".join(orderings.VERDICTS) + " |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(texts) + " |" for texts in ordering_summary(board)]
    details = ordering_details(board)
    if details:
        lines += ["", f"{board.header(board.primary_metric)}:", ""]
        lines += ["| " + " | ".join(ORDERING_HEADERS) + " |", "|---|---|---|---|---|"]
        lines += ["| " + " | ".join(texts) + " |" for texts in details]
    return lines


def _html_table(headers: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(t)}</td>" for t in texts) + "</tr>" for texts in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _html_orderings(board: Leaderboard) -> str:
    if not board.orderings:
        return ""
    parts = [
        "<h2>The paper's orderings</h2>",
        f"<p>{html.escape(ordering_intro(board))}</p>",
        _html_table(["metric", *orderings.VERDICTS], ordering_summary(board)),
    ]
    details = ordering_details(board)
    if details:
        parts.append(f"<p>{html.escape(board.header(board.primary_metric))}:</p>")
        parts.append(_html_table(ORDERING_HEADERS, details))
    return "\n".join(parts) + "\n"


def to_markdown(board: Leaderboard) -> str:
    headers = ["cell", *lead_columns(board), *(title for _, title, _ in header_cells(board))]
    lines = [f"# {board.name}", ""]
    if board.description:
        lines += [board.description.strip(), ""]
    lines += ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in board.rows:
        # The best group in bold, not only the best number: its rows are all the best.
        name = f"**{row.cell}**" if board.ranked and board.in_best_group(row) else row.cell
        texts = [name, *lead_texts(board, row), *row_texts(board, row)]
        lines.append("| " + " | ".join(texts) + " |")
    lines += ["", footer(board), ""]
    failed = [row for row in board.rows if row.status != "ok"]
    for row in failed:
        lines.append(f"- `{row.cell}` failed: {row.error}")
    if board.difficulty:
        lines += ["", *bins.markdown(board.difficulty)]
    lines += _markdown_orderings(board)
    return "\n".join(lines).rstrip() + "\n"


def to_csv(board: Leaderboard) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    header = ["cell", "status", *lead_columns(board)]
    for key in board.columns:
        header += [key, f"{key}_spread", f"{key}_n"]
        # Interval columns only where some row has one, so a board without stays as it was.
        if board.has_interval(key):
            header += [f"{key}_ci_low", f"{key}_ci_high"]
        if board.has_paper(key):
            header.append(f"{key}_paper")
    writer.writerow(header)
    for row in board.rows:
        line: list[object] = [row.cell, row.status, *lead_texts(board, row)]
        for key in board.columns:
            value = row.values.get(key)
            line += [value.value, value.spread, value.n] if value else ["", "", ""]
            if board.has_interval(key):
                line += [value.ci_low, value.ci_high] if value else ["", ""]
            if board.has_paper(key):
                line.append(row.paper.get(key))
        writer.writerow(["" if item is None else item for item in line])
    return out.getvalue()


def to_json(board: Leaderboard) -> str:
    data = {
        "name": board.name,
        "description": board.description,
        "profile": board.profile,
        "primary_metric": board.primary_metric,
        "paper_source": board.paper_source,
        "metrics": {key: metric.model_dump() for key, metric in board.metrics.items()},
        "columns": board.columns,
        "latex_columns": board.latex_columns,
        "latex_spread": board.latex_spread,
        "ranking_note": board.ranking_note,
        "rules_note": board.rules_note,
        "difficulty": board.difficulty,
        "orderings": [ordering.to_dict() for ordering in board.orderings],
        "rows": [
            {
                "cell": row.cell,
                "status": row.status,
                "error": row.error,
                "seeds": row.seeds,
                "seed_values": row.seed_values,
                "group": row.group,
                "metrics": {k: (v.model_dump() if v else None) for k, v in row.values.items()},
                "paper": row.paper,
                "provenance": row.provenance,
            }
            for row in board.rows
        ],
    }
    return json.dumps(data, indent=2, ensure_ascii=False, default=str) + "\n"


# What pdflatex reads as markup, written so that it prints as itself.
LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "_": r"\_",
    "%": r"\%",
    "&": r"\&",
    "#": r"\#",
    "$": r"\$",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    # The default OT1 font encoding prints these as other glyphs in text.
    "<": r"$<$",
    ">": r"$>$",
    "|": r"$|$",
}

# Sequences written as one piece of mathematics (``θu`` is the axis-angle vector).
LATEX_SEQUENCES = {"θu": r"$\theta u$"}

# Every non-ASCII character vsbench writes to LaTeX: anything else is an error at publish time
# (pdflatex stops at a Unicode character it has no definition for).
LATEX_UNICODE = {
    "±": r"$\pm$",
    "↓": r"$\downarrow$",
    "↑": r"$\uparrow$",
    "→": r"$\rightarrow$",
    "←": r"$\leftarrow$",
    "×": r"$\times$",
    "·": r"$\cdot$",
    "−": r"$-$",
    "≤": r"$\leq$",
    "≥": r"$\geq$",
    "≈": r"$\approx$",
    "‖": r"$\|$",
    "°": r"$^\circ$",
    "²": r"$^2$",
    "³": r"$^3$",
    "µ": r"$\mu$",  # MICRO SIGN
    "—": "---",
    "–": "--",
    "…": r"\ldots{}",
    "‘": "`",
    "’": "'",
    "“": "``",
    "”": "''",
    "\u00a0": "~",
    # Greek letters, as mathematics.
    "α": r"$\alpha$",
    "β": r"$\beta$",
    "γ": r"$\gamma$",
    "δ": r"$\delta$",
    "ε": r"$\varepsilon$",
    "ζ": r"$\zeta$",
    "η": r"$\eta$",
    "θ": r"$\theta$",
    "ι": r"$\iota$",
    "κ": r"$\kappa$",
    "λ": r"$\lambda$",
    "μ": r"$\mu$",
    "ν": r"$\nu$",
    "ξ": r"$\xi$",
    "π": r"$\pi$",
    "ρ": r"$\rho$",
    "σ": r"$\sigma$",
    "τ": r"$\tau$",
    "υ": r"$\upsilon$",
    "φ": r"$\phi$",
    "χ": r"$\chi$",
    "ψ": r"$\psi$",
    "ω": r"$\omega$",
    "Γ": r"$\Gamma$",
    "Δ": r"$\Delta$",
    "Θ": r"$\Theta$",
    "Λ": r"$\Lambda$",
    "Ξ": r"$\Xi$",
    "Π": r"$\Pi$",
    "Σ": r"$\Sigma$",
    "Υ": r"$\Upsilon$",
    "Φ": r"$\Phi$",
    "Ψ": r"$\Psi$",
    "Ω": r"$\Omega$",
}

# Accented Latin letters (an author's name in a paper source) as a letter and an accent.
LATEX_ACCENTS = {
    "\u0301": "'",
    "\u0300": "`",
    "\u0302": "^",
    "\u0308": '"',
    "\u0303": "~",
    "\u0327": "c",
    "\u030a": "r",
    "\u030c": "v",
}


def _accented(char: str) -> str | None:
    """``é`` as ``\\'{e}``; None where ``char`` is not an ASCII letter with one accent."""
    parts = unicodedata.normalize("NFD", char)
    if len(parts) == 2 and parts[0].isascii() and parts[0].isalpha() and parts[1] in LATEX_ACCENTS:
        return f"\\{LATEX_ACCENTS[parts[1]]}{{{parts[0]}}}"
    return None


def latex_text(text: str, where: str) -> str:
    """``text`` as LaTeX that pdflatex prints as it reads: markup characters escaped, the
    non-ASCII characters of ``LATEX_UNICODE`` as LaTeX; any other raises a UsageError naming
    the character and ``where`` the text came from."""
    out = []
    i = 0
    while i < len(text):
        sequence = next((s for s in LATEX_SEQUENCES if text.startswith(s, i)), None)
        if sequence is not None:
            out.append(LATEX_SEQUENCES[sequence])
            i += len(sequence)
            continue
        char = text[i]
        i += 1
        if char in LATEX_SPECIAL:
            out.append(LATEX_SPECIAL[char])
        elif char in "\n\t\r":
            out.append(" ")
        elif char.isascii() and char.isprintable():
            out.append(char)
        elif char in LATEX_UNICODE:
            out.append(LATEX_UNICODE[char])
        elif (accented := _accented(char)) is not None:
            out.append(accented)
        else:
            name = unicodedata.name(char, "unnamed")
            raise UsageError(
                f"{where}: character {char!r} (U+{ord(char):04X} {name}) has no LaTeX form; "
                "write it in ASCII or add it to LATEX_UNICODE in vsbench/leaderboard/render.py"
            )
    return "".join(out)


def _latex_number(text: str) -> str:
    """A formatted number with a typeset minus sign, or the no-value dash."""
    if text == "—":
        return "---"
    return latex_text(text, "a number").replace("-", "$-$")


def _latex_header(board: Leaderboard, key: str, stacked: bool = False) -> tuple[str, str]:
    """The two lines of a metric's column head: its short label (else its label), and its
    unit and direction, ``(m) $\\downarrow$``. Two short lines keep a column as narrow as its
    numbers; ``stacked``, a label of several words takes a line per word."""
    metric = board.metrics[key]
    field = "short" if metric.short else "label"
    where = f"leaderboard {board.name}, metrics.{key}"
    title = latex_text(getattr(metric, field), f"{where}.{field}")
    unit = f"({latex_text(metric.unit, f'{where}.unit')}) " if metric.unit else ""
    if stacked and " " in title:
        title = r"\shortstack{" + r"\\".join(title.split()) + "}"
    return title, unit + LATEX_UNICODE[ARROWS[metric.direction]]


def _latex_group_header(board: Leaderboard, keys: list[str], lead: int = 0) -> list[str]:
    """The header row of the groups over the metric columns, and its rules: one
    ``\\multicolumn`` and ``\\cmidrule(lr)`` per run of columns of one group. Empty where no
    column has a group. ``lead``: the columns between the cell names and the metrics."""
    if not any(board.metrics[key].group for key in keys):
        return []
    cells, rules = [""] * (1 + lead), []
    column = 2 + lead  # the first metric's column; the cell names are column 1
    for group, run in itertools.groupby(keys, key=lambda key: board.metrics[key].group):
        run_keys = list(run)
        width = len(run_keys)
        if group:
            where = f"leaderboard {board.name}, metrics.{run_keys[0]}.group"
            title = latex_text(group, where)
            cells.append(rf"\multicolumn{{{width}}}{{c}}{{{title}}}")
            rules.append(rf"\cmidrule(lr){{{column}-{column + width - 1}}}")
        else:
            cells += [""] * width
        column += width
    return [" & ".join(cells) + r" \\", "".join(rules)]


def _cell_lines(board: Leaderboard, row: Row, key: str) -> list[str]:
    """A LaTeX cell's text as it prints, line by line: ``value ± spread`` and, below it, the
    interval (on the same line where there is no spread)."""
    measured = row.values.get(key)
    if row.status != "ok":
        return ["failed"]
    if measured is None or measured.value is None:
        return ["—"]
    text = board.number(key, measured.value)
    if board.latex_spread and measured.spread is not None:
        text += f" ± {board.number(key, measured.spread)}"
    if not (board.latex_spread and measured.interval is not None):
        return [text]
    low, high = (board.number(key, bound) for bound in measured.interval)
    interval = f"[{low}, {high}]"
    # Below value ± spread, as the terminal's table puts it: all three on one line are too
    # wide for a column of a two-column paper once a board has a few such metrics.
    return [text, interval] if measured.spread is not None else [f"{text} {interval}"]


def _latex_line(text: str) -> str:
    """One printed line of a cell in LaTeX: numbers as ``_latex_number`` sets them, ``±`` in
    math, and brackets braced, so that no bracket reads as a command's optional argument."""
    parts = [_latex_number(part) for part in text.split(" ± ")]
    line = r" $\pm$ ".join(parts)
    return line.replace("[", "{[}").replace("]", "{]}")


def _latex_cell(board: Leaderboard, row: Row, key: str) -> str:
    lines = [_latex_line(line) for line in _cell_lines(board, row, key)]
    if len(lines) == 1:
        return lines[0]
    return rf"\begin{{tabular}}[t]{{@{{}}r@{{}}}}{lines[0]}\\{lines[1]}\end{{tabular}}"


WIDE_TABLE = 12
# About how many characters of table text (cell text, plus 1.5 a column for the spacing) fit
# across a column of a two-column paper, and across the page, in \footnotesize; a table
# estimated wider is set in \scriptsize. Measured: servo_recipe's board (57 characters in 5
# columns) ran 15 pt over the column in \footnotesize, and the switching board's (55.5
# characters in 5 columns, its cell names long and its groups two letters) 2 pt over.
COLUMN_CHARS = 54
PAGE_CHARS = 120
LATEX_LEAD_TITLES = {"seeds": "$n$"}


def _estimated_chars(widths: list[list[int]]) -> float:
    """Characters across a table, from each row's cells' printed widths (a cell's widest
    line), plus 1.5 a column for the spacing."""
    columns = max(len(row) for row in widths)
    widest = [max(row[i] for row in widths if i < len(row)) for i in range(columns)]
    return sum(widest) + 1.5 * columns


def to_latex(board: Leaderboard, columns: str = "paper") -> str:
    """A booktabs table: with ``columns="paper"`` the board's ``latex_columns`` in a ``table``
    that fits one column of a two-column paper; with ``"all"`` every column, in a ``table*``
    across both. Metrics with a ``group`` share a header over their ``short`` labels. Where
    the paper reports figures for the columns shown, its rows follow ours, below a rule."""
    keys = board.columns_for_latex(columns)
    # The seed count's column is one digit wide: a one-letter title, explained in the caption,
    # keeps the switching board's 3-seed table inside a column.
    lead = [LATEX_LEAD_TITLES.get(name, name.capitalize()) for name in lead_columns(board)]
    environment = "table*" if columns == "all" else "table"
    wide = len(keys) > WIDE_TABLE
    body, printed = [], []
    for row in board.rows:
        cells = [_latex_cell(board, row, key) for key in keys]
        name = latex_text(row.cell, "cell id")
        if board.ranked and board.in_best_group(row):
            name = rf"\textbf{{{name}}}"
        leading = [latex_text(text, "group") for text in lead_texts(board, row)]
        body.append([name, *leading, *cells])
        plain = [row.cell, *lead_texts(board, row)]
        printed.append(
            [len(text) for text in plain]
            + [max(map(len, _cell_lines(board, row, key))) for key in keys]
        )
    budget = PAGE_CHARS if columns == "all" else COLUMN_CHARS
    small = wide or (bool(printed) and _estimated_chars(printed) > budget)
    name = latex_text(board.name, "leaderboard name")
    paper_rows = [r for r in board.rows if any(r.paper.get(key) is not None for key in keys)]
    caption = f"{name}, measured with vsbench (profile {latex_text(board.profile, 'profile')})."
    if "seeds" in lead_columns(board):
        seeds = LATEX_LEAD_TITLES["seeds"]
        caption += rf" {seeds}: the row's training seeds, its values their mean."
    if paper_rows:
        source = latex_text(board.paper_source, f"leaderboard {board.name}, paper_source")
        caption += r" Under \emph{Paper}: the figures the paper reports" + (
            f", from {source}." if source else "."
        )
    lines = [
        f"% Generated by vsbench leaderboard publish or render ({board.name}.json); do not edit.",
        "% Needs \\usepackage{booktabs}.",
        rf"\begin{{{environment}}}[t]",
        r"\centering",
        rf"\caption{{{caption}}}",
        rf"\label{{tab:{board.name}}}",
        # More than WIDE_TABLE columns fit across a page only in the smaller type, with
        # their labels a word a line; fewer but longer cells in the smaller type alone.
        r"\scriptsize" if small else r"\footnotesize",
        r"\setlength{\tabcolsep}{3pt}",
        rf"\begin{{tabular}}{{l{'c' * len(lead)}{'r' * len(keys)}}}",
        r"\toprule",
        *_latex_group_header(board, keys, len(lead)),
        " & ".join(["Cell", *lead, *(_latex_header(board, key, wide)[0] for key in keys)]) + r" \\",
        " & ".join(["", *[""] * len(lead), *(_latex_header(board, key)[1] for key in keys)])
        + r" \\",
        r"\midrule",
    ]
    lines += [" & ".join(cells) + r" \\" for cells in body]
    if paper_rows:
        width = len(keys) + len(lead) + 1
        lines += [r"\midrule", rf"\multicolumn{{{width}}}{{l}}{{\emph{{Paper}}}} \\"]
        for row in paper_rows:
            cells = [_latex_number(board.number(key, row.paper.get(key))) for key in keys]
            blank = [""] * len(lead)
            lines.append(" & ".join([latex_text(row.cell, "cell id"), *blank, *cells]) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", rf"\end{{{environment}}}", ""]
    return "\n".join(lines)


def _bar_chart_svg(board: Leaderboard) -> str:
    key = board.primary_metric
    bars = [
        (row.cell, row.values[key].value)
        for row in board.rows
        if row.status == "ok" and row.values.get(key) and row.values[key].value is not None
    ]
    if not bars:
        return "<p>No finished cells to chart.</p>"
    top = max(value for _, value in bars) or 1.0
    width, bar_height, label_width = 640, 22, 190
    rows = []
    for i, (cell, value) in enumerate(bars):
        length = (width - label_width - 90) * value / top
        y = i * (bar_height + 6)
        rows.append(
            f'<text x="{label_width - 6}" y="{y + 16}" text-anchor="end">{html.escape(cell)}</text>'
            f'<rect x="{label_width}" y="{y}" width="{length:.1f}" height="{bar_height}" '
            f'fill="#4c72b0"><title>{html.escape(cell)}: {value:.6g}</title></rect>'
            f'<text x="{label_width + length + 6:.1f}" y="{y + 16}">'
            f"{board.number(key, value)}</text>"
        )
    height = len(bars) * (bar_height + 6)
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="12" role="img" '
        f'aria-label="{html.escape(board.header(key))} per cell">' + "".join(rows) + "</svg>"
    )


HTML_SCRIPT = """
function sortBy(th) {
  const table = th.closest('table'), body = table.tBodies[0];
  const index = Array.from(th.parentNode.children).indexOf(th);
  const ascending = th.dataset.order !== 'asc';
  th.parentNode.querySelectorAll('th').forEach(h => delete h.dataset.order);
  th.dataset.order = ascending ? 'asc' : 'desc';
  const key = row => {
    const cell = row.children[index], v = cell.dataset.value;
    return v === undefined || v === '' ? null : (isNaN(+v) ? v : +v);
  };
  const rows = Array.from(body.rows).sort((a, b) => {
    const x = key(a), y = key(b);
    if (x === null) return 1; if (y === null) return -1;
    return (x < y ? -1 : x > y ? 1 : 0) * (ascending ? 1 : -1);
  });
  rows.forEach(r => body.appendChild(r));
}
document.querySelectorAll('th').forEach(th => th.addEventListener('click', () => sortBy(th)));
const wanted = new URLSearchParams(location.hash.slice(1)).get('sort');
if (wanted) { const th = document.querySelector(`th[data-key="${wanted}"]`); if (th) sortBy(th); }
"""


def to_html(board: Leaderboard) -> str:
    heads = ['<th data-key="cell">cell</th>']
    heads += [f'<th data-key="{name}">{name}</th>' for name in lead_columns(board)]
    for key, title, is_paper in header_cells(board):
        data_key = f"{key}_paper" if is_paper else key
        heads.append(f'<th data-key="{data_key}">{html.escape(title)}</th>')
    body = []
    for row in board.rows:
        name = html.escape(row.cell)
        if board.ranked and board.in_best_group(row):
            name = f"<strong>{name}</strong>"
        cells = [f'<td data-value="{html.escape(row.cell)}">{name}</td>']
        cells += [
            f'<td data-value="{html.escape(text)}">{html.escape(text)}</td>'
            for text in lead_texts(board, row)
        ]
        texts = row_texts(board, row)
        for (key, _, is_paper), text in zip(header_cells(board), texts, strict=True):
            measured = row.values.get(key)
            raw = row.paper.get(key) if is_paper else (measured.value if measured else None)
            value = "" if raw is None or row.status != "ok" and not is_paper else repr(raw)
            cells.append(f'<td data-value="{value}">{html.escape(text)}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{html.escape(board.name)} leaderboard</title>
<style>
body {{ font-family: sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
th, td {{ padding: 0.3em 0.8em; border-bottom: 1px solid #ddd; text-align: right; }}
th:first-child, td:first-child {{ text-align: left; }}
th {{ cursor: pointer; background: #f4f4f4; }}
th[data-order="asc"]::after {{ content: " ▲"; }}
th[data-order="desc"]::after {{ content: " ▼"; }}
</style></head>
<body>
<h1>{html.escape(board.name)}</h1>
<p>{html.escape(board.description)}</p>
<table id="leaderboard"><thead><tr>{"".join(heads)}</tr></thead>
<tbody>
{chr(10).join(body)}
</tbody></table>
<h2>{html.escape(board.header(board.primary_metric))}</h2>
{_bar_chart_svg(board)}
<p>{html.escape(footer(board))}</p>
{_html_orderings(board)}<script>{HTML_SCRIPT}</script>
</body></html>
"""


def to_png(board: Leaderboard, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = board.primary_metric
    rows = [r for r in board.rows if r.status == "ok" and r.values.get(key)]
    values = [r.values[key].value or 0.0 for r in rows]
    # Error bars: the confidence interval where there is one, else the spread (± std).
    below, above = [], []
    for row, value in zip(rows, values, strict=True):
        measured = row.values[key]
        if measured.interval is not None:
            below.append(max(value - measured.interval[0], 0.0))
            above.append(max(measured.interval[1] - value, 0.0))
        else:
            below.append(measured.spread or 0.0)
            above.append(measured.spread or 0.0)
    figure, axes = plt.subplots(figsize=(max(6.0, 0.7 * len(rows) + 2), 4.0))
    positions = range(len(rows))
    axes.bar(positions, values, yerr=[below, above], color="#4c72b0", label="vsbench", capsize=3)
    paper = [(i, r.paper.get(key)) for i, r in enumerate(rows) if r.paper.get(key) is not None]
    if paper:
        axes.scatter(*zip(*paper, strict=True), color="#dd8452", zorder=3, label="paper")
        axes.legend()
    axes.set_xticks(list(positions), [r.cell for r in rows], rotation=35, ha="right")
    axes.set_ylabel(board.header(key))
    axes.set_title(f"{board.name} ({board.profile})")
    figure.tight_layout()
    figure.savefig(path, dpi=120, format="png")
    plt.close(figure)


def convergence_runs(board: Leaderboard) -> dict[str, dict[str, dict]]:
    """Scenario -> cell -> the start errors and convergence of its episodes, as servo cells
    store them in their result's provenance (``episodes``); finished rows only, in the
    board's row order. Rows of other tasks, and servo results stored before cells kept them,
    have none."""
    found: dict[str, dict[str, dict]] = {}
    for row in board.rows:
        stored = (row.provenance.get("weights") or {}).get("episodes")
        if row.status != "ok" or not isinstance(stored, dict):
            continue
        for scenario, columns in stored.items():
            found.setdefault(str(scenario), {})[row.cell] = columns
    return found


def convergence_file(board: Leaderboard, scenario: str) -> str:
    """``NAME-convergence-SCENARIO.png``; a scenario name from a published JSON cannot put
    the file anywhere but beside the board."""
    return f"{board.name}-convergence-{re.sub(r'[^A-Za-z0-9_.-]', '_', scenario)}.png"


def difficulty_file(board: Leaderboard, scenario: str) -> str:
    """``NAME-difficulty-SCENARIO.png``, the performance profile of the scenario's bins."""
    return f"{board.name}-difficulty-{re.sub(r'[^A-Za-z0-9_.-]', '_', scenario)}.png"


def convergence_domains(board: Leaderboard) -> dict[str, ConvergenceDomain]:
    """Scenario -> the binned convergence domain of every finished servo row; a one-line
    UsageError naming the row and scenario whose stored episodes are malformed."""
    from vsbench.servo.plots import convergence_domain, domain_samples

    domains: dict[str, ConvergenceDomain] = {}
    for scenario, rows in convergence_runs(board).items():
        for cell, columns in rows.items():
            try:
                if not isinstance(columns, dict):
                    raise TypeError("not a mapping of start_pe, start_re and converged")
                domain_samples(columns)
            except (KeyError, TypeError, ValueError) as exc:
                raise UsageError(
                    f"row {cell}: the stored episodes of scenario {scenario} cannot be drawn "
                    f"({type(exc).__name__}: {exc})"
                ) from None
        try:
            domains[scenario] = convergence_domain(rows)
        except ValueError as exc:  # no finite start error in any row
            raise UsageError(
                f"scenario {scenario}: no convergence domain to draw ({exc})"
            ) from None
    return domains


TEXT_RENDERERS: dict[str, Callable[[Leaderboard], str]] = {
    "md": to_markdown,
    "csv": to_csv,
    "json": to_json,
    "tex": to_latex,
    "html": to_html,
}


def publish(
    board: Leaderboard, out: Path, formats: list[str], latex_columns: str = "paper"
) -> list[Path]:
    """Write ``out/<name>.<format>`` for each format; each file is replaced atomically.
    ``png`` also writes ``out/<name>-convergence-<scenario>.png`` per scenario that servo rows
    stored episodes for: every such row's converged share by start error; and
    ``out/<name>-difficulty-<scenario>.png``, the converged share per difficulty bin with its
    interval (``vsbench.leaderboard.bins``), where the rows kept their final errors.

    Every text is rendered before the first file is written, so a board that cannot be
    rendered (a character LaTeX has no form for, say) replaces none of the published files.
    ``latex_columns`` picks the LaTeX table's columns: ``paper`` or ``all``."""
    from vsbench.atomic import atomic_write, write_text_atomic
    from vsbench.servo.plots import draw_convergence_domain

    texts = {}
    domains: dict[str, ConvergenceDomain] = {}
    for fmt in formats:
        if fmt == "tex":
            texts[fmt] = to_latex(board, latex_columns)
        elif fmt == "png":
            domains = convergence_domains(board)  # malformed episodes: before any file
        else:
            texts[fmt] = TEXT_RENDERERS[fmt](board)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        target = out / f"{board.name}.{fmt}"
        if fmt == "png":
            atomic_write(target, lambda temp: to_png(board, temp))
            written.append(target)
            title = f"{board.name} ({board.profile})"
            for scenario, domain in domains.items():
                figure = out / convergence_file(board, scenario)
                written.append(draw_convergence_domain(domain, figure, scenario, title))
            for scenario in board.difficulty:
                figure = out / difficulty_file(board, scenario)
                atomic_write(
                    figure,
                    lambda temp, s=scenario, t=title: bins.draw(board.difficulty, s, temp, t),
                )
                written.append(figure)
        else:
            write_text_atomic(target, texts[fmt])
            written.append(target)
    return written
