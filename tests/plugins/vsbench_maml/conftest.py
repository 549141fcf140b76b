"""Tiny LSD / SSD datasets and the tiny backbone with BatchNorm, so that meta_switch fits in
seconds."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

SIZE = 32


# Per module, so the throwaway backbone is gone before tests elsewhere list the registries.
@pytest.fixture(scope="module", autouse=True)
def tiny_backbone(register_tiny_backbone: Callable) -> Iterator[str]:
    with register_tiny_backbone("mamltiny", batchnorm=True) as encoder:
        yield encoder


@pytest.fixture(scope="session")
def data(home: Path) -> dict[str, Path]:
    from vsbench.data.generate import generate_dataset, make_spec

    return {
        "lsd": generate_dataset(make_spec(preset="lsd", n=16, size=SIZE, seed=0), progress=False),
        "ssd": generate_dataset(make_spec(preset="ssd", n=16, size=SIZE, seed=1), progress=False),
    }
