"""Loading a dataset: image pairs memory-mapped from their shards."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vsbench.data import format as fmt
from vsbench.errors import UsageError


class PairDataset:
    """The image pairs of one dataset directory, memory-mapped shard by shard.

    ``ds[i]`` is ``(current, reference, label, domain)``: two uint8 ``(H, W, 3)`` images, the
    float32 ``(6,)`` label ``[c*t_c, θu(c*R_c)]`` and the domain (0 = lsd, 1 = ssd).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.manifest: dict[str, Any] = fmt.read_manifest(self.path)
        fmt.require_complete(self.path, self.manifest)
        self.size: int = int(self.manifest["size"])
        self._images: list[np.ndarray] = []
        labels, domains, poses = [], [], []
        for shard in self.manifest["shards"]:
            folder = self.path / shard["name"]
            arrays = {}
            for name in fmt.ARRAYS:
                file = folder / f"{name}.npy"
                if not file.is_file():
                    raise UsageError(
                        f"{self.path}: {shard['name']}/{name}.npy is missing "
                        "(check the dataset with: vsbench data verify)"
                    )
                arrays[name] = np.load(file, mmap_mode="r")
            self._images.append(arrays["images"])
            labels.append(arrays["labels"])
            domains.append(arrays["domains"])
            poses.append(arrays["poses"])
        self._starts = np.cumsum([0] + [len(images) for images in self._images])
        # One shard stays a memory map; several are joined (labels are small).
        self.labels: np.ndarray = _join(labels, (0, 6), np.float32)
        self.domains: np.ndarray = _join(domains, (0,), np.uint8)
        self.poses: np.ndarray = _join(poses, (0, 2, 4, 4), np.float64)

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _locate(self, index: int) -> tuple[int, int]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"pair {index} is out of range for a dataset of {len(self)} pairs")
        index %= len(self)
        shard = int(np.searchsorted(self._starts, index, side="right") - 1)
        return shard, index - int(self._starts[shard])

    def pair(self, index: int) -> np.ndarray:
        """The ``(2, H, W, 3)`` uint8 images of pair ``index``: current, then reference."""
        shard, row = self._locate(int(index))
        return self._images[shard][row]

    def __getitem__(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        images = self.pair(index)
        return images[0], images[1], self.labels[index], int(self.domains[index])

    def __repr__(self) -> str:
        return f"PairDataset({str(self.path)!r}, n={len(self)}, size={self.size})"


def _join(parts: list[np.ndarray], empty: tuple[int, ...], dtype: type) -> np.ndarray:
    if not parts:
        return np.zeros(empty, dtype=dtype)
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def load_dataset(path: str | Path) -> PairDataset:
    """Open the dataset in directory ``path``."""
    return PairDataset(path)
