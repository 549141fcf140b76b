"""The ``ur10e`` scene: the tabletop world seen by a camera on the flange of a UR10e arm.

The arm is written in MJCF from Universal Robots' published DH parameters of the UR10e, one
body per DH frame, with primitive geoms (no meshes). It stands on a pedestal at the table's
edge; its eye-in-hand camera sits on the flange and looks along the tool axis. The servo's
camera twist becomes joint motion by resolved-rate control: every physics step (500 Hz, the
UR controller's rate) the joint velocities are the damped least-squares solution of MuJoCo's
camera-site Jacobian (``mj_jacSite``) for the twist that keeps the camera on its way to the
commanded pose, scaled down as a whole to the joints' speed limits, and integrated.

What the arm cannot do is reported: a start pose it cannot reach, a joint at its limit, a
self-collision or a link in the table, and a controller that ends a servo step far from the
commanded pose block the episode with that reason. Whatever happens, the poses returned are
the ones the arm reached, so labels and errors are always true.

Images show the arm where it stands for the camera pose rendered: each render solves the
inverse kinematics from the home configuration (deterministic, so every render process draws
the same image).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from vsbench.api import Motion, Randomization, UsageError
from vsbench_mujoco.tabletop import BRICK_SIZE, CAMERA_FOVY, TabletopScene

if TYPE_CHECKING:
    import numpy as np

# Universal Robots' standard DH parameters of the UR10e, per joint: d (m), a (m), alpha (rad).
UR10E_DH = (
    (0.1807, 0.0, math.pi / 2),
    (0.0, -0.6127, 0.0),
    (0.0, -0.57155, 0.0),
    (0.17415, 0.0, math.pi / 2),
    (0.11985, 0.0, -math.pi / 2),
    (0.11655, 0.0, 0.0),
)
JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
# ±360° on every joint but the elbow, which the link geometry limits to ±180°.
JOINT_LIMITS = (
    ((-2 * math.pi, 2 * math.pi),) * 2 + ((-math.pi, math.pi),) + ((-2 * math.pi, 2 * math.pi),) * 3
)
# The UR10e's joint speed limits: 120°/s for base and shoulder, 180°/s for the rest.
JOINT_SPEEDS = (math.radians(120),) * 2 + (math.radians(180),) * 4
LINK_RADII = (0.075, 0.06, 0.05, 0.045, 0.045, 0.045)  # per DH body, metres

PHYSICS_TIMESTEP = 0.002  # s: 500 Hz
PEDESTAL_HEIGHT = 0.30  # m above the table top
BASE_POSITION = (-0.65, 0.0, PEDESTAL_HEIGHT)  # the arm's base frame in the world
CAMERA_OFFSET = 0.03  # m along the tool axis from the flange: clear of the wrist's geoms
# A seed of the inverse kinematics towards the nominal camera pose (elbow up, wrist down): the
# home configuration is its solution.
HOME_GUESS = (2.87, -1.67, 1.52, -1.42, -1.57, -1.84)

# The damping of least squares: small enough to track, large enough near singularities.
DAMPING = 0.02
IK_ITERATIONS = 200
IK_MAX_STEP = 0.2  # rad per iteration and joint: keeps the solver on the home branch
IK_TOLERANCE = (1e-4, 1e-4)  # m, rad: a pose within these is reached
# A servo step that ends farther than this from the commanded pose did not settle.
SETTLE_TOLERANCE = (0.01, 0.02)  # m, rad
COLLISION_MARGIN = 0.0  # m: geoms closer than this collide
# The arm keeps its own colours under texture randomization, as a real arm would.
ARM_RGBA = "0.72 0.75 0.78 1"
PEDESTAL_RGBA = "0.25 0.25 0.28 1"
CAMERA_RGBA = "0.1 0.1 0.1 1"


def _fmt(values: Any) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _part(geom: str) -> str:
    """What a user calls the arm part of geom ``ur10e_<part>``: "the wrist_3 link"."""
    part = geom.removeprefix("ur10e_")
    for kind in ("joint", "link"):
        if part.startswith(kind) and part[len(kind) :].isdigit():
            return f"the {JOINT_NAMES[int(part[len(kind) :]) - 1]} {kind}"
    return f"the {part}"


def _rx_quat(alpha: float) -> tuple[float, float, float, float]:
    return (math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0)


def arm_mjcf() -> list[str]:
    """MJCF lines of the pedestal and the arm, one nested body per DH frame.

    Body ``ur10e_link{i}`` turns about its own z (joint ``i``) and holds the link to the next
    joint; the next body sits at ``(a_i, 0, d_i)`` turned by ``alpha_i`` about x. Nested, this
    is the DH chain ``Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``. The camera site's frame is the
    camera's OpenCV frame (z along the tool axis).
    """
    bx, by, bz = BASE_POSITION
    lines = [
        f'    <geom name="ur10e_pedestal" type="box" size="0.12 0.12 {bz / 2}" '
        f'pos="{bx} {by} {bz / 2}" rgba="{PEDESTAL_RGBA}" contype="0" conaffinity="0"/>',
        f'    <body name="ur10e_base" pos="{_fmt(BASE_POSITION)}">',
        '      <geom name="ur10e_base" type="cylinder" size="0.095 0.03" pos="0 0 0.03" '
        f'rgba="{ARM_RGBA}" contype="0" conaffinity="0"/>',
    ]
    placement = ""  # the first link turns about the base frame's z
    for i, ((d, a, alpha), radius, name, limits) in enumerate(
        zip(UR10E_DH, LINK_RADII, JOINT_NAMES, JOINT_LIMITS, strict=True), start=1
    ):
        indent = "      " + "  " * (i - 1)
        lines += [
            f'{indent}<body name="ur10e_link{i}"{placement}>',
            f'{indent}  <joint name="{name}" type="hinge" axis="0 0 1" range="{_fmt(limits)}"/>',
            f'{indent}  <geom name="ur10e_joint{i}" type="cylinder" size="{radius} {radius}" '
            f'rgba="{ARM_RGBA}" contype="0" conaffinity="0"/>',
        ]
        if math.hypot(a, d) > 1e-9:
            lines.append(
                f'{indent}  <geom name="ur10e_link{i}" type="capsule" size="{radius * 0.8:.4g}" '
                f'fromto="0 0 0 {a} 0 {d}" rgba="{ARM_RGBA}" contype="0" conaffinity="0"/>'
            )
        placement = f' pos="{a} 0 {d}" quat="{_fmt(_rx_quat(alpha))}"'
    indent = "      " + "  " * len(UR10E_DH)
    lines += [
        f'{indent}<body name="ur10e_flange"{placement}>',
        f'{indent}  <geom name="ur10e_camera" type="box" size="0.03 0.02 0.012" '
        f'pos="0 0 0.012" rgba="{CAMERA_RGBA}" contype="0" conaffinity="0"/>',
        f'{indent}  <site name="ur10e_eye" pos="0 0 {CAMERA_OFFSET}"/>',
        f"{indent}</body>",
    ]
    for i in range(len(UR10E_DH), 0, -1):
        lines.append("      " + "  " * (i - 1) + "</body>")
    lines.append("    </body>")
    return lines


class UR10eScene(TabletopScene):
    """The tabletop world through the eye-in-hand camera of a UR10e arm (MuJoCo, randomized
    like ``tabletop`` except ``fovy_jitter``).

    Version 1.
    """

    version = "ur10e-1"
    # The paper servoed its real UR10 from the "real" offsets, 10 episodes.
    servo_scenario = "real"
    servo_episodes = 10

    def __init__(
        self,
        seed: int = 0,
        randomization: Randomization | str | None = None,
        size: int = 64,
    ) -> None:
        parsed = Randomization.parse(randomization)
        self.check_randomization(parsed)
        import numpy as np

        super().__init__(seed=seed, randomization=parsed, size=size, fovy=CAMERA_FOVY)
        mujoco = self._mujoco
        m = self.model
        m.opt.timestep = PHYSICS_TIMESTEP
        self._eye = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ur10e_eye")
        self._joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
        self._qpos = np.array([m.jnt_qposadr[j] for j in self._joints])
        self._dof = np.array([m.jnt_dofadr[j] for j in self._joints])
        self._limits = np.array(JOINT_LIMITS)
        self._speeds = np.array(JOINT_SPEEDS)
        self._collision_pairs, self._table_pairs = self._pairs_to_check()
        self.home = self._solve(self.nominal_pose(), np.array(HOME_GUESS))[0]
        self._episode_q = np.zeros((0, 6))

    @classmethod
    def check_randomization(cls, randomization: Randomization) -> None:
        if randomization.fovy_jitter:
            raise UsageError(
                f"scene ur10e: randomization fovy_jitter={randomization.fovy_jitter:g} is not "
                "supported (the arm's camera has one fixed lens; allowed: texture, distractors, "
                "lighting, goal, noise, shadows)"
            )

    # ----------------------------------------------------------------- model

    def extra_bodies(self) -> list[str]:
        return arm_mjcf()

    def _pairs_to_check(self) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
        """Geom pairs whose contact is a self-collision (bodies two or more links apart) and
        arm geoms that must stay clear of the table (every one past the shoulder)."""
        mujoco = self._mujoco
        m = self.model

        def geom(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)

        # Each geom's place along the chain: 0 pedestal and base, i link i, 7 the camera.
        chain: list[tuple[int, int]] = [(geom("ur10e_pedestal"), 0), (geom("ur10e_base"), 0)]
        for i in range(1, 7):
            chain.append((geom(f"ur10e_joint{i}"), i))
            link = geom(f"ur10e_link{i}")
            if link >= 0:
                chain.append((link, i))
        chain.append((geom("ur10e_camera"), 7))
        pairs = [(g1, g2) for g1, i1 in chain for g2, i2 in chain if i2 - i1 >= 2]
        table = geom("table")
        table_pairs = [(g, table) for g, i in chain if i >= 2]
        return pairs, table_pairs

    # ----------------------------------------------------------------- kinematics

    def _set_q(self, q: np.ndarray) -> None:
        self.data.qpos[self._qpos] = q
        self._mujoco.mj_kinematics(self.model, self.data)

    def _eye_pose(self) -> np.ndarray:
        import numpy as np

        pose = np.eye(4)
        pose[:3, :3] = self.data.site_xmat[self._eye].reshape(3, 3)
        pose[:3, 3] = self.data.site_xpos[self._eye]
        return pose

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """The eye-in-hand camera's pose ``T_world_camera`` (OpenCV axes) at joint angles ``q``."""
        self._set_q(q)
        return self._eye_pose()

    def _error(self, target: np.ndarray) -> np.ndarray:
        """The world-frame twist ``[Δp, Δθ]`` from the camera now to ``target``."""
        import numpy as np

        mujoco = self._mujoco
        current = self._eye_pose()
        now, goal, delta = np.empty(4), np.empty(4), np.empty(3)
        mujoco.mju_mat2Quat(now, current[:3, :3].reshape(-1))
        mujoco.mju_mat2Quat(goal, np.ascontiguousarray(target[:3, :3]).reshape(-1))
        mujoco.mju_subQuat(delta, goal, now)  # in the current camera frame
        return np.concatenate([target[:3, 3] - current[:3, 3], current[:3, :3] @ delta])

    def _dls_step(self, twist: np.ndarray) -> np.ndarray:
        """Joint velocities that move the camera by the world-frame ``twist`` (damped least
        squares on the camera site's Jacobian)."""
        import numpy as np

        mujoco = self._mujoco
        m, d = self.model, self.data
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_comPos(m, d)  # mj_jacSite reads the bodies' centres of mass
        mujoco.mj_jacSite(m, d, jacp, jacr, self._eye)
        jac = np.vstack([jacp, jacr])[:, self._dof]
        gram = jac @ jac.T + DAMPING**2 * np.eye(6)
        return jac.T @ np.linalg.solve(gram, twist)

    def _solve(self, target: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse kinematics from ``q0``: the joint angles closest to ``target`` found, and
        the residual ``[Δp, Δθ]`` norms (m, rad)."""
        import numpy as np

        q = np.array(q0, dtype=np.float64)
        for _ in range(IK_ITERATIONS):
            self._set_q(q)
            error = self._error(target)
            residual = np.array([np.linalg.norm(error[:3]), np.linalg.norm(error[3:])])
            if (residual < IK_TOLERANCE).all():
                break
            step = self._dls_step(error)
            largest = np.abs(step).max()
            if largest > IK_MAX_STEP:
                step *= IK_MAX_STEP / largest
            q = np.clip(q + step, *self._limits.T)
        self._set_q(q)
        error = self._error(target)
        return q, np.array([np.linalg.norm(error[:3]), np.linalg.norm(error[3:])])

    def _collision(self) -> str:
        """What the arm hits at its current configuration ("" where nothing)."""
        import numpy as np

        mujoco = self._mujoco
        m, d = self.model, self.data
        fromto = np.zeros(6)
        for pairs, itself in ((self._collision_pairs, True), (self._table_pairs, False)):
            for g1, g2 in pairs:
                if mujoco.mj_geomDistance(m, d, g1, g2, 0.05, fromto) <= COLLISION_MARGIN:
                    first = _part(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g1))
                    if itself:
                        second = _part(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g2))
                        return f"self-collision of {first} and {second}"
                    return f"{first} hits the table"
        return ""

    def _at_limit(self, q: np.ndarray) -> str:
        import numpy as np

        low, high = self._limits.T
        hit = np.nonzero((q <= low + 1e-9) | (q >= high - 1e-9))[0]
        return f"joint {JOINT_NAMES[hit[0]]} at its limit" if len(hit) else ""

    def _solve_from_home(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        """Solve for ``target`` from home: joint angles, the pose reached, why it is blocked."""
        q, residual = self._solve(target, self.home)
        reached = self._eye_pose()
        reason = ""
        if residual[0] > IK_TOLERANCE[0] * 10 or residual[1] > IK_TOLERANCE[1] * 10:
            reason = self._at_limit(q) or (
                f"pose out of reach ({residual[0] * 100:.1f} cm, {residual[1]:.3f} rad short)"
            )
        return q, reached, reason or self._collision()

    # ----------------------------------------------------------------- Scene

    def reach(self, poses: np.ndarray) -> np.ndarray:
        """The camera poses the arm reaches for ``poses``, each solved from home."""
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        return np.stack([self._solve_from_home(pose)[1] for pose in poses])

    def start_episodes(self, poses: np.ndarray) -> Motion:
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        placed = [self._solve_from_home(pose) for pose in poses]
        self._episode_q = np.stack([q for q, _, _ in placed])
        return Motion(np.stack([p for _, p, _ in placed]), [r for _, _, r in placed])

    def move_episodes(self, episodes: np.ndarray, targets: np.ndarray, dt: float) -> Motion:
        import numpy as np

        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 4, 4)
        reached, blocked = np.empty_like(targets), []
        for i, (episode, target) in enumerate(zip(episodes, targets, strict=True)):
            q, reached[i], reason = self._follow(self._episode_q[episode], target, dt)
            self._episode_q[episode] = q
            blocked.append(reason)
        return Motion(reached, blocked)

    def _follow(
        self, q: np.ndarray, target: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, str]:
        """Resolved-rate control from ``q`` towards ``target`` over ``dt`` seconds."""
        import numpy as np

        mujoco = self._mujoco
        steps = max(1, round(dt / PHYSICS_TIMESTEP))
        h = dt / steps
        self._set_q(q)
        start = self._eye_pose()
        start_quat, end_quat, turn = np.empty(4), np.empty(4), np.empty(3)
        mujoco.mju_mat2Quat(start_quat, start[:3, :3].reshape(-1))
        mujoco.mju_mat2Quat(end_quat, np.ascontiguousarray(target[:3, :3]).reshape(-1))
        mujoco.mju_subQuat(turn, end_quat, start_quat)
        waypoint = np.eye(4)
        quat, matrix = np.empty(4), np.empty(9)
        low, high = self._limits.T
        for k in range(1, steps + 1):
            # The commanded path: straight in position, about one axis in rotation.
            fraction = k / steps
            quat[:] = start_quat
            mujoco.mju_quatIntegrate(quat, turn, fraction)
            mujoco.mju_quat2Mat(matrix, quat)
            waypoint[:3, :3] = matrix.reshape(3, 3)
            waypoint[:3, 3] = start[:3, 3] + fraction * (target[:3, 3] - start[:3, 3])
            qdot = self._dls_step(self._error(waypoint) / h)
            scale = np.max(np.abs(qdot) / self._speeds)
            if scale > 1.0:
                qdot /= scale
            q = np.clip(q + qdot * h, low, high)
            self._set_q(q)
        reached = self._eye_pose()
        error = self._error(target)
        pe, re = np.linalg.norm(error[:3]), np.linalg.norm(error[3:])
        reason = self._at_limit(q) or self._collision()
        if not reason and (pe > SETTLE_TOLERANCE[0] or re > SETTLE_TOLERANCE[1]):
            reason = (
                f"controller did not settle ({pe * 100:.1f} cm, {re:.3f} rad from the commanded "
                f"pose after {dt:g} s)"
            )
        return q, reached, reason

    def render(self, poses: np.ndarray) -> np.ndarray:
        """Images at ``poses`` with the arm where inverse kinematics from home puts it."""
        import numpy as np

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        images = np.empty((len(poses), self.size, self.size, 3), dtype=np.uint8)
        for i, pose in enumerate(poses):
            self._solve(pose, self.home)
            images[i] = super().render(pose[None])[0]
        return images

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "arm": "ur10e",
            "base_position": list(BASE_POSITION),
            "camera_offset": CAMERA_OFFSET,
            "physics_timestep": PHYSICS_TIMESTEP,
            "brick_size": list(BRICK_SIZE),
        }
