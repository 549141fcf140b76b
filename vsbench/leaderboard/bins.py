"""Difficulty bins: each row's converged share and median final PE per bin of the episodes'
start translation and of their start rotation, with intervals.

A converged share over a whole scenario hides where a method works: a classical method that
converges from every small offset and from no large one scores the same share as one that
converges half the time anywhere. The bins say which, from the episodes a servo result keeps
(``provenance.episodes``), so they cost no rerun. A suite names its edges per scenario
(``bins:``); by default each axis is cut into thirds of the scenario's limits (the norm of its
translation or rotation limits, ``vsbench.offsets``). Every seed of a row servoed the same
episodes, so a bin holds the same episodes for every seed; its intervals are the two-level
bootstrap of ``vsbench.leaderboard.stats`` over seeds and the bin's episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsbench.suites.results import CellResult

# Axis -> (the episode column binned, its unit, how many of the unit a printed edge shows).
AXES = {"translation": ("start_pe", "cm", 100.0), "rotation": ("start_re", "°", 180 / math.pi)}


def default_edges(scenario: str) -> dict[str, list[float]]:
    """Thirds of the scenario's limits per axis (m, rad): from 0 to the norm of its largest
    translation (rotation) offset."""
    from vsbench.offsets import preset_ranges
    from vsbench.servo.perturbation import limits_of

    ranges = preset_ranges(limits_of(scenario))
    largest = [max(abs(lo), abs(hi)) for lo, hi in zip(ranges.low, ranges.high, strict=True)]
    limits = {"translation": math.hypot(*largest[:3]), "rotation": math.hypot(*largest[3:])}
    return {axis: [limit * k / 3 for k in range(4)] for axis, limit in limits.items()}


def _in_bins(values: np.ndarray, edges: Sequence[float]) -> list[np.ndarray]:
    """One mask per bin ``[edges[i], edges[i+1])``, the last bin closed on the right."""
    masks = []
    for i in range(len(edges) - 1):
        upper = values <= edges[i + 1] if i == len(edges) - 2 else values < edges[i + 1]
        masks.append((values >= edges[i]) & upper)
    return masks


def _interval(arrays: list[np.ndarray], statistic: str, seed: int) -> list[float] | None:
    from vsbench.leaderboard.stats import two_level_interval

    if not len(arrays[0]):
        return None
    found = two_level_interval(arrays, statistic, seed=seed)
    return [found.value, found.low, found.high]


def difficulty(
    board: str, bins: dict[str, dict[str, list[float] | None]], rows: dict[str, list[CellResult]]
) -> dict[str, Any]:
    """Scenario -> axis -> ``{"edges", "rows": {cell: [bin, ...]}}``, each bin ``{"n",
    "converged": [value, low, high], "pe_median": [value, low, high]}`` (None where the bin
    holds no episode), for the finished rows whose every seed kept its episodes."""
    from vsbench.leaderboard.seeds import seed_of

    found: dict[str, Any] = {}
    for cell, results in rows.items():
        stored = [r.provenance.get("episodes") for r in results]
        if not stored or any(not isinstance(s, dict) for s in stored):
            continue
        for scenario in stored[0]:
            columns = [s.get(scenario) or {} for s in stored]
            if any("final_pe" not in c for c in columns):
                continue
            edges = {**default_edges(scenario), **_given(bins.get(scenario))}
            for axis, (column, _, _) in AXES.items():
                starts = np.asarray(columns[0][column], dtype=np.float64)
                entry = found.setdefault(scenario, {}).setdefault(
                    axis, {"edges": edges[axis], "rows": {}}
                )
                cells = []
                for i, mask in enumerate(_in_bins(starts, edges[axis])):
                    converged = [
                        np.asarray(c["converged"], dtype=np.float64)[mask] for c in columns
                    ]
                    final = [np.asarray(c["final_pe"], dtype=np.float64)[mask] for c in columns]
                    seed = seed_of(board, cell, scenario, axis, str(i))
                    cells.append(
                        {
                            "n": int(mask.sum()),
                            "converged": _interval(converged, "mean", seed),
                            "pe_median": _interval(final, "median", seed),
                        }
                    )
                entry["rows"][cell] = cells
    return found


def _given(edges: dict[str, list[float] | None] | None) -> dict[str, list[float]]:
    return {axis: list(e) for axis, e in (edges or {}).items() if e is not None}


def edge_label(axis: str, low: float, high: float) -> str:
    """``"0–7.8 cm"``, ``"2.7–5.3°"``: a bin's start errors in readable units."""
    _, unit, scale = AXES[axis]
    return f"{low * scale:.2g}–{high * scale:.2g} {unit}".replace(" °", "°")


def markdown(found: dict[str, Any]) -> list[str]:
    """The section of a board's Markdown: one table per scenario and axis, a row per method,
    a column per bin: ``converged % [low, high] · median PE (m)`` and the bin's episodes."""
    if not found:
        return []
    lines = [
        "## Difficulty bins",
        "",
        "Converged share (%, vsbench's rule, 95 % interval) and median final PE (m) per bin of "
        "the episodes' start error; n: the bin's episodes.",
    ]
    for scenario, axes in found.items():
        for axis, entry in axes.items():
            edges = entry["edges"]
            labels = [edge_label(axis, lo, hi) for lo, hi in zip(edges, edges[1:], strict=False)]
            lines += ["", f"### {scenario}, start {axis}", ""]
            lines += ["| cell | " + " | ".join(labels) + " |", "|" + "---|" * (len(labels) + 1)]
            for cell, cells in entry["rows"].items():
                texts = []
                for item in cells:
                    if item["converged"] is None:
                        texts.append("— (n 0)")
                        continue
                    value, low, high = (100 * v for v in item["converged"])
                    median = item["pe_median"][0]
                    texts.append(
                        f"{value:.0f} [{low:.0f}, {high:.0f}] · {median:.3f} (n {item['n']})"
                    )
                lines.append(f"| {cell} | " + " | ".join(texts) + " |")
    return lines


def draw(found: dict[str, Any], scenario: str, path: Any, title: str) -> Any:
    """The performance profile of one scenario: converged share against the start error's bin,
    a line per method with its intervals, a panel per axis; written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes_found = found[scenario]
    figure, panels = plt.subplots(1, len(axes_found), figsize=(5.0 * len(axes_found), 3.6))
    panels = np.atleast_1d(panels)
    for panel, (axis, entry) in zip(panels, axes_found.items(), strict=True):
        edges = np.asarray(entry["edges"])
        _, unit, scale = AXES[axis]
        centres = (edges[:-1] + edges[1:]) / 2 * scale
        for cell, cells in entry["rows"].items():
            shown = [
                (x, c["converged"]) for x, c in zip(centres, cells, strict=True) if c["converged"]
            ]
            if not shown:
                continue
            xs = [x for x, _ in shown]
            ys = [100 * v[0] for _, v in shown]
            below = [100 * (v[0] - v[1]) for _, v in shown]
            above = [100 * (v[2] - v[0]) for _, v in shown]
            panel.errorbar(xs, ys, yerr=[below, above], marker="o", capsize=3, label=cell)
        panel.set_xlabel(f"start {axis} ({unit})")
        panel.set_ylabel("converged (%)")
        panel.set_ylim(-5, 105)
        panel.set_xticks(edges * scale)
        panel.grid(alpha=0.3)
    panels[-1].legend(fontsize=7, loc="best")
    figure.suptitle(f"{title}: {scenario}")
    figure.tight_layout()
    figure.savefig(path, dpi=120, format="png")
    plt.close(figure)
    return path
