"""The loader: memory-mapped pairs, labels and domains across shards."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vsbench.data.dataset import PairDataset, load_dataset
from vsbench.errors import UsageError


def test_load_pairs_across_shards(datasets: dict[str, Path]) -> None:
    ds = load_dataset(datasets["lsd"])
    assert isinstance(ds, PairDataset)
    assert len(ds) == 10 and ds.size == 32 and ds.manifest["n"] == 10
    assert ds.labels.shape == (10, 6) and ds.labels.dtype == np.float32
    assert ds.domains.shape == (10,) and ds.domains.dtype == np.uint8
    current, reference, label, domain = ds[9]  # the last pair, in the third shard
    assert current.shape == reference.shape == (32, 32, 3) and current.dtype == np.uint8
    assert label.dtype == np.float32 and label.shape == (6,) and domain == 0
    stored = np.load(datasets["lsd"] / "shard-00002" / "images.npy")
    np.testing.assert_array_equal(current, stored[1, 0])
    np.testing.assert_array_equal(reference, stored[1, 1])
    np.testing.assert_array_equal(label, ds.labels[9])
    assert isinstance(ds.pair(0).base, np.memmap) or isinstance(ds.pair(0), np.memmap)
    with pytest.raises(IndexError):
        ds[10]


def test_one_shard_labels_stay_memory_mapped(datasets: dict[str, Path]) -> None:
    ds = load_dataset(datasets["ssd"])
    assert isinstance(ds.labels, np.memmap) and int(ds[0][3]) == 1


def test_not_a_dataset(tmp_path: Path, datasets: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="no such dataset directory"):
        load_dataset(tmp_path / "missing")
    with pytest.raises(UsageError, match="not a vsbench dataset"):
        load_dataset(tmp_path)
    broken = tmp_path / "broken"
    broken.mkdir()
    manifest = json.loads((datasets["ssd"] / "manifest.json").read_text())
    (broken / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(UsageError, match="shard-00000/images.npy is missing"):
        load_dataset(broken)
