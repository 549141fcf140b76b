"""Training throughput of ``vsbench train``'s code path against a bare hand-written loop.

Both train ``ours_resnet18`` (random init, pose head, Adam, the reference MSE loss) on the same
synthetic pairs with the same batches, memory layout (channels-last) and precision, and time
the wall clock between the ends of consecutive training batches after a warm-up (data loading
included, validation excluded). The target is a ratio of at least 0.95.

    python benchmarks/bench_train.py --size 64 --pairs 704 --epochs 2
    python benchmarks/bench_train.py --sizes 32 64 --pairs 96

Any subset of the options works: a size that --pairs gives no count for takes the default.
Each size's row is printed as soon as it is measured.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time
from typing import NoReturn

import torch

from vsbench.errors import VsbenchError
from vsbench.losses import MseLoss
from vsbench.models.factory import create_model
from vsbench.models.modules import images_to_input
from vsbench.training.data import SyntheticPairs, channel_stats, make_loader, split_train_val
from vsbench.training.train import resolve_precision, train

ENCODER = "ours_resnet18"
WARMUP = 2


def lightning_path(data: SyntheticPairs, args: argparse.Namespace, precision: str) -> float:
    with tempfile.TemporaryDirectory() as out:
        summary = train(
            ENCODER,
            data,
            out,
            epochs=args.epochs,
            finetune_epochs=0,
            batch_size=args.batch_size,
            pretrained=False,
            precision=precision,
            accelerator="cpu",
            devices=1,
            progress=False,
            seed=args.seed,
        )
    return summary.train_samples_per_s


def bare_loop(data: SyntheticPairs, args: argparse.Namespace, precision: str) -> float:
    torch.manual_seed(args.seed)
    train_set, _ = split_train_val(data, 0.1, args.seed)
    mean, std = channel_stats(train_set, 2048, args.seed)
    model = create_model(ENCODER, ["pose"]).train()
    model.set_normalization(mean, std)
    model = model.to(memory_format=torch.channels_last)
    # The same optimizer as the Lightning module: fused Adam.
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=4e-5, fused=True)
    loss_fn = MseLoss()
    autocast = (
        torch.autocast("cpu", dtype=torch.bfloat16)
        if precision == "bf16-mixed"
        else contextlib.nullcontext()
    )
    samples, seconds, batches = 0, 0.0, 0
    for epoch in range(args.epochs):
        last = None
        for current, reference, label, _ in make_loader(
            train_set, args.batch_size, shuffle=True, seed=args.seed + epoch
        ):
            with autocast:
                prediction = model(images_to_input(current), images_to_input(reference))["pose"]
            loss = loss_fn(prediction.float(), label)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            now = time.perf_counter()
            batches += 1
            if last is not None and batches > WARMUP:
                seconds += now - last
                samples += label.shape[0]
            last = now
    return samples / seconds


DEFAULT_SIZES = [64]
DEFAULT_PAIRS = 704  # at each size that --pairs gives no count for
# ours_resnet18's stem (1/4) and its trunk's three 2x2 poolings need images of at least 32².
MIN_SIZE = 32
VAL_FRACTION = 0.1  # both paths split off the quick profile's validation share
HEADER = (
    "| size | pairs | vsbench train samples/s | bare loop samples/s (1st, 2nd) | ratio (>= 0.95) |"
)


def fail(parser: argparse.ArgumentParser, message: str) -> NoReturn:
    """Stop with a one-line error (exit code 2), as argparse does but without the usage."""
    parser.exit(2, f"{parser.prog}: error: {message}\n")


def timed_batches(pairs: int, batch_size: int, epochs: int) -> int:
    """How many training batches both timers count: those after the ``WARMUP`` first ones,
    except the first of each epoch (its time would include the epoch's start)."""
    n_val = min(pairs - 1, max(1, round(pairs * VAL_FRACTION)))  # as split_train_val
    per_epoch = -(-(pairs - n_val) // batch_size)
    return sum(1 for b in range(per_epoch * epochs) if b >= WARMUP and b % per_epoch != 0)


def plan(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list[tuple[int, int]]:
    """``(size, pairs)`` per row: --pairs given fewer times than --sizes leaves the later sizes
    the default count; anything that cannot be measured stops here, before any measurement."""
    sizes = DEFAULT_SIZES if args.sizes is None else args.sizes
    pairs = [] if args.pairs is None else args.pairs
    if len(pairs) > len(sizes):
        fail(
            parser,
            f"--pairs has {len(pairs)} values for {len(sizes)} size(s): give one per size, "
            "or fewer (the later sizes take the default)",
        )
    if args.epochs < 1 or args.batch_size < 1:
        fail(parser, f"--epochs {args.epochs} --batch-size {args.batch_size}: both must be >= 1")
    rows = [(size, pairs[i] if i < len(pairs) else DEFAULT_PAIRS) for i, size in enumerate(sizes)]
    for size, n in rows:
        if size < MIN_SIZE:
            fail(parser, f"size {size}: {ENCODER} needs images of at least {MIN_SIZE}²")
        if n < 2 or timed_batches(n, args.batch_size, args.epochs) < 1:
            fail(
                parser,
                f"{n} pairs at size {size}, batch {args.batch_size}, {args.epochs} epoch(s): "
                f"no training batch is left to time after the {WARMUP} warm-up ones; "
                "give more --pairs or --epochs, or a smaller --batch-size",
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes", "--size", dest="sizes", type=int, nargs="+", help=f"default: {DEFAULT_SIZES}"
    )
    parser.add_argument(
        "--pairs",
        type=int,
        nargs="+",
        help="synthetic pairs per size, in the order of --sizes; sizes without one take "
        f"{DEFAULT_PAIRS}",
    )
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--precision", default="auto")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="one JSON object per line and size")
    args = parser.parse_args()
    rows = plan(parser, args)
    try:
        precision = resolve_precision(args.precision, "cpu")
    except VsbenchError as exc:
        fail(parser, str(exc))

    threads = torch.get_num_threads()
    # Each row is printed as soon as it is measured, so that a later failure loses nothing.
    if not args.json:
        print(f"{ENCODER}, batch {args.batch_size}, {precision}, {threads} threads")
        print(HEADER)
        print("|" + "---|" * 5, flush=True)
    for size, pairs in rows:
        data = SyntheticPairs(pairs, size, seed=args.seed)
        # Alternate the two so that drift in a shared machine's speed hits both alike.
        bare_first = bare_loop(data, args, precision)
        vsbench_path = lightning_path(data, args, precision)
        bare_second = bare_loop(data, args, precision)
        bare = (bare_first + bare_second) / 2
        ratio = vsbench_path / bare
        if args.json:
            result = {
                "encoder": ENCODER,
                "size": size,
                "pairs": pairs,
                "batch_size": args.batch_size,
                "precision": precision,
                "torch_threads": threads,
                "bare_samples_per_s": [round(bare_first, 2), round(bare_second, 2)],
                "vsbench_samples_per_s": round(vsbench_path, 2),
                "ratio": round(ratio, 3),
                "target": 0.95,
            }
            print(json.dumps(result), flush=True)
        else:
            print(
                f"| {size}² | {pairs} | {vsbench_path:.1f} | {bare:.1f} "
                f"({bare_first:.1f}, {bare_second:.1f}) | {ratio:.3f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
