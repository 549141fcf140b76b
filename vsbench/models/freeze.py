"""Freezing and unfreezing parts of a model by parameter-name prefix or by head name.

A selection is a list of ``prefixes`` (dotted names: ``"encoder"`` or ``"encoder."`` selects
``encoder.stem.0.weight`` but not ``encoder_extra.weight``) and of ``heads`` (names in the
model's ``heads`` ModuleDict, as in ``PairModel``; ``heads=["lsd"]`` is the prefix
``heads.lsd``). A prefix that selects nothing, an unknown head or an empty selection is a
UsageError, so that a typo never freezes nothing in silence.

Frozen parameters get ``requires_grad`` False. As ``PairEncoder.freeze_stem`` does for the
stem, a frozen part is also held in eval mode, even when ``model.train()`` is called: each
module that a call touches and whose parameters are then all frozen, and the parameterless
modules (activations, dropout, BatchNorm without affine weights) that it selects or that
such a module contains. Its BatchNorm layers therefore normalize with their running
statistics and keep them, and its dropout is off: a frozen part is a fixed function, whose
output does not depend on the rest of the batch and which no training of other parts changes.
(Frozen weights under training-mode BatchNorm would still move the running statistics: the
frozen part would change.) A module with some parameters still trainable is not held, so a
partly frozen BatchNorm keeps training its statistics. The hold is a forward pre-hook that
sets the module's ``training`` to False, so ``module.training`` may read True between a
``model.train()`` call and the next forward pass.

Unfreezing releases the hold of every module it makes trainable; such a module takes the
model's mode at the next ``model.train()`` or ``model.eval()``. A stem frozen by
``freeze_stem`` stays in eval mode whatever this module does: ``PairEncoder.train`` holds it
for as long as ``stem_frozen`` is set (which is why ``SingleEncoder`` can keep its first conv
trainable inside an eval-mode stem).

After meta-training, each head is fine-tuned alone with::

    for head in model.heads:
        freeze_all_but(model, heads=[head])
        fit(model)  # any training loop over the parameters with requires_grad
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from torch import nn

from vsbench.errors import UsageError, unknown_choice

_HELD = "_vsbench_held_in_eval"  # set on a module once it has the hook; True while held


def _hold_in_eval(module: nn.Module, args: object) -> None:
    """Forward pre-hook: keeps a frozen module in eval mode, whatever ``train()`` said."""
    if getattr(module, _HELD, False):
        module.training = False


def _set_held(module: nn.Module, held: bool) -> None:
    if held:
        if not hasattr(module, _HELD):
            module.register_forward_pre_hook(_hold_in_eval)
        setattr(module, _HELD, True)
        module.training = False
    elif getattr(module, _HELD, False):
        setattr(module, _HELD, False)


def is_held_in_eval(module: nn.Module) -> bool:
    """Whether ``module`` is frozen and held in eval mode by this module's functions."""
    return bool(getattr(module, _HELD, False))


def _covers(prefix: str, name: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _selection(model: nn.Module, prefixes: Iterable[str], heads: Iterable[str]) -> list[str]:
    """The dotted prefixes that ``prefixes`` and ``heads`` name, each checked to select at
    least one parameter or module of ``model``."""
    if isinstance(prefixes, str) or isinstance(heads, str):
        raise UsageError("prefixes and heads take lists of names, not a single string")
    prefixes = [prefix.rstrip(".") for prefix in prefixes]
    heads = list(heads)
    if heads:
        modules = getattr(model, "heads", None)
        if not isinstance(modules, nn.ModuleDict):
            raise UsageError(
                f"{type(model).__name__} has no 'heads' ModuleDict: select by prefixes instead"
            )
        for head in heads:
            if head not in modules:
                raise unknown_choice("head", head, list(modules))
        prefixes += [f"heads.{head}" for head in heads]
    if not prefixes:
        raise UsageError("select what to freeze or unfreeze: give prefixes or heads")
    names = [name for name, _ in model.named_parameters()] + [
        name for name, _ in model.named_modules() if name
    ]
    for prefix in prefixes:
        if not prefix or not any(_covers(prefix, name) for name in names):
            top = ", ".join(name for name, _ in model.named_children()) or "none"
            raise UsageError(
                f"prefix '{prefix}' selects no parameter or module of {type(model).__name__} "
                f"(its top-level modules: {top})"
            )
    return prefixes


def _apply(model: nn.Module, frozen: Callable[[str], bool | None]) -> None:
    """Set ``requires_grad`` of every parameter for which ``frozen(name)`` is not None, then
    hold in eval mode, or release, each module that this touched.

    A module with parameters is held exactly when all of them are frozen. A parameterless
    one (an activation, a dropout, a BatchNorm without affine weights) takes ``frozen`` of its
    own name where that is not None, else follows the module that contains it.
    """
    touched: set[str] = set()
    for name, parameter in model.named_parameters():
        wanted = frozen(name)
        if wanted is not None:
            parameter.requires_grad_(not wanted)
            touched.add(name)
    decided: dict[str, bool] = {}  # module name -> held, for the modules this call set
    for module_name, module in model.named_modules():  # parents before their children
        prefix = f"{module_name}." if module_name else ""
        own = [(prefix + name, p) for name, p in module.named_parameters()]
        parent = module_name.rpartition(".")[0]
        if own:
            if not any(name in touched for name, _ in own):
                continue
            held = not any(p.requires_grad for _, p in own)
        elif frozen(module_name) is not None:
            held = bool(frozen(module_name))
        elif module_name and parent in decided:
            held = decided[parent]
        else:
            continue
        _set_held(module, held)
        decided[module_name] = held


def freeze(model: nn.Module, *, prefixes: Iterable[str] = (), heads: Iterable[str] = ()) -> None:
    """Freeze the selected parameters (``requires_grad`` False) and hold the modules that end
    up wholly frozen in eval mode; the rest of the model is left as it is."""
    selected = _selection(model, prefixes, heads)
    _apply(model, lambda name: True if any(_covers(p, name) for p in selected) else None)


def unfreeze(model: nn.Module, *, prefixes: Iterable[str] = (), heads: Iterable[str] = ()) -> None:
    """Make the selected parameters trainable and release their modules from eval mode (they
    follow ``model.train()`` again); the rest of the model is left as it is."""
    selected = _selection(model, prefixes, heads)
    _apply(model, lambda name: False if any(_covers(p, name) for p in selected) else None)


def freeze_all_but(
    model: nn.Module, *, prefixes: Iterable[str] = (), heads: Iterable[str] = ()
) -> None:
    """Make exactly the selected parameters trainable and freeze all others (holding the
    wholly frozen modules in eval mode), e.g. ``freeze_all_but(model, heads=["lsd"])``."""
    selected = _selection(model, prefixes, heads)
    _apply(model, lambda name: not any(_covers(p, name) for p in selected))


def frozen_names(model: nn.Module) -> list[str]:
    """The names of ``model``'s parameters with ``requires_grad`` False, in model order."""
    return [name for name, parameter in model.named_parameters() if not parameter.requires_grad]
