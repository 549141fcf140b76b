"""Each test pair's loss under a trained run, in the test set's order.

A board compares two rows pair by pair over the test set they share
(``vsbench.leaderboard.seeds``), which needs every pair's loss, not only their mean (RL). The
regression task stores them beside the run's scores; the losses are ``vsbench.metrics.
pair_losses`` of the same predictions ``evaluate`` makes (same precision), so their mean is
the run's RL.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def run_pair_losses(
    run: str | Path, data: str | Path | Any, *, batch_size: int = 64, precision: str = "auto"
) -> np.ndarray:
    """The loss of every pair of ``data`` (a dataset folder or a loaded dataset) under the best
    checkpoint of run folder ``run``, on the CPU."""
    import torch

    from vsbench.metrics import pair_losses
    from vsbench.models.checkpoint import load_checkpoint
    from vsbench.models.modules import images_to_input
    from vsbench.quiet import library_output
    from vsbench.training.data import load_pairs, make_loader
    from vsbench.training.precision import resolve_precision
    from vsbench.training.train import _autocast

    model, _ = load_checkpoint(run)
    model = model.to(memory_format=torch.channels_last).eval()
    dataset = load_pairs(data) if isinstance(data, (str, Path)) else data
    precision = resolve_precision(precision, "cpu")
    predictions, labels = [], []
    with library_output(), torch.inference_mode():
        for current, reference, label, _ in make_loader(dataset, batch_size, shuffle=False, seed=0):
            with _autocast(precision, torch.device("cpu")):
                outputs = model(images_to_input(current), images_to_input(reference))
            predictions.append(outputs["pose"].float())
            labels.append(label)
    return pair_losses(torch.cat(predictions), torch.cat(labels))
