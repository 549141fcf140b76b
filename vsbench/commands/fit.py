"""``vsbench fit``: fit a method into an artifact that ``vsbench servo --checkpoint`` runs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vsbench.errors import UsageError

# The training sets a method is fitted on, by role: those of the switching suite (the LSD set
# on seed 0, the SSD set on seed 1), so that fitting here shares their data and networks.
DATA_SEEDS = {"lsd": 0, "ssd": 1}


def cmd_fit(args: argparse.Namespace) -> int:
    from vsbench import plugins, recipes
    from vsbench.commands.servo import parse_options
    from vsbench.profiles import get_profile

    plugins.get("method", args.method)
    profile = get_profile(args.profile)
    given = parse_options(args.param, flag="--param", example="epochs=2")
    if args.encoder:
        plugins.get("encoder", args.encoder)
        given["encoder"] = args.encoder
    out = fit_method(
        args.method,
        Path(args.out),
        profile,
        recipe=args.recipe,
        settings=given,
        scene=args.scene,
        randomization=_randomization(args.randomization),
        seed=args.seed,
    )
    print(
        f"{args.method} fitted into {out} (profile {profile.name}, recipe "
        f"{args.recipe or recipes.DEFAULT_RECIPE}); servo it with: vsbench servo --method "
        f"{args.method} --checkpoint {out}"
    )
    return 0


def fit_method(
    method: str,
    out: Path,
    profile: Any,
    *,
    recipe: str | None = None,
    settings: dict[str, Any] | None = None,
    scene: str = "tabletop",
    randomization: dict[str, Any] | None = None,
    seed: int = 0,
) -> Path:
    """Fit ``method`` into the artifact folder ``out`` on the switching suite's training sets
    at ``profile``'s size (rendered, or reused from the cache), with ``recipe``'s settings and
    ``settings`` over them. Every setting is checked before anything renders."""
    from vsbench import plugins, recipes
    from vsbench.offsets import PRESETS
    from vsbench.suites import datasets
    from vsbench.suites.spec import SuiteDataset

    method_cls = plugins.get("method", method).obj
    resolved, _ = recipes.resolve(method_cls, recipe, dict(settings or {}), None)
    unknown = [role for role in method_cls.datasets if role not in PRESETS]
    if unknown:
        raise UsageError(
            f"method {method} trains on '{unknown[0]}' data, which vsbench fit cannot "
            "make (no offset preset of that name): fit it in a suite with params.data"
        )
    data = {}
    for role in method_cls.datasets:
        spec = SuiteDataset(
            scene=scene,
            preset=role,
            role="train",
            seed=DATA_SEEDS.get(role, 0),
            randomization=dict(randomization or {}),
        )
        data[role] = datasets.ensure(spec, profile).path
    return method_cls().fit(data, Path(out), profile=profile, seed=seed, **resolved)


def _randomization(text: str | None) -> dict[str, Any]:
    """``--randomization`` as a suite dataset's mapping (empty: the scene's default)."""
    if not text:
        return {}
    from vsbench.scenes import Randomization

    return Randomization.parse(text).to_dict()


def add_commands(subparsers: Any) -> None:
    """Add the ``fit`` command to the top-level ``vsbench`` parser."""
    from vsbench.profiles import DEFAULT_PROFILE, profile_help

    fit = subparsers.add_parser(
        "fit",
        help="fit a method into an artifact for vsbench servo",
        description="Render (or reuse) the training sets a method needs at the profile's size "
        "(its LSD set as the switching suite's, seed 0; its SSD set, seed 1), fit the method "
        "on them with its recipe, and write its artifact to --out. Shared networks and "
        "datasets come from the cache, as in a suite.",
    )
    fit.add_argument("--method", required=True, help="method name, e.g. lsd_only, cnn_switch")
    fit.add_argument("--out", required=True, metavar="DIR", help="the artifact folder to write")
    fit.add_argument(
        "--profile", default=DEFAULT_PROFILE, help=f"size of the run: {profile_help()}"
    )
    fit.add_argument("--recipe", help="the method's recipe: vsbench (default) or paper")
    fit.add_argument("--encoder", help="the encoder to train (default: the method's)")
    fit.add_argument(
        "--param",
        action="append",
        metavar="KEY=VALUE",
        help="a fit setting laid over the recipe, e.g. epochs=2 (repeatable)",
    )
    fit.add_argument("--scene", default="tabletop", help="scene of the training sets (tabletop)")
    fit.add_argument(
        "--randomization", metavar="SPEC", help="their randomization (default: all on)"
    )
    fit.add_argument("--seed", type=int, default=0, help="training seed (0)")
    fit.set_defaults(handler=cmd_fit)
