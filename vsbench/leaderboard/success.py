"""The field's success rules: when a servo episode counts as converged, by whose definition.

Papers count success differently, so a share converged means little without its rule. A
board computes each rule its suite names (``success_rules:``) from the episodes a servo result
keeps (``provenance.episodes``: start and final errors), so a rule added later needs no rerun:

- ``vsbench``: final PE below the run's ``converge_pe`` (1 cm) and final RE below its
  ``converge_re`` (1°), the servo task's own ``<scenario>_converged``;
- ``cns``: final translation below 10 % of the camera's distance to the target at the goal
  (the scene's camera height) and rotation below 10° (CNS, 2023);
- ``vitvs``: both errors reduced by at least 90 % from the start (ViT-VS, ART-VS).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vsbench.errors import UsageError

RULES = {
    "vsbench": "PE < 1 cm and RE < 1° (the run's converge_pe and converge_re)",
    "cns": "PE < 10 % of the camera's distance to the target and RE < 10°",
    "vitvs": "PE and RE both reduced by at least 90 % from the start",
}
DEFAULT_RULES = ("vsbench",)
CNS_TRANSLATION = 0.10  # of the distance to the target
CNS_ROTATION = math.radians(10.0)
VITVS_REDUCTION = 0.90


def check_rules(rules: list[str]) -> None:
    """A one-line UsageError for a rule no board knows."""
    for rule in rules:
        if rule not in RULES:
            raise UsageError(f"unknown success rule '{rule}' (allowed: {', '.join(RULES)})")


def column(scenario: str, rule: str) -> str:
    """The metric key of a scenario's converged share under ``rule`` (the vsbench rule's is the
    servo task's own ``<scenario>_converged``)."""
    return f"{scenario}_converged" if rule == "vsbench" else f"{scenario}_converged_{rule}"


def is_rule_column(key: str) -> bool:
    """Whether ``key`` is a column a board adds for a success rule (``column``)."""
    head, _, rule = key.rpartition("_")
    return rule in RULES and rule != "vsbench" and head.endswith("_converged")


def outcomes(
    rule: str, episodes: dict[str, list], provenance: dict[str, Any], scenario: str
) -> np.ndarray | None:
    """Each episode's success (1.0 or 0.0) under ``rule``; None where the result lacks what
    the rule needs (its final errors, or for ``cns`` the scene's camera height)."""
    if "final_pe" not in episodes:
        return None
    final_pe = np.asarray(episodes["final_pe"], dtype=np.float64)
    final_re = np.asarray(episodes["final_re"], dtype=np.float64)
    if rule == "vsbench":
        return np.asarray(episodes["converged"], dtype=np.float64)
    if rule == "cns":
        scene = (provenance.get("runs") or {}).get(scenario, {}).get("scene") or {}
        distance = scene.get("camera_height")
        if not distance:
            return None
        ok = (final_pe < CNS_TRANSLATION * float(distance)) & (final_re < CNS_ROTATION)
        return ok.astype(np.float64)
    if rule == "vitvs":
        start_pe = np.asarray(episodes["start_pe"], dtype=np.float64)
        start_re = np.asarray(episodes["start_re"], dtype=np.float64)
        kept = 1.0 - VITVS_REDUCTION
        return ((final_pe <= kept * start_pe) & (final_re <= kept * start_re)).astype(np.float64)
    check_rules([rule])
    return None
