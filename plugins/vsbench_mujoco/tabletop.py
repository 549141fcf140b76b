"""The ``tabletop`` scene: a free-flying camera above a brick on a table among distractors.

Everything is built in code from MuJoCo primitives and procedural textures; nothing is loaded
from disk. The world has its origin at the centre of the table top (z up); the brick lies at the
origin. Domain randomization (after Tobin et al. 2017) only writes model fields that the
renderer reads every frame (material textures and colours, mocap positions, light settings,
camera fovy), so re-randomizing costs well under a millisecond and needs no recompilation.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vsbench.api import Randomization, Scene

if TYPE_CHECKING:
    import numpy as np

BRICK_SIZE = (0.20, 0.10, 0.06)  # metres, full extents along x, y, z
TABLE_HALF = (1.20, 0.90)  # half extents of the table top, wider than the nominal view
PLACEMENT_HALF = (0.85, 0.70)  # distractors stand within this part of the table
TABLE_THICKNESS = 0.04
TABLE_HEIGHT = 0.75  # table top above the floor
MAX_LIGHTS = 4
TEXTURE_PIXELS = 64
TEXTURE_BANK_SEED = 20200709  # the bank is part of the scene, the same for every dataset
BRICK_CLEARANCE = 0.22  # distractor centres stay this far from the brick centre

# Camera above the brick centre, looking straight down. With a 90° field of view at 1 m every
# corner of the brick stays in the image over the whole LSD range (tests check it); the
# prototype's 0.8 m / 60° lost the brick centre in 1 % of LSD samples.
CAMERA_HEIGHT = 1.0
CAMERA_FOVY = 90.0

# The goal factor: the reference camera's offset from the nominal pose (in its own frame,
# OpenCV axes), and the brick's shift and yaw on the table. Within these limits the brick
# stays in view of the current camera at LSD offsets (every corner at sampled offsets; at the
# range's own corners, where all six components sit at their limits at once, the centre).
GOAL_CAMERA_RANGES = (
    *((-0.05, 0.05),) * 3,  # tx ty tz (m)
    *((-0.05, 0.05),) * 2,  # rx ry (rad): tilt
    (-0.30, 0.30),  # rz (rad)
)
GOAL_BRICK_SHIFT = 0.05  # metres along x and y
GOAL_BRICK_YAW = 1.5707963267948966  # the brick looks the same turned by π: ±π/2 covers it
# The noise factor: per image, Gaussian sensor noise with a standard deviation up to
# NOISE_MAX_SIGMA (in [0, 1] intensity units) after a Gaussian blur of up to BLUR_MAX_SIGMA
# pixels at 64² (scaled with the image size).
NOISE_MAX_SIGMA = 0.02
BLUR_MAX_SIGMA = 0.8

# MuJoCo cameras look along −z with y up; OpenCV cameras look along +z with y down: the
# orientation of a MuJoCo camera is the OpenCV one times diag(1, −1, −1).
OPENCV_TO_MUJOCO = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))


@dataclass(frozen=True)
class Part:
    """One primitive of a distractor, in the distractor's own frame (z up from the table)."""

    kind: str  # MuJoCo geom type
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)  # degrees


@dataclass(frozen=True)
class Distractor:
    name: str
    parts: tuple[Part, ...]
    radius: float  # footprint radius, for non-overlapping placement


def _cylinder(radius: float, half: float, z: float) -> Part:
    return Part("cylinder", (radius, half), (0.0, 0.0, z))


DISTRACTORS: tuple[Distractor, ...] = (
    Distractor(
        "mug",
        (
            _cylinder(0.040, 0.050, 0.050),
            Part("capsule", (0.010, 0.025), (0.052, 0.0, 0.050)),
        ),
        0.065,
    ),
    Distractor(
        "bottle",
        (
            _cylinder(0.035, 0.080, 0.080),
            _cylinder(0.014, 0.035, 0.195),
            _cylinder(0.016, 0.008, 0.235),
        ),
        0.040,
    ),
    Distractor(
        "dumbbell",
        (
            Part("capsule", (0.012, 0.075), (0.0, 0.0, 0.035), (0.0, 90.0, 0.0)),
            Part("cylinder", (0.035, 0.020), (0.070, 0.0, 0.035), (0.0, 90.0, 0.0)),
            Part("cylinder", (0.035, 0.020), (-0.070, 0.0, 0.035), (0.0, 90.0, 0.0)),
        ),
        0.100,
    ),
    Distractor("can", (_cylinder(0.033, 0.060, 0.060),), 0.040),
    Distractor("ball", (Part("sphere", (0.040,), (0.0, 0.0, 0.040)),), 0.045),
    Distractor("book", (Part("box", (0.090, 0.065, 0.018), (0.0, 0.0, 0.018)),), 0.110),
    Distractor("bowl", (_cylinder(0.065, 0.025, 0.025),), 0.070),
    Distractor(
        "marker", (Part("capsule", (0.009, 0.060), (0.0, 0.0, 0.009), (0.0, 90.0, 0.0)),), 0.070
    ),
    Distractor("fruit", (Part("ellipsoid", (0.060, 0.025, 0.025), (0.0, 0.0, 0.025)),), 0.065),
    Distractor("block", (Part("box", (0.030, 0.030, 0.030), (0.0, 0.0, 0.030)),), 0.045),
    Distractor("can", (_cylinder(0.033, 0.060, 0.060),), 0.040),
    Distractor("box", (Part("box", (0.060, 0.040, 0.050), (0.0, 0.0, 0.050)),), 0.075),
)

# Where the distractors stand when their randomization is off: a fixed, plausible table.
FIXED_DISTRACTORS: dict[int, tuple[float, float, float]] = {
    0: (0.40, 0.30, 0.6),
    1: (-0.45, 0.25, 0.0),
    2: (-0.35, -0.35, 0.4),
    5: (0.50, -0.30, -0.3),
}

# Fixed look when texture randomization is off: plain colours, no texture.
FIXED_COLOURS = {
    "floor": (0.45, 0.45, 0.48),
    "table": (0.62, 0.46, 0.30),
    "brick": (0.70, 0.24, 0.16),
    "distractor": (0.35, 0.50, 0.70),
}


def _hidden_position(slot: int) -> tuple[float, float, float]:
    # Far below the floor plane, which hides everything under it.
    return (10.0 + slot, 0.0, -10.0)


# --------------------------------------------------------------------------- textures


def _value_noise(rng: np.random.Generator, pixels: int, cells: int) -> np.ndarray:
    """Smooth noise in [0, 1]: a random coarse grid, bilinearly upsampled (tiles seamlessly)."""
    import numpy as np

    grid = rng.random((cells, cells))
    coords = np.arange(pixels) * cells / pixels
    i0 = np.floor(coords).astype(int)
    frac = coords - i0
    frac = frac * frac * (3 - 2 * frac)
    i1 = (i0 + 1) % cells
    rows = grid[i0] * (1 - frac)[:, None] + grid[i1] * frac[:, None]
    return rows[:, i0] * (1 - frac)[None, :] + rows[:, i1] * frac[None, :]


def _pattern(rng: np.random.Generator, kind: str, pixels: int) -> np.ndarray:
    """A greyscale pattern in [0, 1] of one kind, its parameters drawn from ``rng``."""
    import numpy as np

    y, x = np.mgrid[0:pixels, 0:pixels] / pixels
    if kind == "checker":
        k = int(rng.integers(2, 9))
        return ((np.floor(x * k) + np.floor(y * k)) % 2).astype(float)
    if kind == "stripes":
        k = int(rng.integers(2, 12))
        return ((np.floor((x if rng.random() < 0.5 else y) * k * 2)) % 2).astype(float)
    if kind == "noise":
        octaves = [_value_noise(rng, pixels, c) / (i + 1) for i, c in enumerate((4, 8, 16))]
        total = sum(octaves)
        return (total - total.min()) / (np.ptp(total) + 1e-9)
    if kind == "marble":
        noise = _value_noise(rng, pixels, 8)
        k = int(rng.integers(1, 5))
        return 0.5 + 0.5 * np.sin(2 * np.pi * (k * x + 1.5 * noise))
    if kind == "grid":
        k = int(rng.integers(3, 10))
        width = 0.08 + 0.1 * rng.random()
        return (((x * k) % 1 < width) | ((y * k) % 1 < width)).astype(float)
    if kind == "dots":
        k = int(rng.integers(3, 9))
        r = 0.15 + 0.25 * rng.random()
        return (np.hypot((x * k) % 1 - 0.5, (y * k) % 1 - 0.5) < r).astype(float)
    if kind == "speckle":
        return (rng.random((pixels, pixels)) < 0.3 + 0.4 * rng.random()).astype(float)
    raise ValueError(kind)


PATTERNS = ("checker", "stripes", "noise", "marble", "grid", "dots", "speckle")


def texture_bank(count: int = 27, pixels: int = TEXTURE_PIXELS) -> list[np.ndarray]:
    """``count`` procedural RGB textures (uint8, pixels×pixels×3), the same on every call.

    The first is plain white; each other one mixes two light colours by a pattern. Per-sample
    colour comes from the material tint.
    """
    import numpy as np

    rng = np.random.default_rng(TEXTURE_BANK_SEED)
    # Texture 0 is plain white: "untextured" materials use it, because a material switched to
    # no texture at run time (mat_texid -1) keeps drawing with whatever texture was bound last.
    bank = [np.full((pixels, pixels, 3), 255, dtype=np.uint8)]
    for i in range(count):
        pattern = _pattern(rng, PATTERNS[i % len(PATTERNS)], pixels)[..., None]
        a, b = rng.uniform(0.35, 1.0, size=(2, 3))
        bank.append(np.round(255 * (a * pattern + b * (1 - pattern))).astype(np.uint8))
    return bank


# --------------------------------------------------------------------------- model


def _fmt(values: Any) -> str:
    import numpy as np

    return " ".join(f"{float(v):.6g}" for v in np.atleast_1d(values))


def build_mjcf(size: int, extra_bodies: Sequence[str] = ()) -> str:
    """The scene's MJCF: floor, table, brick, every distractor slot, lights and the camera,
    with ``extra_bodies`` (MJCF lines, e.g. an arm) in the world body."""
    top = -TABLE_THICKNESS / 2
    floor_z = -TABLE_HEIGHT
    leg_half = (TABLE_HEIGHT - TABLE_THICKNESS) / 2
    materials = ["floor", "table", "brick"] + [f"distractor{i}" for i in range(len(DISTRACTORS))]
    lines = [
        '<mujoco model="tabletop">',
        f'  <visual><global offwidth="{max(size, 64)}" offheight="{max(size, 64)}"/>',
        '    <quality shadowsize="1024"/>',
        '    <headlight ambient="0.1 0.1 0.1" diffuse="0 0 0" specular="0 0 0"/></visual>',
        "  <asset>",
        *(f'    <material name="{m}" texuniform="true"/>' for m in materials),
        "  </asset>",
        "  <worldbody>",
        f'    <geom name="floor" type="plane" size="6 6 0.1" pos="0 0 {floor_z}" '
        'material="floor"/>',
        f'    <geom name="table" type="box" size="{TABLE_HALF[0]} {TABLE_HALF[1]} '
        f'{TABLE_THICKNESS / 2}" pos="0 0 {top}" material="table"/>',
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (TABLE_HALF[0] - 0.05), sy * (TABLE_HALF[1] - 0.05)
            lines.append(
                f'    <geom type="box" size="0.03 0.03 {leg_half}" '
                f'pos="{x} {y} {-TABLE_THICKNESS - leg_half}" material="table"/>'
            )
    bx, by, bz = (s / 2 for s in BRICK_SIZE)
    # A mocap body, so that the goal factor can move it without recompiling.
    lines += [
        '    <body name="brick" mocap="true" pos="0 0 0">',
        f'      <geom name="brick" type="box" size="{bx} {by} {bz}" pos="0 0 {bz}" '
        'material="brick"/>',
        "    </body>",
    ]
    for slot, distractor in enumerate(DISTRACTORS):
        lines.append(
            f'    <body name="distractor{slot}" mocap="true" pos="{_fmt(_hidden_position(slot))}">'
        )
        for part in distractor.parts:
            lines.append(
                f'      <geom type="{part.kind}" size="{_fmt(part.size)}" pos="{_fmt(part.pos)}" '
                f'euler="{_fmt(part.euler)}" material="distractor{slot}"/>'
            )
        lines.append("    </body>")
    for i in range(MAX_LIGHTS):
        lines.append(
            f'    <light name="light{i}" pos="0 0 2" dir="0 0 -1" cutoff="70" castshadow="false"/>'
        )
    lines += [
        *extra_bodies,
        f'    <camera name="eye" pos="0 0 {CAMERA_HEIGHT}" fovy="{CAMERA_FOVY}"/>',
        "  </worldbody>",
        "</mujoco>",
    ]
    return "\n".join(lines)


def build_model(size: int, extra_bodies: Sequence[str] = ()) -> Any:
    """Compile the scene (with ``extra_bodies``) with its procedural texture bank attached."""
    import mujoco

    spec = mujoco.MjSpec.from_string(build_mjcf(size, extra_bodies))
    for i, image in enumerate(texture_bank()):
        texture = spec.add_texture(
            name=f"bank{i}",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            width=image.shape[1],
            height=image.shape[0],
            nchannel=3,
        )
        texture.data = image.tobytes()
    return spec.compile()


class TabletopScene(Scene):
    """Free-flying camera above a brick on a table among distractors (MuJoCo, randomized).

    Version 2: the goal (reference camera and brick pose) and the noise factors.
    """

    version = "2"
    renders_depth = True

    def __init__(
        self,
        seed: int = 0,
        randomization: Randomization | str | None = None,
        size: int = 64,
        camera_height: float = CAMERA_HEIGHT,
        fovy: float = CAMERA_FOVY,
    ) -> None:
        super().__init__(seed=seed, randomization=randomization, size=size)
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco
        import numpy as np

        self._mujoco = mujoco
        self.camera_height = float(camera_height)
        self.fovy = float(fovy)
        self.model = build_model(size, self.extra_bodies())
        self.data = mujoco.MjData(self.model)
        self._renderer: Any = None
        m = self.model
        self._camera = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "eye")
        self.brick_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "brick")
        self._materials = {
            name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, name)
            for name in ["floor", "table", "brick"]
            + [f"distractor{i}" for i in range(len(DISTRACTORS))]
        }
        self._textures = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, f"bank{i}") for i in range(m.ntex)
        ]
        self._mocap = [
            int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"distractor{i}")])
            for i in range(len(DISTRACTORS))
        ]
        brick_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "brick")
        self._brick_mocap = int(m.body_mocapid[brick_body])
        self.current_fovy = self.fovy
        self.goal_offset = np.zeros(6)
        self.brick_pose = (0.0, 0.0, 0.0)  # x, y (m), yaw (rad) on the table
        self.noise_seed: int | None = None
        self.noise_sigma, self.blur_sigma = 0.0, 0.0
        self.randomize(seed)

    def extra_bodies(self) -> list[str]:
        """MJCF lines a scene built on this one adds to the world body (an arm); none here."""
        return []

    # ----------------------------------------------------------------- camera

    def intrinsics(self) -> np.ndarray:
        import numpy as np

        focal = (self.size / 2) / np.tan(np.radians(self.current_fovy) / 2)
        centre = (self.size - 1) / 2
        return np.array([[focal, 0.0, centre], [0.0, focal, centre], [0.0, 0.0, 1.0]])

    def nominal_pose(self) -> np.ndarray:
        import numpy as np

        pose = np.eye(4)
        pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down, image x along world x
        pose[:3, 3] = (0.0, 0.0, BRICK_SIZE[2] / 2 + self.camera_height)
        return pose

    def reference_pose(self) -> np.ndarray:
        """The nominal pose moved by this randomization's goal offset (none with ``no_goal``)."""
        from vsbench.api import offset_pose

        return offset_pose(self.nominal_pose(), self.goal_offset[None])[0]

    def target_corners(self) -> np.ndarray:
        """The brick's 8 corners in world coordinates, ``(8, 3)``, where it lies now."""
        import numpy as np

        half = np.asarray(BRICK_SIZE) / 2
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        x, y, yaw = self.brick_pose
        c, s = np.cos(yaw), np.sin(yaw)
        turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return (signs * half) @ turn.T + np.array([x, y, half[2]])

    # ----------------------------------------------------------------- randomization

    def randomize(self, seed: int) -> None:
        from vsbench.api import factor_generators

        rng = factor_generators(seed)
        r = self.randomization
        self._set_goal(rng["goal"] if r.goal else None)
        self._set_appearance(rng["texture"] if r.texture else None)
        self._set_distractors(rng["distractors"] if r.distractors else None)
        self._set_lights(rng["lighting"] if r.lighting else None)
        self._set_noise(rng["noise"] if r.noise else None)
        jitter = r.fovy_jitter * (2 * rng["fovy"].random() - 1) if r.fovy_jitter else 0.0
        self.current_fovy = self.fovy + jitter
        self.model.cam_fovy[self._camera] = self.current_fovy
        self._mujoco.mj_kinematics(self.model, self.data)

    def _set_goal(self, rng: np.random.Generator | None) -> None:
        import numpy as np

        if rng is None:
            self.goal_offset = np.zeros(6)
            self.brick_pose = (0.0, 0.0, 0.0)
        else:
            low, high = np.array(GOAL_CAMERA_RANGES).T
            self.goal_offset = rng.uniform(low, high)
            x, y = rng.uniform(-GOAL_BRICK_SHIFT, GOAL_BRICK_SHIFT, 2)
            self.brick_pose = (float(x), float(y), float(rng.uniform(-1, 1) * GOAL_BRICK_YAW))
        x, y, yaw = self.brick_pose
        self.data.mocap_pos[self._brick_mocap] = (x, y, 0.0)
        self.data.mocap_quat[self._brick_mocap] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))

    def _set_noise(self, rng: np.random.Generator | None) -> None:
        if rng is None:
            self.noise_seed, self.noise_sigma, self.blur_sigma = None, 0.0, 0.0
            return
        self.noise_seed = int(rng.integers(2**63))
        self.noise_sigma = float(rng.uniform(0.0, NOISE_MAX_SIGMA))
        self.blur_sigma = float(rng.uniform(0.0, BLUR_MAX_SIGMA) * self.size / 64)

    def _degrade(self, image: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Blur and sensor noise; the noise is drawn from the randomization's noise seed and
        the pose alone, so a pose renders the same bytes in any process."""
        from vsbench.api import degrade_image

        return degrade_image(image, pose, self.noise_seed, self.blur_sigma, self.noise_sigma)

    def _set_appearance(self, rng: np.random.Generator | None) -> None:
        from vsbench.api import random_colour

        m = self.model
        role = int(self._mujoco.mjtTextureRole.mjTEXROLE_RGB)
        for name, mat in self._materials.items():
            if rng is None:
                fixed = FIXED_COLOURS.get(name, FIXED_COLOURS["distractor"])
                m.mat_texid[mat, role] = self._textures[0]
                m.mat_rgba[mat] = (*fixed, 1.0)
                m.mat_specular[mat] = 0.3
                m.mat_shininess[mat] = 0.3
                continue
            # One in five surfaces is plain (bank texture 0), the rest get a patterned texture.
            textured = rng.random() < 0.8
            pattern = int(rng.integers(1, len(self._textures)))
            m.mat_texid[mat, role] = self._textures[pattern if textured else 0]
            repeat = rng.uniform(1.0, 12.0) if name in ("floor", "table") else rng.uniform(5, 30)
            m.mat_texrepeat[mat] = (repeat, repeat)
            m.mat_rgba[mat] = (*random_colour(rng), 1.0)
            m.mat_specular[mat] = rng.uniform(0.0, 0.8)
            m.mat_shininess[mat] = rng.uniform(0.0, 1.0)

    def _set_distractors(self, rng: np.random.Generator | None) -> None:
        import numpy as np

        if rng is None:
            placements = FIXED_DISTRACTORS
        else:
            count = int(rng.integers(2, 9))
            slots = rng.permutation(len(DISTRACTORS))[:count]
            placements = self._place(rng, [int(s) for s in slots])
        for slot, mocap in enumerate(self._mocap):
            if slot in placements:
                x, y, yaw = placements[slot]
                self.data.mocap_pos[mocap] = (x, y, 0.0)
                self.data.mocap_quat[mocap] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
            else:
                self.data.mocap_pos[mocap] = _hidden_position(slot)
                self.data.mocap_quat[mocap] = (1.0, 0.0, 0.0, 0.0)

    @staticmethod
    def _place(rng: np.random.Generator, slots: list[int]) -> dict[int, tuple[float, float, float]]:
        """Non-overlapping spots on the table, clear of the brick; slots that find no spot in
        a few tries stay off the table."""
        from vsbench.api import scatter

        return scatter(
            rng,
            slots,
            [d.radius for d in DISTRACTORS],
            PLACEMENT_HALF,
            BRICK_CLEARANCE,
        )

    def _set_lights(self, rng: np.random.Generator | None) -> None:
        from vsbench.api import set_lights

        set_lights(
            self.model,
            range(MAX_LIGHTS),
            rng,
            centre=(0.0, 0.0, 0.0),
            fixed_offsets=((0.8, 0.6, 2.0), (-0.8, -0.4, 1.8)),
            spread=1.5,
            heights=(0.8, 2.5),
            shadows=self.randomization.shadows,
        )

    # ----------------------------------------------------------------- rendering

    def _ready_renderer(self) -> Any:
        if self._renderer is None:
            from vsbench.api import open_renderer

            self._renderer = open_renderer(self.model, self.size, self.randomization.shadows)
        return self._renderer

    def _place_camera(self, pose: np.ndarray) -> None:
        import numpy as np

        mujoco = self._mujoco
        rotation = np.asarray(pose[:3, :3], dtype=np.float64) @ np.asarray(OPENCV_TO_MUJOCO)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
        self.model.cam_pos[self._camera] = pose[:3, 3]
        self.model.cam_quat[self._camera] = quat
        # mj_kinematics does not move cameras; mj_camlight does.
        mujoco.mj_camlight(self.model, self.data)

    def render(self, poses: np.ndarray) -> np.ndarray:
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        renderer = self._ready_renderer()
        images = np.empty((len(poses), self.size, self.size, 3), dtype=np.uint8)
        for i, pose in enumerate(poses):
            self._place_camera(pose)
            renderer.update_scene(self.data, camera=self._camera)
            images[i] = self._degrade(renderer.render(), pose)
        return images

    def render_depth(self, poses: np.ndarray) -> np.ndarray:
        """``(B, size, size)`` float32: each pixel's depth in metres along the optical axis,
        without the sensor noise and blur of the colour renders."""
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        renderer = self._ready_renderer()
        depths = np.empty((len(poses), self.size, self.size), dtype=np.float32)
        renderer.enable_depth_rendering()
        try:
            for i, pose in enumerate(poses):
                self._place_camera(pose)
                renderer.update_scene(self.data, camera=self._camera)
                depths[i] = renderer.render()
        finally:
            renderer.disable_depth_rendering()
        return depths

    def render_target_mask(self, poses: np.ndarray) -> np.ndarray:
        """``(B, size, size)`` bool: the pixels where the brick is seen at each pose.

        A segmentation render, in which every object has its own unique colour (its id).
        """
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        renderer = self._ready_renderer()
        masks = np.empty((len(poses), self.size, self.size), dtype=bool)
        renderer.enable_segmentation_rendering()
        try:
            for i, pose in enumerate(poses):
                self._place_camera(pose)
                renderer.update_scene(self.data, camera=self._camera)
                ids = renderer.render()
                masks[i] = (ids[..., 0] == self.brick_geom) & (
                    ids[..., 1] == int(self._mujoco.mjtObj.mjOBJ_GEOM)
                )
        finally:
            renderer.disable_segmentation_rendering()
        return masks

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "camera_height": self.camera_height,
            "fovy": self.fovy,
            "brick_size": list(BRICK_SIZE),
        }

    def close(self) -> None:
        if self._renderer is not None:
            from vsbench.api import close_renderer

            renderer, self._renderer = self._renderer, None
            close_renderer(renderer)
