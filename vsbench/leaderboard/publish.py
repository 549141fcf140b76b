"""Load a suite's stored results and turn them into a leaderboard."""

from __future__ import annotations

import json
from pathlib import Path

from vsbench.errors import UsageError
from vsbench.leaderboard import table
from vsbench.suites import cache
from vsbench.suites.results import load_results
from vsbench.suites.spec import SuiteSpec, group_problem, load_spec


def results_folder(name: str, profile: str, results: Path | None = None) -> Path:
    """Where suite ``name`` keeps its results under ``profile``: ``ROOT/<suite>/<profile>`` of
    the results root ``results`` (what ``suite run --results`` took; default: the vsbench
    home's), or ``results`` itself where it is already such a folder."""
    if results is not None and (results / "suite.json").is_file():
        return results
    root = results if results is not None else cache.home() / "results"
    return root / name / profile


def load_board(name: str, profile: str = "quick", results: Path | None = None) -> table.Leaderboard:
    """The leaderboard of suite ``name`` from its results folder (spec and cell results)."""
    folder = results_folder(name, profile, results)
    spec_file = folder / "suite.json"
    if not spec_file.exists():
        raise UsageError(
            f"no results of suite '{name}' (profile {profile}) in {folder}; "
            f"run it first: vsbench suite run {name} --profile {profile}"
            + ("" if results is None else f" --results {results}")
        )
    spec = SuiteSpec.model_validate(json.loads(spec_file.read_text()))
    if spec.name != name:
        raise UsageError(f"{folder} holds results of suite '{spec.name}', not '{name}'")
    spec = current_presentation(spec)
    results_list = [r for r in load_results(folder) if r.suite == name]
    profiles = {r.profile for r in results_list}
    shown = profiles.pop() if len(profiles) == 1 else profile
    return table.build(spec, shown, results_list)


# What a published NAME.json must hold to be rendered again.
PUBLISHED_FIELDS = ("name", "profile", "primary_metric", "metrics", "columns", "rows")
# Presentation fields of the suite spec that a NAME.json published before they existed lacks.
PRESENTATION_FIELDS = ("latex_columns", "latex_spread")
METRIC_PRESENTATION_FIELDS = ("group", "short")


def current_presentation(spec: SuiteSpec) -> SuiteSpec:
    """The spec a suite ran with, laid out as the registered suite of its name and version
    lays it out now (``PRESENTATION_FIELDS``: which columns the LaTeX table shows, ...). How
    a board is laid out may change after a run without a rerun; what it measured may not, so a
    registered spec of another version changes nothing."""
    from vsbench.suites.runner import suite_files

    known = suite_files().get(spec.name)
    if known is None:
        return spec
    current = load_spec(known[0])
    if current.version != spec.version or not set(current.latex_columns) <= set(spec.columns):
        return spec
    return spec.model_copy(update={key: getattr(current, key) for key in PRESENTATION_FIELDS})


def load_published(path: Path) -> tuple[table.Leaderboard, list[str]]:
    """The board a published ``NAME.json`` holds, exactly as it was rendered, and notes on what
    it lacked. Every number, label, format and provenance comes from the file; only the
    presentation fields it predates (``PRESENTATION_FIELDS``, ``METRIC_PRESENTATION_FIELDS``)
    come from the registered suite spec of the same name, or keep their defaults."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"no published leaderboard {path}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise UsageError(f"{path}: a published leaderboard is a JSON object")
    missing = [key for key in PUBLISHED_FIELDS if key not in data]
    if missing:
        raise UsageError(
            f"{path}: field {missing[0]!r} is missing; is it a NAME.json of "
            "vsbench leaderboard publish?"
        )
    if not isinstance(data["name"], str) or Path(data["name"]).name != data["name"]:
        raise UsageError(f"{path}: field 'name': {data['name']!r} is not a leaderboard name")
    notes = _fill_presentation(path, data)
    try:
        board = table.from_json(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"{path}: not a leaderboard vsbench can render: {exc}") from None
    for key in board.columns:
        if key not in board.metrics:
            raise UsageError(f"{path}: columns: {key!r} is not one of its metrics")
    for key in board.latex_columns:
        if key not in board.columns:
            raise UsageError(f"{path}: latex_columns: {key!r} is not one of its columns")
    problem = group_problem(board.columns, board.metrics) or group_problem(
        board.latex_columns, board.metrics
    )
    if problem:
        raise UsageError(f"{path}: {problem}")
    return board, notes


def _fill_presentation(path: Path, data: dict) -> list[str]:
    """Put into ``data`` the presentation fields it lacks, from the registered suite spec of
    its name; the notes say which came from where."""
    from vsbench.suites.runner import suite_files

    lacking = [key for key in PRESENTATION_FIELDS if key not in data]
    lacking_metric = sorted(
        {
            field
            for metric in data["metrics"].values()
            for field in METRIC_PRESENTATION_FIELDS
            if isinstance(metric, dict) and field not in metric
        }
    )
    if not lacking and not lacking_metric:
        return []
    fields = ", ".join([*lacking, *(f"metrics.*.{field}" for field in lacking_metric)])
    known = suite_files()
    if data["name"] not in known:
        return [f"{path} has no {fields}: defaults (no registered suite {data['name']!r})"]
    spec_file = known[data["name"]][0]
    spec = load_spec(spec_file)
    for key in lacking:
        data[key] = getattr(spec, key)
    absent = [key for key in data.get("latex_columns") or [] if key not in data["columns"]]
    if absent:
        raise UsageError(f"{spec_file}: latex_columns: {absent[0]!r} is not a column of {path}")
    for key, metric in data["metrics"].items():
        if key in spec.metrics and isinstance(metric, dict):
            for field in METRIC_PRESENTATION_FIELDS:
                metric.setdefault(field, getattr(spec.metrics[key], field))
    return [f"{path} has no {fields}: taken from the suite spec {spec_file.name}"]


def column_runs(board: table.Leaderboard) -> list[tuple[str | None, list[str]]]:
    """The board's columns in runs of one group (a scenario's) each, with the columns of no
    group leading the first run; one run without a title where there are fewer than two
    groups."""
    from itertools import groupby

    ungrouped = [key for key in board.columns if not board.metrics[key].group]
    grouped = [key for key in board.columns if board.metrics[key].group]
    runs: list[tuple[str | None, list[str]]] = [
        (group, list(keys))
        for group, keys in groupby(grouped, key=lambda key: board.metrics[key].group)
    ]
    if len(runs) < 2:
        return [(None, list(board.columns))]
    runs[0] = (runs[0][0], ungrouped + runs[0][1])
    return runs


def _title(board: table.Leaderboard, key: str, in_group: bool) -> str:
    """A column's title; inside a scenario's table its short label, the scenario being the
    table's title."""
    metric = board.metrics[key]
    if not (in_group and metric.group and metric.short):
        return board.header(key)
    unit = f" ({metric.unit})" if metric.unit else ""
    return f"{metric.short}{unit} {table.ARROWS[metric.direction]}"


def terminal_table(
    board: table.Leaderboard, width: int = 140, values_only: bool = False
):  # -> rich.console.Group
    """The whole board for a terminal ``width`` characters wide: one table per scenario, and
    a scenario's columns over as many tables as it takes for none to be cut or squeezed;
    each value with its spread, its interval on a line of its own under it (``values_only``:
    each metric's value alone, without the paper's columns)."""
    from rich.console import Group
    from rich.table import Table

    from vsbench.leaderboard.render import header_cells, lead_columns, lead_texts

    runs = column_runs(board)
    lead = lead_columns(board)
    lead_rows = [lead_texts(board, row) for row in board.rows]
    # Each column costs its widest line, a space either side and a border.
    lead_width = 1 + 3 + max([len("cell"), *(len(row.cell) for row in board.rows)])
    for i, name in enumerate(lead):
        lead_width += 3 + max([len(name), *(len(texts[i]) for texts in lead_rows)])
    tables = []
    for group, keys in runs:
        columns: list[Column] = []
        for key, title, is_paper in header_cells(board):
            if key not in keys:
                continue
            if is_paper:
                if values_only:
                    continue
                texts = [board.number(key, row.paper.get(key)) for row in board.rows]
            else:
                title = _title(board, key, group is not None)
                texts = [
                    _value_text(board, row, key)
                    if values_only
                    else board.cell_text(row, key).replace(" [", "\n[")
                    for row in board.rows
                ]
            columns.append((title, is_paper, texts))
        chunks = _packed(columns, width - lead_width)
        for part, chunk in enumerate(chunks, 1):
            widths = _fitted_widths(chunk, width - lead_width)
            title = f"{board.name} (profile {board.profile})" + (f": {group}" if group else "")
            if len(chunks) > 1:
                title += f" ({part}/{len(chunks)})"
            out = Table(title=title, title_justify="left")
            out.add_column("cell", no_wrap=True)
            for name in lead:
                out.add_column(name, justify="center")
            for (header, is_paper, _), column_width in zip(chunk, widths, strict=True):
                out.add_column(
                    header,
                    justify="right",
                    style="dim" if is_paper else None,
                    width=column_width,
                )
            for i, row in enumerate(board.rows):
                texts = [column[2][i] for column in chunk]
                out.add_row(row.cell, *lead_rows[i], *texts, style=_row_style(board, row))
            tables.append(out)
    return Group(*tables)


# A terminal table's metric column: its title, whether it holds the paper's figures, and its
# text in each row.
Column = tuple[str, bool, list[str]]


def _packed(columns: list[Column], room: int) -> list[list[Column]]:
    """``columns`` in order, as many to a table as fit in ``room`` characters at their least
    widths (each column costs 3 more: a space either side and a border); at least one."""
    chunks: list[list[Column]] = [[]]
    used = 0
    for column in columns:
        need = 3 + _least_width(column)
        if chunks[-1] and used + need > room:
            chunks.append([])
            used = 0
        chunks[-1].append(column)
        used += need
    return chunks


def _least_width(column: Column) -> int:
    """The narrowest a column can be with no value wrapped and no word of its title cut."""
    title, _, texts = column
    lines = [line for text in texts for line in text.splitlines()]
    return max([len(word) for word in title.split()] + [len(line) for line in lines])


def _fitted_widths(chunk: list[Column], room: int) -> list[int]:
    """Each column's width in ``room`` characters (borders and padding included): its least
    width, and what is left over shared a character at a time among the titles that wrap.
    Rich left to itself shrinks values too when a table is wider than the console."""
    widths = [_least_width(column) for column in chunk]
    left = room - sum(3 + w for w in widths)
    while left > 0:
        short = [i for i, (title, _, _) in enumerate(chunk) if widths[i] < len(title)]
        for i in short[:left]:
            widths[i] += 1
        left -= len(short[:left])
        if not short:
            break
    return widths


def summary_tables(board: table.Leaderboard, width: int = 140):  # -> rich.console.Group
    """What the end of a suite run prints: ``terminal_table`` with each metric's value alone
    (no spread, interval or paper column)."""
    return terminal_table(board, width, values_only=True)


def _row_style(board: table.Leaderboard, row: table.Row) -> str | None:
    """Bold for the best row (the best group on a ranked board), red for a failed one."""
    best = board.best_row(board.primary_metric)
    top = board.in_best_group(row) if board.ranked else row.cell == best
    return "bold" if top else ("red" if row.status != "ok" else None)


def _value_text(board: table.Leaderboard, row: table.Row, key: str) -> str:
    if row.status != "ok":
        return "failed"
    measured = row.values.get(key)
    return board.number(key, measured.value if measured is not None else None)
