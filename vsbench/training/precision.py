"""Which numeric precision training and inference run in."""

from __future__ import annotations

from vsbench.errors import UsageError

# Lightning's names: fp32, bf16 autocast, fp16 autocast (GPUs).
PRECISIONS = ("auto", "32-true", "bf16-mixed", "16-mixed")


def resolve_precision(precision: str, accelerator: str = "auto") -> str:
    """``auto``: bf16 autocast on a CPU with native bf16 (AMX / AVX-512 BF16), else fp32."""
    from vsbench.hardware import cpu_has_fast_bf16

    if precision not in PRECISIONS:
        raise UsageError(f"unknown precision '{precision}' (allowed: {', '.join(PRECISIONS)})")
    if precision != "auto":
        return precision
    if accelerator == "cpu":
        on_cpu = True
    else:
        import torch

        on_cpu = accelerator == "auto" and not torch.cuda.is_available()
    return "bf16-mixed" if on_cpu and cpu_has_fast_bf16() else "32-true"
