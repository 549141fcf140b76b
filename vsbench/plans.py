"""The trainings a method's ``fit`` will do, declared so that a run can be priced before it runs.

A method plugin may register, beside its method, a *training plan*: a function that, given the
settings ``fit`` will receive, the profile and the training seed, lists the networks that ``fit`` trains
(``PlannedTraining``). The run's estimate (``vsbench.suites.estimate``) prices each shared
training once per run, however many cells' fits ask for it: lsd_only, the switches, the
meta-switch's warm start and cnn_dvs's far expert are one LSD regressor on a board. A method
with no plan is priced as one network trained on all its training sets, for itself alone.

A plan says what ``fit`` does without running it, so it can drift from ``fit``; the builtin
methods' tests fit every planned method and check that the shared trainings ``fit`` used are
the ones its plan lists, shared between methods exactly where the plans say so.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

# The kinds of shared training (``vsbench.api.shared_pose_training`` and
# ``shared_joint_training``); any other kind is the method's own training.
SHARED_KINDS = ("pose", "joint", "classifier")


@dataclass(frozen=True)
class PlannedTraining:
    """One network a method's ``fit`` trains.

    ``name``: the network's run folder in the artifact (``lsd``, ``ssd``, ...). ``kind``:
    ``pose`` (``shared_pose_training``), ``joint`` or ``classifier`` (``shared_joint_training``
    with and without a pose head), or a kind of the method's own, trained for each cell.
    ``datasets``: the training sets it sees (joined where several), by the roles of the
    method's ``datasets``. ``seed``: its training seed. ``settings``: the keyword arguments its
    training receives (the shared training's ``**settings``, ``classifier_weight`` included),
    which decide the network together with the above. ``start``: the name of the planned
    training it starts from, if any.
    """

    name: str
    kind: str
    datasets: tuple[str, ...]
    seed: int
    settings: Mapping[str, Any] = field(default_factory=dict)
    start: str | None = None

    @property
    def shared(self) -> bool:
        return self.kind in SHARED_KINDS


TrainingPlan = Callable[..., Sequence[PlannedTraining]]
"""``plan(settings, *, profile, seed) -> [PlannedTraining, ...]``: ``settings`` are the keyword
arguments ``fit`` receives besides ``profile``, ``encoder`` and ``seed``; ``profile`` and
``seed`` are the ones it receives."""


def training_signatures(
    trainings: Sequence[PlannedTraining], data: Mapping[str, Any], encoder: str
) -> dict[str, str]:
    """Each shared training's signature (name -> text): what decides the network, with each
    role in ``data`` replaced by what identifies that data (a dataset spec), and a start by
    its own signature. Two trainings with one signature are one training."""
    by_name = {t.name: t for t in trainings}
    signatures: dict[str, str] = {}

    def signature(training: PlannedTraining) -> str:
        if training.name not in signatures:
            start = by_name.get(training.start) if training.start else None
            signatures[training.name] = json.dumps(
                {
                    "kind": training.kind,
                    "encoder": encoder,
                    "data": [data.get(role) for role in training.datasets],
                    "seed": training.seed,
                    "settings": dict(training.settings),
                    "start": signature(start) if start is not None else None,
                },
                sort_keys=True,
                default=str,
            )
        return signatures[training.name]

    return {t.name: signature(t) for t in trainings if t.shared}


def defaults_of(function: Callable[..., Any]) -> dict[str, Any]:
    """The default of each parameter of ``function`` that has one: what a plan takes where
    ``settings`` leave a setting out, read from the ``fit`` (or training function) it mirrors
    rather than copied into the plan."""
    import inspect

    return {
        name: parameter.default
        for name, parameter in inspect.signature(function).parameters.items()
        if parameter.default is not inspect.Parameter.empty
    }


def plan_lsd_regressor(
    settings: Mapping[str, Any], *, profile: Any = None, seed: int
) -> list[PlannedTraining]:
    """The plan of a fit that trains one LSD regressor, ``lsd``, as lsd_only does:
    ``shared_pose_training`` on the LSD set with the ``vsbench`` recipe under ``settings``."""
    from vsbench.training.pose_recipes import with_recipe

    return [PlannedTraining("lsd", "pose", ("lsd",), seed, with_recipe(dict(settings)))]


def plan_switch_networks(
    settings: Mapping[str, Any], *, profile: Any = None, seed: int, classifier: bool = False
) -> list[PlannedTraining]:
    """The plan of ``vsbench.api.train_switch_networks`` called with these ``settings``,
    ``seed`` and ``classifier``: ``lsd`` (seed), ``ssd`` (seed + 1, started from ``lsd``
    unless ``ssd_from_lsd`` is false) and, with ``classifier``, ``classifier`` on LSD + SSD
    (seed + 2). A method whose ``fit`` is that call registers this as its plan (with
    ``functools.partial`` for ``classifier=True``)."""
    from vsbench.training.pose_recipes import train_switch_networks, without_none

    settings = dict(settings)
    defaults = defaults_of(train_switch_networks)
    ssd_from_lsd, ssd_epochs, classifier_weight, classifier_epochs, classifier_pairs = (
        settings.pop(name, defaults[name])
        for name in (
            "ssd_from_lsd",
            "ssd_epochs",
            "classifier_weight",
            "classifier_epochs",
            "classifier_pairs",
        )
    )
    planned = plan_lsd_regressor(settings, seed=seed)
    settings = dict(planned[0].settings)
    ssd = without_none({**settings, "epochs": ssd_epochs or settings.get("epochs")})
    planned.append(
        PlannedTraining("ssd", "pose", ("ssd",), seed + 1, ssd, "lsd" if ssd_from_lsd else None)
    )
    if classifier:
        alone = without_none(
            {
                **settings,
                "epochs": classifier_epochs or settings.get("epochs"),
                "max_train_pairs": classifier_pairs or settings.get("max_train_pairs"),
            }
        )
        alone["classifier_weight"] = classifier_weight
        planned.append(PlannedTraining("classifier", "classifier", ("lsd", "ssd"), seed + 2, alone))
    return planned
