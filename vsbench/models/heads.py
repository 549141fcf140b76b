"""Heads: small networks on an encoder's feature vector (the interface and the builtins)."""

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


class PoseHead(Head):
    """6-D pose (c*t_c, θu) regression: FC in→hidden, ReLU, FC hidden→6 (ref code 1024→4096→6)."""

    def __init__(self, hidden: int = 4096, dropout: float = 0.0) -> None:
        self.hidden = hidden
        self.dropout = dropout

    def build(self, in_features: int) -> Any:
        from torch import nn

        if self.hidden <= 0:
            return nn.Linear(in_features, 6)
        return nn.Sequential(
            nn.Linear(in_features, self.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(self.dropout),
            nn.Linear(self.hidden, 6),
        )


class ClassifierHead(Head):
    """Class logits from one FC layer (default 2-way: LSD vs SSD); train with cross-entropy."""

    def __init__(self, classes: int = 2) -> None:
        self.classes = classes

    def build(self, in_features: int) -> Any:
        from torch import nn

        return nn.Linear(in_features, self.classes)
