"""The ``servo`` suite task: train a method with its own recipe, then servo it in closed loop.

A servo cell names its method and what it runs on in ``params``:

- ``method``: a registered method (``oracle``, ``lsd_only``, ...);
- ``scenarios``: start-offset presets to servo from (default ``[proximal, distal]``), and
  ``perturbed``: the proximal episodes again in the servo scene's perturbed variant
  (``tabletop_perturbed``; ``vsbench.servo.perturbation``): the reference under other light
  with the distractors elsewhere, and mid-episode a lighting change, an occluder and blur;
- ``episodes``: episodes per scenario (default: the profile's);
- ``size``: the image side of the servo renders for a method whose policy has no trained
  size (the classical ones; default the profile's): ``pbvs_features`` at 224² beside the
  networks' 64², on the same episodes;
- ``starts``: how start offsets are drawn within each scenario's limits, ``uniform`` (the
  default, the paper's protocol) or ``mixture`` (the datasets' draw, half of it near the goal);
- ``data``: the training sets the method needs beyond the cell's ``train`` set (which is its
  ``lsd`` data), each a suite dataset mapping, e.g. ``{ssd: {preset: ssd, seed: 1}}``;
  generated through the data cache at the profile's training size;
- ``fit``: fit settings laid over the cell's recipe (``recipe:``, default ``vsbench``), e.g.
  ``epochs`` or ``swap_fraction``; ``options``: policy options laid over the recipe's;
- ``servo``: servo settings (``gain``, ``dt``, ``max_linear``, ``max_angular``, ...);
- ``transfer``: fine-tune the fitted method's pose heads on a few pairs of another scene
  before servoing, as the paper did for its real UR10 (``vsbench.training.transfer``):
  ``scene`` (required), ``preset`` (default ``real``), ``n`` (pairs, default 100), ``seed``
  (default 1), ``randomization`` (default: every factor on), and ``epochs``, ``batch_size``,
  ``lr`` and ``warmup_steps`` (default 100; 0: none) of the fine-tuning.

The method servos in the scene its training set was rendered in, with that set's
randomization (the extra ``data`` sets take it too unless they name their own); with a
``transfer``, in the transfer set's scene and randomization instead. The profile
gives the image size, the training schedule, the episodes and the steps. Metrics:
``size_mb`` (MiB of saved weights, 2²⁰ bytes), and per scenario ``<scenario>_pe`` / ``_re``
(mean ± std of the final errors; ``_pe`` with a seeded 95 % bootstrap interval of its mean),
``_pe_median``, ``_converged`` (convergence rate, with its 95 % bootstrap interval),
``_closer`` (the share of episodes that ended closer to the goal than they started) and
``_blocked`` (the share an arm could not follow to the end).

Beside the metrics, the result's provenance keeps, per scenario, the start and final errors
and the outcome of every episode (``episodes``: ``{scenario: {start_pe, start_re, final_pe,
final_re, converged, failed}}``, one list each in episode order, m and rad), and the scene's
description (``runs.<scenario>.scene``): what a board's convergence-domain figure and its
episode-by-episode comparisons are drawn from, since a board is rendered from stored results.

The cell's ``seed`` seeds its scene and episodes; its training (fit and transfer) takes
``training_seed`` where the cell has one, so a row trained under several seeds servos the same
episodes.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.errors import UsageError
from vsbench.suites.results import MetricValue

if TYPE_CHECKING:
    from vsbench.servo.metrics import Episode
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.spec import CellSpec
    from vsbench.suites.tasks import Outcome, Stage

PARAMS = (
    "method",
    "scenarios",
    "episodes",
    "size",
    "starts",
    "data",
    "fit",
    "options",
    "servo",
    "transfer",
)
TRANSFER_PARAMS = (
    "scene",
    "preset",
    "n",
    "seed",
    "randomization",
    "epochs",
    "batch_size",
    "lr",
    "warmup_steps",
)
TUNING_PARAMS = ("epochs", "batch_size", "lr", "warmup_steps")
TRANSFER_DEFAULTS = {"preset": "real", "n": 100, "seed": 1}
DEFAULT_SCENARIOS = ("proximal", "distal")
DEFAULT_STARTS = "uniform"
PLOTTED_EPISODES = 2
SERVO_SCENE = "tabletop"  # the scene every servo cell runs in


def _params(cell: CellSpec, profile: str | None = None) -> dict[str, Any]:
    """The cell's params, with its ``profile_params`` for ``profile`` merged in."""
    params = cell.params if profile is None else cell.params_for(profile)
    unknown = sorted(set(params) - set(PARAMS))
    if unknown:
        raise UsageError(
            f"cell {cell.id}: unknown servo param '{unknown[0]}' (allowed: {', '.join(PARAMS)})"
        )
    if "method" not in params:
        raise UsageError(f"cell {cell.id}: a servo cell needs params.method")
    return dict(params)


def transfer_plan(cell: CellSpec, params: dict[str, Any], profile: Any) -> tuple[Any, Any] | None:
    """The transfer set's generation spec and the fine-tuning settings of a cell with
    ``params.transfer`` (None without one); a one-line UsageError for a bad one."""
    from vsbench.data.generate import make_spec
    from vsbench.training.transfer import TransferSettings

    if "transfer" not in params:
        return None
    given = params["transfer"]
    if not isinstance(given, dict) or "scene" not in given:
        raise UsageError(f"cell {cell.id}: params.transfer needs a scene, e.g. {{scene: ur10e}}")
    unknown = sorted(set(given) - set(TRANSFER_PARAMS))
    if unknown:
        raise UsageError(
            f"cell {cell.id}: unknown transfer param '{unknown[0]}' "
            f"(allowed: {', '.join(TRANSFER_PARAMS)})"
        )
    merged = {**TRANSFER_DEFAULTS, **given}
    spec = make_spec(
        scene=merged["scene"],
        preset=merged["preset"],
        n=merged["n"],
        size=profile.image_size,
        seed=merged["seed"],
        randomization=merged.get("randomization") or None,
    )
    tuning = {k: merged[k] for k in TUNING_PARAMS if k in merged}
    warmup = tuning.get("warmup_steps", 0)
    if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
        raise UsageError(
            f"cell {cell.id}: params.transfer.warmup_steps must be an integer >= 0, got {warmup!r}"
        )
    return spec, TransferSettings(**tuning)


def servo_scene(prepared: PreparedCell, params: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """The scene a servo cell servos in and its randomization: the transfer set's where the
    cell has one, else the training set's."""
    if "transfer" in params:
        return params["transfer"]["scene"], dict(params["transfer"].get("randomization") or {})
    return SERVO_SCENE, _scene_randomization(prepared)


def check_servo(cell: CellSpec) -> list[str]:
    """Every problem with a servo cell's names, without running anything."""
    from vsbench import plugins, recipes
    from vsbench.methods import check_policy_options
    from vsbench.offsets import check_start_distribution, preset_ranges
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.perturbation import PERTURBED, perturbed_scene
    from vsbench.suites.spec import SuiteDataset

    try:
        params = _params(cell)
        method = plugins.get("method", params["method"]).obj
        for profile in [None, *cell.profile_params]:
            merged = _params(cell, profile)
            recipes.resolve(method, cell.recipe, merged.get("fit"), merged.get("options"))
            for name in ("episodes", "size"):
                value = merged.get(name, 1)
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise UsageError(f"params.{name} must be a positive integer, got {value!r}")
        check_policy_options(method, params.get("options", {}))
        from vsbench.profiles import get_profile

        # First: the scene checks below read the transfer's scene, which this requires.
        transfer_plan(cell, params, get_profile("quick"))
        transfer = params.get("transfer")
        scene_name = transfer["scene"] if isinstance(transfer, dict) else SERVO_SCENE
        if method.needs_depth and not getattr(
            plugins.get("scene", scene_name).obj, "renders_depth", False
        ):
            raise UsageError(
                f"method {params['method']} needs the reference image's depth; scene "
                f"{scene_name} cannot render depth"
            )
        for scenario in params.get("scenarios", DEFAULT_SCENARIOS):
            if scenario != PERTURBED:
                preset_ranges(scenario)
                continue
            try:
                perturbed_scene(scene_name)
            except UsageError as error:
                raise UsageError(f"scenario {PERTURBED}: {error}") from None
        check_start_distribution(params.get("starts", DEFAULT_STARTS))
        ServoSettings(**params.get("servo", {}))
        for role, spec in params.get("data", {}).items():
            SuiteDataset(**{"role": "train", **spec})
            if role not in method.datasets:
                raise UsageError(f"method {params['method']} does not train on '{role}' data")
    except (UsageError, TypeError, ValueError) as exc:
        return [str(exc).splitlines()[0]]
    return []


def servo_encoder(cell: CellSpec, profile: Any) -> str | None:
    """The encoder a servo cell's method trains (None for a method that trains none)."""
    from vsbench import plugins
    from vsbench.suites.keys import fit_encoder

    params = _params(cell, profile.name)
    method = plugins.get("method", params["method"]).obj
    if not method.datasets:
        return None
    return cell.encoder or fit_encoder(method, cell, params)


def _training_data(prepared: PreparedCell, method: Any, params: dict[str, Any]) -> dict[str, Path]:
    from vsbench.suites import datasets
    from vsbench.suites.spec import SuiteDataset

    data: dict[str, Path] = {}
    for role in method.datasets:
        if role in params.get("data", {}):
            randomization = _scene_randomization(prepared)
            spec = SuiteDataset(
                **{"role": "train", "randomization": randomization, **params["data"][role]}
            )
            data[role] = datasets.ensure(spec, prepared.profile).path
        elif role == "lsd":
            data[role] = prepared.datasets["train"]
        else:
            raise UsageError(
                f"cell {prepared.cell.id}: method {method.name} needs '{role}' data "
                f"(add params.data.{role})"
            )
    return data


def _scene_randomization(prepared: PreparedCell) -> dict[str, Any]:
    """The randomization of the cell's training set, which the servo scene also takes."""
    train = prepared.config.get("datasets", {}).get("train") or {}
    return dict(train.get("randomization") or {})


def _interval(ci: list[float] | None) -> dict[str, float]:
    """``ci_low`` / ``ci_high`` of a finite interval; none for a NaN one (diverged PEs)."""
    if ci is None or not all(math.isfinite(v) for v in ci):
        return {}
    return {"ci_low": ci[0], "ci_high": ci[1]}


def _scenario_metrics(name: str, summary: dict[str, Any]) -> dict[str, MetricValue]:
    n = int(summary["n"])
    pe, re = summary["final_pe"], summary["final_re"]
    pe_ci, rate_ci = _interval(summary["final_pe_ci"]), _interval(summary["convergence_rate_ci"])
    return {
        f"{name}_pe": MetricValue(value=pe["mean"], spread=pe["std"], n=n, **pe_ci),
        f"{name}_re": MetricValue(value=re["mean"], spread=re["std"], n=n),
        f"{name}_pe_median": MetricValue(value=pe["median"], n=n),
        f"{name}_converged": MetricValue(value=summary["convergence_rate"], n=n, **rate_ci),
        f"{name}_closer": MetricValue(value=summary["closer_rate"], n=n),
        f"{name}_blocked": MetricValue(value=summary["blocked_rate"], n=n),
        f"{name}_failed": MetricValue(value=summary["failure_rate"], n=n),
        f"{name}_lost": MetricValue(value=summary["lost_rate"], n=n),
    }


def run_servo(prepared: PreparedCell, stage: Stage) -> Outcome:
    """Fit the cell's method, servo it from every scenario, and score the episodes."""
    from vsbench import plugins, recipes
    from vsbench.atomic import write_json_atomic
    from vsbench.methods import weights_bytes
    from vsbench.servo.control import ServoSettings
    from vsbench.servo.perturbation import PERTURBED, limits_of, perturbed_scene
    from vsbench.servo.plots import plot_run
    from vsbench.servo.render_pool import default_workers
    from vsbench.servo.runner import run_episodes

    cell, profile = prepared.cell, prepared.profile
    params = _params(cell, profile.name)
    method = plugins.get("method", params["method"]).obj()
    settings = ServoSettings(**{**params.get("servo", {}), "steps": profile.steps})
    artifact = prepared.folder / "artifact"
    if artifact.exists():  # what a killed attempt left behind
        shutil.rmtree(artifact)
    stage("train")
    recipe = cell.recipe or recipes.DEFAULT_RECIPE
    fit_settings, options = recipes.resolve(
        type(method), recipe, params.get("fit"), params.get("options")
    )
    if cell.encoder:
        fit_settings["encoder"] = cell.encoder
    training_seed = cell.seed if cell.training_seed is None else cell.training_seed
    method.fit(
        _training_data(prepared, method, params),
        artifact,
        profile=profile,
        seed=training_seed,
        **fit_settings,
    )
    transfer = None
    plan = transfer_plan(cell, params, profile)
    if plan is not None:
        from vsbench.data.generate import generate_dataset
        from vsbench.training.transfer import transfer_heads

        stage("transfer")
        pairs = generate_dataset(plan[0], workers=profile.data_workers, progress=False)
        fitted, artifact = artifact, prepared.folder / "transferred"
        if artifact.exists():
            shutil.rmtree(artifact)
        transfer = transfer_heads(fitted, pairs, artifact, settings=plan[1], seed=training_seed)
    policy = method.policy(artifact, **options)
    scene_name, randomization = servo_scene(prepared, params)
    metrics = {"size_mb": MetricValue(value=weights_bytes(artifact) / 2**20)}
    starts = params.get("starts", DEFAULT_STARTS)
    runs: dict[str, Any] = {}
    episodes: dict[str, dict[str, list]] = {}
    for scenario in params.get("scenarios", DEFAULT_SCENARIOS):
        stage(f"servo {scenario}")
        size = policy.image_size or int(params.get("size", profile.image_size))
        perturbed = scenario == PERTURBED
        scene_cls = (
            perturbed_scene(scene_name) if perturbed else plugins.get("scene", scene_name).obj
        )
        with scene_cls(seed=cell.seed, randomization=randomization, size=size) as scene:
            run = run_episodes(
                scene,
                policy,
                limits_of(scenario),
                int(params.get("episodes", profile.episodes)),
                settings,
                seed=cell.seed,
                method=method.name,
                # The images, and so the run, are the same for any number of render workers.
                workers=default_workers(),
                starts=starts,
                perturbed=perturbed,
            )
        record = run.to_dict(traces=True)
        write_json_atomic(prepared.folder / f"servo-{scenario}.json", record)
        plot_run(run.episodes, prepared.folder / "plots" / scenario, cell.id, PLOTTED_EPISODES)
        metrics.update(_scenario_metrics(scenario, run.summary()))
        runs[scenario] = {
            "wall_s": run.wall_s,
            "steps_per_s": run.steps_per_s,
            "scene": record["scene"],
        }
        episodes[scenario] = episode_outcomes(run.episodes)
    provenance = {
        "method": method.name,
        "recipe": {"name": recipe, "fit": fit_settings, "policy": options},
        "artifact": str(artifact),
        "transfer": transfer,
        "scene": {"name": scene_name, "randomization": randomization},
        "policy": policy.describe(),
        "servo": settings.to_dict(),
        "starts": starts,
        "runs": runs,
        "episodes": episodes,
    }
    return metrics, provenance


def episode_outcomes(episodes: list[Episode]) -> dict[str, list]:
    """The start and final errors (m, rad), convergence and failure of each episode, a column
    each: a few kB per scenario, where the full traces (``servo-<scenario>.json``) stay in the
    cell's folder. Boards compare rows episode by episode from these."""
    return {
        "start_pe": [e.start_pe for e in episodes],
        "start_re": [e.start_re for e in episodes],
        "final_pe": [e.final_pe for e in episodes],
        "final_re": [e.final_re for e in episodes],
        "converged": [e.converged for e in episodes],
        "failed": [e.failed for e in episodes],
    }
