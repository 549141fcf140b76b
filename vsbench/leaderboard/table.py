"""A leaderboard as data: rows of cell results under the columns a suite spec names."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vsbench.errors import UsageError
from vsbench.leaderboard.orderings import Ordering, paper_orderings
from vsbench.suites.results import CellResult, MetricValue
from vsbench.suites.spec import MetricSpec, SuiteSpec

ARROWS = {"down": "↓", "up": "↑"}


@dataclass
class Row:
    cell: str
    status: str
    values: dict[str, MetricValue | None]
    paper: dict[str, float | None]
    error: str | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    # The finished trainings the row's values come from, and each one's value per column
    # (seed order; empty for a one-seed row, whose values are its seed's).
    seeds: int = 1
    seed_values: dict[str, list[float | None]] = field(default_factory=dict)
    # Its letters in the board's ranking: rows that share a letter do not differ
    # significantly (``vsbench.leaderboard.seeds.ranking``); empty where it is not ranked.
    group: str = ""


@dataclass
class Leaderboard:
    name: str
    description: str
    profile: str
    primary_metric: str
    columns: list[str]
    metrics: dict[str, MetricSpec]
    rows: list[Row]
    paper_source: str = ""
    # The columns of the LaTeX table a paper shows (empty: ``columns``), and whether its cells
    # show the spread: presentation only, from the suite spec.
    latex_columns: list[str] = field(default_factory=list)
    latex_spread: bool = True
    # How the rows' groups were found (one sentence; empty: no ranking).
    ranking_note: str = ""
    # What the success rules of its converged columns count (one sentence; empty: none).
    rules_note: str = ""
    # Scenario -> axis -> the rows' difficulty bins (``vsbench.leaderboard.bins``).
    difficulty: dict[str, Any] = field(default_factory=dict)
    # The pairs of rows the paper orders, with the board's verdict on each
    # (``vsbench.leaderboard.orderings``).
    orderings: list[Ordering] = field(default_factory=list)

    @property
    def ranked(self) -> bool:
        """Whether the board has a group column."""
        return any(row.group for row in self.rows)

    @property
    def most_seeds(self) -> int:
        return max((row.seeds for row in self.rows), default=1)

    def in_best_group(self, row: Row) -> bool:
        return "a" in row.group

    def columns_for_latex(self, which: str) -> list[str]:
        """``paper``: the columns a paper shows; ``all``: every column of the board but the
        success rules' shares, for which a page has no room."""
        from vsbench.leaderboard.success import is_rule_column

        if which == "all":
            return [key for key in self.columns if not is_rule_column(key)]
        if which == "paper":
            return list(self.latex_columns or self.columns)
        raise UsageError(f"--latex-columns: unknown choice {which!r} (allowed: paper, all)")

    def header(self, key: str) -> str:
        """Column title with the metric's direction, e.g. ``RL ↓``."""
        metric = self.metrics[key]
        unit = f" ({metric.unit})" if metric.unit else ""
        return f"{metric.label}{unit} {ARROWS[metric.direction]}"

    def has_paper(self, key: str) -> bool:
        return any(row.paper.get(key) is not None for row in self.rows)

    def has_interval(self, key: str) -> bool:
        """Whether any row's ``key`` has a confidence interval (the CSV's ``_ci_`` columns)."""
        return any(
            row.values.get(key) is not None and row.values[key].interval is not None
            for row in self.rows
        )

    def number(self, key: str, value: float | None) -> str:
        """A value in the metric's format and scale; an em dash where there is none."""
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "—"
        metric = self.metrics[key]
        return format(value * metric.scale, metric.format)

    def cell_text(self, row: Row, key: str, plus_minus: str = "±") -> str:
        measured = row.values.get(key)
        if row.status != "ok":
            return "failed"
        if measured is None or measured.value is None:
            return "—"
        text = self.number(key, measured.value)
        if measured.spread is not None:
            text += f" {plus_minus} {self.number(key, measured.spread)}"
        if measured.interval is not None:
            low, high = measured.interval
            text += f" [{self.number(key, low)}, {self.number(key, high)}]"
        return text

    def best_row(self, key: str) -> str | None:
        """The cell with the best value of ``key``. Only finite values of finished (``ok``)
        rows compete: a NaN compares false with everything, so ``min`` / ``max`` would keep
        one that comes first, and a failed row's leftover values are no result."""
        scored = []
        for row in self.rows:
            measured = row.values.get(key)
            if row.status != "ok" or measured is None or measured.value is None:
                continue
            if math.isfinite(measured.value):
                scored.append((measured.value, row.cell))
        if not scored:
            return None
        pick = min if self.metrics[key].direction == "down" else max
        return pick(scored)[1]


def build(spec: SuiteSpec, profile: str, results: list[CellResult]) -> Leaderboard:
    """Rows in the spec's cell order; cells without a result file are left out. A row run
    under several seeds combines its finished ones (``vsbench.leaderboard.seeds``), and the
    rows are grouped by the primary metric where their episodes allow it."""
    from vsbench.leaderboard import bins, seeds

    columns, metrics = with_rule_columns(spec)
    by_cell: dict[str, list[CellResult]] = {}
    for result in sorted(results, key=lambda r: r.seed_index):
        by_cell.setdefault(result.cell, []).append(result)
    rows = []
    finished: dict[str, list[CellResult]] = {}
    for cell in spec.all_cells():
        trainings = by_cell.get(cell.id)
        if not trainings:
            continue
        ok = [r for r in trainings if r.status == "ok"]
        shown = ok or trainings[:1]
        failed = [r for r in trainings if r.status != "ok"]
        errors = [f"seed {r.seed_index}: {r.error}" for r in failed] if ok else []
        if ok:
            finished[cell.id] = ok
        rows.append(
            Row(
                cell=cell.id,
                status=shown[0].status,
                values={key: seeds.combined(shown, key, spec.name) for key in columns},
                paper={key: spec.paper.get(cell.id, {}).get(key) for key in columns},
                error="; ".join(errors) or shown[0].error,
                provenance=provenance_of(shown[0], shown),
                seeds=len(shown),
                seed_values=(
                    {key: [_value(r, key) for r in shown] for key in columns}
                    if len(shown) > 1
                    else {}
                ),
            )
        )
    primary = spec.metrics[spec.primary_metric]
    ranking = seeds.ranking(finished, spec.primary_metric, primary.direction == "up", spec.name)
    note = ""
    if ranking is not None:
        for row in rows:
            row.group = ranking.letters.get(row.cell, "")
        unranked = [row.cell for row in rows if not row.group]
        left_out = (
            f" Not ranked (no per-episode results): {', '.join(unranked)}." if unranked else ""
        )
        unit = seeds.unit_name(spec.primary_metric)
        left_out = left_out.replace("per-episode", f"per-{unit.removesuffix('s')}")
        note = f"Group: by {primary.label}. {ranking.footer(unit)}{left_out}"
    return Leaderboard(
        name=spec.name,
        description=spec.description,
        profile=profile,
        primary_metric=spec.primary_metric,
        columns=columns,
        metrics=metrics,
        rows=rows,
        paper_source=spec.paper_source,
        latex_columns=list(spec.latex_columns or spec.columns),
        latex_spread=spec.latex_spread,
        ranking_note=note,
        rules_note=rules_note(spec) if len(columns) > len(spec.columns) else "",
        difficulty=bins.difficulty(
            spec.name, {name: e.model_dump() for name, e in spec.bins.items()}, finished
        ),
        orderings=paper_orderings(spec, rows, finished),
    )


def with_rule_columns(spec: SuiteSpec) -> tuple[list[str], dict[str, MetricSpec]]:
    """The board's columns and metrics: the suite's, with a converged-share column per success
    rule it names beside each scenario's own (``vsbench.leaderboard.success``)."""
    from vsbench.leaderboard.success import column

    columns, metrics = [], dict(spec.metrics)
    for key in spec.columns:
        columns.append(key)
        scenario = key.removesuffix("_converged")
        if scenario == key:
            continue
        base = spec.metrics[key]
        for rule in spec.success_rules:
            if rule == "vsbench":
                continue
            ruled = column(scenario, rule)
            columns.append(ruled)
            metrics[ruled] = base.model_copy(
                update={
                    "label": f"{base.label} ({rule})",
                    "short": f"{base.short or base.label} ({rule})",
                }
            )
    return columns, metrics


def rules_note(spec: SuiteSpec) -> str:
    """One sentence on what each success rule of the board counts as converged."""
    from vsbench.leaderboard.success import RULES

    shown = dict.fromkeys(["vsbench", *spec.success_rules])
    rules = "; ".join(f"{rule}, {RULES[rule]}" for rule in shown)
    return f"Converged, by the rule in brackets (none: vsbench): {rules}."


def _value(result: CellResult, key: str) -> float | None:
    from vsbench.leaderboard.seeds import unit_values

    measured = result.metrics.get(key)
    if measured is not None:
        return measured.value
    units = unit_values(result, key)  # a column the board computes from the episodes
    return None if units is None else float(np.mean(units[0]))


def from_json(data: dict[str, Any]) -> Leaderboard:
    """The board a published ``NAME.json`` holds (what ``render.to_json`` wrote), as it was
    rendered: its metric specs, columns, rows, paper figures and provenance."""
    metrics = {key: MetricSpec.model_validate(spec) for key, spec in data["metrics"].items()}
    rows = [
        Row(
            cell=row["cell"],
            status=row["status"],
            values={
                key: None if value is None else MetricValue.model_validate(value)
                for key, value in row["metrics"].items()
            },
            paper=dict(row.get("paper") or {}),
            error=row.get("error"),
            provenance=dict(row.get("provenance") or {}),
            seeds=int(row.get("seeds", 1)),
            seed_values=dict(row.get("seed_values") or {}),
            group=str(row.get("group") or ""),
        )
        for row in data["rows"]
    ]
    columns = list(data["columns"])
    return Leaderboard(
        name=data["name"],
        description=data.get("description", ""),
        profile=data["profile"],
        primary_metric=data["primary_metric"],
        columns=columns,
        metrics=metrics,
        rows=rows,
        paper_source=data.get("paper_source", ""),
        latex_columns=list(data.get("latex_columns") or columns),
        latex_spread=bool(data.get("latex_spread", True)),
        ranking_note=str(data.get("ranking_note") or ""),
        rules_note=str(data.get("rules_note") or ""),
        difficulty=dict(data.get("difficulty") or {}),
        orderings=[Ordering.from_dict(o) for o in data.get("orderings") or []],
    )


def _without_home(value: Any, home: str) -> Any:
    """``value`` with paths inside the vsbench home written relative to ``$VSBENCH_HOME``, so a
    published leaderboard does not carry the folders of the machine that ran it."""
    if isinstance(value, dict):
        return {key: _without_home(item, home) for key, item in value.items()}
    if isinstance(value, list):
        return [_without_home(item, home) for item in value]
    # The home itself or a path below it; not a sibling that merely shares the prefix
    # (``/data/vsbench-old`` beside ``/data/vsbench``).
    if isinstance(value, str) and (value == home or value.startswith(home + os.sep)):
        return "$VSBENCH_HOME" + value[len(home) :]
    return value


def provenance_of(result: CellResult, trainings: Sequence[CellResult] = ()) -> dict[str, Any]:
    """A row's provenance: its first training's, and for a row of several trainings, where and
    when each one ran (``trainings``: they may come from different machines and commits)."""
    from vsbench.suites.cache import home

    provenance = _provenance(result)
    if len(trainings) > 1:
        provenance["trainings"] = [_training(r) for r in trainings]
    return _without_home(provenance, str(home()))


def _training(result: CellResult) -> dict[str, Any]:
    record = {
        "seed_index": result.seed_index,
        "cache_key": result.cache_key,
        "git_commit": result.git_commit,
        "hardware": result.hardware,
        "wall_time_s": result.wall_time_s,
        "finished_at": result.finished_at,
    }
    if "precision" in result.provenance:
        record["precision"] = result.provenance["precision"]
    return record


def _provenance(result: CellResult) -> dict[str, Any]:
    return {
        "cache_key": result.cache_key,
        "git_commit": result.git_commit,
        "versions": result.versions,
        "hardware": result.hardware,
        "seed": result.seed,
        "wall_time_s": result.wall_time_s,
        "finished_at": result.finished_at,
        "weights": result.provenance,
        "config": result.config,
    }
