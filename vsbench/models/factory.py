"""Build encoders and models by name: ``create_encoder("ours_resnet18")``, ``create_model``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from vsbench import plugins
from vsbench.errors import PluginError
from vsbench.models.backbone import WeightsNotFoundError
from vsbench.models.head import Head
from vsbench.notices import notice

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
        notice(f"{exc}; starting {entry.backbone.name} from random init")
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
    check_feature_shape(encoder, entry)
    return encoder


# The size of the image pair a new encoder is checked with (VGG16's five poolings need 32).
PROBE_SIZE = 64
_checked: set[str] = set()


def check_feature_shape(encoder: Any, entry: Any) -> None:
    """Forward a zero image pair through a new encoder, once per encoder name and process, and
    fail in one line, naming the backbone, where its features are not ``(B, out_features)``.

    A backbone whose trunk returns another width than its ``feature_channels`` would otherwise
    fail later, in every cell, as a shape mismatch in the head that names neither."""
    import torch

    if entry.name in _checked:
        return
    backbone = entry.backbone
    declared = f"stem_channels = {backbone.obj.stem_channels}, feature_channels = " + str(
        backbone.obj.feature_channels
    )
    device = next((p.device for p in encoder.parameters()), torch.device("cpu"))
    pair = torch.zeros(2, 3, PROBE_SIZE, PROBE_SIZE, device=device)
    was_training = encoder.training
    encoder.eval()
    try:
        with torch.no_grad():
            features = encoder(pair, pair)
    except Exception as exc:
        detail = (str(exc).splitlines() or [""])[0]
        raise PluginError(
            f"encoder {entry.name}: a {PROBE_SIZE}×{PROBE_SIZE} image pair does not pass through "
            f"backbone '{backbone.name}' (plugin '{backbone.plugin}', {declared}): "
            f"{type(exc).__name__}: {detail}"
        ) from None
    finally:
        encoder.train(was_training)
    expected = (2, encoder.out_features)
    if tuple(features.shape) != expected:
        raise PluginError(
            f"backbone '{backbone.name}' (plugin '{backbone.plugin}') declares {declared}, but "
            f"encoder {entry.name} gives features of shape {tuple(features.shape)} for 2 pairs, "
            f"not {expected}: the trunk must return a flat (B, feature_channels) tensor"
        )
    _checked.add(entry.name)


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
