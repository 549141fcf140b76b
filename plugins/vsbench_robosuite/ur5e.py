"""The ``ur5e`` scene: robosuite's UR5e arm with its eye-in-hand camera above a brick on a table.

The camera rides on the arm, so it reaches only what the arm reaches. Servo episodes move it
through robosuite's operational-space (OSC pose) controller; dataset labels come from the poses
the arm actually achieves (``reach``), measured from the simulator's camera extrinsics.

World frame: robosuite's (z up, the floor at z = 0, the table top at ``TABLE_TOP``); the brick
lies at ``BRICK_XY`` on the table, in front of the arm's base.

Domain randomization follows the ``tabletop`` scene, factor by factor, each from its own stream
of ``SeedSequence([seed]).spawn(6)``: texture (floor, table, brick and distractor materials
drawn from robosuite's own textures and MuJoCo's procedural ones), distractors, lighting, goal
(reference camera offset and brick pose), noise (blur and sensor noise), ``fovy_jitter`` and
``shadows``. Every factor of ``Randomization`` is supported. The arm, the table and the wall
behind keep their robosuite look.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vsbench.api import Motion, Randomization, Scene

if TYPE_CHECKING:
    import numpy as np

BRICK_SIZE = (0.20, 0.10, 0.06)  # metres, full extents along x, y, z (as in tabletop)
TABLE_SIZE = (1.0, 1.4, 0.05)  # full extents of robosuite's table
TABLE_TOP = 0.8  # height of the table top above the floor
BRICK_XY = (-0.15, 0.0)  # the brick's nominal centre on the table, 0.51 m from the arm's base
PLACEMENT_HALF = (0.45, 0.65)  # distractors stand within this part of the table (world x, y)
BRICK_CLEARANCE = 0.24  # distractor centres stay this far from the brick centre
MAX_LIGHTS = 4

# The reference camera looks straight down at the brick from CAMERA_HEIGHT above its top face,
# image x along world −y (the arm's base behind the image's bottom edge). With the "real" start
# range (±0.15 m in z) the camera stays between 0.45 and 0.75 m above the brick, which the
# UR5e reaches without stretching out or folding in. robosuite's eye-in-hand camera: 75° fovy.
CAMERA_HEIGHT = 0.60

# The goal factor, as in tabletop: the reference camera's offset from the nominal pose (its own
# frame, OpenCV axes), and the brick's shift and yaw on the table.
GOAL_CAMERA_RANGES = (
    *((-0.05, 0.05),) * 3,  # tx ty tz (m)
    *((-0.05, 0.05),) * 2,  # rx ry (rad): tilt
    (-0.30, 0.30),  # rz (rad)
)
GOAL_BRICK_SHIFT = 0.05
GOAL_BRICK_YAW = 1.5707963267948966
NOISE_MAX_SIGMA = 0.02
BLUR_MAX_SIGMA = 0.8

# The controller: robosuite's BASIC composite controller, its arm part OSC_POSE taking absolute
# end-effector poses in the world frame. kp = 1500 (critically damped) settles a servo step
# (up to a few centimetres) to about a tenth of it within the default dt of 0.1 s, so the arm
# follows the servo law rather than lagging a step behind; robosuite's default kp = 150 covers
# only about a third of each step in that time.
CONTROL_FREQ = 20  # Hz: the controller's goal updates; torques are recomputed every 2 ms step
OSC_KP = 1500.0

# Tolerances. IK: a pose counts as reached when the camera lies within REACH_TOLERANCE_M and
# REACH_TOLERANCE_RAD of it. A servo step counts as followed when, after dt, the camera lies
# within SETTLE_TOLERANCE_M and SETTLE_TOLERANCE_RAD of its target (a few times the residual
# lag of a normal step; a blocked or stalled arm leaves far more).
REACH_TOLERANCE_M = 0.005
REACH_TOLERANCE_RAD = 0.01
SETTLE_TOLERANCE_M = 0.02
SETTLE_TOLERANCE_RAD = 0.05
JOINT_LIMIT_MARGIN = 0.01  # rad: a joint this close to its limit is at it
IK_ITERATIONS = 200
IK_DAMPING = 0.02

# MuJoCo cameras look along −z with y up; OpenCV cameras along +z with y down.
OPENCV_TO_MUJOCO = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))

# Texture bank: robosuite's 2D textures, then MuJoCo's procedural ones (tinted per sample).
ROBOSUITE_TEXTURES = (
    "blue-wood",
    "brass-ambra",
    "ceramic",
    "clay",
    "cream-plaster",
    "dark-wood",
    "dirt",
    "gray-felt",
    "gray-plaster",
    "gray-woodgrain",
    "green-wood",
    "light-gray-floor-tile",
    "light-wood",
    "metal",
    "pink-plaster",
    "red-wood",
    "steel-brushed",
    "steel-scratched",
    "white-bricks",
    "wood-tiles",
    "wood-varnished-panels",
    "yellow-plaster",
)
PROCEDURAL_TEXTURES = (
    'builtin="checker" rgb1="1 1 1" rgb2="0.55 0.55 0.55"',
    'builtin="checker" rgb1="1 1 1" rgb2="0.2 0.2 0.2" mark="edge" markrgb="0.6 0.6 0.6"',
    'builtin="gradient" rgb1="1 1 1" rgb2="0.35 0.35 0.35"',
    'builtin="flat" rgb1="1 1 1" mark="random" random="0.25" markrgb="0.3 0.3 0.3"',
    'builtin="flat" rgb1="0.8 0.8 0.8" mark="cross" markrgb="1 1 1"',
)

FIXED_COLOURS = {"brick": (0.70, 0.24, 0.16), "distractor": (0.35, 0.50, 0.70)}


@dataclass(frozen=True)
class Distractor:
    name: str
    mjcf: str  # the geoms, in the distractor's frame (z up from the table)
    radius: float  # footprint radius, for non-overlapping placement


# Low objects only: the hand (no gripper) passes about 0.25 m above the table at the lowest
# camera poses of the "real" range.
DISTRACTORS: tuple[Distractor, ...] = (
    Distractor("mug", '<geom type="cylinder" size="0.04 0.05" pos="0 0 0.05"/>', 0.05),
    Distractor("can", '<geom type="cylinder" size="0.033 0.06" pos="0 0 0.06"/>', 0.04),
    Distractor("ball", '<geom type="sphere" size="0.04" pos="0 0 0.04"/>', 0.045),
    Distractor("book", '<geom type="box" size="0.09 0.065 0.018" pos="0 0 0.018"/>', 0.11),
    Distractor("bowl", '<geom type="cylinder" size="0.065 0.025" pos="0 0 0.025"/>', 0.07),
    Distractor(
        "marker", '<geom type="capsule" size="0.009 0.06" pos="0 0 0.009" euler="0 90 0"/>', 0.07
    ),
    Distractor("fruit", '<geom type="ellipsoid" size="0.06 0.025 0.025" pos="0 0 0.025"/>', 0.065),
    Distractor("block", '<geom type="box" size="0.03 0.03 0.03" pos="0 0 0.03"/>', 0.045),
    Distractor("box", '<geom type="box" size="0.06 0.04 0.05" pos="0 0 0.05"/>', 0.075),
)
# Where the distractors stand (x, y about BRICK_XY, yaw) when their randomization is off.
FIXED_DISTRACTORS: dict[int, tuple[float, float, float]] = {
    0: (0.28, 0.25, 0.6),
    3: (-0.25, -0.32, -0.3),
    4: (0.05, 0.38, 0.0),
}


def _hidden_position(slot: int) -> tuple[float, float, float]:
    # Below the floor plane, which hides everything under it.
    return (10.0 + slot, 0.0, -10.0)


# --------------------------------------------------------------------------- small helpers


def _rotvec(rotation: np.ndarray) -> np.ndarray:
    """The axis-angle vector of a rotation matrix (robust near 0 and π)."""
    import mujoco
    import numpy as np

    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=np.float64).reshape(-1))
    if quat[0] < 0:
        quat = -quat
    vec = np.empty(3)
    mujoco.mju_quat2Vel(vec, quat, 1.0)
    return vec


def _pose_error(target: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-frame position error and rotation error (axis-angle) from ``pose`` to ``target``."""
    return target[:3, 3] - pose[:3, 3], _rotvec(target[:3, :3] @ pose[:3, :3].T)


# --------------------------------------------------------------------------- robosuite env


def _make_env(size: int) -> Any:
    """robosuite's UR5e on its table with the brick, distractor slots, lights and textures."""
    from pathlib import Path

    from vsbench_robosuite.compat import import_robosuite

    robosuite = import_robosuite()
    from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
    from robosuite.models.arenas import TableArena
    from robosuite.models.tasks import ManipulationTask

    textures = Path(robosuite.__file__).parent / "models" / "assets" / "textures"

    class ServoTableEnv(ManipulationEnv):
        """The UR5e at one end of the table; everything else is static scenery."""

        def reward(self, action: Any = None) -> float:
            return 0.0

        def _load_model(self) -> None:
            super()._load_model()
            robot = self.robots[0].robot_model
            robot.set_base_xpos(robot.base_xpos_offset["table"](TABLE_SIZE[0]))
            arena = TableArena(table_full_size=TABLE_SIZE, table_offset=(0.0, 0.0, TABLE_TOP))
            arena.set_origin([0, 0, 0])
            _add_scenery(arena, textures, size)
            self.model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[robot])

    config = robosuite.load_composite_controller_config(controller="BASIC")
    # Only the UR5e's one arm: robosuite warns about every configured part a robot lacks.
    config["body_parts"] = {"right": config["body_parts"]["right"]}
    arm = config["body_parts"]["right"]
    arm.update(input_type="absolute", input_ref_frame="world", kp=OSC_KP, damping_ratio=1.0)
    env = ServoTableEnv(
        robots="UR5e",
        controller_configs=config,
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        ignore_done=True,
        hard_reset=False,
        control_freq=CONTROL_FREQ,
        initialization_noise=None,
        gripper_types=None,
    )
    env.reset()
    return env


def _add_scenery(arena: Any, textures: Any, size: int) -> None:
    """Brick, distractor slots, lights, texture bank and the materials randomization uses."""
    import xml.etree.ElementTree as ET

    def add(parent: Any, text: str) -> None:
        parent.append(ET.fromstring(text))

    for name in ROBOSUITE_TEXTURES:
        add(arena.asset, f'<texture name="vs_tex_{name}" type="2d" file="{textures / name}.png"/>')
    for i, attributes in enumerate(PROCEDURAL_TEXTURES):
        add(
            arena.asset,
            f'<texture name="vs_tex_p{i}" type="2d" width="64" height="64" {attributes}/>',
        )
    add(
        arena.asset,
        '<texture name="vs_tex_plain" type="2d" builtin="flat" rgb1="1 1 1" width="8" height="8"/>',
    )
    materials = ["floor", "table", "brick"] + [f"distractor{i}" for i in range(len(DISTRACTORS))]
    for name in materials:
        add(arena.asset, f'<material name="vs_{name}" texture="vs_tex_plain" texuniform="true"/>')
    bx, by, bz = (s / 2 for s in BRICK_SIZE)
    add(
        arena.worldbody,
        f'<body name="vs_brick" pos="{BRICK_XY[0]} {BRICK_XY[1]} {TABLE_TOP}">'
        f'<geom name="vs_brick" type="box" size="{bx} {by} {bz}" pos="0 0 {bz}" '
        'material="vs_brick" group="1"/></body>',
    )
    for slot, distractor in enumerate(DISTRACTORS):
        x, y, z = _hidden_position(slot)
        body = ET.fromstring(f'<body name="vs_distractor{slot}" pos="{x} {y} {z}"/>')
        geom = ET.fromstring(distractor.mjcf)
        geom.set("material", f"vs_distractor{slot}")
        geom.set("group", "1")
        body.append(geom)
        arena.worldbody.append(body)
    for i in range(MAX_LIGHTS):
        add(arena.worldbody, f'<light name="vs_light{i}" pos="0 0 2.5" dir="0 0 -1" cutoff="70"/>')
    # Renders up to the scene's size (robosuite's default offscreen buffer is 640×480).
    visual = arena.root.find("visual")
    if visual is None:
        visual = ET.SubElement(arena.root, "visual")
    glob = visual.find("global")
    if glob is None:
        glob = ET.SubElement(visual, "global")
    glob.set("offwidth", str(max(size, 640)))
    glob.set("offheight", str(max(size, 480)))


# --------------------------------------------------------------------------- the scene


class UR5eScene(Scene):
    """robosuite's UR5e with its eye-in-hand camera above a brick on a table (randomized).

    The camera moves only as far as the arm takes it: ``reach`` returns the poses the arm's
    inverse kinematics achieve, ``start_episodes`` and ``move_episodes`` keep one arm state per
    servo episode and drive it with robosuite's OSC pose controller, blocking an episode whose
    arm is out of reach, at a joint limit, in a collision or not following its controller.
    Supports every randomization factor.
    """

    version = "1"
    # The paper servoed its real UR10 from the "real" offsets, 10 episodes.
    servo_scenario = "real"
    servo_episodes = 10

    def __init__(
        self, seed: int = 0, randomization: Randomization | str | None = None, size: int = 64
    ) -> None:
        super().__init__(seed=seed, randomization=randomization, size=size)
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco
        import numpy as np

        self._mujoco = mujoco
        self.env = _make_env(size)
        self.model = self.env.sim.model._model
        self.data = self.env.sim.data._data
        m = self.model
        robot = self.env.robots[0]
        self._arm_qpos = np.asarray(robot._ref_joint_pos_indexes, dtype=np.int64)
        self._arm_qvel = np.asarray(robot._ref_joint_vel_indexes, dtype=np.int64)
        self._arm_joints = [m.joint(name).id for name in robot.robot_joints]
        self._joint_names = list(robot.robot_joints)
        self._limits = m.jnt_range[self._arm_joints].copy()
        self._camera = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "robot0_eye_in_hand")
        self._camera_body = int(m.cam_bodyid[self._camera])
        self._controller = robot.part_controllers["right"]
        self._eef_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, self._controller.ref_name)
        self._robot_bodies = self._bodies_under(m.body(robot.robot_model.root_body).id)
        # A scratch MjData for inverse kinematics and rendering, so that neither touches the
        # servo episodes' simulation state.
        self._pose_data = mujoco.MjData(m)
        self._pose_data.qpos[:] = self.data.qpos
        self._home_q = self.data.qpos[self._arm_qpos].copy()
        self._home_q = self._solve(self.nominal_pose(), self._home_q)[0]
        self._pose_data.qpos[self._arm_qpos] = self._home_q
        self._forward(self._pose_data)
        camera = self._camera_pose(self._pose_data)
        site = self._site_pose(self._pose_data)
        self._camera_to_eef = np.linalg.inv(camera) @ site
        # Contacts that exist at home (the gripper's linkage touches itself by design) are part
        # of the model, not collisions.
        mujoco.mj_forward(m, self._pose_data)
        self._built_in_contacts: set[tuple[int, int]] = set()
        self._built_in_contacts = {self._contact_pair(c) for c in self._contacts(self._pose_data)}
        self._episodes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

        self._renderer: Any = None
        self._scene_option = mujoco.MjvOption()
        self._scene_option.geomgroup[:] = 0
        self._scene_option.geomgroup[1] = 1  # robosuite's visual geoms; group 0 is collision
        self._materials = {
            name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, f"vs_{name}")
            for name in ["floor", "table", "brick"]
            + [f"distractor{i}" for i in range(len(DISTRACTORS))]
        }
        self._bank = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, f"vs_tex_{name}")
            for name in (*ROBOSUITE_TEXTURES, *(f"p{i}" for i in range(len(PROCEDURAL_TEXTURES))))
        ]
        self._plain = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, "vs_tex_plain")
        self._surfaces = {
            "floor": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
            "table": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table_visual"),
        }
        self._surface_material = {k: int(m.geom_matid[g]) for k, g in self._surfaces.items()}
        self._brick_body = m.body("vs_brick").id
        self.brick_geom = m.geom("vs_brick").id
        self._distractor_bodies = [m.body(f"vs_distractor{i}").id for i in range(len(DISTRACTORS))]
        self._lights = [m.light(f"vs_light{i}").id for i in range(MAX_LIGHTS)]
        for light in range(m.nlight):
            if light not in self._lights:
                m.light_active[light] = 0  # robosuite's own light: lighting is the scene's
        m.vis.headlight.diffuse[:] = 0.0
        m.vis.headlight.specular[:] = 0.0
        self.fovy = float(m.cam_fovy[self._camera])
        self.current_fovy = self.fovy
        self.goal_offset = np.zeros(6)
        self.brick_pose = (0.0, 0.0, 0.0)
        self.noise_seed: int | None = None
        self.noise_sigma, self.blur_sigma = 0.0, 0.0
        self.randomize(seed)

    # ----------------------------------------------------------------- kinematics

    def _bodies_under(self, root: int) -> set[int]:
        parents = self.model.body_parentid
        bodies = {root}
        for body in range(self.model.nbody):
            chain = body
            while chain > 0 and chain not in bodies:
                chain = int(parents[chain])
            if chain in bodies:
                bodies.add(body)
        return bodies

    def _forward(self, data: Any) -> None:
        """Body, site and camera poses of ``data.qpos`` (no dynamics, no collisions)."""
        self._mujoco.mj_kinematics(self.model, data)
        self._mujoco.mj_camlight(self.model, data)

    def _camera_pose(self, data: Any) -> np.ndarray:
        """The eye-in-hand camera's ``T_world_camera`` in the OpenCV convention."""
        import numpy as np

        pose = np.eye(4)
        rotation = data.cam_xmat[self._camera].reshape(3, 3)
        pose[:3, :3] = rotation @ np.asarray(OPENCV_TO_MUJOCO)
        pose[:3, 3] = data.cam_xpos[self._camera]
        return pose

    def _site_pose(self, data: Any) -> np.ndarray:
        import numpy as np

        pose = np.eye(4)
        pose[:3, :3] = data.site_xmat[self._eef_site].reshape(3, 3)
        pose[:3, 3] = data.site_xpos[self._eef_site]
        return pose

    def _solve(self, target: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Damped least squares on the camera's Jacobian, from joint angles ``start``.

        Returns the joint angles and the camera pose they give (the closest the arm gets).
        """
        import numpy as np

        mujoco, m, data = self._mujoco, self.model, self._pose_data
        q = np.array(start, dtype=np.float64)
        low, high = self._limits.T
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for _ in range(IK_ITERATIONS):
            data.qpos[self._arm_qpos] = q
            self._forward(data)
            pose = self._camera_pose(data)
            dp, dr = _pose_error(target, pose)
            error = np.concatenate([dp, dr])
            if np.linalg.norm(dp) < 1e-6 and np.linalg.norm(dr) < 1e-6:
                break
            mujoco.mj_comPos(m, data)
            mujoco.mj_jac(m, data, jacp, jacr, data.cam_xpos[self._camera], self._camera_body)
            jac = np.vstack([jacp[:, self._arm_qvel], jacr[:, self._arm_qvel]])
            step = jac.T @ np.linalg.solve(jac @ jac.T + IK_DAMPING**2 * np.eye(6), error)
            norm = np.linalg.norm(step)
            if norm > 0.3:  # small steps keep the solution on the branch it starts on
                step *= 0.3 / norm
            q = np.clip(q + step, low, high)
        data.qpos[self._arm_qpos] = q
        self._forward(data)
        return q, self._camera_pose(data)

    def _joint_at_limit(self, q: np.ndarray) -> str:
        low, high = self._limits.T
        for i, value in enumerate(q):
            if value <= low[i] + JOINT_LIMIT_MARGIN or value >= high[i] - JOINT_LIMIT_MARGIN:
                return f"joint {i + 1} ({self._joint_names[i]}) at its limit"
        return ""

    def _contact_pair(self, contact: Any) -> tuple[int, int]:
        b1, b2 = (int(self.model.geom_bodyid[g]) for g in (contact.geom1, contact.geom2))
        return (min(b1, b2), max(b1, b2))

    def _contacts(self, data: Any) -> list[Any]:
        """The penetrating contacts that involve the arm or its gripper (after mj_forward)."""
        found = []
        for contact in data.contact[: data.ncon]:
            if contact.dist >= 0.0:
                continue
            pair = self._contact_pair(contact)
            if pair[0] in self._robot_bodies or pair[1] in self._robot_bodies:
                found.append(contact)
        return found

    def _collision(self, data: Any) -> str:
        """The first collision of the arm with itself or the world in ``data`` (after
        ``mj_forward``); ``""`` if none."""
        for contact in self._contacts(data):
            pair = self._contact_pair(contact)
            if pair in self._built_in_contacts:
                continue
            names = [self.model.body(b).name for b in pair]
            both = pair[0] in self._robot_bodies and pair[1] in self._robot_bodies
            return f"{'self-collision' if both else 'collision'}: {names[0]} with {names[1]}"
        return ""

    def _reached(self, target: np.ndarray, achieved: np.ndarray, q: np.ndarray, data: Any) -> str:
        """Why the arm at ``q`` (its state in ``data``) did not reach ``target``; ``""`` if it
        did."""
        import numpy as np

        dp, dr = _pose_error(target, achieved)
        distance, angle = float(np.linalg.norm(dp)), float(np.linalg.norm(dr))
        limit = self._joint_at_limit(q)
        if distance > REACH_TOLERANCE_M or angle > REACH_TOLERANCE_RAD:
            short = f"{100 * distance:.1f} cm, {np.degrees(angle):.1f}° short"
            return f"pose out of reach: {short}" + (f" ({limit})" if limit else "")
        if limit:
            return limit
        self._mujoco.mj_forward(self.model, data)
        return self._collision(data)

    def _reach_one(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        q, achieved = self._solve(target, self._home_q)
        return q, achieved, self._reached(target, achieved, q, self._pose_data)

    # ----------------------------------------------------------------- camera

    def intrinsics(self) -> np.ndarray:
        import numpy as np

        focal = (self.size / 2) / np.tan(np.radians(self.current_fovy) / 2)
        centre = (self.size - 1) / 2
        return np.array([[focal, 0.0, centre], [0.0, focal, centre], [0.0, 0.0, 1.0]])

    def nominal_pose(self) -> np.ndarray:
        import numpy as np

        pose = np.eye(4)
        # Looking straight down; image x along world −y, image y along world −x (towards the
        # arm's base).
        pose[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        pose[:3, 3] = (*BRICK_XY, TABLE_TOP + BRICK_SIZE[2] + CAMERA_HEIGHT)
        return pose

    def reference_pose(self) -> np.ndarray:
        """The nominal pose moved by this randomization's goal offset (none with ``no_goal``)."""
        from vsbench.api import offset_pose

        return offset_pose(self.nominal_pose(), self.goal_offset[None])[0]

    def reach(self, poses: np.ndarray) -> np.ndarray:
        """The camera poses the arm achieves for ``poses`` (inverse kinematics from the home
        configuration; a pose out of reach gives the closest pose the arm gets to)."""
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        return np.stack([self._solve(pose, self._home_q)[1] for pose in poses])

    # ----------------------------------------------------------------- servo episodes

    def start_episodes(self, poses: np.ndarray) -> Motion:
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        self._episodes = []
        reached, blocked = [], []
        nv = self.model.nv
        for pose in poses:
            _, achieved, reason = self._reach_one(pose)
            # The arm at rest where inverse kinematics put it (in the scratch data).
            self._episodes.append((self._pose_data.qpos.copy(), np.zeros(nv), np.zeros(nv)))
            reached.append(achieved)
            blocked.append(reason)
        return Motion(np.stack(reached), blocked)

    def move_episodes(self, episodes: np.ndarray, targets: np.ndarray, dt: float) -> Motion:
        """Each episode's arm, restored into the one robosuite env, follows its target camera
        pose for ``dt`` seconds under the OSC pose controller (``round(dt × CONTROL_FREQ)``
        controller steps, at least one); its state is saved again afterwards."""
        import numpy as np

        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 4, 4)
        steps = max(1, round(dt * CONTROL_FREQ))
        sim, data = self.env.sim, self.data
        reached, blocked = [], []
        for e, target in zip(np.asarray(episodes, dtype=np.int64), targets, strict=True):
            qpos, qvel, warmstart = self._episodes[e]
            data.qpos[:], data.qvel[:], data.qacc_warmstart[:] = qpos, qvel, warmstart
            sim.forward()
            eef = target @ self._camera_to_eef
            action = np.concatenate([eef[:3, 3], _rotvec(eef[:3, :3])])
            for _ in range(steps):
                self.env.step(action)
            sim.forward()  # a step leaves poses of the state before it
            self._episodes[e] = (data.qpos.copy(), data.qvel.copy(), data.qacc_warmstart.copy())
            achieved = self._camera_pose(data)
            reached.append(achieved)
            blocked.append(self._followed(target, achieved))
        return Motion(np.stack(reached), blocked)

    def _followed(self, target: np.ndarray, achieved: np.ndarray) -> str:
        import numpy as np

        limit = self._joint_at_limit(self.data.qpos[self._arm_qpos])
        if limit:
            return limit
        collision = self._collision(self.data)
        if collision:
            return collision
        dp, dr = _pose_error(target, achieved)
        distance, angle = float(np.linalg.norm(dp)), float(np.linalg.norm(dr))
        if distance > SETTLE_TOLERANCE_M or angle > SETTLE_TOLERANCE_RAD:
            # Far from the target: out of reach if IK cannot get there either.
            _, _, reason = self._reach_one(target)
            if reason.startswith("pose out of reach"):
                return reason
            return (
                f"controller did not settle: camera {100 * distance:.1f} cm, "
                f"{np.degrees(angle):.1f}° from its target"
            )
        return ""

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

    def _place_body(self, body: int, xy: tuple[float, float], z: float, yaw: float) -> None:
        import numpy as np

        self.model.body_pos[body] = (BRICK_XY[0] + xy[0], BRICK_XY[1] + xy[1], z)
        self.model.body_quat[body] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))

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
        self._place_body(self._brick_body, (x, y), TABLE_TOP, yaw)

    def _set_noise(self, rng: np.random.Generator | None) -> None:
        if rng is None:
            self.noise_seed, self.noise_sigma, self.blur_sigma = None, 0.0, 0.0
            return
        self.noise_seed = int(rng.integers(2**63))
        self.noise_sigma = float(rng.uniform(0.0, NOISE_MAX_SIGMA))
        self.blur_sigma = float(rng.uniform(0.0, BLUR_MAX_SIGMA) * self.size / 64)

    def _set_appearance(self, rng: np.random.Generator | None) -> None:
        from vsbench.api import random_colour

        m = self.model
        role = int(self._mujoco.mjtTextureRole.mjTEXROLE_RGB)
        for name, geom in self._surfaces.items():
            # Off: robosuite's own floor and table; on: the scene's randomized materials.
            m.geom_matid[geom] = (
                self._surface_material[name] if rng is None else self._materials[name]
            )
        for name, mat in self._materials.items():
            if rng is None:
                fixed = FIXED_COLOURS.get(name, FIXED_COLOURS["distractor"])
                m.mat_texid[mat, role] = self._plain
                m.mat_rgba[mat] = (*fixed, 1.0)
                m.mat_specular[mat] = 0.3
                m.mat_shininess[mat] = 0.3
                continue
            textured = rng.random() < 0.8
            pattern = int(rng.integers(len(self._bank)))
            m.mat_texid[mat, role] = self._bank[pattern] if textured else self._plain
            repeat = rng.uniform(1.0, 8.0) if name in ("floor", "table") else rng.uniform(5, 30)
            m.mat_texrepeat[mat] = (repeat, repeat)
            m.mat_rgba[mat] = (*random_colour(rng), 1.0)
            m.mat_specular[mat] = rng.uniform(0.0, 0.8)
            m.mat_shininess[mat] = rng.uniform(0.0, 1.0)

    def _set_distractors(self, rng: np.random.Generator | None) -> None:
        if rng is None:
            placements = FIXED_DISTRACTORS
        else:
            count = int(rng.integers(2, 7))
            slots = rng.permutation(len(DISTRACTORS))[:count]
            placements = self._place(rng, [int(s) for s in slots])
        for slot, body in enumerate(self._distractor_bodies):
            if slot in placements:
                x, y, yaw = placements[slot]
                self._place_body(body, (x, y), TABLE_TOP, yaw)
            else:
                self.model.body_pos[body] = _hidden_position(slot)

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
            shift=(-BRICK_XY[0], -BRICK_XY[1]),
        )

    def _set_lights(self, rng: np.random.Generator | None) -> None:
        from vsbench.api import set_lights

        set_lights(
            self.model,
            self._lights,
            rng,
            centre=(*BRICK_XY, TABLE_TOP),
            fixed_offsets=((0.8, 0.6, 1.6), (-0.4, -0.8, 1.4)),
            spread=1.2,
            heights=(0.8, 2.0),
            shadows=self.randomization.shadows,
        )

    # ----------------------------------------------------------------- rendering

    def _ready_renderer(self) -> Any:
        if self._renderer is None:
            from vsbench.api import open_renderer

            self._renderer = open_renderer(self.model, self.size, self.randomization.shadows)
        return self._renderer

    def _degrade(self, image: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Blur and sensor noise; the noise is drawn from the randomization's noise seed and
        the pose alone, so a pose renders the same bytes in any process."""
        from vsbench.api import degrade_image

        return degrade_image(image, pose, self.noise_seed, self.blur_sigma, self.noise_sigma)

    def render(self, poses: np.ndarray) -> np.ndarray:
        """Images from the eye-in-hand camera with the arm at the configuration that gives each
        pose (inverse kinematics from the home configuration, so the image depends only on the
        randomization and the pose)."""
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        renderer = self._ready_renderer()
        images = np.empty((len(poses), self.size, self.size, 3), dtype=np.uint8)
        for i, pose in enumerate(poses):
            self._solve(pose, self._home_q)  # leaves the arm there in the scratch data
            renderer.update_scene(
                self._pose_data, camera=self._camera, scene_option=self._scene_option
            )
            # mujoco.Renderer reads the frame back bottom row first and flips it already, so
            # row 0 is the top of the view (the tests check it).
            images[i] = self._degrade(renderer.render(), pose)
        return images

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "robot": "UR5e",
            "camera_height": CAMERA_HEIGHT,
            "fovy": self.fovy,
            "brick_size": list(BRICK_SIZE),
            "controller": {"type": "OSC_POSE", "kp": OSC_KP, "control_freq": CONTROL_FREQ},
        }

    def close(self) -> None:
        if self._renderer is not None:
            from vsbench.api import close_renderer

            renderer, self._renderer = self._renderer, None
            close_renderer(renderer)
        if self.env is not None:
            self.env.close()
            self.env = None
