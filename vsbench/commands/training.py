"""``vsbench train`` and ``vsbench evaluate``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from vsbench.commands.arguments import non_negative_int
from vsbench.errors import UsageError


def _pretrained(value: str) -> bool | str:
    """``--pretrained``: True (cached ImageNet weights), "fetch" (download them first where
    none are cached), False (random init) or an existing weights file."""
    lowered = value.lower()
    if lowered in ("true", "yes", "1", "imagenet"):
        return True
    if lowered == "fetch":
        return "fetch"
    if lowered in ("false", "no", "0", "none", "random"):
        return False
    if not Path(value).is_file():
        raise UsageError(
            f"--pretrained {value}: expected true, fetch, false or an existing weights file"
        )
    return value


def _devices(value: str) -> int | str:
    return int(value) if value.isdigit() else value


def cmd_train(args: argparse.Namespace) -> int:
    from vsbench.profiles import get_profile
    from vsbench.training.train import train

    overrides = {
        "epochs": args.epochs,
        "finetune_epochs": args.finetune_epochs,
        "batch_size": args.batch_size,
        "lr": args.lr,
        "loss": args.loss,
        "num_workers": args.num_workers,
        "warmup_steps": args.warmup_steps,
    }
    result = train(
        args.encoder,
        args.data,
        args.out,
        schedule=get_profile(args.profile).training,
        val_data=args.val_data,
        seed=args.seed,
        pretrained=None if args.pretrained is None else _pretrained(args.pretrained),
        allow_random_init=True if args.allow_random_init else None,
        precision=args.precision,
        accelerator=args.accelerator,
        devices=_devices(args.devices),
        strategy=args.strategy,
        num_nodes=args.num_nodes,
        progress=not args.quiet,
        swap_fraction=args.swap_fraction,
        zero_fraction=args.zero_fraction,
        init_from=args.init_from,
        max_train_pairs=args.max_train_pairs,
        heads_only=args.heads_only,
        **overrides,
    )
    best = result.best
    print(
        f"{args.encoder}: best epoch {result.best_epoch}, validation RL {result.val_rl:.6f} "
        f"(constant predictor {result.constant_predictor_val['rl']:.6f}), "
        f"median {best.get('val_median_t_m', float('nan')):.4f} m / "
        f"{best.get('val_median_r_rad', float('nan')):.4f} rad; "
        f"{result.train_samples_per_s:.1f} samples/s ({result.precision}); wrote {args.out}"
    )
    return 0


def _with_ci(value: float | None, ci: tuple[float, float] | None) -> str:
    """``0.006100  95% CI [0.005800, 0.006400]``; a dash where there is no value."""
    if value is None:
        return "—"
    if ci is None:
        return f"{value:.6f}"
    return f"{value:.6f}  95% CI [{ci[0]:.6f}, {ci[1]:.6f}]"


def cmd_evaluate(args: argparse.Namespace) -> int:
    from vsbench.training.train import evaluate

    scores = evaluate(
        args.run,
        args.data,
        batch_size=args.batch_size,
        precision=args.precision,
        device=args.device,
        seed=args.seed,
    )
    if args.json:
        print(json.dumps(scores.to_dict(), indent=2))
        return 0
    constant = "—" if scores.constant_rl is None else f"{scores.constant_rl:.6f}"
    batch1 = "—" if scores.ms_per_pair_batch1 is None else f"{scores.ms_per_pair_batch1:.2f}"
    print(f"{scores.encoder} on {scores.data} ({scores.n} pairs, {scores.precision})")
    print(f"  RL            {_with_ci(scores.rl, scores.rl_ci)}   (constant predictor {constant})")
    shuffled = _with_ci(scores.rl_shuffled, scores.rl_shuffled_ci)
    what = (
        "(needs 2 pairs or more)"
        if scores.rl_shuffled is None
        else "(each pair with another pair's I*)"
    )
    print(f"  RL shuffled   {shuffled}   {what}")
    print(f"  median t err  {scores.median_t_m:.4f} m")
    print(f"  median r err  {scores.median_r_rad:.4f} rad")
    print(
        f"  inference     {scores.ms_per_pair:.2f} ms/pair at batch {scores.batch_size}, "
        f"{batch1} ms/pair at batch 1"
    )
    return 0


def add_commands(subparsers: Any) -> None:
    """Add ``train`` and ``evaluate`` to the top-level ``vsbench`` parser."""
    from vsbench.profiles import profile_help, profile_names
    from vsbench.training.precision import PRECISIONS

    train = subparsers.add_parser("train", help="train an encoder with a pose head")
    train.add_argument("--encoder", required=True, help="e.g. ours_resnet18 (vsbench models list)")
    train.add_argument("--data", required=True, help="training dataset folder")
    train.add_argument("--val-data", help="validation dataset folder (default: split off --data)")
    train.add_argument("--out", required=True, help="run folder to write")
    train.add_argument(
        "--profile",
        default="quick",
        choices=profile_names(),
        help=f"training schedule of this profile: {profile_help()}",
    )
    train.add_argument("--epochs", type=int, help="stage-1 epochs (default: the profile's)")
    train.add_argument("--finetune-epochs", type=int, help="stage-2 epochs at the lower rate")
    train.add_argument("--batch-size", type=int)
    train.add_argument("--lr", type=float, help="stage-1 learning rate")
    train.add_argument("--loss", choices=["mse", "eq1", "auto"])
    train.add_argument("--num-workers", type=int, help="data loader worker processes")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--swap-fraction",
        type=float,
        default=0.0,
        help="share of pairs served swapped, with the inverse label (0)",
    )
    train.add_argument(
        "--zero-fraction",
        type=float,
        default=0.0,
        help="share of pairs served as (I*, I*) with label 0 (0)",
    )
    train.add_argument("--init-from", help="start from this run folder's weights (same encoder)")
    train.add_argument(
        "--warmup-steps",
        type=non_negative_int("--warmup-steps"),
        help="with --init-from: optimizer steps over which the rate ramps up linearly to --lr, "
        "so the first full-rate steps do not undo the trained weights (0: none; default: the "
        "profile's)",
    )
    train.add_argument(
        "--heads-only",
        action="store_true",
        help="train the heads (FC layers) alone, the encoder frozen (needs --init-from)",
    )
    train.add_argument(
        "--max-train-pairs", type=int, help="train on a seeded random subset of this many pairs"
    )
    train.add_argument(
        "--pretrained",
        help="true (cached ImageNet weights), fetch (download them first where none are "
        "cached: vsbench weights fetch), false or a weights file (default: the profile's)",
    )
    train.add_argument(
        "--allow-random-init",
        action="store_true",
        help="start from random init where no ImageNet weights are cached",
    )
    train.add_argument(
        "--precision",
        default="auto",
        choices=list(PRECISIONS),
        help="auto: bf16 autocast on CPUs with native bf16, else fp32",
    )
    train.add_argument("--accelerator", default="auto", help="Lightning accelerator")
    train.add_argument("--devices", default="auto", help="Lightning devices")
    train.add_argument("--strategy", default="auto", help="Lightning strategy, e.g. ddp")
    train.add_argument("--num-nodes", type=int, default=1)
    train.add_argument("--quiet", action="store_true", help="no progress bar or model summary")
    train.set_defaults(handler=cmd_train)

    evaluate = subparsers.add_parser("evaluate", help="score a trained run on a dataset")
    evaluate.add_argument("run", help="run folder written by vsbench train, or a checkpoint")
    evaluate.add_argument("--data", required=True, help="dataset folder to score on")
    evaluate.add_argument("--batch-size", type=int, default=64)
    evaluate.add_argument("--precision", default="auto", choices=list(PRECISIONS))
    evaluate.add_argument("--device", default="cpu", help="cpu or cuda")
    evaluate.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the shuffled references and of the bootstrap resamples (0)",
    )
    evaluate.add_argument("--json", action="store_true", help="machine-readable output")
    evaluate.set_defaults(handler=cmd_evaluate)
