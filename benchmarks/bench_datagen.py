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
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from vsbench.data.generate import generate_dataset, make_spec  # noqa: E402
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 224])
    parser.add_argument("--pairs", type=int, nargs="+", default=[800, 240], help="per size")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["VSBENCH_HOME"] = str(Path(tmp) / "home")
        for size, pairs in zip(args.sizes, args.pairs, strict=True):
            raw = raw_renders_per_s(size, max(pairs // 4, 50))
            shard = max(pairs // 8, 1)
            one = generate_pairs_per_s(size, pairs, shard, 1, Path(tmp))
            two = generate_pairs_per_s(size, pairs, shard, 2, Path(tmp))
            rows.append((size, pairs, raw, one, two))
    print(f"CPU cores: {os.cpu_count()}, load average before: {load_before:.2f}")
    header = (
        "| size | pairs | raw renders/s | 1 worker pairs/s | 2 workers pairs/s "
        "| 1w / (raw/2) (>= 0.80) | 2w / 1w (>= 1.70) |"
    )
    print(header)
    print("|" + "---|" * 7)
    for size, pairs, raw, one, two in rows:
        print(
            f"| {size}² | {pairs} | {raw:.1f} | {one:.1f} | {two:.1f} "
            f"| {one / (raw / 2):.2f} | {two / one:.2f} |"
        )


if __name__ == "__main__":
    main()
