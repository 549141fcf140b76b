"""The Head interface: a small network on an encoder's feature vector."""

from __future__ import annotations

from typing import Any


class Head:
    """Base class of heads; register subclasses through ``register_heads``.

    The keyword arguments of ``__init__`` are the head's options; ``options()`` returns them
    so that a checkpoint can rebuild the same head.
    """

    def build(self, in_features: int) -> Any:
        """Return a torch module mapping ``(B, in_features)`` features to this head's output."""
        raise NotImplementedError(f"{type(self).__name__}.build")

    def options(self) -> dict[str, Any]:
        return {k: v for k, v in vars(self).items() if not k.startswith("_")}
