"""The torch modules of the three fusion designs (imported only when an encoder is built)."""

from __future__ import annotations

import torch

from vsbench.api import PairEncoder


class SingleEncoder(PairEncoder):
    """Both images stacked as 6 channels into one network."""

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        return self.trunk(self.stem(torch.cat([current, reference], dim=1)))


class SiameseEncoder(PairEncoder):
    """Each image through the whole shared backbone; the two vectors concatenated."""

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        # Both images go through the shared network as one batch: one call instead of two.
        first, second = self.trunk(self.stem(torch.cat([current, reference]))).chunk(2)
        return torch.cat([first, second], dim=1)


class OursEncoder(PairEncoder):
    """Each image through the shared stem; the feature maps concatenated depth-wise before
    one trunk."""

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        first, second = self.stem(torch.cat([current, reference])).chunk(2)
        return self.trunk(torch.cat([first, second], dim=1))
