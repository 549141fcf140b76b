"""Training data: loading datasets, train/validation splits, batches, input statistics.

A dataset is anything with ``len()``, ``ds[i] -> (current uint8 HxWx3, reference uint8 HxWx3,
label float32 (6,), domain int)`` and ``labels`` (N, 6), as ``vsbench.data.dataset`` loads.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vsbench.errors import UsageError
from vsbench.geometry import inverse_label
from vsbench.methods import MODE_SSD


class PairSubset:
    """The pairs of ``dataset`` at ``indices``, with their ``labels`` and ``domains``."""

    def __init__(self, dataset: Any, indices: Sequence[int]) -> None:
        self.dataset = dataset
        self.indices = np.asarray(indices, dtype=np.int64)
        self.labels = np.asarray(dataset.labels, dtype=np.float32)[self.indices]
        domains = getattr(dataset, "domains", None)
        self.domains = None if domains is None else np.asarray(domains)[self.indices]

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> tuple[Any, Any, Any, int]:
        return self.dataset[int(self.indices[i])]


class SwappedAndZeroPairs:
    """Training pairs with two free augmentations, drawn afresh each time a pair is read.

    With probability ``swap`` a pair (I, I*) is served as (I*, I) with the inverse label
    (``vsbench.geometry.inverse_label``); with probability ``zero`` it is served as (I*, I*)
    with the label 0. Neither needs a render. Both teach what a servo loop relies on near the
    goal: zero pose for identical images, and an estimate that flips with the pair's order.
    ``labels`` stay those of the wrapped pairs (they feed the label statistics).
    """

    def __init__(self, dataset: Any, swap: float, zero: float, seed: int) -> None:
        for name, value in (("swap_fraction", swap), ("zero_fraction", zero)):
            if not 0.0 <= value <= 1.0:
                raise UsageError(f"{name} must be in [0, 1], got {value!r}")
        if swap + zero > 1.0:
            raise UsageError(f"swap_fraction + zero_fraction must be <= 1, got {swap + zero:g}")
        self.dataset = dataset
        self.swap = swap
        self.zero = zero
        self.labels = dataset.labels
        self.domains = getattr(dataset, "domains", None)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int) -> tuple[Any, Any, Any, int]:
        current, reference, label, domain = self.dataset[i]
        draw = self.rng.random()
        if draw < self.zero:
            return reference, reference, np.zeros(6, dtype=np.float32), MODE_SSD
        if draw < self.zero + self.swap:
            return reference, current, inverse_label(np.asarray(label, dtype=np.float32)), domain
        return current, reference, label, domain


def load_pairs(path: str | Path) -> Any:
    """The dataset stored in folder ``path`` (see ``vsbench.data.dataset``)."""
    path = Path(path)
    if not (path / "manifest.json").is_file():
        raise UsageError(f"{path} is not a dataset folder (no manifest.json in it)")
    try:
        from vsbench.data.dataset import load_dataset
    except ImportError as exc:
        raise UsageError(f"cannot load dataset {path}: {exc}") from exc
    return load_dataset(path)


def split_train_val(dataset: Any, fraction: float, seed: int) -> tuple[PairSubset, PairSubset]:
    """A seeded random split: ``fraction`` of the pairs (at least one) for validation."""
    n = len(dataset)
    if n < 2:
        raise UsageError(f"a dataset of {n} pairs cannot be split into training and validation")
    order = np.random.default_rng(seed).permutation(n)
    n_val = min(n - 1, max(1, round(n * fraction)))
    return PairSubset(dataset, np.sort(order[n_val:])), PairSubset(dataset, np.sort(order[:n_val]))


def subsample(pairs: PairSubset, n: int, seed: int) -> PairSubset:
    """A seeded random ``n`` of ``pairs`` (all of them where there are no more than ``n``)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UsageError(f"max_train_pairs must be a positive integer, got {n!r}")
    if n >= len(pairs):
        return pairs
    picks = np.random.default_rng(np.random.SeedSequence([seed, 8])).choice(len(pairs), n, False)
    return PairSubset(pairs.dataset, np.sort(pairs.indices[picks]))


def channel_stats(dataset: Any, max_pairs: int, seed: int) -> tuple[list[float], list[float]]:
    """Per-channel mean and std in [0, 1] over both images of up to ``max_pairs`` pairs."""
    n = len(dataset)
    rng = np.random.default_rng(seed)
    picks = np.sort(rng.choice(n, size=min(n, max_pairs), replace=False))
    total = np.zeros(3)
    total_sq = np.zeros(3)
    count = 0
    for i in picks:
        current, reference = dataset[int(i)][:2]
        for image in (current, reference):
            pixels = np.asarray(image, dtype=np.float64).reshape(-1, 3) / 255.0
            total += pixels.sum(0)
            total_sq += (pixels**2).sum(0)
            count += pixels.shape[0]
    mean = total / count
    std = np.sqrt(np.maximum(total_sq / count - mean**2, 0.0))
    return mean.tolist(), np.maximum(std, 1e-3).tolist()


def collate_pairs(samples: list[tuple[Any, Any, Any, int]]) -> tuple[torch.Tensor, ...]:
    """Stack samples into (current (B,H,W,3) uint8, reference, labels (B,6), domains (B,))."""
    current = torch.from_numpy(np.stack([s[0] for s in samples]))
    reference = torch.from_numpy(np.stack([s[1] for s in samples]))
    labels = torch.from_numpy(np.stack([np.asarray(s[2], dtype=np.float32) for s in samples]))
    domains = torch.tensor([int(s[3]) for s in samples], dtype=torch.long)
    return current, reference, labels, domains


def make_loader(
    dataset: Any, batch_size: int, *, shuffle: bool, seed: int, num_workers: int = 0
) -> torch.utils.data.DataLoader:
    generator = torch.Generator().manual_seed(seed)
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle,
        num_workers=num_workers,
        collate_fn=collate_pairs,
        generator=generator,
        persistent_workers=num_workers > 0,
    )


def image_size(dataset: Any) -> int:
    size = getattr(dataset, "size", None)
    return int(size) if size else int(np.asarray(dataset[0][0]).shape[0])


class SyntheticPairs:
    """A learnable stand-in for a rendered dataset: the current image is the reference texture
    shifted in proportion to the label's x/y translation, with its red and blue gains changed
    in proportion too (an easy cue, so that a few epochs learn something).

    Labels: tx, ty uniform in ±0.3 m, the other components 0. Each pair has its own random
    texture, so the label can only be read by comparing both images.
    """

    def __init__(self, n: int, size: int = 32, seed: int = 0, max_shift: float = 0.3) -> None:
        rng = np.random.default_rng(seed)
        margin = size // 4
        self.size = size
        self.labels = np.zeros((n, 6), dtype=np.float32)
        self.labels[:, :2] = rng.uniform(-max_shift, max_shift, size=(n, 2))
        self.domains = np.zeros(n, dtype=np.uint8)
        self.images = np.empty((n, 2, size, size, 3), dtype=np.uint8)
        canvas = size + 2 * margin
        cells = max(2, -(-canvas // 4))
        for i in range(n):
            coarse = rng.uniform(40, 170, size=(cells, cells, 3))
            texture = np.kron(coarse, np.ones((4, 4, 1)))[:canvas, :canvas]
            dx, dy = np.round(self.labels[i, :2] / max_shift * margin).astype(int)
            self.images[i, 1] = texture[margin : margin + size, margin : margin + size]
            shifted = texture[margin + dy : margin + dy + size, margin + dx : margin + dx + size]
            gain = 1 + 0.4 * self.labels[i, :2] / max_shift
            self.images[i, 0] = np.clip(shifted * [gain[0], 1.0, gain[1]], 0, 255)
        self.manifest = {"kind": "synthetic", "n": n, "size": size, "seed": seed}

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        return self.images[i, 0], self.images[i, 1], self.labels[i], int(self.domains[i])
