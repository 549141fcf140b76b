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
        hint = f" (fetch them with: vsbench weights fetch {exc.backbone})" if exc.fetchable else ""
        notice(
            f"no local ImageNet weights for backbone {entry.backbone.name} ({exc.source}): "
            f"starting it from random init{hint}"
        )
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
# (fusion class, backbone class) pairs checked in this process: a name can be registered again
# with another class (after plugins.reset()), so the classes are the key, not the name.
_checked: set[tuple[type, type]] = set()


def _shape(value: Any) -> tuple[int, ...] | None:
    shape = getattr(value, "shape", None)
    return None if shape is None else tuple(shape)


def check_feature_shape(encoder: Any, entry: Any) -> None:
    """Forward a zero image pair through a new encoder, once per fusion and backbone class in a
    process, and fail in one line, naming the backbone and its plugin, where the stem does not
    give ``stem_channels`` maps or the trunk does not give flat ``(B, feature_channels)``
    features (or the encoder not ``(B, out_features)``).

    Such a backbone would otherwise fail later, in every cell, as a shape mismatch in the head
    that names neither. The pair is made on the encoder's device, so that this also runs on
    torch's "meta" device, where ``parameter_count`` builds models."""
    import torch

    key = (entry.fusion.obj, entry.backbone.obj)
    if key in _checked:
        return
    backbone = entry.backbone
    stem_channels = getattr(backbone.obj, "stem_channels", None)
    feature_channels = getattr(backbone.obj, "feature_channels", None)
    who = f"backbone '{backbone.name}' (plugin '{backbone.plugin}')"
    declared = f"stem_channels = {stem_channels}, feature_channels = {feature_channels}"
    device = next((p.device for p in encoder.parameters()), torch.device("cpu"))
    pair = torch.zeros(2, 3, PROBE_SIZE, PROBE_SIZE, device=device)
    # What the stem and the trunk return, to name the part at fault rather than the encoder.
    seen: dict[str, list[Any]] = {"stem": [], "trunk": []}
    hooks = []
    for part in seen:
        module = getattr(encoder, part, None)
        if isinstance(module, torch.nn.Module):
            hooks.append(
                module.register_forward_hook(
                    lambda _module, _input, output, _part=part: seen[_part].append(_shape(output))
                )
            )
    was_training = encoder.training
    encoder.eval()
    failure: Exception | None = None
    features = None
    try:
        with torch.no_grad():
            features = encoder(pair, pair)
    except Exception as exc:  # reported below, after the stem's output is looked at
        failure = exc
    finally:
        encoder.train(was_training)
        for hook in hooks:
            hook.remove()
    for shape in seen["stem"]:
        if shape is not None and (len(shape) != 4 or shape[1] != stem_channels):
            raise PluginError(
                f"{who} declares stem_channels = {stem_channels}, but its stem gives maps of "
                f"shape {shape} in encoder {entry.name}: the stem must return "
                "(B, stem_channels, h, w)"
            )
    if failure is not None:
        detail = (str(failure).splitlines() or [""])[0]
        raise PluginError(
            f"encoder {entry.name}: a {PROBE_SIZE}×{PROBE_SIZE} image pair does not pass through "
            f"{who} ({declared}): {type(failure).__name__}: {detail}"
        ) from None
    for shape in seen["trunk"]:
        if shape is not None and (len(shape) != 2 or shape[1] != feature_channels):
            raise PluginError(
                f"{who} declares feature_channels = {feature_channels}, but its trunk returns "
                f"shape {shape} in encoder {entry.name}: the trunk must return a flat "
                "(B, feature_channels) tensor"
            )
    expected = (2, encoder.out_features)
    if _shape(features) != expected:
        raise PluginError(
            f"encoder {entry.name} ({who}, {declared}) gives features of shape "
            f"{_shape(features)} for 2 pairs, not {expected}: the fusion's out_features "
            "does not match what its forward returns"
        )
    _checked.add(key)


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
