"""Servo throughput with render workers: episode-steps/s with 1 and with 2 workers.

Both runs servo the same episodes (same seed) with the same method; the wall clock runs from
the start of the episodes to the last final render, worker start-up included, policy and scene
loading excluded. The policy runs in this process; only the renders go to the workers.

Target: 2 workers reach at least 1.7x the episode-steps/s of 1 worker (100 proximal episodes
at 64² on 2 idle cores).

    python benchmarks/bench_servo_workers.py
    python benchmarks/bench_servo_workers.py --episodes 20 --steps 20
    python benchmarks/bench_servo_workers.py --method lsd_only --checkpoint RUN

Prints one row per worker count, then the ratio as the last line.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

from vsbench.errors import VsbenchError  # noqa: E402
from vsbench.servo.control import ServoSettings  # noqa: E402
from vsbench.servo.runner import ServoRun, load_policy, run_episodes  # noqa: E402

WORKER_COUNTS = (1, 2)
TARGET = 1.7


def measure(args: argparse.Namespace) -> list[ServoRun]:
    """One run per worker count, on the same scene, policy and episodes."""
    from vsbench import plugins

    policy = load_policy(args.method, args.checkpoint)
    size = args.size or policy.image_size or 64
    settings = ServoSettings(steps=args.steps)
    runs = []
    with plugins.get("scene", args.scene).obj(seed=args.seed, size=size) as scene:
        for workers in WORKER_COUNTS:
            run = run_episodes(
                scene,
                policy,
                args.scenario,
                args.episodes,
                settings,
                seed=args.seed,
                method=args.method,
                workers=workers,
            )
            steps = sum(len(e.photometric) for e in run.episodes)
            print(
                f"| {workers} | {args.method} | {args.episodes} | {args.steps} | {size} "
                f"| {steps} | {run.wall_s:.2f} | {run.steps_per_s:.1f} |",
                flush=True,
            )
            runs.append(run)
    return runs


def positive(text: str) -> int:
    value = int(text) if text.lstrip("-").isdigit() else 0
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got '{text}'")
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=positive, default=100)
    parser.add_argument("--steps", type=positive, default=50)
    parser.add_argument("--size", type=positive, help="image side (default: the method's, or 64)")
    parser.add_argument("--method", default="oracle")
    parser.add_argument("--checkpoint", metavar="RUN", help="artifact folder of a fitted method")
    parser.add_argument("--scenario", default="proximal")
    parser.add_argument("--scene", default="tabletop")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print("| workers | method | episodes | steps | size | episode-steps | wall s | steps/s |")
    print("|---|---|---|---|---|---|---|---|")
    try:
        one, two = measure(args)
    except VsbenchError as error:
        print(f"bench_servo_workers: error: {error}", file=sys.stderr)
        return error.exit_code
    same = [e.to_dict(True) for e in one.episodes] == [e.to_dict(True) for e in two.episodes]
    ratio = two.steps_per_s / one.steps_per_s if one.steps_per_s > 0 else float("nan")
    print(
        f"2 workers / 1 worker: {ratio:.2f}x (target >= {TARGET:.2f}), "
        f"same traces: {'yes' if same else 'NO'}"
    )
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
