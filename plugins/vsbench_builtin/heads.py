"""The builtin heads: 6-D pose regression and a class-logit classifier."""

from __future__ import annotations

from typing import Any

from vsbench.api import Head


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
