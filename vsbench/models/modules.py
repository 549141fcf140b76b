"""The torch modules that encoders and models are made of (imported only when one is built)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn


class PairEncoder(nn.Module):
    """Base of the torch modules a fusion design builds: ``forward(current, reference)`` maps
    two normalized ``(B, 3, H, W)`` images to a ``(B, out_features)`` feature vector.

    It holds the backbone's ``stem`` and ``trunk`` so that the core can freeze the stem where
    pretrained weights were loaded: a frozen stem takes no gradient and keeps its BatchNorm
    statistics (it stays in eval mode).
    """

    def __init__(self, stem: nn.Module, trunk: nn.Module, out_features: int) -> None:
        super().__init__()
        self.stem = stem
        self.trunk = trunk
        self.out_features = out_features
        self.stem_frozen = False

    def freeze_stem(self) -> None:
        self.stem_frozen = True
        for parameter in self.stem.parameters():
            parameter.requires_grad_(False)
        self.stem.eval()

    def train(self, mode: bool = True) -> PairEncoder:
        super().train(mode)
        if self.stem_frozen:
            self.stem.eval()
        return self

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError(f"{type(self).__name__}.forward")

    def encode_reference(self, reference: torch.Tensor) -> torch.Tensor | None:
        """The features of the normalized ``reference`` images that ``forward_with_reference``
        can reuse at every step of a servo episode, or None where the design has none (this
        default: every step then runs the full ``forward``)."""
        return None

    def forward_with_reference(
        self,
        current: torch.Tensor,
        reference: torch.Tensor | None,
        encoded: torch.Tensor | None,
        both_orders: bool = False,
    ) -> torch.Tensor:
        """``forward(current, reference)``, reusing ``encoded`` (from ``encode_reference``)
        where it is not None; ``reference`` is needed only where ``encoded`` is None.

        With ``both_orders`` the result holds ``2B`` rows: the pairs (current, reference)
        followed by the swapped pairs (reference, current), computed as one batch. This default
        runs the full ``forward``; designs whose reference features can be reused override it.
        """
        if reference is None:
            raise ValueError(f"{type(self).__name__} needs the reference images themselves")
        if both_orders:
            return self(torch.cat([current, reference]), torch.cat([reference, current]))
        return self(current, reference)


class PairModel(nn.Module):
    """An encoder plus named heads, with the input normalization stored as buffers.

    ``forward(current, reference)`` takes float images ``(B, 3, H, W)`` in [0, 1] and returns
    ``{head name: output}``.
    """

    def __init__(
        self,
        encoder: PairEncoder,
        heads: dict[str, nn.Module],
        mean: Sequence[float],
        std: Sequence[float],
        encoder_name: str = "",
        head_specs: dict[str, dict[str, Any]] | None = None,
    ) -> None:
        super().__init__()
        self.encoder = encoder
        self.heads = nn.ModuleDict(heads)
        self.register_buffer("input_mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("input_std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1))
        self.encoder_name = encoder_name
        self.head_specs = head_specs or {}
        self.provenance: dict[str, Any] = {}

    def set_normalization(self, mean: Sequence[float], std: Sequence[float]) -> None:
        self.input_mean.copy_(torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1))
        self.input_std.copy_(torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1))

    def normalize(self, images: torch.Tensor) -> torch.Tensor:
        return (images - self.input_mean) / self.input_std

    def features(self, current: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        return self.encoder(self.normalize(current), self.normalize(reference))

    def forward(self, current: torch.Tensor, reference: torch.Tensor) -> dict[str, torch.Tensor]:
        features = self.features(current, reference)
        return {name: head(features) for name, head in self.heads.items()}

    def normalize_as_encoder(self, images: torch.Tensor) -> torch.Tensor:
        """``normalize(images)`` in float32, cast to the dtype of the encoder's weights (bf16
        where the encoder was converted, while the normalization buffers stay float32)."""
        dtype = next(self.encoder.parameters()).dtype
        return self.normalize(images).to(dtype)

    def encode_reference(self, reference: torch.Tensor) -> torch.Tensor | None:
        """The encoder's reusable features of float ``reference`` images in [0, 1] (see
        ``PairEncoder.encode_reference``), or None where its design has none."""
        return self.encoder.encode_reference(self.normalize_as_encoder(reference))

    def forward_with_reference(
        self,
        current: torch.Tensor,
        reference: torch.Tensor | None,
        encoded: torch.Tensor | None,
        both_orders: bool = False,
    ) -> dict[str, torch.Tensor]:
        """``forward(current, reference)`` reusing the reference's ``encoded`` features where
        not None; with ``both_orders`` every output holds ``2B`` rows, the pairs followed by
        the swapped pairs (see ``PairEncoder.forward_with_reference``)."""
        features = self.encoder.forward_with_reference(
            self.normalize_as_encoder(current),
            None if reference is None else self.normalize_as_encoder(reference),
            encoded,
            both_orders,
        )
        return {name: head(features) for name, head in self.heads.items()}


def images_to_input(images: torch.Tensor) -> torch.Tensor:
    """uint8 ``(B, H, W, 3)`` images to float ``(B, 3, H, W)`` in [0, 1], channels-last."""
    if images.dtype != torch.uint8 or images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(
            f"expected uint8 images of shape (B, H, W, 3), got {images.dtype} {tuple(images.shape)}"
        )
    # permute keeps the (B, H, W, C) storage, which is exactly the channels-last layout.
    return images.permute(0, 3, 1, 2).float().div_(255.0)


def count_parameters(module: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
