"""Does the optimized servo path estimate what the plain one does? Per step and per episode.

On a trained artifact, the same proximal episodes (same scene seeds and start offsets) run
with a method's plain policy (``fast=False``, fp32, full forwards). Then:

1. **Per step (open loop).** Every observation the plain policy saw is replayed, in order,
   to the optimized policy in fp32 and, where the CPU has a bf16 fast path, in bf16: once as
   configured (its estimates) and once without bias calibration or the symmetric average
   (the networks' own answers on (I, I*), of which an estimate is a difference). The largest
   difference of each from the plain path's, relative to the largest of the plain networks'
   answers, is checked against a tolerance (fp32 ``1e-5``, bf16 ``5e-2``).
2. **Per episode (closed loop).** The optimized policy servos the same episodes itself, and so
   does the plain policy with every estimate scaled by ``1 + 1e-6`` (a rounding's worth). A
   closed loop amplifies any difference (a render is not a smooth function of the pose: a
   pixel flips at an edge), so the final PE and RE of the optimized run are set beside this
   run's: the loop's own sensitivity, measured on the same episodes.

The last line is ``numerics fp32: ... : ok`` (or ``OVER``); it exits 1 where a per-step
difference is over its tolerance.

    python benchmarks/servo_numerics.py ARTIFACT                 # 20 proximal episodes, 100 steps
    python benchmarks/servo_numerics.py ARTIFACT --episodes 5 --steps 30

``ARTIFACT`` is a method's artifact folder (``method.json`` beside its networks), e.g. a servo
cell's ``artifact/`` under the vsbench home. The episodes run at the image size the artifact
was trained on, in the scene's full randomization without its sensor noise (drawn per camera
pose: two poses a rounding apart would see different noise).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

# Relative to the largest answer of the plain path's networks on the run's pairs, before the
# policy subtracts the bias (their answer on (I*, I*)) and averages both orders. That is the
# scale bf16 works at: the fast path's networks compute and return their answers in bf16, so
# each answer carries a rounding of up to 2^-9 of its size from its last op alone, and more
# accumulated through the layers (2^-8 spacing each op). An estimate is a difference of such
# answers; it can be far smaller than they are (an untrained network answers about the same on
# every pair: estimates ~2 % of its answers), so its error is bounded by the answers' scale,
# not its own. fp32 paths differ only in the order of floating-point sums. The answers are
# checked on that scale too, so a wrong network forward shows even where the estimates are
# tiny.
STEP_TOLERANCE = {"fp32": 1e-5, "bf16": 5e-2}
PERTURBATION = 1e-6


class Recording:
    """A policy that records what it was started with and every observation it answered."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.image_size = policy.image_size
        self.references: list[np.ndarray] = []
        self.calls: list[tuple[Any, np.ndarray]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.policy, name)

    def start(self, references: np.ndarray) -> None:
        self.references.append(references.copy())
        self.policy.start(references)

    def estimate(self, observation: Any) -> Any:
        answer = self.policy.estimate(observation)
        # The runner may reuse its buffers from step to step: keep copies.
        kept = replace(
            observation,
            current=observation.current.copy(),
            reference=observation.reference.copy(),
            episodes=observation.episodes.copy(),
        )
        self.calls.append((kept, np.array(answer.pose, dtype=np.float64)))
        return answer


class Scaled:
    """A policy whose pose estimates are scaled by ``factor``."""

    def __init__(self, policy: Any, factor: float) -> None:
        self.policy = policy
        self.factor = factor
        self.image_size = policy.image_size

    def __getattr__(self, name: str) -> Any:
        return getattr(self.policy, name)

    def estimate(self, observation: Any) -> Any:
        answer = self.policy.estimate(observation)
        return replace(answer, pose=np.asarray(answer.pose) * self.factor)


def make_policy(artifact: Path, **options: Any) -> Any:
    from vsbench import plugins

    method = json.loads((artifact / "method.json").read_text())["method"]
    return plugins.get("method", method).obj().policy(artifact, **options)


def servo(policy: Any, episodes: int, steps: int, scene: str) -> Any:
    """The run of ``episodes`` proximal episodes with ``policy``."""
    from vsbench import plugins
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.runner import run_episodes

    scene_cls = plugins.get("scene", scene).obj
    with scene_cls(size=policy.image_size or 64, randomization="no_noise") as world:
        return run_episodes(world, policy, "proximal", episodes, ServoSettings(steps=steps))


def replay(recording: Recording, policy: Any) -> list[np.ndarray]:
    """``policy``'s pose estimates on the recorded observations, in order, started with the
    recorded references."""
    for references in recording.references:
        policy.start(references)
    return [
        np.asarray(policy.estimate(observation).pose, dtype=np.float64)
        for observation, _ in recording.calls
    ]


def largest_difference(poses: list[np.ndarray], others: list[np.ndarray]) -> float:
    return max(float(np.abs(a - b).max()) for a, b in zip(poses, others, strict=True))


def largest_value(poses: list[np.ndarray]) -> float:
    return max(float(np.abs(pose).max()) for pose in poses)


class StepDifferences(NamedTuple):
    """The largest per-step differences of an optimized path from the plain one, relative to
    ``scale`` (the largest of the plain networks' answers)."""

    answers: float
    estimates: float
    scale: float

    def within(self, tolerance: float) -> bool:
        return max(self.answers, self.estimates) <= tolerance


def step_differences(
    artifact: Path, recording: Recording, plain_answers: list[np.ndarray], precision: str
) -> StepDifferences:
    """How far the optimized path in ``precision`` strays from the recorded plain run, step by
    step: its estimates, and its networks' answers (no bias calibration, no symmetric average)
    against ``plain_answers``."""
    raw = {"calibrate_bias": False, "symmetric": False}
    scale = largest_value(plain_answers)
    answers = replay(recording, make_policy(artifact, precision=precision, **raw))
    estimates = replay(recording, make_policy(artifact, precision=precision))
    plain_estimates = [pose for _, pose in recording.calls]
    return StepDifferences(
        answers=largest_difference(answers, plain_answers) / scale,
        estimates=largest_difference(estimates, plain_estimates) / scale,
        scale=scale,
    )


def final_differences(plain: Any, other: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per episode |final PE − plain's| (m) and |final RE − plain's| (rad)."""
    pairs = list(zip(plain.episodes, other.episodes, strict=True))
    return (
        np.array([abs(a.pe[-1] - b.pe[-1]) for a, b in pairs]),
        np.array([abs(a.re[-1] - b.re[-1]) for a, b in pairs]),
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("artifact", type=Path, help="a method's artifact folder")
    parser.add_argument("--episodes", type=int, default=20, help="proximal episodes (default 20)")
    parser.add_argument("--steps", type=int, default=100, help="steps an episode (default 100)")
    parser.add_argument("--scene", default="tabletop", help="scene (default tabletop)")
    args = parser.parse_args()
    if not (args.artifact / "method.json").is_file():
        parser.error(f"{args.artifact} holds no method.json: not a method's artifact")

    from vsbench.hardware import cpu_has_fast_bf16, cpu_model

    bf16 = cpu_has_fast_bf16()
    print(f"cpu: {cpu_model()}; bf16 fast path (AMX / AVX-512 BF16): {'yes' if bf16 else 'no'}")
    print(f"{args.artifact}: {args.episodes} proximal episodes x {args.steps} steps, no noise")
    precisions = {"fp32": "32-true", **({"bf16": "bf16-mixed"} if bf16 else {})}

    recording = Recording(make_policy(args.artifact, fast=False, precision="32-true"))
    runs = {"plain fp32": servo(recording, args.episodes, args.steps, args.scene)}
    plain_answers = replay(
        recording,
        make_policy(
            args.artifact, fast=False, precision="32-true", calibrate_bias=False, symmetric=False
        ),
    )
    differences = {}
    for name, precision in precisions.items():
        differences[name] = step_differences(args.artifact, recording, plain_answers, precision)
        optimized = make_policy(args.artifact, precision=precision)
        runs[f"optimized {name}"] = servo(optimized, args.episodes, args.steps, args.scene)
    perturbed = Scaled(
        make_policy(args.artifact, fast=False, precision="32-true"), 1 + PERTURBATION
    )
    runs[f"plain x(1+{PERTURBATION:g})"] = servo(perturbed, args.episodes, args.steps, args.scene)

    plain = runs["plain fp32"]
    print()
    print(
        f"{'closed loop':22s} {'mean final PE':>13s} {'mean final RE':>13s} "
        f"{'max |dPE|':>10s} {'median |dPE|':>12s} {'max |dRE|':>10s}"
    )
    for label, run in runs.items():
        summary = run.summary()
        d_pe, d_re = final_differences(plain, run)
        print(
            f"{label:22s} {summary['final_pe']['mean']:13.4f} {summary['final_re']['mean']:13.4f} "
            f"{d_pe.max():10.2e} {np.median(d_pe):12.2e} {d_re.max():10.2e}"
        )
    print("(|d|: per episode, against the plain fp32 run; m and rad)")
    print()
    failed = False
    estimates = sum(len(observation.episodes) for observation, _ in recording.calls)
    for name, step in differences.items():
        ok = step.within(STEP_TOLERANCE[name])
        failed |= not ok
        print(
            f"numerics {name}: per-step network answers within {step.answers:.1e} and "
            f"estimates within {step.estimates:.1e} of the plain path's (relative to its largest "
            f"answer, {step.scale:.1e}) over {estimates} estimates; tolerance "
            f"{STEP_TOLERANCE[name]:g}: " + ("ok" if ok else "OVER")
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
