"""Closed-loop servo throughput of the learned methods: the plain path against the optimized one.

The loop is the one a robot runs, one episode at a time (batch 1): render the current image,
estimate the pose with the policy (its default corrections: bias calibration and the
symmetric estimate), apply the control law. Each method runs its plain policy (``fast=False``,
fp32, full forwards: the path before the optimization) and its default policy (the optimized
path, default precision) on the same episodes (same scene seeds and start offsets).

Networks: a trained artifact given with ``--artifact`` (repeatable) for the method that wrote
it; with ``--fit PROFILE`` every other method fitted at that profile (``vsbench fit``: shared
networks are trained once, so cnn_switch and a method built on its networks run the same
weights); else freshly initialized weights of the same architecture for every builtin method
in ``METHODS`` (the time of a method that runs the same networks whatever they answer does not
depend on their values; a method whose networks' answers decide what runs, a blend, needs
trained ones). The output says which.

    python benchmarks/bench_servo.py                      # 224², every method
    python benchmarks/bench_servo.py --size 64 --steps 20 --methods lsd_only
    python benchmarks/bench_servo.py --scene ur10e --methods lsd_only   # through an arm

In an arm scene the loop's control includes the arm's own controller, and episodes start from
the scene's servo preset (``real``). The servo velocities are capped (0.1 m/s, 0.2 rad/s) in
every scene, so that fresh weights keep an arm within what it can follow; the cap costs
nothing. An episode the arm blocks ends early; the output counts them.

    python benchmarks/bench_servo.py --methods soft_switch,cnn_switch --fit smoke

With two or more methods, a line ``optimized steps/s relative to LAST: ...`` gives each
method's steps/s over the last one's. The last line is ``servo steps/s: naive X, optimized Y,
ratio Z`` for lsd_only.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

METHODS = ["lsd_only", "comb", "vanilla_switch", "cnn_switch", "implicit_switch", "dvs", "cnn_dvs"]
NETWORKS = {
    "lsd_only": {"lsd": {"pose": "pose"}},
    "comb": {"comb": {"pose": "pose"}},
    "vanilla_switch": {"lsd": {"pose": "pose"}, "ssd": {"pose": "pose"}},
    "cnn_switch": {
        "lsd": {"pose": "pose"},
        "ssd": {"pose": "pose"},
        "classifier": {"mode": "classifier"},
    },
    "implicit_switch": {"joint": {"pose": "pose", "mode": "classifier"}},
    "dvs": {},  # classical: no networks, one path
    "cnn_dvs": {"lsd": {"pose": "pose"}},
}
ENCODER = "ours_resnet18"


def method_object(name: str) -> Any:
    from vsbench import plugins

    return plugins.get("method", name).obj()


def fresh_artifact(method: str, out: Path, size: int) -> Path:
    """An artifact of ``method`` holding freshly initialized ``ours_resnet18`` networks."""
    import torch

    from vsbench.api import create_model, save_checkpoint

    for i, (network, heads) in enumerate(NETWORKS[method].items()):
        torch.manual_seed(i)
        model = create_model(ENCODER, heads, pretrained=False)
        save_checkpoint(model, out / network / "best", {"image_size": size})
    contents: dict[str, Any] = {"encoder": ENCODER, "networks": list(NETWORKS[method])}
    if method == "vanilla_switch":
        contents["calibration"] = {"threshold": 0.05}
    return method_object(method).write_artifact(out, contents)


class TimedScene:
    """A scene whose renders (with their per-image randomization) are timed: ``spans`` holds
    ``(start, seconds)`` of each call."""

    def __init__(self, scene: Any) -> None:
        self.scene = scene
        self.spans: list[tuple[float, float]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.scene, name)

    def randomize(self, seed: int) -> Any:
        started = time.perf_counter()
        try:
            return self.scene.randomize(seed)
        finally:
            self.spans.append((started, time.perf_counter() - started))

    def render(self, poses: Any) -> Any:
        started = time.perf_counter()
        try:
            return self.scene.render(poses)
        finally:
            self.spans.append((started, time.perf_counter() - started))


class TimedPolicy:
    """A policy whose ``estimate`` calls are timed; ``started_at`` marks the loop's start."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.inference_s = 0.0
        self.started_at = 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.policy, name)

    def start(self, references: Any) -> None:
        self.policy.start(references)
        self.started_at = time.perf_counter()

    def estimate(self, observation: Any) -> Any:
        started = time.perf_counter()
        try:
            return self.policy.estimate(observation)
        finally:
            self.inference_s += time.perf_counter() - started


def servo_loop(scene: Any, policy: Any, episodes: int, steps: int) -> dict[str, float]:
    """Run ``episodes`` episodes one after another (batch 1, episode ``e`` with seed ``e``);
    returns steps/s of the loop and its split into render, inference and control (ms/step)."""
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.runner import run_episodes

    # Fresh weights may drive the camera anywhere: no episode stops for its distance, and the
    # caps keep an arm within its joint speeds.
    settings = ServoSettings(steps=steps, diverge_pe=1e9, max_linear=0.1, max_angular=0.2)
    total = {"steps": 0, "loop_s": 0.0, "render_s": 0.0, "inference_s": 0.0, "blocked": 0}
    for e in range(episodes):
        timed_scene, timed_policy = TimedScene(scene), TimedPolicy(policy)
        marks: list[float] = []
        run = run_episodes(
            timed_scene,
            timed_policy,
            scene.servo_scenario,
            1,
            settings,
            seed=e,
            progress=lambda _step, _active, marks=marks: marks.append(time.perf_counter()),
        )
        # The loop: from the end of start() to the end of the last step, and the renders in it
        # (not the reference rendered before, nor the final image after).
        total["blocked"] += sum(episode.blocked for episode in run.episodes)
        if not marks:
            continue  # blocked at its start
        begin, end = timed_policy.started_at, marks[-1]
        total["steps"] += len(marks)
        total["loop_s"] += end - begin
        total["inference_s"] += timed_policy.inference_s
        total["render_s"] += sum(s for t, s in timed_scene.spans if begin <= t <= end)
    n = max(total["steps"], 1)
    render = 1e3 * total["render_s"] / n
    inference = 1e3 * total["inference_s"] / n
    loop = 1e3 * total["loop_s"] / n
    return {
        "steps_per_s": n / total["loop_s"],
        "render_ms": render,
        "inference_ms": inference,
        "control_ms": max(loop - render - inference, 0.0),
        "blocked": total["blocked"],
    }


def forward_flops(policy: Any, size: int) -> float:
    """Forward FLOPs (2 per multiply-add, convolutions and matmuls) of one estimate, batch 1."""
    import numpy as np
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from vsbench.api import Observation

    rng = np.random.default_rng(0)
    reference = rng.integers(0, 256, (1, size, size, 3), dtype=np.uint8)
    current = rng.integers(0, 256, (1, size, size, 3), dtype=np.uint8)
    policy.start(reference)
    observation = Observation(current, reference, np.arange(1), np.zeros(1), 0, None)
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        policy.estimate(observation)
    return float(counter.get_total_flops())


def matmul_gflops(dtype: Any, n: int = 2048, repeats: int = 5) -> float:
    """Measured throughput of an ``n``³ matmul in ``dtype`` (best of ``repeats``), GFLOP/s."""
    import torch

    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - started)
    return 2 * n**3 / best / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="tabletop", help="scene (default tabletop; ur10e, ur5e)")
    parser.add_argument("--size", type=int, default=224, help="image side (default 224)")
    parser.add_argument("--steps", type=int, default=40, help="servo steps an episode")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per policy (batch 1)")
    parser.add_argument(
        "--methods", default=",".join(METHODS), help=f"comma-separated (default {METHODS})"
    )
    parser.add_argument(
        "--artifact",
        type=Path,
        action="append",
        default=[],
        help="a trained artifact (its method uses it; repeatable)",
    )
    parser.add_argument(
        "--fit",
        metavar="PROFILE",
        help="fit the methods without an artifact at this profile (its image size)",
    )
    parser.add_argument(
        "--precision",
        default="auto",
        choices=["auto", "32-true", "bf16-mixed"],
        help="the optimized path's precision (default auto: bf16 where the CPU has it)",
    )
    args = parser.parse_args()

    import torch

    from vsbench import plugins
    from vsbench.hardware import cpu_has_fast_bf16, cpu_model

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    trained = {}
    for artifact in args.artifact:
        method = json.loads((artifact / "method.json").read_text())["method"]
        trained[method] = artifact
        if method not in methods:
            methods.insert(0, method)
    registered = {entry.name for entry in plugins.registries()["method"]}
    unknown = sorted(set(methods) - registered)
    if unknown:
        parser.error(f"unknown methods {unknown} (registered: {sorted(registered)})")
    untrainable = [m for m in methods if m not in METHODS and m not in trained]
    if untrainable and not args.fit:
        parser.error(
            f"{untrainable}: no fresh-weights layout for these; give --artifact or --fit PROFILE"
        )
    size = args.size
    if args.fit:
        from vsbench.profiles import get_profile

        size = get_profile(args.fit).image_size
    bf16 = cpu_has_fast_bf16()
    print(f"cpu: {cpu_model()} ({os.cpu_count()} cores, torch threads {torch.get_num_threads()})")
    print(f"bf16 fast path (AMX / AVX-512 BF16): {'yes' if bf16 else 'no'}")
    scene_cls = plugins.get("scene", args.scene).obj
    print(
        f"scene {args.scene} ({scene_cls.servo_scenario} starts), encoder {ENCODER}, "
        f"{size}², {args.episodes} episode(s) x {args.steps} steps"
    )

    rows = []
    lsd_policy = None
    with tempfile.TemporaryDirectory() as temp, scene_cls(size=size) as scene:
        for method in methods:
            if method in trained:
                artifact = trained[method]
                weights = f"trained ({artifact.name})"
            elif args.fit:
                from vsbench.commands.fit import fit_method

                artifact = fit_method(method, Path(temp) / method, get_profile(args.fit))
                weights = f"fit ({args.fit})"
            else:
                artifact, weights = fresh_artifact(method, Path(temp) / method, size), "fresh"
            make_policy = method_object(method).policy
            if "fast" in inspect.signature(make_policy).parameters:
                policies = {
                    "naive": make_policy(artifact, fast=False, precision="32-true"),
                    "optimized": make_policy(artifact, precision=args.precision),
                }
            else:  # a method without networks has one path
                policies = {"optimized": make_policy(artifact)}
            for label, policy in policies.items():
                servo_loop(scene, policy, 1, min(3, args.steps))  # warm-up, not timed
                figures = servo_loop(scene, policy, args.episodes, args.steps)
                precision = ",".join(policy.describe().get("precision", ["32-true"]))
                rows.append((method, label, weights, precision, figures))
                print(
                    f"  {method:16s} {label:9s} {figures['steps_per_s']:7.1f} steps/s",
                    flush=True,
                )
            if method == "lsd_only":
                lsd_policy = policies["optimized"]

    print()
    header = (
        f"{'method':16s} {'path':9s} {'weights':10s} {'precision':10s} {'steps/s':>8s} "
        f"{'render ms':>9s} {'infer ms':>9s} {'control ms':>10s}"
    )
    print(header)
    print("-" * len(header))
    for method, label, weights, precision, f in rows:
        print(
            f"{method:16s} {label:9s} {weights:10s} {precision:10s} {f['steps_per_s']:8.1f} "
            f"{f['render_ms']:9.2f} {f['inference_ms']:9.2f} {f['control_ms']:10.2f}"
            + (f"  ({f['blocked']} blocked)" if f["blocked"] else "")
        )
    print()
    optimized = {
        method: f["steps_per_s"] for method, label, _, _, f in rows if label == "optimized"
    }
    if len(optimized) > 1:
        last = methods[-1]
        print(
            f"optimized steps/s relative to {last}: "
            + ", ".join(f"{m} {v / optimized[last]:.2f}" for m, v in optimized.items() if m != last)
        )
    lsd = {label: f for method, label, _, _, f in rows if method == "lsd_only"}
    if lsd_policy is None or len(lsd) < 2:
        print("(lsd_only not run: no roofline and no servo steps/s line)")
        return
    precision = lsd_policy.describe()["precision"][0]
    flops = forward_flops(lsd_policy, size)
    peaks = {"32-true": matmul_gflops(torch.float32)}
    if bf16:
        peaks["bf16-mixed"] = matmul_gflops(torch.bfloat16)
    print(
        "matmul 2048³: "
        + ", ".join(
            f"{'bf16' if k != '32-true' else 'fp32'} {v:.0f} GFLOP/s" for k, v in peaks.items()
        )
    )
    print(f"lsd_only optimized forward: {flops / 1e9:.2f} GFLOP per step ({precision})")
    achieved = flops * lsd["optimized"]["steps_per_s"] / 1e9
    peak = peaks.get(precision, peaks["32-true"])
    print(f"roofline: {achieved:.1f} GFLOP/s of {peak:.1f} ({100 * achieved / peak:.0f} %)")
    naive, optimized = lsd["naive"]["steps_per_s"], lsd["optimized"]["steps_per_s"]
    print(
        f"servo steps/s: naive {naive:.1f}, optimized {optimized:.1f}, ratio {optimized / naive:.2f}"
    )


if __name__ == "__main__":
    main()
