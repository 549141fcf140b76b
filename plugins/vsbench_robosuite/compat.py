"""Importing robosuite quietly, and the two places where robosuite 1.5 breaks on newer MuJoCo.

robosuite 1.5 logs setup advice at import (``robosuite_models`` and ``mink`` not installed, no
private macro file) that concerns features this scene does not use; ``import_robosuite`` drops
exactly those messages. Newer MuJoCo releases (3.17 and later) changed two things robosuite 1.5
relies on, and robosuite 1.5.2 still has both:

- ``mjModel.jnt_type`` items are numpy integers that no longer compare equal to ``mjtJoint``
  members inside a tuple (``x in (mjJNT_HINGE, ...)``), so robosuite's joint address lookup
  asserts on every hinge joint;
- ``mjData.qM`` is gone and ``mj_fullM`` now takes ``(m, d, dst)``, which robosuite's
  ``Controller.update`` calls the old way.

``patch_robosuite`` replaces those two robosuite functions with equivalents for the installed
MuJoCo, and only where the installed MuJoCo needs it.
"""

from __future__ import annotations

import logging
import re
from types import ModuleType
from typing import Any

# robosuite's import-time messages about optional parts this scene does not use.
IMPORT_CHATTER = re.compile(
    r"Could not import robosuite_models|Could not load the mink-based|private macro file|"
    r"setup_macros\.py"
)
ROBOSUITE_LOGGER = "robosuite_logs"


class _DropImportChatter(logging.Filter):
    """Drops robosuite's info lines (which config file it loaded) and its import advice."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return False
        return IMPORT_CHATTER.search(record.getMessage()) is None


def import_robosuite() -> ModuleType:
    """``robosuite``, imported without its setup advice and patched for the installed MuJoCo."""
    # A filter on the logger holds for the handlers robosuite attaches while it imports.
    logger = logging.getLogger(ROBOSUITE_LOGGER)
    if not any(isinstance(f, _DropImportChatter) for f in logger.filters):
        logger.addFilter(_DropImportChatter())
    import robosuite

    patch_robosuite()
    return robosuite


def _joint_address(model: Any, name: str, addresses: Any, free: int, ball: int) -> Any:
    import mujoco

    joint = model.joint_name2id(name)
    kind = int(model.jnt_type[joint])
    start = int(addresses[joint])
    width = {int(mujoco.mjtJoint.mjJNT_FREE): free, int(mujoco.mjtJoint.mjJNT_BALL): ball}
    size = width.get(kind, 1)
    return start if size == 1 else (start, start + size)


def _controller_update(self: Any, force: bool = False) -> None:
    """robosuite 1.5's ``Controller.update`` with the mass matrix read the new way."""
    import mujoco
    import numpy as np

    if not (self.new_update or force):
        return
    if force or not self.lite_physics:
        self.sim.forward()
    if self.ref_name is not None:
        self.update_reference_data()
    self.joint_pos = np.array(self.sim.data.qpos[self.qpos_index])
    self.joint_vel = np.array(self.sim.data.qvel[self.qvel_index])
    nv = self.sim.model.nv
    mass_matrix = np.zeros((nv, nv), dtype=np.float64)
    mujoco.mj_fullM(self.sim.model._model, self.sim.data._data, mass_matrix)
    self.mass_matrix = mass_matrix[self.qvel_index, :][:, self.qvel_index]
    self.new_update = False


def patch_robosuite() -> None:
    """Fix robosuite 1.5's joint lookup and mass matrix for the installed MuJoCo (idempotent)."""
    import mujoco
    import numpy as np
    from robosuite.controllers.parts.controller import Controller
    from robosuite.utils import binding_utils

    hinge = mujoco.mjtJoint.mjJNT_HINGE
    if np.int32(int(hinge)) not in (hinge,):
        binding_utils.MjModel.get_joint_qpos_addr = lambda self, name: _joint_address(
            self, name, self.jnt_qposadr, 7, 4
        )
        binding_utils.MjModel.get_joint_qvel_addr = lambda self, name: _joint_address(
            self, name, self.jnt_dofadr, 6, 3
        )
    if not hasattr(mujoco.MjData, "qM"):
        Controller.update = _controller_update
