"""Training throughput of ``vsbench train``'s code path against a bare hand-written loop.

Both train ``ours_resnet18`` (random init, pose head, Adam, the reference MSE loss) on the same
synthetic pairs with the same batches, memory layout (channels-last) and precision, and time
the wall clock between the ends of consecutive training batches after a warm-up (data loading
included, validation excluded). The target is a ratio of at least 0.95.

    python benchmarks/bench_train.py --size 64 --pairs 704 --epochs 2
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time

import torch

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--pairs", type=int, default=704)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--precision", default="auto")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    precision = resolve_precision(args.precision, "cpu")
    data = SyntheticPairs(args.pairs, args.size, seed=args.seed)
    # Alternate the two so that drift in a shared machine's speed hits both alike.
    bare_first = bare_loop(data, args, precision)
    vsbench_path = lightning_path(data, args, precision)
    bare_second = bare_loop(data, args, precision)
    bare = (bare_first + bare_second) / 2
    result = {
        "encoder": ENCODER,
        "size": args.size,
        "batch_size": args.batch_size,
        "precision": precision,
        "torch_threads": torch.get_num_threads(),
        "bare_samples_per_s": [round(bare_first, 2), round(bare_second, 2)],
        "vsbench_samples_per_s": round(vsbench_path, 2),
        "ratio": round(vsbench_path / bare, 3),
        "target": 0.95,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{ENCODER} {args.size}², batch {args.batch_size}, {precision}, "
            f"{result['torch_threads']} threads: vsbench train {vsbench_path:.1f} samples/s, "
            f"bare loop {bare:.1f} samples/s ({bare_first:.1f}, {bare_second:.1f}); "
            f"ratio {result['ratio']:.3f} (target >= 0.95)"
        )


if __name__ == "__main__":
    main()
