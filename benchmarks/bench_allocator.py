"""Training speed with glibc malloc's defaults against the settings the vsbench command starts
with (vsbench/allocator.py).

Each measurement is a fresh process, since glibc reads its settings only at start: it trains
an encoder (random init, pose head, fused Adam, the reference MSE loss, channels-last, the
precision ``vsbench train`` picks) on synthetic pairs and times the batches after a warm-up.
The two settings alternate, round after round, so that drift in a shared machine's speed hits
both alike. Besides samples/s it reports the page faults per batch, the share of the CPU time
spent in the kernel, and the peak resident memory: the price of keeping freed memory.

    python benchmarks/bench_allocator.py
    python benchmarks/bench_allocator.py --encoders ours_resnet18 --batches 20 --rounds 3
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import statistics
import subprocess
import sys
import time

DEFAULT_ENCODERS = ["single_vgg16", "ours_resnet18"]
WARMUP = 2


def measure(args: argparse.Namespace) -> dict[str, float]:
    """Train ``args.child`` in this process and return its figures."""
    import torch

    from vsbench.losses import MseLoss
    from vsbench.models.factory import create_model
    from vsbench.models.modules import images_to_input
    from vsbench.training.data import SyntheticPairs, make_loader
    from vsbench.training.train import resolve_precision

    torch.manual_seed(0)
    precision = resolve_precision(args.precision, "cpu")
    data = SyntheticPairs(args.batch_size * (WARMUP + args.batches), args.size, seed=0)
    model = create_model(args.child, ["pose"]).train().to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4, fused=True)
    loss_fn = MseLoss()
    autocast = (
        torch.autocast("cpu", dtype=torch.bfloat16)
        if precision == "bf16-mixed"
        else contextlib.nullcontext()
    )
    start = None
    for batch, (current, reference, label, _) in enumerate(
        make_loader(data, args.batch_size, shuffle=True, seed=0)
    ):
        if batch == WARMUP:
            start = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
        with autocast:
            prediction = model(images_to_input(current), images_to_input(reference))["pose"]
        loss = loss_fn(prediction.float(), label)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    assert start is not None
    seconds = time.perf_counter() - start[0]
    end = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (end.ru_utime - start[1].ru_utime) + (end.ru_stime - start[1].ru_stime)
    return {
        "precision": precision,
        "threads": torch.get_num_threads(),
        "samples_per_s": args.batch_size * args.batches / seconds,
        "faults_per_batch": (end.ru_minflt - start[1].ru_minflt) / args.batches,
        "kernel_share": (end.ru_stime - start[1].ru_stime) / cpu if cpu else 0.0,
        "peak_rss_mib": end.ru_maxrss / 1024,  # Linux reports KiB
    }


def environment(tuned: bool) -> dict[str, str]:
    from vsbench.allocator import TUNABLES

    env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    if tuned:
        env["GLIBC_TUNABLES"] = TUNABLES
    return env


def run_child(encoder: str, tuned: bool, args: argparse.Namespace) -> dict[str, float]:
    command = [sys.executable, __file__, "--child", encoder, "--size", str(args.size)]
    command += ["--batch-size", str(args.batch_size), "--batches", str(args.batches)]
    command += ["--precision", args.precision]
    done = subprocess.run(
        command, env=environment(tuned), capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines() or [f"exit code {done.returncode}"]
        sys.exit(f"bench_allocator: {encoder} failed: {lines[-1]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--encoders", nargs="+", default=DEFAULT_ENCODERS)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--batches", type=int, default=10, help="timed, after 2 warm-up ones")
    parser.add_argument("--rounds", type=int, default=2, help="alternations of the two settings")
    parser.add_argument("--precision", default="auto")
    parser.add_argument("--json", action="store_true", help="one JSON object per encoder")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args)))
        return
    if min(args.size, args.batch_size, args.batches, args.rounds) < 1:
        parser.error("--size, --batch-size, --batches and --rounds must all be >= 1")

    if not args.json:
        print(f"batch {args.batch_size}, {args.size}², {args.batches} timed batches per process")
        print(
            "| encoder | precision | samples/s: defaults | samples/s: vsbench | ratio "
            "| faults/batch | kernel share | peak RSS MiB |"
        )
        print("|" + "---|" * 8, flush=True)
    for encoder in args.encoders:
        runs: dict[bool, list[dict[str, float]]] = {False: [], True: []}
        for _ in range(args.rounds):
            for tuned in (False, True):
                runs[tuned].append(run_child(encoder, tuned, args))
        speed = {t: statistics.mean(r["samples_per_s"] for r in runs[t]) for t in runs}
        faults = {t: statistics.mean(r["faults_per_batch"] for r in runs[t]) for t in runs}
        kernel = {t: statistics.mean(r["kernel_share"] for r in runs[t]) for t in runs}
        rss = {t: max(r["peak_rss_mib"] for r in runs[t]) for t in runs}
        precision = runs[True][0]["precision"]
        if args.json:
            result = {
                "encoder": encoder,
                "precision": precision,
                "threads": runs[True][0]["threads"],
                "samples_per_s": {
                    "defaults": [round(r["samples_per_s"], 2) for r in runs[False]],
                    "vsbench": [round(r["samples_per_s"], 2) for r in runs[True]],
                },
                "ratio": round(speed[True] / speed[False], 3),
                "faults_per_batch": {"defaults": faults[False], "vsbench": faults[True]},
                "kernel_share": {"defaults": kernel[False], "vsbench": kernel[True]},
                "peak_rss_mib": {"defaults": rss[False], "vsbench": rss[True]},
            }
            print(json.dumps(result), flush=True)
            continue
        print(
            f"| {encoder} | {precision} | {speed[False]:.1f} | {speed[True]:.1f} "
            f"| {speed[True] / speed[False]:.2f} | {faults[False]:,.0f} → {faults[True]:,.0f} "
            f"| {kernel[False]:.0%} → {kernel[True]:.0%} | {rss[False]:,.0f} → {rss[True]:,.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
