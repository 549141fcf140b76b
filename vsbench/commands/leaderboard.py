"""`vsbench leaderboard show|publish|render`."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from vsbench.errors import UsageError

PIPED_WIDTH = 140


def board_console():  # -> rich.console.Console
    """A console for a board's tables: the terminal's width, or ``PIPED_WIDTH`` where the
    output has no width of its own (a pipe, a log file) rather than rich's 80, unless COLUMNS
    names one."""
    from rich.console import Console

    console = Console()
    sized = console.is_terminal or os.environ.get("COLUMNS", "").isdigit()
    return Console(width=console.width if sized else PIPED_WIDTH, soft_wrap=False)


def cmd_show(args: argparse.Namespace) -> int:
    from vsbench.leaderboard.publish import load_board, terminal_table
    from vsbench.leaderboard.render import footer

    board = load_board(args.name, args.profile, args.results)
    console = board_console()
    console.print(terminal_table(board, console.width))
    console.print(footer(board).replace("`", ""), highlight=False)
    return 0


def _formats(value: str) -> list[str]:
    from vsbench.leaderboard import FORMATS

    formats = [f.strip() for f in value.split(",") if f.strip()]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise UsageError(
            f"--formats: unknown format {unknown[0] if unknown else '(none)'!r} "
            f"(allowed: {','.join(FORMATS)})"
        )
    return formats


def cmd_publish(args: argparse.Namespace) -> int:
    from vsbench.leaderboard.publish import load_board
    from vsbench.leaderboard.render import publish
    from vsbench.suites.cache import ensure_writable

    formats = _formats(args.formats)
    board = load_board(args.name, args.profile, args.results)
    out = ensure_writable(args.out, "leaderboard output")
    for path in publish(board, out, formats, args.latex_columns):
        print(path)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    import sys

    from vsbench.leaderboard.publish import load_published
    from vsbench.leaderboard.render import publish
    from vsbench.suites.cache import ensure_writable

    formats = _formats(args.formats)
    board, notes = load_published(args.board)
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    out = args.out if args.out is not None else args.board.parent
    out = ensure_writable(out, "leaderboard output")
    for path in publish(board, out, formats, args.latex_columns):
        print(path)
    return 0


def add_commands(commands: argparse._SubParsersAction) -> None:
    from vsbench.leaderboard import FORMATS

    group = commands.add_parser("leaderboard", help="show and publish leaderboards of suites")
    actions = group.add_subparsers(dest="leaderboard_command", required=True)
    for name, handler, helptext in [
        ("show", cmd_show, "print a suite's leaderboard in the terminal"),
        ("publish", cmd_publish, "write the leaderboard as md, csv, json, tex, html, png"),
    ]:
        action = actions.add_parser(name, help=helptext)
        action.add_argument("name", help="suite name, e.g. cnn_design")
        action.add_argument("--profile", default="quick", help="profile the suite ran with")
        action.add_argument(
            "--results",
            type=Path,
            help="the results root a suite ran with (--results of suite run), or its "
            "<suite>/<profile> folder (default: the vsbench home)",
        )
        action.set_defaults(handler=handler)
        if name == "publish":
            action.add_argument("--formats", default=",".join(FORMATS), help="comma list")
            action.add_argument("--out", type=Path, default=Path("leaderboards"))
            _latex_columns_option(action)

    render = actions.add_parser(
        "render",
        help="render the formats of a board again from its published NAME.json",
        description="Rebuild a leaderboard from a NAME.json that publish wrote (its numbers, "
        "labels and provenance as they are) and render other formats from it.",
    )
    render.add_argument("board", type=Path, help="a published NAME.json")
    render.add_argument(
        "--formats",
        default=",".join(f for f in FORMATS if f != "json"),
        help="comma list (default: every format but json)",
    )
    render.add_argument("--out", type=Path, help="output folder (default: the JSON's folder)")
    _latex_columns_option(render)
    render.set_defaults(handler=cmd_render)


def _latex_columns_option(action: argparse.ArgumentParser) -> None:
    action.add_argument(
        "--latex-columns",
        choices=["paper", "all"],
        default="paper",
        help="the LaTeX table's columns: paper (the suite's latex_columns, one column of a "
        "two-column page; default) or all (every column, in a table* across the page)",
    )
