"""Recipes: a method's training choices and run-time corrections, bundled under a name.

Every method has the recipes ``vsbench`` (its defaults, good choices for a CPU) and ``paper``
(the method as the paper's text describes it); a method may add more. A recipe's ``fit``
settings go to ``Method.fit`` and its ``policy`` options to ``Method.policy``; what a suite
cell or a command line sets itself is laid over them. This module imports nothing heavy.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError, did_you_mean, unknown_choice

if TYPE_CHECKING:
    from vsbench.methods import Method

DEFAULT_RECIPE = "vsbench"


@dataclass(frozen=True)
class Recipe:
    """``fit``: settings for ``Method.fit``; ``policy``: options for ``Method.policy``."""

    description: str
    fit: Mapping[str, Any] = field(default_factory=dict)
    policy: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"description": self.description, "fit": dict(self.fit), "policy": dict(self.policy)}


# The recipes of a method that trains nothing: there is nothing to choose.
NOTHING_TO_CHOOSE: dict[str, Recipe] = {
    "vsbench": Recipe("nothing to set: the method trains nothing and corrects nothing"),
    "paper": Recipe("nothing to set: the method trains nothing and corrects nothing"),
}


def recipe_names(method: type[Method]) -> list[str]:
    return list(method.recipes)


def get_recipe(method: type[Method], name: str) -> Recipe:
    """Recipe ``name`` of ``method``; an unknown name is a one-line UsageError."""
    try:
        return method.recipes[name]
    except KeyError:
        error = unknown_choice("recipe", name, list(method.recipes))
        raise UsageError(f"method {method.name}: {error}") from None


def fit_settings(method: type[Method]) -> list[str]:
    """The settings ``method.fit`` takes: its own keyword arguments and, where it passes the
    rest on to ``vsbench.api.train`` (a ``**settings`` argument), the training schedule's
    fields and train's own options, plus the keyword-only arguments of
    ``method.fit_passes_settings_to`` where it names the function that gets them first."""
    from vsbench.profiles import TrainingSchedule

    parameters = list(inspect.signature(method.fit).parameters.values())
    own = [
        p.name
        for p in parameters
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
        and p.name not in ("self", "data", "out", "profile", "seed")
    ]
    if not method.datasets or not any(p.kind is p.VAR_KEYWORD for p in parameters):
        return own  # a method that trains nothing passes nothing on to training
    passed_to = method.fit_passes_settings_to
    if passed_to is not None:
        own += [
            p.name
            for p in inspect.signature(passed_to).parameters.values()
            if p.kind is p.KEYWORD_ONLY and p.name not in own
        ]
    return [*own, *TRAINING_OPTIONS, *(f.name for f in _fields(TrainingSchedule))]


# train()'s keyword options that a method's ``**settings`` may pass on (vsbench.api.train).
TRAINING_OPTIONS = ("swap_fraction", "zero_fraction", "max_train_pairs", "precision")


def _fields(cls: type) -> tuple[Any, ...]:
    from dataclasses import fields

    return fields(cls)


def check_fit_settings(method: type[Method], settings: Mapping[str, Any]) -> None:
    """A one-line UsageError for the first setting ``method.fit`` does not take."""
    allowed = fit_settings(method)
    for name in settings:
        if name not in allowed:
            raise UsageError(
                f"method {method.name} takes no fit setting '{name}'"
                f"{did_you_mean(name, allowed)} (allowed: {', '.join(sorted(allowed))})"
            )


def resolve(
    method: type[Method],
    name: str | None,
    fit: Mapping[str, Any] | None = None,
    policy: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The fit settings and policy options of recipe ``name`` (default ``vsbench``) with
    ``fit`` and ``policy`` laid over them; unknown names are one-line UsageErrors."""
    from vsbench.methods import check_policy_options

    recipe = get_recipe(method, name or DEFAULT_RECIPE)
    settings = {**recipe.fit, **(fit or {})}
    options = {**recipe.policy, **(policy or {})}
    check_fit_settings(method, settings)
    check_policy_options(method, options)
    return settings, options
