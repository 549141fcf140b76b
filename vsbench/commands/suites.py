"""`vsbench suite run|list|show`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vsbench.commands.arguments import positive_int


def shown_path(path: Path) -> str:
    """``path`` with ``~`` for the home folder, as a shell takes it back: shorter, and a pasted
    transcript carries no user name."""
    try:
        return str(Path("~") / path.resolve().relative_to(Path.home().resolve()))
    except ValueError:
        return str(path)


def cmd_run(args: argparse.Namespace) -> int:
    from vsbench.commands.leaderboard import board_console
    from vsbench.errors import UsageError
    from vsbench.leaderboard import table
    from vsbench.leaderboard.publish import summary_tables
    from vsbench.suites.executors import check_cell_resources
    from vsbench.suites.runner import run_suite

    # Here, not only where the executor is made: that is after the data is rendered.
    check_cell_resources(args.cpus_per_cell, args.gpus_per_cell)
    reserving = args.cpus_per_cell is not None or args.gpus_per_cell is not None
    if args.executor == "local" and reserving:
        raise UsageError(
            "--cpus-per-cell and --gpus-per-cell are for --executor ray (the local executor "
            "runs cells on this machine as they are)"
        )
    outcome = run_suite(
        args.suite,
        profile_name=args.profile,
        executor_name=args.executor,
        jobs=args.jobs,
        address=args.address,
        cpus_per_cell=args.cpus_per_cell,
        gpus_per_cell=args.gpus_per_cell,
        results_root=args.results,
        estimate=args.estimate,
        skip_missing=args.skip_missing,
        seeds=args.seeds,
    )
    board = table.build(outcome.spec, outcome.profile.name, outcome.results)
    console = board_console()
    console.print(summary_tables(board, console.width))
    ran = len(outcome.results) - len(outcome.reused)
    results = "" if args.results is None else f" --results {args.results}"
    print(
        f"{len(outcome.results)} cells ({ran} ran, {len(outcome.reused)} cached) in "
        f"{outcome.wall_time_s:.1f} s; results in {shown_path(outcome.results_folder)}\n"
        f"publish with: vsbench leaderboard publish {outcome.spec.name} "
        f"--profile {outcome.profile.name}{results}"
    )
    for cell_id, why in outcome.skipped.items():
        print(f"skipped: {cell_id}: {why}", file=sys.stderr)
    for failed in outcome.failed:
        print(f"failed: {failed.cell}: {failed.error}", file=sys.stderr)
    return 1 if outcome.failed else 0


def cmd_list(args: argparse.Namespace) -> int:
    from vsbench.suites.runner import suite_files
    from vsbench.suites.spec import load_spec

    for name, (path, plugin) in sorted(suite_files().items()):
        spec = load_spec(path)
        print(f"{name:16} {len(spec.all_cells()):3} cells  (plugin {plugin})  {spec.description}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    import json

    from vsbench.profiles import get_profile
    from vsbench.suites.runner import find_suite
    from vsbench.suites.spec import load_spec

    path = find_suite(args.suite)
    spec = load_spec(path)
    profile = get_profile(args.profile)
    print(f"{spec.name} v{spec.version} ({path})\n{spec.description}\n")
    print(f"profile {profile.name}: {profile.description}")
    print(f"  {profile.summary()}\n")
    for cell in spec.all_cells():
        what = cell.encoder or ""
        seeds = cell.seeds or spec.seeds
        print(
            f"  {cell.id:22} {cell.task:11} {what:18} loss={cell.loss} "
            f"train={cell.train} test={cell.test} seeds={seeds}"
        )
        params = cell.params_for(profile.name)
        if params:
            print(f"  {'':22} params: {json.dumps(params, sort_keys=True)}")
    return 0


def add_commands(commands: argparse._SubParsersAction) -> None:
    from vsbench.profiles import profile_help

    group = commands.add_parser("suite", help="run, list and inspect benchmark suites")
    actions = group.add_subparsers(dest="suite_command", required=True)
    run = actions.add_parser("run", help="run a suite (finished cells are reused)")
    run.add_argument("suite", help="a suite name (see: vsbench suite list) or a YAML file")
    run.add_argument("--profile", default="quick", help=profile_help())
    run.add_argument("--executor", default="local", help="local (default) or ray")
    run.add_argument("--jobs", type=int, default=1, help="cells run at once by the executor")
    run.add_argument("--address", help="Ray cluster address for --executor ray")
    run.add_argument(
        "--cpus-per-cell",
        type=int,
        help="CPUs each cell reserves on Ray, and its training's torch threads (default 1)",
    )
    run.add_argument(
        "--gpus-per-cell",
        type=float,
        help="GPUs each cell reserves on Ray: 0, 1 or a fraction (0.5: two cells share a GPU); "
        "default 1 on a cluster with GPUs, else 0",
    )
    run.add_argument(
        "--results",
        type=Path,
        help="results root; cells land in ROOT/<suite>/<profile> (default: the vsbench home)",
    )
    run.add_argument(
        "--seeds",
        type=positive_int("--seeds"),
        help="independent trainings of every row that does not set its own seeds (default: "
        "the suite's seeds, 1 where it sets none); each is its own cached cell, and every seed "
        "of a row servos the same episodes (or is scored on the same test pairs)",
    )
    run.add_argument(
        "--skip-missing",
        action="store_true",
        help="run the cells whose plugins are installed and report the others as skipped "
        "(default: a cell that names a missing plugin stops the run before it starts)",
    )
    run.add_argument(
        "--no-estimate",
        dest="estimate",
        action="store_false",
        help="skip the estimate of the run's time (a few timed training batches per design) "
        "that is printed before the first cell",
    )
    run.set_defaults(handler=cmd_run)
    listing = actions.add_parser("list", help="every registered suite")
    listing.set_defaults(handler=cmd_list)
    show = actions.add_parser("show", help="a suite's cells under a profile")
    show.add_argument("suite")
    show.add_argument("--profile", default="quick", help=profile_help())
    show.set_defaults(handler=cmd_show)
