"""The batched servo runner: B episodes in lock-step, one policy call per step.

Episode ``e`` of a run with ``seed`` starts at offset ``e`` of
``sample_start_offsets(scenario, B, default_rng(SeedSequence([seed, 3, k])), starts)`` from the
reference pose of a scene randomized with ``SeedSequence([seed, 2, k, e])`` (its goal, where the
scene varies it), where ``k = scenario_stream(name)`` comes from the scenario's name: each
scenario has its own offsets and scenes (the distal episodes are not the proximal ones scaled
up). Datasets draw from streams 0 (offsets) and 1 (scenes), so a servo run never repeats the
offsets or scenes of a dataset with the same seed. Every step
renders the active episodes' current images, asks the policy for pose estimates once for all of
them, applies the PBVS law and has the scene move the cameras (``Scene.move_episodes``: a
free-flying camera goes where the law says, an arm follows with its controller). Episodes that
diverge (a non-finite estimate, or the camera far from the goal), that the scene blocks (an arm
out of reach, at a joint limit, in a collision or not settling) or, when asked, converge drop
out; the rest go on.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsbench.errors import UsageError
from vsbench.geometry import relative_pose_label
from vsbench.methods import Observation, Policy
from vsbench.offsets import (
    OffsetRanges,
    check_start_distribution,
    offset_pose,
    resolve_ranges,
    sample_start_offsets,
)
from vsbench.scenes import Scene
from vsbench.servo.control import ServoSettings, control_step, velocity_step
from vsbench.servo.metrics import Episode, photometric_error, summarize
from vsbench.servo.perturbation import (
    REFERENCE,
    Schedule,
    can_perturb,
    perturbed_scene,
    schedule,
)
from vsbench.servo.render_pool import Renderer, make_renderer

Scenario = str | OffsetRanges | Mapping[str, tuple[float, float]]
Progress = Callable[[int, int], None]  # (step done, active episodes)
# (step, active episodes, their current images): images[i] is episode active[i]'s.
StepHook = Callable[[int, np.ndarray, np.ndarray], None]


@dataclass
class ServoRun:
    """The outcome of a servo run: its episodes, settings and what it ran on."""

    method: str
    scenario: dict[str, list[float]]
    scenario_name: str
    seed: int
    settings: ServoSettings
    episodes: list[Episode]
    policy: dict[str, Any] = field(default_factory=dict)
    scene: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    steps_per_s: float = 0.0
    starts: str = "uniform"
    # What the policy commanded: "pose" (estimates through the PBVS law), "velocity" (camera
    # velocities it computed itself) or both, sorted.
    commands: list[str] = field(default_factory=list)
    # The perturbed scenario's schedule of each episode (``vsbench.servo.perturbation``);
    # None for a plain run.
    perturbation: list[Schedule] | None = None

    def summary(self) -> dict[str, Any]:
        return summarize(self.episodes)

    def to_dict(self, traces: bool = True) -> dict[str, Any]:
        return {
            "method": self.method,
            "scenario": self.scenario_name,
            "ranges": self.scenario,
            "seed": self.seed,
            "starts": self.starts,
            "settings": self.settings.to_dict(),
            "policy": self.policy,
            "commands": self.commands,
            "perturbed": self.perturbation is not None,
            **(
                {"perturbation": [s.to_dict() for s in self.perturbation]}
                if self.perturbation is not None
                else {}
            ),
            "scene": self.scene,
            "wall_s": self.wall_s,
            "steps_per_s": self.steps_per_s,
            "summary": self.summary(),
            "episodes": [e.to_dict(traces) for e in self.episodes],
        }


def scenario_name(scenario: Scenario) -> str:
    """A preset's name; ``custom`` for ranges given as such."""
    return scenario if isinstance(scenario, str) else "custom"


def scenario_stream(name: str) -> int:
    """The seed stream of scenario ``name``: a number fixed by the name alone (CRC-32), so a
    rerun draws the same episodes and two scenarios of one run draw different ones."""
    return zlib.crc32(name.encode())


def episode_scene_seed(seed: int, index: int, scenario: str = "proximal") -> int:
    """The scene-randomization seed of episode ``index`` of a ``scenario`` run with ``seed``."""
    sequence = np.random.SeedSequence([seed, 2, scenario_stream(scenario), index])
    return int(sequence.generate_state(1)[0])


def start_offsets(
    scenario: Scenario,
    episodes: int,
    seed: int,
    starts: str = "uniform",
    name: str | None = None,
) -> np.ndarray:
    """``(episodes, 6)`` start offsets of a run, drawn from its seed and scenario name alone
    (``name`` defaults to the preset's; ``starts``: ``uniform`` or ``mixture``)."""
    stream = scenario_stream(name or scenario_name(scenario))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 3, stream]))
    return sample_start_offsets(scenario, episodes, rng, starts)


def _reference_pose(scene: Scene, seed: int) -> np.ndarray:
    """The goal of an episode: the scene's reference pose in its randomization ``seed``."""
    scene.randomize(seed)
    return scene.reference_pose()


def _errors(goals: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    label = relative_pose_label(goals, poses).astype(np.float64)
    return label, np.linalg.norm(label[:, :3], axis=1), np.linalg.norm(label[:, 3:], axis=1)


def run_episodes(
    scene: Scene,
    policy: Policy,
    scenario: Scenario,
    episodes: int,
    settings: ServoSettings,
    *,
    seed: int = 0,
    method: str = "",
    progress: Progress | None = None,
    on_step: StepHook | None = None,
    workers: int = 1,
    starts: str = "uniform",
    perturbed: bool = False,
) -> ServoRun:
    """Servo ``episodes`` episodes with ``policy`` in ``scene``; see the module docstring.

    ``starts``: how start offsets are drawn within the scenario's limits, ``uniform`` (the
    paper's protocol) or ``mixture`` (as the datasets draw them).

    ``perturbed``: the same episodes with each one's perturbations
    (``vsbench.servo.perturbation``): the reference rendered at the reference moment, every
    current image at its step's; the scene must have a ``perturb(moment)`` method.

    ``on_step``, when given, gets every step's current images before the policy sees them.
    ``workers`` > 1 renders in that many processes (at most one per episode), each with its
    own copy of ``scene`` (built from its class, seed, randomization and size); the policy
    runs here. The images, and so the run, are the same for every worker count.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UsageError(f"servo episodes must be a positive integer, got {episodes!r}")
    if policy.image_size is not None and policy.image_size != scene.size:
        raise UsageError(
            f"method {method or type(policy).__name__} was trained on {policy.image_size}² "
            f"images; the scene renders {scene.size}² (use --size {policy.image_size})"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UsageError(f"servo seed must be a non-negative integer, got {seed!r}")
    if getattr(policy, "needs_depth", False) and not getattr(scene, "renders_depth", False):
        raise UsageError(
            f"method {method or type(policy).__name__} needs the reference image's depth; "
            f"scene {type(scene).__name__} cannot render depth (its renders_depth is false)"
        )
    check_start_distribution(starts)
    if perturbed and not can_perturb(scene):
        raise UsageError(
            f"scene {type(scene).__name__} cannot be perturbed (it has no perturb(moment) "
            "method): servo a perturbed run in a scene's _perturbed variant"
        )
    ranges = resolve_ranges(scenario)
    renderer = make_renderer(scene, workers, episodes)
    try:
        return _run(
            scene,
            renderer,
            policy,
            scenario,
            ranges,
            episodes,
            settings,
            seed,
            method,
            progress,
            on_step,
            starts,
            perturbed,
        )
    finally:
        renderer.close()


def _run(
    scene: Scene,
    renderer: Renderer,
    policy: Policy,
    scenario: Scenario,
    ranges: OffsetRanges,
    episodes: int,
    settings: ServoSettings,
    seed: int,
    method: str,
    progress: Progress | None,
    on_step: StepHook | None,
    starts: str,
    perturbed: bool,
) -> ServoRun:
    started = time.perf_counter()
    name = scenario_name(scenario)
    offsets = start_offsets(ranges, episodes, seed, starts, name)
    seeds = [episode_scene_seed(seed, e, name) for e in range(episodes)]
    goals = np.stack([_reference_pose(scene, s) for s in seeds])
    reference_poses = scene.reach(goals)
    start = scene.start_episodes(offset_pose(goals, offsets))  # each offset from its own goal
    poses = np.array(start.poses, dtype=np.float64)
    schedules = [schedule(s, settings.steps) for s in seeds] if perturbed else None
    references = renderer.render(
        seeds, reference_poses, [REFERENCE] * episodes if perturbed else None
    )
    intrinsics, depths = reference_geometry(
        scene, seeds, reference_poses, getattr(policy, "needs_depth", False), perturbed
    )

    _, pe, re = _errors(reference_poses, poses)
    runs = [
        Episode(e, seeds[e], offsets[e].tolist(), pe=[float(pe[e])], re=[float(re[e])])
        for e in range(episodes)
    ]
    for e, reason in enumerate(start.blocked):
        runs[e].blocked_reason = f"at the start: {reason}" if reason else ""
    commands: set[str] = set()
    policy.start(references)
    active = np.asarray([e for e in range(episodes) if not runs[e].blocked], dtype=np.int64)
    for step in range(settings.steps):
        if active.size == 0:
            break
        moments = None if schedules is None else [schedules[e].at(step) for e in active]
        current = renderer.render([seeds[e] for e in active], poses[active], moments)
        if on_step is not None:
            on_step(step, active.copy(), current)
        if step == 0:
            for i, e in enumerate(active):
                runs[e].images["start"] = current[i]
        truth, _, _ = _errors(reference_poses[active], poses[active])
        photo = photometric_error(current, references[active])
        observation = Observation(
            current,
            references[active],
            active.copy(),
            photo,
            step,
            truth,
            intrinsics=None if intrinsics is None else intrinsics[active],
            reference_depth=None if depths is None else depths[active],
        )
        estimate = policy.estimate(observation)
        lost = _reasons(estimate.lost, len(active), "lost")
        failed = _reasons(estimate.failed, len(active), "failed")
        if estimate.velocity is None:
            commands.add("pose")
            command = np.asarray(estimate.pose, dtype=np.float64).reshape(len(active), 6)
        else:
            commands.add("velocity")
            command = np.asarray(estimate.velocity, dtype=np.float64).reshape(len(active), 6)
        finite = np.isfinite(command).all(axis=1) | (lost != "") | (failed != "")
        held = ~np.isfinite(command).all(axis=1) | (lost != "") | (failed != "")
        safe = np.where(held[:, None], 0.0, command)
        if estimate.velocity is None:
            targets, v, w = control_step(poses[active], safe, settings)
        else:
            targets, v, w = velocity_step(poses[active], safe, settings)
        motion = scene.move_episodes(active.copy(), targets, settings.dt)
        moved = np.asarray(motion.poses, dtype=np.float64)
        kind = "pose estimate" if estimate.velocity is None else "velocity"
        _, new_pe, new_re = _errors(reference_poses[active], moved)
        speed = np.linalg.norm(np.concatenate([v, w], axis=1), axis=1)
        keep = []
        for i, e in enumerate(active):
            run = runs[e]
            run.photometric.append(float(photo[i]))
            run.mode.append(int(estimate.mode[i]))
            if not finite[i]:
                run.velocity.append(float("nan"))
                run.diverged, run.diverged_reason = True, f"non-finite {kind} at step {step}"
                continue
            if failed[i]:
                run.velocity.append(0.0)
                run.failed_reason = f"{failed[i]} at step {step}"
                continue
            if lost[i]:
                run.lost_steps += 1
                run.lost_reason = run.lost_reason or f"{lost[i]} (first at step {step})"
            poses[e] = moved[i]
            run.velocity.append(float(speed[i]))
            run.pe.append(float(new_pe[i]))
            run.re.append(float(new_re[i]))
            if not new_pe[i] < settings.diverge_pe:  # also catches a non-finite pose
                run.diverged = True
                run.diverged_reason = f"camera {new_pe[i]:.3g} m from the goal at step {step}"
                continue
            if motion.blocked[i]:
                run.blocked_reason = f"{motion.blocked[i]} at step {step}"
                continue
            inside = new_pe[i] < settings.converge_pe and new_re[i] < settings.converge_re
            if settings.stop_at_convergence and inside:
                continue
            keep.append(e)
        active = np.asarray(keep, dtype=np.int64)
        if progress is not None:
            progress(step + 1, len(active))

    # A perturbed run's last images are those after every event: relit, clear and sharp.
    ends = None if schedules is None else [s.at(settings.steps) for s in schedules]
    finals = renderer.render(seeds, poses, ends)
    final_offsets, _, _ = _errors(reference_poses, poses)
    for e, run in enumerate(runs):
        run.final_offset = final_offsets[e].tolist()
        run.images["reference"] = references[e]
        run.images["final"] = finals[e]
        run.images.setdefault("start", finals[e])
        run.finish(settings.converge_pe, settings.converge_re)
    wall = time.perf_counter() - started
    total_steps = sum(len(run.photometric) for run in runs)
    return ServoRun(
        method=method,
        scenario=ranges.to_dict(),
        scenario_name=name,
        seed=seed,
        starts=starts,
        settings=settings,
        episodes=runs,
        policy=policy.describe(),
        scene={"size": scene.size, **scene.describe()},
        wall_s=wall,
        steps_per_s=total_steps / wall if wall > 0 else 0.0,
        commands=sorted(commands),
        perturbation=schedules,
    )


def reference_geometry(
    scene: Scene,
    seeds: list[int],
    reference_poses: np.ndarray,
    depth: bool,
    perturbed: bool = False,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Each episode's camera matrix ``(B, 3, 3)`` (``None`` for a scene that defines no
    ``intrinsics``) and, with ``depth``, its reference image's depth map ``(B, H, W)``, under
    the episode's randomization (rendered here, once; ``perturbed``: at the reference moment,
    as the reference image is)."""
    # The base class's intrinsics() raises; a scene (or a wrapper of one) that defines its own
    # gives its camera.
    own = getattr(getattr(scene, "intrinsics", None), "__func__", Scene.intrinsics)
    has_intrinsics = own is not Scene.intrinsics
    if not has_intrinsics and depth:
        raise UsageError(f"scene {type(scene).__name__} defines no intrinsics()")
    matrices = np.empty((len(seeds), 3, 3)) if has_intrinsics else None
    depths = np.empty((len(seeds), scene.size, scene.size), dtype=np.float32) if depth else None
    if matrices is None:
        return None, None
    for e, seed in enumerate(seeds):
        scene.randomize(seed)
        if perturbed:
            scene.perturb(REFERENCE)  # type: ignore[attr-defined]
        matrices[e] = check_intrinsics(scene.intrinsics(), scene)
        if depths is not None:
            depths[e] = scene.render_depth(reference_poses[e][None])[0]
    return matrices, depths


def check_intrinsics(matrix: Any, scene: Scene) -> np.ndarray:
    """``matrix`` as a 3×3 pinhole camera matrix for the scene's images, or a one-line error:
    positive focal lengths and the principal point inside the image."""
    name = type(scene).__name__
    try:
        k = np.asarray(matrix, dtype=np.float64).reshape(3, 3)
    except (TypeError, ValueError):
        raise UsageError(f"scene {name}: intrinsics() must be a 3×3 camera matrix") from None
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    inside = 0 <= cx <= scene.size - 1 and 0 <= cy <= scene.size - 1
    if not (np.isfinite(k).all() and fx > 0 and fy > 0 and inside):
        raise UsageError(
            f"scene {name}: intrinsics fx={fx:g}, fy={fy:g}, cx={cx:g}, cy={cy:g} do not fit "
            f"its {scene.size}² images (focal lengths > 0, principal point inside the image)"
        )
    return k


def _reasons(values: Any, n: int, field_name: str) -> np.ndarray:
    """An estimate's per-episode reasons as ``(n,)`` str ('' for none)."""
    if values is None:
        return np.full(n, "", dtype=object)
    reasons = np.asarray([str(v or "") for v in values], dtype=object)
    if reasons.shape != (n,):
        raise UsageError(f"a policy's Estimate.{field_name} must hold one reason per episode")
    return reasons


def load_policy(
    method: str, checkpoint: str | Path | None, recipe: str | None = None, **options: Any
) -> Policy:
    """The policy of registered method ``method`` from its artifact folder, with the policy
    options of ``recipe`` (default ``vsbench``) under ``options``."""
    from vsbench import plugins, recipes

    method_cls = plugins.get("method", method).obj
    _, options = recipes.resolve(method_cls, recipe, None, options)
    if checkpoint is not None and not Path(checkpoint).exists():
        raise UsageError(f"checkpoint {checkpoint} does not exist")
    return method_cls().policy(Path(checkpoint) if checkpoint is not None else None, **options)


def servo(
    *,
    scene: str = "tabletop",
    method: str,
    checkpoint: str | Path | None = None,
    scenario: Scenario = "proximal",
    episodes: int = 100,
    settings: ServoSettings | None = None,
    size: int | None = None,
    seed: int = 0,
    randomization: Any = None,
    recipe: str | None = None,
    options: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
    on_step: StepHook | None = None,
    workers: int = 1,
    starts: str = "uniform",
    perturbed: bool = False,
) -> ServoRun:
    """Load a method's policy, build the scene at the policy's image size, run the episodes
    (rendering in ``workers`` processes when more than 1) from ``starts`` start offsets;
    ``perturbed``: in the scene's perturbed variant (``<scene>_perturbed``), perturbed.

    ``size`` defaults to the size the policy was trained at (64 for a policy without one); a
    ``size`` that differs from it is refused. ``recipe`` names the method's recipe whose
    run-time corrections apply (default ``vsbench``); ``options`` override them.
    """
    from vsbench import plugins

    settings = settings or ServoSettings()
    resolve_ranges(scenario)  # bad ranges and starts fail before anything loads
    check_start_distribution(starts)
    policy = load_policy(method, checkpoint, recipe, **dict(options or {}))
    side = size or policy.image_size or 64
    scene_cls = perturbed_scene(scene) if perturbed else plugins.get("scene", scene).obj
    with scene_cls(seed=seed, randomization=randomization, size=side) as world:
        return run_episodes(
            world,
            policy,
            scenario,
            episodes,
            settings,
            seed=seed,
            method=method,
            progress=progress,
            on_step=on_step,
            workers=workers,
            starts=starts,
            perturbed=perturbed,
        )
