"""The Head interface: a small network on an encoder's feature vector."""

from __future__ import annotations

from typing import Any


class Head:
    """Base class of heads; register subclasses through ``register_heads``."""

    def build(self, in_features: int) -> Any:
        """Return a torch module mapping ``(B, in_features)`` features to this head's output."""
        raise NotImplementedError(f"{type(self).__name__}.build")
