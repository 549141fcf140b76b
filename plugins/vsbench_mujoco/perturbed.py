"""The ``tabletop_perturbed`` scene: the tabletop with what a real reference image brings.

A real reference is taken at another time than the servo run. Servoed in this scene with
``perturbed`` on, every episode (``vsbench.api.Moment`` says which of these apply to a render):

- sees its reference under other lighting (half-way to a new draw of the lighting factor),
  with the distractors placed elsewhere;
- has its lighting change once, mid-episode, as much again;
- has an occluder (a flat board) cross part of the view, above the table;
- has its images blur for a while.

Each draw comes from the episode's scene seed alone, so any process renders the same bytes.
The brick, the goal, the textures and the camera are the tabletop's: where no moment applies,
a render is the tabletop's render (the occluder waits out of view). The scene lives in its own
module so that the tabletop's renders, and so every dataset rendered from them, stay as they are.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from vsbench_mujoco.tabletop import TabletopScene

if TYPE_CHECKING:
    import numpy as np

    from vsbench.api import Moment

# The occluder: a board of these half extents (m) flying this high above the table, along a
# straight path across the goal camera's view, at most OCCLUDER_MISS (m) beside its centre.
# At the goal's height it covers about 10 % of the view as it passes the centre.
OCCLUDER_HALF = (0.15, 0.10, 0.005)
OCCLUDER_HEIGHT = 0.55
OCCLUDER_MISS = 0.15
# Its path runs from this far before the view's centre to as far after it (m).
OCCLUDER_REACH = 0.7
OCCLUDER_HIDDEN = (0.0, 0.0, -5.0)  # below the floor, out of every view
# Other lighting is this far (0: none, 1: a fresh draw of the lighting factor) from the
# episode's towards a new draw: each light's colour and the ambient level are mixed, and a
# light on in one of the two is on.
LIGHT_CHANGE = 0.5
# The blur of a blurred moment: a Gaussian of this many pixels at 64² (scaled with the size).
BLUR_SIGMA = 1.5
# Seed streams of the draws, after the episode's scene seed.
REFERENCE_LIGHTS, REFERENCE_DISTRACTORS, NEW_LIGHTS, OCCLUDER = range(4)


class PerturbedTabletopScene(TabletopScene):
    """The tabletop scene, perturbed by ``perturb(moment)`` after ``randomize(seed)``."""

    version = "1"

    def extra_bodies(self) -> list[str]:
        x, y, z = OCCLUDER_HIDDEN
        hx, hy, hz = OCCLUDER_HALF
        return [
            *super().extra_bodies(),
            f'    <body name="occluder" mocap="true" pos="{x} {y} {z}">'
            f'<geom name="occluder" type="box" size="{hx} {hy} {hz}" rgba="0.4 0.4 0.4 1"'
            ' contype="0" conaffinity="0"/></body>',
        ]

    def randomize(self, seed: int) -> None:
        super().randomize(seed)
        mujoco, m = self._mujoco, self.model
        self.episode_seed = seed
        self.extra_blur = 0.0
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "occluder")
        self._occluder = int(m.body_mocapid[body])
        self._occluder_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "occluder")
        self.data.mocap_pos[self._occluder] = OCCLUDER_HIDDEN
        mujoco.mj_kinematics(m, self.data)

    def _draws(self, stream: int) -> np.random.Generator:
        import numpy as np

        return np.random.default_rng(np.random.SeedSequence([self.episode_seed, 11, stream]))

    def perturb(self, moment: Moment) -> None:
        """Apply ``moment`` to the episode drawn by the last ``randomize``."""
        if moment.reference:
            self._change_lights(REFERENCE_LIGHTS)
            self._set_distractors(self._draws(REFERENCE_DISTRACTORS))
        if moment.relit:
            self._change_lights(NEW_LIGHTS)
        if moment.occluder is not None:
            self._place_occluder(moment.occluder)
        self.extra_blur = BLUR_SIGMA * self.size / 64 if moment.blurred else 0.0
        self._mujoco.mj_kinematics(self.model, self.data)

    def _lights(self) -> dict[str, Any]:
        """The lights' fields, with an unlit light's colours at zero."""
        import numpy as np

        m = self.model
        on = m.light_active.astype(bool).copy()
        return {
            "on": on,
            "pos": m.light_pos.copy(),
            "dir": m.light_dir.copy(),
            "diffuse": m.light_diffuse * on[:, None],
            "specular": m.light_specular * on[:, None],
            "ambient": np.array(m.vis.headlight.ambient),
        }

    def _change_lights(self, stream: int) -> None:
        """Move the episode's lighting ``LIGHT_CHANGE`` of the way to a new draw."""
        import numpy as np

        before = self._lights()
        self._set_lights(self._draws(stream))
        after, m, k = self._lights(), self.model, LIGHT_CHANGE
        for light in range(m.nlight):
            if before["on"][light] and not after["on"][light]:  # keeps its place, dimmed
                m.light_pos[light], m.light_dir[light] = before["pos"][light], before["dir"][light]
            elif before["on"][light] and after["on"][light]:
                direction = (1 - k) * before["dir"][light] + k * after["dir"][light]
                m.light_pos[light] = (1 - k) * before["pos"][light] + k * after["pos"][light]
                m.light_dir[light] = direction / np.linalg.norm(direction)
            m.light_active[light] = before["on"][light] or after["on"][light]
        m.light_diffuse[:] = (1 - k) * before["diffuse"] + k * after["diffuse"]
        m.light_specular[:] = (1 - k) * before["specular"] + k * after["specular"]
        m.vis.headlight.ambient[:] = (1 - k) * before["ambient"] + k * after["ambient"]

    def _place_occluder(self, progress: float) -> None:
        """The occluder ``progress`` (0 to 1) along this episode's path across the view."""
        import numpy as np

        from vsbench.api import random_colour

        rng = self._draws(OCCLUDER)
        heading = rng.uniform(0.0, math.pi)
        miss = rng.uniform(-OCCLUDER_MISS, OCCLUDER_MISS)
        colour = random_colour(rng)
        along = np.array([math.cos(heading), math.sin(heading)])
        beside = np.array([-along[1], along[0]])
        centre = self.reference_pose()[:2, 3]
        xy = centre + miss * beside + (2 * progress - 1) * OCCLUDER_REACH * along
        self.data.mocap_pos[self._occluder] = (xy[0], xy[1], OCCLUDER_HEIGHT)
        half = heading / 2
        self.data.mocap_quat[self._occluder] = (math.cos(half), 0.0, 0.0, math.sin(half))
        self.model.geom_rgba[self._occluder_geom] = (*colour, 1.0)

    def _degrade(self, image: np.ndarray, pose: np.ndarray) -> np.ndarray:
        import numpy as np

        from vsbench.api import gaussian_blur

        image = super()._degrade(image, pose)
        if not self.extra_blur:
            return image
        blurred = gaussian_blur(image.astype(np.float32), self.extra_blur)
        return np.clip(np.rint(blurred), 0, 255).astype(np.uint8)

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "perturbation": {
                "occluder_half_extents": list(OCCLUDER_HALF),
                "occluder_height": OCCLUDER_HEIGHT,
                "occluder_miss": OCCLUDER_MISS,
                "blur_sigma_px_at_64": BLUR_SIGMA,
            },
        }
