"""The perturbed scenario: when each episode's perturbations happen, seeded per episode.

A real reference image is taken at another time than the servo run: ART-VS's perturbed track
(IROS 2026) and vsbench's ``perturbed`` scenario render it under other lighting and with the
distractors elsewhere; mid-episode the lighting changes, an occluder crosses part of the view,
and the image blurs for a while. This module decides *when* (a schedule per episode, drawn
from the episode's scene seed and the run's step count alone); the scene decides *what* they
look like: a scene that can be perturbed has a ``perturb(moment)`` method, called after
``randomize(seed)`` and before a render (``vsbench_mujoco``'s ``tabletop_perturbed``).

The perturbed scenario starts from the proximal limits on the proximal episodes (the same
offsets and goals), so a row's perturbed convergence compares with its plain one episode by
episode.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

PERTURBED = "perturbed"  # the scenario's name in a servo cell's ``scenarios``
PLAIN = "proximal"  # the scenario whose limits and episodes it perturbs
SCENE_SUFFIX = "_perturbed"  # the perturbed variant of scene ``S`` is registered as ``S_perturbed``
STREAM = 5  # the schedules' seed stream (the runner's episodes use 2 and 3)

# Fractions of the run's steps: the lighting changes once, at a step drawn in RELIGHT; an
# occluder crosses the view in OCCLUDER_SPAN of the steps from a start drawn in
# OCCLUDER_START; the images blur for BLUR_SPAN of the steps from a start drawn in BLUR_START.
RELIGHT = (0.2, 0.5)
OCCLUDER_START = (0.1, 0.5)
OCCLUDER_SPAN = 0.3
BLUR_START = (0.1, 0.7)
BLUR_SPAN = 0.1


@dataclass(frozen=True)
class Moment:
    """What perturbs one render: ``reference`` (the reference image, taken under other light
    with the distractors elsewhere), ``relit`` (the lighting changed mid-episode), ``occluder``
    (where the occluder is along its path across the view, 0 to 1; None while it is out of
    view) and ``blurred``."""

    reference: bool = False
    relit: bool = False
    occluder: float | None = None
    blurred: bool = False


REFERENCE = Moment(reference=True)


@dataclass(frozen=True)
class Schedule:
    """One episode's perturbations, in steps: the lighting changes at ``relight``; the
    occluder is in view for ``occluder_steps`` steps from ``occluder``; the images blur for
    ``blur_steps`` steps from ``blur``."""

    relight: int
    occluder: int
    occluder_steps: int
    blur: int
    blur_steps: int

    def at(self, step: int) -> Moment:
        """The moment of the current image rendered at ``step`` (0 = the start)."""
        inside = self.occluder <= step < self.occluder + self.occluder_steps
        progress = (step - self.occluder + 0.5) / self.occluder_steps if inside else None
        return Moment(
            relit=step >= self.relight,
            occluder=progress,
            blurred=self.blur <= step < self.blur + self.blur_steps,
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def schedule(scene_seed: int, steps: int) -> Schedule:
    """The perturbations of the episode whose scene seed is ``scene_seed`` in a run of
    ``steps`` steps: the same for the same two numbers, in any process."""
    rng = np.random.default_rng(np.random.SeedSequence([scene_seed, STREAM]))

    def start(bounds: tuple[float, float]) -> int:
        return int(rng.integers(int(bounds[0] * steps), max(int(bounds[1] * steps), 1)))

    return Schedule(
        relight=start(RELIGHT),
        occluder=start(OCCLUDER_START),
        occluder_steps=max(1, round(OCCLUDER_SPAN * steps)),
        blur=start(BLUR_START),
        blur_steps=max(1, round(BLUR_SPAN * steps)),
    )


def limits_of(scenario: str) -> str:
    """The start-offset preset whose limits scenario ``scenario`` draws from."""
    return PLAIN if scenario == PERTURBED else scenario


def perturbed_scene_name(scene: str) -> str:
    """The registered name of scene ``scene``'s perturbed variant."""
    return scene if scene.endswith(SCENE_SUFFIX) else f"{scene}{SCENE_SUFFIX}"


def can_perturb(scene: Any) -> bool:
    """Whether a scene (class or instance) has a ``perturb(moment)`` method."""
    return callable(getattr(scene, "perturb", None))


def perturbed_scene(scene: str) -> Any:
    """The class of registered scene ``scene``'s perturbed variant, or a one-line error."""
    from vsbench import plugins
    from vsbench.errors import UsageError

    variant = perturbed_scene_name(scene)
    found = plugins.get("scene", variant).obj if variant in plugins.registries()["scene"] else None
    if not can_perturb(found):
        raise UsageError(
            f"scene {scene} has no perturbed variant (no registered scene {variant} with a "
            "perturb(moment) method; tabletop has one)"
        )
    return found
