"""The ``vsbench data`` commands: generate, verify, show, combine."""

from __future__ import annotations

import argparse
from typing import Any

from vsbench.commands.arguments import positive_int
from vsbench.errors import UsageError, VsbenchError


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got '{text}'")
    return value


def cmd_generate(args: argparse.Namespace) -> int:
    from vsbench.data.generate import generate_dataset, make_spec
    from vsbench.offsets import parse_range

    ranges = dict(parse_range(text) for text in args.range or [])
    spec = make_spec(
        scene=args.scene,
        preset=args.preset,
        ranges=ranges or None,
        n=args.n,
        size=args.size,
        seed=args.seed,
        randomization=args.randomization,
        domain=args.domain,
        shard_size=args.shard_size,
    )
    path = generate_dataset(spec, args.out, workers=args.workers, progress=not args.quiet)
    print(f"{path}  ({spec.n} pairs, {spec.size}x{spec.size}, key {spec.key})")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    from vsbench.data.format import read_manifest, verify

    problems = verify(args.dir)
    if problems:
        for line in problems:
            print(f"FAIL {line}")
        raise VsbenchError(f"{args.dir}: {len(problems)} problem(s) found; the dataset is corrupt")
    manifest = read_manifest(args.dir)
    print(f"ok: {manifest['n']} pairs in {len(manifest['shards'])} shards, all checksums match")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from vsbench.data.show import show_dataset

    print(show_dataset(args.dir, args.out, n=args.n, seed=args.seed))
    return 0


def cmd_combine(args: argparse.Namespace) -> int:
    from vsbench.data.combine import combine_datasets
    from vsbench.data.format import read_manifest

    out = combine_datasets(args.dirs, args.out)
    manifest = read_manifest(out)
    counts = ", ".join(f"{k} {manifest['counts'].get(k, 0)}" for k in ("pairs", "lsd", "ssd"))
    print(f"{out}  ({counts})")
    return 0


def add_commands(subparsers: Any) -> None:
    """Add the ``data`` command group to the top-level ``vsbench`` parser."""
    from vsbench.offsets import PRESETS

    data = subparsers.add_parser("data", help="generate, check and inspect datasets of pairs")
    commands = data.add_subparsers(dest="data_command", metavar="COMMAND", required=True)

    generate = commands.add_parser(
        "generate",
        help="render image pairs at sampled camera offsets",
        description="Render a dataset of image pairs. Without --out it goes to the cache "
        "(VSBENCH_HOME/datasets/KEY). Rerunning a killed command resumes it.",
    )
    generate.add_argument("--scene", default="tabletop", help="scene name (default tabletop)")
    generate.add_argument("--preset", help=f"offset limits: {', '.join(PRESETS)} (default lsd)")
    generate.add_argument(
        "--range",
        action="append",
        metavar="AXIS=MIN:MAX",
        help="override one offset limit, e.g. tz=-0.1:0.1 (axes tx ty tz rx ry rz; repeatable)",
    )
    generate.add_argument("--n", type=positive_int("--n"), required=True, help="pairs")
    generate.add_argument(
        "--size", type=positive_int("--size"), default=64, help="image side in pixels (64)"
    )
    generate.add_argument("--seed", type=_seed, default=0, help="random seed (0)")
    generate.add_argument(
        "--workers", type=positive_int("--workers"), default=1, help="processes (1)"
    )
    generate.add_argument(
        "--randomization",
        default=None,
        metavar="SPEC",
        help="domain randomization, e.g. all (default), none, no_texture, none,lighting, "
        "fovy_jitter=3, shadows",
    )
    generate.add_argument("--domain", choices=["lsd", "ssd"], help="domain label stored")
    generate.add_argument(
        "--shard-size", type=positive_int("--shard-size"), default=250, help="pairs per shard"
    )
    generate.add_argument("--out", help="dataset directory (default: in the cache)")
    generate.add_argument("--quiet", action="store_true", help="no progress bar")
    generate.set_defaults(handler=cmd_generate)

    verify = commands.add_parser("verify", help="re-check every checksum of a dataset")
    verify.add_argument("dir")
    verify.set_defaults(handler=cmd_verify)

    show = commands.add_parser("show", help="write a PNG grid of pairs with their labels")
    show.add_argument("dir")
    show.add_argument("--out", required=True, help="PNG file to write")
    show.add_argument("--n", type=positive_int("--n"), default=8, help="pairs to draw (8)")
    show.add_argument("--seed", type=_seed, default=0, help="which pairs (0)")
    show.set_defaults(handler=cmd_show)

    combine = commands.add_parser("combine", help="join datasets, e.g. LSD + SSD")
    combine.add_argument("dirs", nargs="+", metavar="DIR")
    combine.add_argument("--out", required=True, help="new dataset directory")
    combine.set_defaults(handler=cmd_combine)


__all__ = ["UsageError", "add_commands"]
