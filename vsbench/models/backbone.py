"""The Backbone interface: an image CNN that splits into a per-image stem and a trunk.

This module imports no torch at import time, so that listing plugins stays fast; the helpers
below import it inside their bodies.
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, ClassVar
from urllib.parse import urlparse

from vsbench.errors import UsageError, VsbenchError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class WeightsNotFoundError(VsbenchError):
    """``pretrained=True`` was asked for, but no local copy of the weights exists.

    ``backbone``: the registered name; ``source``: its ``weights_source``; ``fetchable``:
    whether ``vsbench weights fetch`` can download them."""

    def __init__(self, message: str, backbone: str = "", source: str = "", fetchable: bool = False):
        super().__init__(message)
        self.backbone = backbone
        self.source = source
        self.fetchable = fetchable


class Backbone:
    """Base class of backbones; register subclasses through ``register_backbones``.

    A subclass declares its channel counts and normalization as class attributes, and builds
    its two parts. The stem sees one image (or, for early fusion, both images stacked as
    ``image_channels = 6``); the trunk maps stem features (``trunk_in_channels`` of them: twice
    ``stem_channels`` where two stems are concatenated) to a vector of ``feature_channels``.
    """

    stem_channels: ClassVar[int]
    feature_channels: ClassVar[int]
    # What a subclass must define: a backbone that leaves one out is refused when it registers.
    required: ClassVar[tuple[str, ...]] = ("stem_channels", "feature_channels")
    mean: ClassVar[tuple[float, float, float]] = IMAGENET_MEAN
    std: ClassVar[tuple[float, float, float]] = IMAGENET_STD
    # Where pretrained weights come from: "timm:resnet18.a1_in1k" (a timm pretrained tag),
    # "torchvision:GoogLeNet_Weights.IMAGENET1K_V1" (a torchvision weights enum member) or
    # "url:https://host/file.pth#sha256=<64 hex digits>"; `vsbench weights fetch` downloads
    # from it. Anything else is a label only: nothing to fetch.
    weights_source: ClassVar[str] = ""
    # Where a local copy may already be: Hugging Face hub repos (timm) and torch hub file names.
    hf_repos: ClassVar[list[str]] = []
    hub_patterns: ClassVar[list[str]] = []

    def __init__(self) -> None:
        # What ``build`` loaded: "random", "cache:PATH" or "file:PATH" (for provenance).
        self.weights = "random"

    def build(
        self,
        pretrained: bool | str | Path = False,
        *,
        image_channels: int = 3,
        trunk_in_channels: int | None = None,
    ) -> tuple[Any, Any]:
        """Return ``(stem, trunk)`` as torch modules; ``pretrained`` may be a weights file.

        ``stem`` maps ``(B, image_channels, H, W)`` images to ``(B, stem_channels, h, w)``;
        ``trunk`` maps ``(B, trunk_in_channels, h, w)`` to ``(B, feature_channels)``.
        Widened first layers get the pretrained weights tiled and scaled, so that equal
        inputs give the original response.
        """
        raise NotImplementedError(f"{type(self).__name__}.build")

    @classmethod
    def find_local_weights(cls) -> Path | None:
        """The locally cached pretrained weights file, or None when there is none.

        Looks in the declared ``hf_repos`` and ``hub_patterns``, then where ``weights_source``
        downloads to (``vsbench weights fetch``). Never downloads."""
        found = find_cached_file(cls.hf_repos, cls.hub_patterns)
        if found is None:
            found = find_cached_file(*source_locations(cls.weights_source))
        return found

    def resolve_weights(self, pretrained: bool | str | Path) -> Path | None:
        """The weights file ``pretrained`` asks for (None: random init); records the choice.

        ``pretrained``: False or None (random init), True (the cached ImageNet weights),
        ``"fetch"`` (the cached ones, downloaded first from ``weights_source`` where none are
        cached) or a weights file."""
        if pretrained is False or pretrained is None:
            self.weights = "random"
            return None
        if pretrained is True or pretrained == FETCH:
            cls = type(self)
            found = cls.find_local_weights()
            if found is None and pretrained == FETCH:
                from vsbench.weights import fetch_weights

                found = fetch_weights(backbone_name(cls), cls).path
            if found is None:
                fetchable = parse_weights_source(self.weights_source) is not None
                fetch = (
                    f"fetch them with: vsbench weights fetch {backbone_name(cls)}, or "
                    if fetchable
                    else ""
                )
                raise WeightsNotFoundError(
                    f"no local ImageNet weights for backbone {cls.__name__} "
                    f"({self.weights_source}) in {', '.join(str(p) for p in weight_caches())}; "
                    f"{fetch}pass a weights file (pretrained=PATH, --pretrained PATH) or allow "
                    "random init",
                    backbone=backbone_name(cls),
                    source=self.weights_source,
                    fetchable=fetchable,
                )
            self.weights = f"cache:{found}"
            return found
        path = Path(pretrained)
        if not path.is_file():
            raise UsageError(f"pretrained weights file {path} does not exist")
        self.weights = f"file:{path}"
        return path


# The ``pretrained`` value that downloads the weights where none are cached.
FETCH = "fetch"
SOURCE_KINDS = ("timm", "torchvision", "url")
SHA256 = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class WeightsSource:
    """A parsed ``weights_source``: ``kind`` is "timm", "torchvision" or "url"; ``name`` the
    timm pretrained tag, the torchvision weights ("GoogLeNet_Weights.IMAGENET1K_V1") or the
    URL without its fragment; ``sha256`` the checksum a url: source declares ("" if none)."""

    kind: str
    name: str
    sha256: str = ""

    @property
    def file_name(self) -> str:
        """The file name a url: source is stored under in torch hub's checkpoints folder."""
        return Path(urlparse(self.name).path).name if self.kind == "url" else ""


def parse_weights_source(source: str) -> WeightsSource | None:
    """``timm:NAME``, ``torchvision:Enum.MEMBER`` or ``url:URL#sha256=HEX`` as a
    ``WeightsSource``; None for any other text (a label such as "none published").

    Parsing does not check the checksum's form; ``vsbench weights fetch`` does."""
    kind, colon, rest = source.strip().partition(":")
    if not colon or kind not in SOURCE_KINDS or not rest:
        return None
    if kind != "url":
        return WeightsSource(kind, rest)
    url, _, fragment = rest.partition("#")
    sha256 = fragment[len("sha256=") :] if fragment.startswith("sha256=") else ""
    return WeightsSource(kind, url, sha256.lower())


def source_locations(source: str) -> tuple[list[str], list[str]]:
    """Where ``vsbench weights fetch`` stores the weights of ``source``, as the
    ``(hf_repos, hub_patterns)`` that ``find_cached_file`` reads."""
    parsed = parse_weights_source(source)
    if parsed is None:
        return [], []
    if parsed.kind == "timm":
        # timm hosts its pretrained tags on the Hugging Face hub as timm/<tag>.
        return [f"timm/{parsed.name}"], []
    if parsed.kind == "torchvision":
        name = torchvision_file_name(parsed.name)
        return [], [glob.escape(name)] if name else []
    return [], [glob.escape(parsed.file_name)] if parsed.file_name else []


@cache
def torchvision_file_name(weights: str) -> str:
    """The checkpoint file name of torchvision weights ("googlenet-1378be20.pth"), or ""
    where torchvision is missing or has no such weights."""
    try:
        from torchvision.models import get_weight

        url = get_weight(weights).url
    except (ImportError, ValueError, KeyError):
        return ""
    return Path(urlparse(url).path).name


def backbone_name(cls: type) -> str:
    """The name ``cls`` is registered under, or its class name where it is not registered."""
    from vsbench import plugins

    for entry in plugins.registries()["backbone"]:
        if entry.obj is cls:
            return entry.name
    return cls.__name__


def torch_hub_dir() -> Path:
    """torch.hub's cache folder (as ``torch.hub.get_dir()`` computes it), without torch."""
    if os.environ.get("TORCH_HOME"):
        return Path(os.environ["TORCH_HOME"]) / "hub"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "torch" / "hub"


def hf_hub_cache() -> Path:
    """The Hugging Face hub cache folder that timm downloads into."""
    for variable in ("HF_HUB_CACHE", "HUGGINGFACE_HUB_CACHE"):
        if os.environ.get(variable):
            return Path(os.environ[variable])
    if os.environ.get("HF_HOME"):
        return Path(os.environ["HF_HOME"]) / "hub"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "huggingface" / "hub"


def weight_caches() -> list[Path]:
    """The folders pretrained weights are looked up in: torch hub's checkpoints, the HF hub."""
    return [torch_hub_dir() / "checkpoints", hf_hub_cache()]


def find_cached_file(hf_repos: list[str], hub_patterns: list[str]) -> Path | None:
    """The first existing file among HF hub snapshots of ``hf_repos`` (e.g. "timm/vgg16.tv_in1k")
    and torch hub checkpoints matching ``hub_patterns`` (e.g. "vgg16-*.pth"). Never downloads."""
    cache = hf_hub_cache()
    for repo in hf_repos:
        folder = cache / f"models--{repo.replace('/', '--')}" / "snapshots"
        for name in ("model.safetensors", "pytorch_model.bin"):
            found = sorted(folder.glob(f"*/{name}"))
            if found:
                return found[-1]
    checkpoints = torch_hub_dir() / "checkpoints"
    for pattern in hub_patterns:
        found = sorted(checkpoints.glob(pattern))
        if found:
            return found[-1]
    return None


def load_weights_file(path: Path) -> dict[str, Any]:
    """A state dict from a safetensors or torch file; never unpickles arbitrary objects."""
    import torch

    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path))
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise UsageError(
            f"cannot read weights file {path}: {type(exc).__name__}: {exc}".splitlines()[0]
        ) from exc
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise UsageError(f"weights file {path} holds no state dict")
    return state


def load_part(module: Any, state: dict[str, Any], prefix_map: dict[str, str], path: Path) -> None:
    """Load the entries of ``state`` whose keys start with a ``prefix_map`` key into ``module``,
    renaming that prefix to its value; every tensor of ``module`` must be found."""
    import torch

    wanted = module.state_dict()
    picked: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        for source, target in prefix_map.items():
            if key.startswith(source):
                name = target + key[len(source) :]
                if name in wanted:
                    picked[name] = value
    missing = [k for k in wanted if k not in picked and not k.endswith("num_batches_tracked")]
    if missing:
        raise UsageError(
            f"weights file {path} lacks {len(missing)} tensors this backbone needs "
            f"(first: {missing[0]}); is it the right architecture?"
        )
    for name, value in picked.items():
        if tuple(value.shape) != tuple(wanted[name].shape):
            value = (
                value.reshape(wanted[name].shape)
                if value.numel() == wanted[name].numel()
                else value
            )
        if tuple(value.shape) != tuple(wanted[name].shape):
            raise UsageError(
                f"weights file {path}: tensor {name} has shape {tuple(value.shape)}, "
                f"expected {tuple(wanted[name].shape)}"
            )
        picked[name] = value
    module.load_state_dict(picked, strict=False)


def widen_conv(conv: Any, in_channels: int, copy_weights: bool) -> Any:
    """A copy of ``conv`` taking ``in_channels`` (a multiple of its own) inputs.

    With ``copy_weights`` the kernel is tiled over the new inputs and divided by the factor,
    so that identical stacked inputs give the old response; otherwise it is freshly initialised.
    """
    import torch
    from torch import nn

    if in_channels == conv.in_channels:
        return conv
    factor, rest = divmod(in_channels, conv.in_channels)
    if rest:
        raise ValueError(f"cannot widen a conv of {conv.in_channels} inputs to {in_channels}")
    wide = nn.Conv2d(
        in_channels,
        conv.out_channels,
        conv.kernel_size,
        stride=conv.stride,
        padding=conv.padding,
        dilation=conv.dilation,
        groups=conv.groups,
        bias=conv.bias is not None,
        device=conv.weight.device,
        dtype=conv.weight.dtype,
    )
    if copy_weights:
        with torch.no_grad():
            wide.weight.copy_(conv.weight.repeat(1, factor, 1, 1) / factor)
            if conv.bias is not None:
                wide.bias.copy_(conv.bias)
    return wide
