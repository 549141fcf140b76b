"""Data generation throughput: the raw renderer against ``vsbench data generate``.

At each image size it measures, in one run:

- raw: renders/s of the tabletop scene alone in this process (LSD poses, one randomization
  per pair as in generation), after a warm-up;
- generate: pairs/s of ``generate_dataset`` with 1 and with 2 workers, wall clock from the call
  to the finished manifest (worker start-up, writing and checksums included), into a
  throwaway cache.

Targets: one worker reaches at least 80 % of half the raw rate (a pair is two renders), and two
workers reach at least 1.7x one worker.

    python benchmarks/bench_datagen.py --sizes 64 224
    python benchmarks/bench_datagen.py --sizes 32 --pairs 40

Any subset of the options works: a size that --pairs gives no count for takes its default.
Each row is printed as soon as it is measured.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import NoReturn

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from vsbench.data.generate import generate_dataset, make_spec  # noqa: E402
from vsbench.errors import VsbenchError  # noqa: E402
from vsbench.offsets import offset_pose, sample_offsets  # noqa: E402


def raw_renders_per_s(size: int, pairs: int) -> float:
    from vsbench import plugins

    scene = plugins.get("scene", "tabletop").obj(size=size)
    try:
        nominal = scene.nominal_pose()
        poses = offset_pose(nominal, sample_offsets("lsd", pairs, np.random.default_rng(0)))
        scene.render(poses[:4])
        start = time.perf_counter()
        for i, pose in enumerate(poses):
            scene.randomize(i)
            scene.render(np.stack([pose, nominal]))
        return 2 * pairs / (time.perf_counter() - start)
    finally:
        scene.close()


def generate_pairs_per_s(size: int, pairs: int, shard: int, workers: int, root: Path) -> float:
    spec = make_spec(preset="lsd", n=pairs, size=size, seed=workers, shard_size=shard)
    start = time.perf_counter()
    generate_dataset(spec, root / f"{size}-{workers}", workers=workers, progress=False)
    return pairs / (time.perf_counter() - start)


DEFAULT_SIZES = [64, 224]
# Pairs measured at each size where --pairs does not say; other sizes take the nearest one's.
DEFAULT_PAIRS = {64: 800, 224: 240}
HEADER = (
    "| size | pairs | raw renders/s | 1 worker pairs/s | 2 workers pairs/s "
    "| 1w / (raw/2) (>= 0.80) | 2w / 1w (>= 1.70) |"
)


def default_pairs(size: int) -> int:
    """The pairs measured at ``size`` where --pairs gives none: those of the nearest default
    size (the smaller one on a tie)."""
    nearest = min(DEFAULT_PAIRS, key=lambda known: (abs(known - size), known))
    return DEFAULT_PAIRS[nearest]


def fail(parser: argparse.ArgumentParser, message: str) -> NoReturn:
    """Stop with a one-line error (exit code 2), as argparse does but without the usage."""
    parser.exit(2, f"{parser.prog}: error: {message}\n")


def plan(
    parser: argparse.ArgumentParser, sizes: list[int] | None, pairs: list[int] | None
) -> list[tuple[int, int]]:
    """``(size, pairs)`` per row: --pairs given fewer times than --sizes leaves the later sizes
    their default; anything that cannot be measured stops here, before any measurement."""
    sizes = DEFAULT_SIZES if sizes is None else sizes
    pairs = [] if pairs is None else pairs
    if len(pairs) > len(sizes):
        fail(
            parser,
            f"--pairs has {len(pairs)} values for {len(sizes)} size(s): give one per size, "
            "or fewer (the later sizes take their default)",
        )
    rows = [
        (size, pairs[i] if i < len(pairs) else default_pairs(size)) for i, size in enumerate(sizes)
    ]
    for size, n in rows:
        if size < 1 or n < 1:
            fail(parser, f"size {size} with {n} pairs: both must be positive")
        try:
            make_spec(preset="lsd", n=n, size=size, seed=1, shard_size=max(n // 8, 1))
        except VsbenchError as exc:
            fail(parser, f"size {size} with {n} pairs: {exc}")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", help=f"default: {DEFAULT_SIZES}")
    parser.add_argument(
        "--pairs",
        type=int,
        nargs="+",
        help="pairs per size, in the order of --sizes; sizes without one take their default "
        f"({', '.join(f'{n} at {s}²' for s, n in DEFAULT_PAIRS.items())}, else the nearest's)",
    )
    args = parser.parse_args()
    rows = plan(parser, args.sizes, args.pairs)
    load_before = os.getloadavg()[0]
    # Each row is printed as soon as it is measured, so that a later failure loses nothing.
    print(f"CPU cores: {os.cpu_count()}, load average before: {load_before:.2f}")
    print(HEADER)
    print("|" + "---|" * 7, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["VSBENCH_HOME"] = str(Path(tmp) / "home")
        for size, pairs in rows:
            raw = raw_renders_per_s(size, max(pairs // 4, 50))
            shard = max(pairs // 8, 1)
            one = generate_pairs_per_s(size, pairs, shard, 1, Path(tmp))
            two = generate_pairs_per_s(size, pairs, shard, 2, Path(tmp))
            print(
                f"| {size}² | {pairs} | {raw:.1f} | {one:.1f} | {two:.1f} "
                f"| {one / (raw / 2):.2f} | {two / one:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
