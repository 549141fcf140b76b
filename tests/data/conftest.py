"""Tiny datasets shared by the data tests, generated once into a private cache."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

SIZE = 32


@pytest.fixture(autouse=True)
def private_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test gets its own VSBENCH_HOME, so nothing reaches the user's cache."""
    home = tmp_path / "home"
    monkeypatch.setenv("VSBENCH_HOME", str(home))
    return home


@pytest.fixture(scope="session")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Path]]:
    """An LSD set of 10 pairs in 3 shards and an SSD set of 4 pairs, both 32²."""
    from vsbench.data.generate import generate_dataset, make_spec

    root = tmp_path_factory.mktemp("datasets")
    previous = os.environ.get("VSBENCH_HOME")
    os.environ["VSBENCH_HOME"] = str(root / "home")
    try:
        lsd = make_spec(preset="lsd", n=10, size=SIZE, seed=0, shard_size=4)
        ssd = make_spec(preset="ssd", n=4, size=SIZE, seed=1, shard_size=4)
        yield {
            "lsd": generate_dataset(lsd, root / "lsd", progress=False),
            "ssd": generate_dataset(ssd, root / "ssd", progress=False),
        }
    finally:
        if previous is None:
            os.environ.pop("VSBENCH_HOME", None)
        else:
            os.environ["VSBENCH_HOME"] = previous
