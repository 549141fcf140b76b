"""``vsbench transfer``: fine-tune a method's pose heads on a few pairs of another scene."""

from __future__ import annotations

import argparse
from typing import Any

from vsbench.commands.arguments import non_negative_int, positive_int


def cmd_transfer(args: argparse.Namespace) -> int:
    from vsbench.training.transfer import TransferSettings, transfer_heads

    settings = TransferSettings(
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        warmup_steps=args.warmup_steps,
    )
    record = transfer_heads(
        args.artifact,
        args.data,
        args.out,
        settings=settings,
        seed=args.seed,
        precision=args.precision,
        progress=not args.quiet,
    )
    tuned = ", ".join(record["fine_tuned"]) or "none"
    copied = f"; copied {', '.join(record['copied'])} as they were" if record["copied"] else ""
    print(
        f"fine-tuned the heads of {tuned} on {record['pairs']} pairs "
        f"({settings.epochs} epochs){copied}; wrote {args.out}"
    )
    return 0


def add_commands(subparsers: Any) -> None:
    """Add the ``transfer`` command to the top-level ``vsbench`` parser."""
    from vsbench.training.precision import PRECISIONS
    from vsbench.training.transfer import (
        TRANSFER_BATCH_SIZE,
        TRANSFER_EPOCHS,
        TRANSFER_LR,
        TRANSFER_WARMUP_STEPS,
    )

    transfer = subparsers.add_parser(
        "transfer",
        help="fine-tune a method's pose heads on pairs of another scene",
        description="Fine-tune only the FC layers (the pose heads) of every network in a method "
        "artifact on a few pairs, e.g. 100 collected through an arm scene, as the paper did "
        "before servoing its real UR10; write a new artifact of the same method.",
    )
    transfer.add_argument("artifact", help="the method artifact folder (what its fit wrote)")
    transfer.add_argument("--data", required=True, help="the transfer pairs (a dataset folder)")
    transfer.add_argument("--out", required=True, help="the new artifact folder")
    transfer.add_argument(
        "--epochs",
        type=positive_int("--epochs"),
        default=TRANSFER_EPOCHS,
        help=f"epochs over the pairs ({TRANSFER_EPOCHS})",
    )
    transfer.add_argument(
        "--batch-size",
        type=positive_int("--batch-size"),
        default=TRANSFER_BATCH_SIZE,
        help=f"({TRANSFER_BATCH_SIZE})",
    )
    transfer.add_argument("--lr", type=float, default=TRANSFER_LR, help=f"({TRANSFER_LR:g})")
    transfer.add_argument(
        "--warmup-steps",
        type=non_negative_int("--warmup-steps"),
        default=TRANSFER_WARMUP_STEPS,
        help="optimizer steps over which the rate ramps up linearly to --lr, so the first "
        f"full-rate steps do not undo the trained heads (0: none; {TRANSFER_WARMUP_STEPS})",
    )
    transfer.add_argument("--seed", type=int, default=0)
    transfer.add_argument("--precision", default="auto", choices=list(PRECISIONS))
    transfer.add_argument("--quiet", action="store_true", help="no progress bar")
    transfer.set_defaults(handler=cmd_transfer)
