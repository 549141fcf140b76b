"""The ``vsbench servo`` command: closed-loop episodes with a method, summarized."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from vsbench.commands.arguments import positive_int
from vsbench.errors import UsageError


def scenario_from(text: str, overrides: list[str] | None) -> Any:
    """A preset name, or comma-separated ``AXIS=MIN:MAX`` ranges (unnamed axes 0); ``--range``
    options replace components of either."""
    from vsbench.offsets import parse_range, preset_ranges, resolve_ranges

    if "=" in text:
        base = resolve_ranges(dict(parse_range(part) for part in text.split(",") if part.strip()))
        name = "custom"
    else:
        base, name = preset_ranges(text), text
    if overrides:
        base = base.with_ranges(dict(parse_range(part) for part in overrides))
        name = "custom"
    return (name, base)


def parse_options(
    pairs: list[str] | None, flag: str = "--option", example: str = "noise_t=0.01"
) -> dict[str, Any]:
    """``KEY=VALUE`` pairs (method options, fit settings); a VALUE that reads as JSON
    (numbers, true) is decoded."""
    options: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{flag} '{pair}': write KEY=VALUE, e.g. {example}")
        try:
            options[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            options[key.strip()] = value
    return options


def cmd_servo(args: argparse.Namespace) -> int:
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.plots import DOMAIN_FILE, plot_convergence_domain, plot_run
    from vsbench.servo.render_pool import default_workers
    from vsbench.servo.runner import servo

    settings = ServoSettings(
        gain=args.gain,
        dt=args.dt,
        steps=args.steps,
        max_linear=args.max_linear,
        max_angular=args.max_angular,
        converge_pe=args.converge_pe,
        converge_re=math.radians(args.converge_re_deg),
        stop_at_convergence=args.stop_at_convergence,
    )
    from vsbench import plugins

    scene_cls = plugins.get("scene", args.scene).obj
    if args.perturbed:
        scene_cls = _perturbed_variant(args.scene)
    name, ranges = scenario_from(args.scenario or scene_cls.servo_scenario, args.range)
    recorder = None
    if args.video:
        from vsbench.servo.video import FrameRecorder, check_writable

        check_writable(args.video)  # before the episodes, not after them
        recorder = FrameRecorder(args.video_limit)
    if args.plots:
        from vsbench.suites.cache import ensure_writable

        ensure_writable(Path(args.plots), "--plots")  # before the episodes, not after them
    run = servo(
        scene=args.scene,
        method=args.method,
        checkpoint=args.checkpoint,
        scenario=name if name != "custom" else ranges,
        episodes=args.episodes or scene_cls.servo_episodes,
        settings=settings,
        size=args.size,
        seed=args.seed,
        randomization=args.randomization,
        recipe=args.recipe,
        options=parse_options(args.option),
        workers=args.workers or default_workers(),
        on_step=recorder,
        starts=args.starts,
        perturbed=args.perturbed,
    )
    if args.out:
        from vsbench.atomic import write_json_atomic

        write_json_atomic(Path(args.out), run.to_dict(traces=True))
    if args.plots:
        plot_run(run.episodes, args.plots, title=f"{args.method} {name}", limit=args.plot_limit)
        plot_convergence_domain(
            {args.method: run.episodes}, Path(args.plots) / DOMAIN_FILE, name, args.method
        )
    if recorder is not None:
        _write_videos(run, recorder, args.video, title=f"{args.method} {name}")
    if args.json:
        print(json.dumps(run.to_dict(traces=False), indent=2, default=str))
        return 0
    _print_summary(run, name)
    return 0


def _perturbed_variant(scene: str) -> Any:
    """The class of scene ``scene``'s perturbed variant, or a one-line error."""
    from vsbench.servo.perturbation import perturbed_scene

    try:
        return perturbed_scene(scene)
    except UsageError as error:
        raise UsageError(f"--perturbed: {error}") from None


def _write_videos(run: Any, recorder: Any, folder: str, title: str) -> None:
    from vsbench.notices import notice
    from vsbench.servo.video import write_videos

    paths, format = write_videos(run.episodes, recorder, folder, title=title)
    why = "" if format == "mp4" else " (no ffmpeg on the PATH for MP4)"
    count = f"{len(paths)} episode video" + ("" if len(paths) == 1 else "s")
    notice(f"wrote {count} to {folder} as {format.upper()}{why}")


def _print_summary(run: Any, scenario: str) -> None:
    s = run.summary()

    def stat(key: str, unit: str) -> str:
        v = s[key]
        return f"{v['mean']:.4g} ± {v['std']:.4g} {unit} (median {v['median']:.4g})"

    pe_low, pe_high = s["final_pe_ci"]
    rate_low, rate_high = s["convergence_rate_ci"]
    lines = [
        f"method {run.method}, scenario {scenario}{' perturbed' if run.perturbation else ''} "
        f"({run.starts} starts), {s['n']} episodes × "
        f"{run.settings.steps} steps, λ {run.settings.gain:g}, dt {run.settings.dt:g}",
        f"  start PE  {stat('start_pe', 'm')}",
        f"  final PE  {stat('final_pe', 'm')}, mean 95 % CI [{pe_low:.4g}, {pe_high:.4g}]",
        f"  start RE  {stat('start_re', 'rad')}",
        f"  final RE  {stat('final_re', 'rad')}",
        f"  converged {s['convergence_rate']:.0%} (95 % CI {rate_low:.0%}–{rate_high:.0%}), "
        f"diverged {s['divergence_rate']:.0%}, ended closer {s['closer_rate']:.0%}",
        f"  {run.steps_per_s:.1f} episode-steps/s, {run.wall_s:.1f} s",
    ]
    # What went wrong in how many episodes, and the first one's reason, so it is not hidden:
    # an arm that could not follow, a policy that failed, steps lost to too few matches.
    problems = [
        ("blocked", lambda e: e.blocked, f"{s['blocked_rate']:.0%} by the arm", "blocked_reason"),
        ("failed", lambda e: e.failed, f"{s['failure_rate']:.0%}", "failed_reason"),
        ("lost", lambda e: e.lost_steps, f"{s['lost_rate']:.0%} of the steps", "lost_reason"),
    ]
    for label, hit, share, reason in problems:
        episodes = [e for e in run.episodes if hit(e)]
        if not episodes:
            continue
        where = f", in {len(episodes)} episodes" if label == "lost" else ""
        first = episodes[0]
        lines.insert(
            -1,
            f"  {label:<9} {share}{where} (episode {first.index}: {getattr(first, reason)})",
        )
    sys.stdout.write("\n".join(lines) + "\n")


def add_commands(subparsers: Any) -> None:
    """Add the ``servo`` command to the top-level ``vsbench`` parser."""
    from vsbench.offsets import PRESETS, START_DISTRIBUTIONS

    servo = subparsers.add_parser(
        "servo",
        help="run closed-loop PBVS episodes with a method",
        description="Servo a camera from offsets drawn from a scenario to the reference pose, "
        "acting on a method's pose estimates; print final errors and convergence.",
    )
    servo.add_argument("--scene", default="tabletop", help="scene name (default tabletop)")
    servo.add_argument("--method", required=True, help="method name, e.g. oracle, lsd_only")
    servo.add_argument(
        "--checkpoint", metavar="RUN", help="the artifact folder the method's fit wrote"
    )
    servo.add_argument(
        "--scenario",
        help=f"start offsets: a preset ({', '.join(PRESETS)}) or AXIS=MIN:MAX,... "
        "(default: the scene's, proximal; real in an arm scene)",
    )
    servo.add_argument(
        "--range", action="append", metavar="AXIS=MIN:MAX", help="override one scenario limit"
    )
    servo.add_argument(
        "--episodes",
        type=positive_int("--episodes"),
        help="episodes to servo (default: the scene's, 100; 10 in an arm scene)",
    )
    servo.add_argument("--steps", type=positive_int("--steps"), default=200)
    servo.add_argument("--size", type=positive_int("--size"), help="image side (the method's)")
    servo.add_argument("--gain", type=float, default=1.0, help="λ in 1/s (default 1)")
    servo.add_argument("--dt", type=float, default=0.1, help="time step in s (default 0.1)")
    servo.add_argument("--max-linear", type=float, help="cap on ‖v‖ in m/s")
    servo.add_argument("--max-angular", type=float, help="cap on ‖ω‖ in rad/s")
    servo.add_argument(
        "--converge-pe", type=float, default=0.01, help="converged below this PE (m; 0.01)"
    )
    servo.add_argument(
        "--converge-re-deg", type=float, default=1.0, help="converged below this RE (degrees; 1)"
    )
    servo.add_argument(
        "--stop-at-convergence", action="store_true", help="drop converged episodes early"
    )
    servo.add_argument(
        "--starts",
        choices=START_DISTRIBUTIONS,
        default="uniform",
        help="start offsets uniform within the scenario's limits (default, the paper's "
        "protocol) or drawn as the datasets draw them (mixture: half near the goal)",
    )
    servo.add_argument(
        "--perturbed",
        action="store_true",
        help="the same episodes in the scene's perturbed variant (tabletop_perturbed): the "
        "reference under other light with the distractors elsewhere, and mid-episode a "
        "lighting change, an occluder crossing the view and blur (docs/servo.md)",
    )
    servo.add_argument("--seed", type=int, default=0, help="seed of offsets and scenes (0)")
    servo.add_argument(
        "--workers",
        type=positive_int("--workers"),
        help="render processes (default: the number of cores; 1 renders in this process)",
    )
    servo.add_argument(
        "--recipe",
        help="the method's recipe whose run-time corrections apply: vsbench (default) or paper "
        "(vsbench plugins show METHOD lists them)",
    )
    servo.add_argument(
        "--randomization",
        metavar="SPEC",
        help="scene randomization, e.g. no_goal for the paper's fixed goal (default: all on)",
    )
    servo.add_argument(
        "--option", action="append", metavar="KEY=VALUE", help="a method option, e.g. noise_t=0.01"
    )
    servo.add_argument(
        "--plots",
        metavar="DIR",
        help="write figures (PNG) here: the first --plot-limit episodes' (episode-NNN.png) and "
        "the run's convergence domain, the converged share by start translation and rotation "
        "error (convergence-domain.png)",
    )
    servo.add_argument(
        "--plot-limit",
        metavar="N",
        type=positive_int("--plot-limit"),
        default=4,
        help="episodes with a figure of their own (default 4)",
    )
    servo.add_argument(
        "--video", metavar="DIR", help="write episode videos here (MP4 with ffmpeg, else GIF)"
    )
    servo.add_argument("--video-limit", type=positive_int("--video-limit"), default=4)
    servo.add_argument("--out", metavar="FILE", help="write the full run with traces (JSON)")
    servo.add_argument("--json", action="store_true", help="machine-readable output")
    servo.set_defaults(handler=cmd_servo)
