"""A PNG grid of a dataset's pairs with their labels, for a quick look."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vsbench.atomic import atomic_write
from vsbench.data.dataset import load_dataset
from vsbench.errors import UsageError

DOMAIN_NAMES = {0: "lsd", 1: "ssd"}


def show_dataset(path: str | Path, out: str | Path, n: int = 8, seed: int = 0) -> Path:
    """Draw ``n`` pairs picked at random (from ``seed``) as a grid: current | reference, with
    the label (t in cm, θu in degrees) and domain of each."""
    if n <= 0:
        raise UsageError(f"--n must be a positive integer, got {n}")
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise UsageError(f"--out {out}: the grid is written as PNG, give a name ending in .png")
    if out.is_dir():
        raise UsageError(f"--out {out}: is a directory, give a file name ending in .png")
    dataset = load_dataset(path)
    count = min(n, len(dataset))
    picks = np.sort(np.random.default_rng(seed).choice(len(dataset), count, replace=False))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = min(count, 4)
    rows = -(-count // columns)
    figure, axes = plt.subplots(
        rows, 2 * columns, figsize=(2 * columns * 1.6, rows * 2.5), squeeze=False
    )
    for ax in axes.flat:
        ax.axis("off")
    for k, index in enumerate(picks):
        current, reference, label, domain = dataset[int(index)]
        row, col = divmod(k, columns)
        left, right = axes[row, 2 * col], axes[row, 2 * col + 1]
        left.imshow(current)
        right.imshow(reference)
        t = label[:3] * 100
        r = np.degrees(label[3:])
        left.set_title(f"#{index} {DOMAIN_NAMES.get(domain, domain)}  I", fontsize=7)
        right.set_title("I*", fontsize=7)
        left.text(
            0.0,
            -0.04,
            f"t [{t[0]:.1f} {t[1]:.1f} {t[2]:.1f}] cm\nθu [{r[0]:.1f} {r[1]:.1f} {r[2]:.1f}]°",
            transform=left.transAxes,
            fontsize=6,
            va="top",
        )
    figure.suptitle(f"{Path(path).name}: {count} of {len(dataset)} pairs", fontsize=9)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        atomic_write(out, lambda temp: figure.savefig(temp, dpi=110))
    finally:
        plt.close(figure)
    return out
