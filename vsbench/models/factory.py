"""Build encoders and models by name: ``create_encoder("ours_resnet18")``, ``create_model``."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from vsbench import plugins
from vsbench.models.backbone import WeightsNotFoundError
from vsbench.models.heads import Head

# Parameter counts of the paper's encoder comparison (with the pose head), in millions.
PAPER_PARAMS_M: dict[str, float] = {
    "single_vgg16": 134.3,
    "siamese_vgg16": 134.5,
    "ours_vgg16": 136.4,
    "siamese_googlenet": 7.29,
    "ours_googlenet": 7.12,
    "single_resnet18": 10.4,
    "siamese_resnet18": 14.4,
    "ours_resnet18": 10.5,
}

_warned_random_init: set[str] = set()

HeadsSpec = Sequence[str] | Mapping[str, "str | Head | Mapping[str, Any]"]


def create_encoder(
    name: str, pretrained: bool | str | Path = False, *, allow_random_init: bool = False
) -> Any:
    """The encoder ``<fusion>_<backbone>`` as a torch module (a ``PairEncoder``).

    ``pretrained``: False (random init), True (ImageNet weights from the local timm/torch hub
    cache) or a weights file. Where True finds no weights, this raises, unless
    ``allow_random_init``: then it warns once per backbone and starts from random init.
    The stem is frozen only when pretrained weights were loaded. ``encoder.provenance`` says
    what happened.
    """
    entry = plugins.get("encoder", name)
    backbone = entry.backbone.obj()
    fusion = entry.fusion.obj()
    fallback = ""
    try:
        encoder = fusion.build(backbone, pretrained)
    except WeightsNotFoundError as exc:
        if not allow_random_init:
            raise
        fallback = str(exc)
        if entry.backbone.name not in _warned_random_init:
            _warned_random_init.add(entry.backbone.name)
            warnings.warn(f"{exc}; starting {entry.backbone.name} from random init", stacklevel=2)
        backbone = entry.backbone.obj()
        encoder = fusion.build(backbone, False)
    loaded = getattr(backbone, "weights", "random") != "random"
    if loaded:
        encoder.freeze_stem()
    encoder.provenance = {
        "encoder": name,
        "fusion": entry.fusion.name,
        "backbone": entry.backbone.name,
        "plugin": entry.plugin,
        "pretrained_requested": str(pretrained) if not isinstance(pretrained, bool) else pretrained,
        "weights": getattr(backbone, "weights", "random")
        if not fallback
        else "random (no local weights; allowed)",
        "stem_frozen": loaded,
    }
    encoder.mean = tuple(backbone.mean)
    encoder.std = tuple(backbone.std)
    return encoder


def _head_specs(heads: HeadsSpec) -> dict[str, dict[str, Any]]:
    """Normalise a heads argument to ``{output name: {"head": kind, "options": {...}}}``."""
    if isinstance(heads, str):
        heads = [heads]
    if not isinstance(heads, Mapping):
        return {name: {"head": name, "options": {}} for name in heads}
    specs: dict[str, dict[str, Any]] = {}
    for output, spec in heads.items():
        if isinstance(spec, str):
            specs[output] = {"head": spec, "options": {}}
        elif isinstance(spec, Head):
            kind = _head_kind(spec)
            specs[output] = {"head": kind, "options": spec.options()}
        else:
            specs[output] = {"head": spec["head"], "options": dict(spec.get("options", {}))}
    return specs


def _head_kind(head: Head) -> str:
    for entry in plugins.registries()["head"]:
        if type(head) is entry.obj:
            return entry.name
    raise ValueError(f"head {type(head).__name__} is not registered")


def create_model(
    encoder: str | Any,
    heads: HeadsSpec = ("pose",),
    *,
    pretrained: bool | str | Path = False,
    allow_random_init: bool = False,
) -> Any:
    """A ``PairModel``: an encoder (a name, or a module from ``create_encoder``) plus heads.

    ``heads`` is a list of head names (each output named after its head), or a mapping of
    output name to a head name, a ``Head`` instance or ``{"head": name, "options": {...}}``,
    e.g. ``{"lsd": "pose", "ssd": "pose", "mode": "classifier"}``.
    """
    from vsbench.models.modules import PairModel

    if isinstance(encoder, str):
        encoder = create_encoder(encoder, pretrained, allow_random_init=allow_random_init)
    specs = _head_specs(heads)
    modules = {}
    for output, spec in specs.items():
        head_cls = plugins.get("head", spec["head"]).obj
        modules[output] = head_cls(**spec["options"]).build(encoder.out_features)
        spec["options"] = head_cls(**spec["options"]).options()
    name = getattr(encoder, "provenance", {}).get("encoder", "")
    model = PairModel(encoder, modules, encoder.mean, encoder.std, name, specs)
    model.provenance = dict(getattr(encoder, "provenance", {}))
    return model


def parameter_count(name: str, heads: HeadsSpec = ("pose",)) -> int:
    """Parameters of encoder ``name`` plus ``heads``, counted without allocating weights."""
    import torch

    from vsbench.models.modules import count_parameters

    with torch.device("meta"):
        model = create_model(name, heads)
    return count_parameters(model)
