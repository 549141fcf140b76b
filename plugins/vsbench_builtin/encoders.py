"""The torch modules of the three fusion designs (imported only when an encoder is built)."""

from __future__ import annotations

import torch

from vsbench.api import PairEncoder


class SingleEncoder(PairEncoder):
    """Both images stacked as 6 channels into one network.

    Its first conv stays trainable when the rest of the stem is frozen: pretrained weights
    start it as [W/2, W/2], which sees only I + I*, so frozen it would make the encoder blind
    to the order of the pair, f(I, I*) = f(I*, I).
    """

    def freeze_stem(self) -> None:
        super().freeze_stem()
        first = next(m for m in self.stem.modules() if isinstance(m, torch.nn.Conv2d))
        for parameter in first.parameters():
            parameter.requires_grad_(True)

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
    one trunk.

    The reference's stem features do not depend on the current image, so
    ``encode_reference`` returns them and ``forward_with_reference`` runs only the current
    image's stem, then the trunk on both orders of the pair as one batch where asked.
    """

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        first, second = self.stem(torch.cat([current, reference])).chunk(2)
        return self.trunk(torch.cat([first, second], dim=1))

    def encode_reference(self, reference: torch.Tensor) -> torch.Tensor | None:
        return self.stem(reference)

    def forward_with_reference(
        self,
        current: torch.Tensor,
        reference: torch.Tensor | None,
        encoded: torch.Tensor | None,
        both_orders: bool = False,
    ) -> torch.Tensor:
        if encoded is None:
            if reference is None:
                raise ValueError("OursEncoder needs the reference images or their stem features")
            first, second = self.stem(torch.cat([current, reference])).chunk(2)
        else:
            first, second = self.stem(current), encoded
        if both_orders:
            pairs = torch.cat(
                [torch.cat([first, second], dim=1), torch.cat([second, first], dim=1)]
            )
            return self.trunk(pairs)
        return self.trunk(torch.cat([first, second], dim=1))
