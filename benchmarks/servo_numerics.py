"""Does the optimized servo path estimate what the plain one does? Per step and per episode.

On a trained artifact, the same proximal episodes (same scene seeds and start offsets) run
with a method's plain policy (``fast=False``, fp32, full forwards). Then:

1. **Per step (open loop).** Every observation the plain policy saw is replayed, in order,
   to the optimized policy in fp32 and, where the CPU has a bf16 fast path, in bf16. The
   difference of each pose estimate from the plain one, relative to the largest plain
   estimate of the run, is checked against a tolerance (fp32 ``1e-5``, bf16 ``5e-2``; or
   ``1e-7`` absolute, for an untrained network's tiny estimates).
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
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

# Relative to the largest plain estimate of the run: fp32 paths differ only in the order of
# floating-point sums; bf16 weights round each weight to 8 bits of mantissa.
STEP_TOLERANCE = {"fp32": 1e-5, "bf16": 5e-2}
# m and rad: what counts as equal where the estimates themselves are tiny (an untrained
# network), as in the unit test of the fast path.
ABSOLUTE_TOLERANCE = 1e-7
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


def replay(recording: Recording, policy: Any) -> tuple[float, float]:
    """The largest difference of ``policy``'s estimates from the recorded ones over the
    recorded observations: absolute, and relative to the largest recorded estimate."""
    for references in recording.references:
        policy.start(references)
    worst = 0.0
    scale = max(float(np.abs(pose).max()) for _, pose in recording.calls)
    for observation, pose in recording.calls:
        answer = np.asarray(policy.estimate(observation).pose, dtype=np.float64)
        worst = max(worst, float(np.abs(answer - pose).max()))
    return worst, worst / scale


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
    step_differences = {}
    for name, precision in precisions.items():
        optimized = make_policy(args.artifact, precision=precision)
        step_differences[name] = replay(recording, optimized)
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
    for name, (absolute, relative) in step_differences.items():
        ok = relative <= STEP_TOLERANCE[name] or absolute <= ABSOLUTE_TOLERANCE
        failed |= not ok
        print(
            f"numerics {name}: per-step estimates within {relative:.1e} of the plain path's "
            f"(relative to its largest estimate; {absolute:.1e} absolute) over {estimates} "
            f"estimates; tolerance {STEP_TOLERANCE[name]:g} relative or "
            f"{ABSOLUTE_TOLERANCE:g} absolute: " + ("ok" if ok else "OVER")
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
