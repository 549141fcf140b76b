"""`vsbench cache list|gc|verify`: what the cache holds, removing what no current key reaches,
checking what it holds."""

from __future__ import annotations

import argparse
import shutil
import time
from typing import Any

from vsbench.errors import UsageError, VsbenchError


def human_size(size: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{size:.1f} GiB"


def human_age(seconds: float) -> str:
    if seconds < 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 86400 * 2:
        return f"{seconds / 3600:.0f} h"
    return f"{seconds / 86400:.0f} d"


def _kinds(args: argparse.Namespace) -> tuple[str, ...]:
    return tuple(args.kind) if args.kind else ("cell", "network", "dataset")


def cmd_list(args: argparse.Namespace) -> int:
    from vsbench.data.cache import home
    from vsbench.suites.cache_store import entries

    found = [e for e in entries() if e.kind in _kinds(args)]
    if not found:
        print(f"the cache {home()} holds no {' or '.join(_kinds(args))}")
        return 0
    now = time.time()
    rows = [
        (e.kind, e.state, human_size(e.size), human_age(now - e.modified), e.what, e.key, e.reason)
        for e in found
    ]
    heads = ("kind", "state", "size", "age", "what", "key", "why")
    widths = [max(len(str(r[i])) for r in [heads, *rows]) for i in range(len(heads) - 1)]
    for row in [heads, *rows]:
        cells = [str(v).ljust(w) for v, w in zip(row[:-1], widths, strict=True)]
        print("  ".join([*cells, str(row[-1])]).rstrip())
    by_state: dict[str, list[Any]] = {}
    for entry in found:
        by_state.setdefault(entry.state, []).append(entry)
    totals = ", ".join(
        f"{len(items)} {state} ({human_size(sum(e.size for e in items))})"
        for state, items in sorted(by_state.items())
    )
    print(f"{len(found)} entries in {home()}: {totals}")
    return 0


def cmd_gc(args: argparse.Namespace) -> int:
    from vsbench.data.cache import exclusive, home
    from vsbench.suites.cache_store import REMOVABLE, entries, leftover_trash, remove

    with exclusive() as alone:
        if not alone:
            raise UsageError(
                f"another vsbench run is using the cache {home()}; run cache gc when it has "
                "finished (nothing was deleted)"
            )
        found = [e for e in entries() if e.kind in _kinds(args) and e.state in REMOVABLE]
        trash = leftover_trash()
        total = sum(e.size for e in found)
        for entry in found:
            verb = "removing" if args.yes else "would remove"
            why = f" ({entry.reason})" if entry.reason else ""
            print(f"{verb} {entry.kind} {entry.key}  {entry.what}  {human_size(entry.size)}{why}")
        if not args.yes:
            print(
                f"{len(found)} entries, {human_size(total)} would be freed "
                "(a dry run: add --yes to delete them)"
            )
            return 0
        for entry in found:
            remove(entry)
        for folder in trash:
            shutil.rmtree(folder, ignore_errors=True)
        print(f"removed {len(found)} entries, {human_size(total)} freed")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    from vsbench.suites.cache_store import entries, verify

    found = [e for e in entries(sizes=False) if e.kind in _kinds(args)]
    problems = []
    for entry in found:
        problems += verify(entry)
    for line in problems:
        print(f"FAIL {line}")
    if problems:
        raise VsbenchError(f"cache verify: {len(problems)} problem(s) in {len(found)} entries")
    print(
        f"ok: {len(found)} entries, every referenced file present, checkpoints load, "
        "dataset checksums match"
    )
    return 0


def add_commands(subparsers: Any) -> None:
    """Add the ``cache`` command group to the top-level ``vsbench`` parser."""
    cache = subparsers.add_parser(
        "cache",
        help="list, clean and check the cache of cells, shared networks and datasets",
        description="The cache under VSBENCH_HOME holds suite cells, shared networks and "
        "datasets by content key. An entry is current when the code and the specs there now "
        "compute its key, stale when none does (gc removes it), partial when a killed run "
        "left it unfinished (gc removes it), unknown when a plugin it needs is missing "
        "(gc keeps it).",
    )
    commands = cache.add_subparsers(dest="cache_command", metavar="COMMAND", required=True)
    kinds = ("cell", "network", "dataset")

    def add_kind(parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--kind",
            action="append",
            choices=kinds,
            help="only this kind of entry (repeatable; default all)",
        )

    listing = commands.add_parser("list", help="every entry: state, size, age, what it is")
    add_kind(listing)
    listing.set_defaults(handler=cmd_list)

    gc = commands.add_parser(
        "gc",
        help="remove what no current key reaches (a dry run unless --yes)",
        description="Remove stale and partial entries. Without --yes it only lists them and "
        "the space they take. It refuses while another vsbench run uses the cache.",
    )
    add_kind(gc)
    gc.add_argument("--yes", action="store_true", help="delete them")
    gc.set_defaults(handler=cmd_gc)

    check = commands.add_parser(
        "verify", help="every referenced file present, checkpoints load, checksums match"
    )
    add_kind(check)
    check.set_defaults(handler=cmd_verify)
