"""The Method interface: a training recipe plus its run-time switching policy."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class Method:
    """Base class of methods; register subclasses through ``register_methods``.

    ``fit`` trains whatever models the method needs and writes them under ``out``;
    ``policy`` loads them back and returns an object whose ``estimate(current, reference)``
    gives the pose estimate ``[c*t_c, θu]`` per pair and the active mode.
    """

    def fit(self, data: dict[str, Path], out: Path, **settings: Any) -> Path:
        raise NotImplementedError(f"{type(self).__name__}.fit")

    def policy(self, artifact: Path | None) -> Any:
        raise NotImplementedError(f"{type(self).__name__}.policy")
