"""The Executor interface: where and how suite cells run."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any


class Executor:
    """Base class of executors; register subclasses through ``register_executors``."""

    def run(self, cells: Iterable[Any], run_cell: Callable[[Any], Any]) -> Iterator[Any]:
        """Run ``run_cell`` on every cell and yield the results as they finish."""
        raise NotImplementedError(f"{type(self).__name__}.run")
