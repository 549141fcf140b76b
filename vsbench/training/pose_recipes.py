"""How the learned methods train their pose networks: the recipes' settings, the LSD-then-SSD
pair of a switch, and LSD + SSD joined into one dataset. Every pose regressor is trained once
and shared by the methods that ask for the same one (``vsbench.api.shared_pose_training``),
so a plugin that calls ``train_lsd_then_ssd`` with the ``vsbench`` recipe's settings gets the
very networks the builtin switches train. Plugins reach all of it through ``vsbench.api``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vsbench.data.cache import content_key, datasets_dir
from vsbench.profiles import Profile
from vsbench.recipes import Recipe

DEFAULT_ENCODER = "ours_resnet18"

# The learned methods' recipes. ``vsbench``: the reference code's MSE loss, swapped and
# zero-offset pairs (free to make: no renders), and both run-time corrections, each measured in
# docs/servo.md. ``paper``: as the paper's text says: Eq. 1, the pairs as rendered, no
# corrections, and (for the switches) each regressor trained on its own data from the start.
VSBENCH_FIT = {"loss": "mse", "swap_fraction": 0.4, "zero_fraction": 0.1}
PAPER_FIT = {"loss": "eq1", "swap_fraction": 0.0, "zero_fraction": 0.0}
CORRECTIONS = {"calibrate_bias": True, "symmetric": True}
NO_CORRECTIONS = {"calibrate_bias": False, "symmetric": False}

POSE_RECIPES = {
    "vsbench": Recipe(
        "MSE loss, swapped + zero pairs; bias calibration and the symmetric estimate",
        fit=VSBENCH_FIT,
        policy=CORRECTIONS,
    ),
    "paper": Recipe(
        "the paper's text: Eq. 1 loss, pairs as rendered, no run-time corrections",
        fit=PAPER_FIT,
        policy=NO_CORRECTIONS,
    ),
}
SWITCH_RECIPES = {
    "vsbench": Recipe(
        f"{POSE_RECIPES['vsbench'].description}; the SSD regressor fine-tuned from the LSD one",
        fit={**VSBENCH_FIT, "ssd_from_lsd": True},
        policy=CORRECTIONS,
    ),
    "paper": Recipe(
        f"{POSE_RECIPES['paper'].description}; each regressor trained on its own data alone",
        fit={**PAPER_FIT, "ssd_from_lsd": False},
        policy=NO_CORRECTIONS,
    ),
}


def with_recipe(settings: dict[str, Any]) -> dict[str, Any]:
    """``settings`` over the ``vsbench`` recipe's training choices (what ``fit`` does when
    called without a recipe)."""
    return {**VSBENCH_FIT, **settings}


def without_none(settings: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in settings.items() if v is not None}


def train_lsd_then_ssd(
    encoder: str,
    data: dict[str, Path],
    out: Path,
    profile: Profile,
    seed: int,
    ssd_from_lsd: bool,
    ssd_epochs: int | None,
    settings: dict[str, Any],
) -> None:
    """The two regressors of a switch: ``lsd/`` on LSD pairs, then ``ssd/`` on SSD pairs,
    fine-tuned from the LSD one when ``ssd_from_lsd`` (from scratch at CPU scale, the SSD
    regressor barely learns: its small labels carry little signal), for ``ssd_epochs``
    (default: the schedule's)."""
    from vsbench.training.shared import shared_pose_training

    lsd = shared_pose_training(encoder, data["lsd"], out / "lsd", profile, seed, **settings)
    start = (out / "lsd", lsd) if ssd_from_lsd else None
    ssd_settings = without_none({**settings, "epochs": ssd_epochs or settings.get("epochs")})
    shared_pose_training(
        encoder, data["ssd"], out / "ssd", profile, seed + 1, start, **ssd_settings
    )


def train_switch_networks(
    encoder: str,
    data: dict[str, Path],
    out: Path,
    profile: Profile,
    seed: int,
    classifier: bool = False,
    *,
    ssd_from_lsd: bool = True,
    ssd_epochs: int | None = None,
    classifier_weight: float = 1.0,
    classifier_epochs: int | None = None,
    classifier_pairs: int | None = None,
    **settings: Any,
) -> list[str]:
    """The networks of a switch under ``out``, with ``settings`` over the ``vsbench`` recipe's
    training choices: ``lsd/`` and ``ssd/`` (``train_lsd_then_ssd``, seeds ``seed`` and
    ``seed + 1``) and, with ``classifier``, an LSD/SSD classifier ``classifier/`` trained on
    LSD + SSD (seed ``seed + 2``; ``classifier_epochs`` and ``classifier_pairs``, its
    ``max_train_pairs``, apply to it alone). The very networks ``vanilla_switch``
    (``classifier=False``) and ``cnn_switch`` (``classifier=True``) train for the same
    arguments, shared with them. Returns the folders' names, as ``method.json`` lists them.

    A method whose ``fit`` passes its ``**settings`` here names this function as its
    ``fit_passes_settings_to``: the keyword-only arguments are then its settings too."""
    from vsbench.errors import UsageError
    from vsbench.training.shared import shared_joint_training

    missing = [role for role in ("lsd", "ssd") if role not in data]
    if missing:
        raise UsageError(
            f"the networks of a switch train on lsd and ssd data; missing: {', '.join(missing)}"
        )
    settings = with_recipe(settings)
    train_lsd_then_ssd(encoder, data, out, profile, seed, ssd_from_lsd, ssd_epochs, settings)
    if not classifier:
        return ["lsd", "ssd"]
    classifier_settings = without_none(
        {
            **settings,
            "epochs": classifier_epochs or settings.get("epochs"),
            "max_train_pairs": classifier_pairs or settings.get("max_train_pairs"),
        }
    )
    shared_joint_training(
        encoder,
        combined(data["lsd"], data["ssd"]),
        out / "classifier",
        profile,
        seed + 2,
        with_pose=False,
        classifier_weight=classifier_weight,
        **classifier_settings,
    )
    return ["lsd", "ssd", "classifier"]


def combined(lsd: Path, ssd: Path) -> Path:
    """LSD + SSD in one dataset, in the dataset cache (made once per pair of sources)."""
    from vsbench.data.combine import combine_datasets
    from vsbench.data.format import dataset_key

    keys = [dataset_key(p) for p in (lsd, ssd)]
    return combine_datasets([lsd, ssd], datasets_dir() / f"combined-{content_key(keys)}")
