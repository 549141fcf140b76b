"""``vsbench weights fetch`` and ``vsbench weights list``: each backbone's ImageNet weights."""

from __future__ import annotations

import argparse
import json
from typing import Any


def weight_rows() -> list[dict[str, Any]]:
    """One row per backbone: its name, plugin, ``weights_source`` and cached file (or None)."""
    from vsbench import plugins

    rows = []
    for entry in plugins.registries()["backbone"]:
        path = entry.obj.find_local_weights()
        rows.append(
            {
                "backbone": entry.name,
                "plugin": entry.plugin,
                "source": entry.obj.weights_source,
                "file": None if path is None else str(path),
                "size": None if path is None else path.stat().st_size,
            }
        )
    return rows


def cmd_weights_list(args: argparse.Namespace) -> int:
    rows = weight_rows()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    from vsbench.weights import human_size

    table = Table("backbone", "source", "cached file", "size", box=None, pad_edge=False)
    for row in rows:
        cached = row["file"] is not None
        table.add_row(
            row["backbone"],
            row["source"] or "—",
            row["file"] if cached else "not cached",
            human_size(row["size"]) if cached else "—",
        )
    Console(width=160).print(table)
    from vsbench.models.backbone import parse_weights_source

    missing = [
        row["backbone"]
        for row in rows
        if row["file"] is None and parse_weights_source(row["source"]) is not None
    ]
    if missing:
        print(f"\n(fetch them with: vsbench weights fetch {' '.join(missing)})")
    return 0


def cmd_weights_fetch(args: argparse.Namespace) -> int:
    from vsbench.weights import backbones_to_fetch, fetch_weights

    picked = backbones_to_fetch(args.backbones)
    if not picked:
        print("no registered backbone declares a weights source to fetch from")
    for name, cls in picked:
        print(fetch_weights(name, cls).line(), flush=True)
    return 0


def add_commands(subparsers: Any) -> None:
    """Add ``weights fetch`` and ``weights list`` to the top-level ``vsbench`` parser."""
    weights = subparsers.add_parser("weights", help="download and list backbone ImageNet weights")
    commands = weights.add_subparsers(dest="weights_command", required=True)
    fetch = commands.add_parser(
        "fetch",
        help="download ImageNet weights into the timm / torch hub caches (skips cached ones)",
    )
    fetch.add_argument(
        "backbones",
        nargs="*",
        metavar="BACKBONE",
        help="backbone names (default: every backbone that declares a weights source)",
    )
    fetch.set_defaults(handler=cmd_weights_fetch)
    listing = commands.add_parser("list", help="each backbone, its source and its cached file")
    listing.add_argument("--json", action="store_true", help="machine-readable output")
    listing.set_defaults(handler=cmd_weights_list)
