"""``vsbench models list``: every encoder, with its parameter count beside the paper's."""

from __future__ import annotations

import argparse
import json
from typing import Any


def model_rows(pattern: str = "*", params: bool = False) -> list[dict[str, Any]]:
    """One row per encoder; with ``params``, its parameter count with the pose head."""
    from vsbench import plugins
    from vsbench.models.factory import PAPER_PARAMS_M, parameter_count

    rows = []
    for entry in plugins.registries().encoders.entries(pattern):
        paper = PAPER_PARAMS_M.get(entry.name)
        row: dict[str, Any] = {
            "encoder": entry.name,
            "fusion": entry.fusion.name,
            "backbone": entry.backbone.name,
            "plugin": entry.plugin,
            "paper_params": None if paper is None else round(paper * 1e6),
        }
        if params:
            count = parameter_count(entry.name)
            row["params"] = count
            row["vs_paper"] = None if paper is None else count / (paper * 1e6) - 1
        rows.append(row)
    return rows


def cmd_models_list(args: argparse.Namespace) -> int:
    rows = model_rows(args.pattern, args.params)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    columns = ["encoder", "fusion", "backbone"]
    columns += ["params (M)", "paper (M)", "vs paper"] if args.params else ["paper (M)"]
    table = Table(*columns, box=None, pad_edge=False)
    for row in rows:
        paper = "—" if row["paper_params"] is None else f"{row['paper_params'] / 1e6:.2f}"
        cells = [row["encoder"], row["fusion"], row["backbone"]]
        if args.params:
            delta = "—" if row["vs_paper"] is None else f"{100 * row['vs_paper']:+.1f} %"
            cells += [f"{row['params'] / 1e6:.2f}", paper, delta]
        else:
            cells.append(paper)
        table.add_row(*cells)
    Console(width=120).print(table)
    if not args.params:
        print("\n(add --params to count each encoder's parameters, pose head included)")
    return 0


def add_commands(subparsers: Any) -> None:
    """Add ``models list`` to the top-level ``vsbench`` parser."""
    models = subparsers.add_parser("models", help="encoders and their parameter counts")
    commands = models.add_subparsers(dest="models_command", required=True)
    listing = commands.add_parser("list", help="every encoder (<fusion>_<backbone>)")
    listing.add_argument("pattern", nargs="?", default="*", help="wildcard, e.g. 'ours_*'")
    listing.add_argument("--params", action="store_true", help="count parameters (pose head in)")
    listing.add_argument("--json", action="store_true", help="machine-readable output")
    listing.set_defaults(handler=cmd_models_list)
