"""The ``vsbench`` command line."""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from vsbench import __version__
from vsbench.allocator import restart_with_tuned_malloc
from vsbench.errors import UsageError, VsbenchError
from vsbench.interrupts import Interrupted, raise_on_signals

DESCRIPTION = (
    "Benchmark the CNNs that regress relative camera pose for visual servoing: train and "
    "servo them in suites, and publish leaderboards. Start with: vsbench suite list"
)

# The command groups, in the order of ``vsbench --help``; each is a module of vsbench.commands.
COMMAND_GROUPS = (
    "plugins",
    "doctor",
    "data",
    "models",
    "weights",
    "training",
    "fit",
    "transfer",
    "servo",
    "suites",
    "cache",
    "leaderboard",
)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit with code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse says "argument --seeds: --seeds must be ...": the flag once is enough.
        message = re.sub(r"^argument (\S+): (?=\1 )", "", message)
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


Handler = Callable[[argparse.Namespace], int]


def build_parser() -> Parser:
    parser = Parser(prog="vsbench", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"vsbench {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    # Each group only declares its arguments here; handlers import what they run.
    for group in COMMAND_GROUPS:
        importlib.import_module(f"vsbench.commands.{group}").add_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command in ``argv``; return its exit status: 0, 1 (failed), 2 (bad input),
    128 + N (stopped by signal N: 130 for Ctrl-C, 143 for SIGTERM)."""
    try:
        # SIGINT and SIGTERM raise Interrupted from here on, even inside Lightning's fit.
        with raise_on_signals():
            args = build_parser().parse_args(argv)
            handler: Handler = args.handler
            return handler(args)
    except VsbenchError as exc:
        print(f"vsbench: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except Interrupted as exc:
        print(f"vsbench: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("vsbench: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    except BrokenPipeError:
        # The reader went away (``vsbench suite show ... | head``): stop quietly, and keep
        # Python from complaining again when it flushes stdout at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:
        # A plugin's mistake is one line naming the plugin and where its code raised; a
        # failure in vsbench itself keeps its traceback (a bug to report).
        from vsbench.plugins import raising_plugin_frame

        where = None if os.environ.get("VSBENCH_TRACEBACK") else raising_plugin_frame(exc)
        if where is None:
            raise
        plugin, file, line = where
        message = str(exc).splitlines()[0] if str(exc) else ""
        print(
            f"vsbench: error: plugin '{plugin}' raised {type(exc).__name__}: {message} "
            f"({file}:{line}; VSBENCH_TRACEBACK=1 shows the traceback)",
            file=sys.stderr,
        )
        return 1


def run() -> NoReturn:
    """The ``vsbench`` console command: ``main`` in a process that started with vsbench's
    malloc settings (vsbench.allocator), re-executed once to get them where it lacks them."""
    restart_with_tuned_malloc()
    sys.exit(main())


if __name__ == "__main__":
    run()
