"""The switching methods of the paper, each a training recipe plus a run-time policy.

Every ``fit`` writes its networks as run folders under the artifact folder (``lsd/``, ``ssd/``,
``comb/``, ``classifier/``, ``joint/``) beside ``method.json``, which names the method and
holds any calibrated setting. torch and the training stack load inside the methods only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vsbench.errors import UsageError
from vsbench.methods import MODE_SSD, Method, Observation
from vsbench_methods.networks import CnnPolicy, Network
from vsbench_methods.policies import ImplicitPolicy, SinglePolicy, SwitchPolicy
from vsbench_methods.shared import dataset_key, shared_training

DEFAULT_ENCODER = "ours_resnet18"


# Training defaults of every learned method's recipe (a method's ``fit`` overrides win):
# swapped and zero-offset pairs, free to make (no renders), measured in docs/servo.md.
AUGMENTATION = {"swap_fraction": 0.4, "zero_fraction": 0.1}


def _recipe(settings: dict[str, Any]) -> dict[str, Any]:
    return {**AUGMENTATION, **settings}


def _without_none(settings: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in settings.items() if v is not None}


def _need(method: str, data: dict[str, Path], roles: tuple[str, ...]) -> None:
    missing = [role for role in roles if role not in data]
    if missing:
        raise UsageError(
            f"method {method} trains on {', '.join(roles)} data; missing: {', '.join(missing)}"
        )


def _train_pose(
    encoder: str,
    data: Path,
    out: Path,
    profile: Any,
    seed: int,
    init_from: tuple[Path, dict[str, Any]] | None = None,
    **settings: Any,
) -> dict[str, Any]:
    """Train (or reuse, see ``shared_training``) a pose regressor into run folder ``out``.

    ``init_from``: ``(run folder, its identity)`` of a regressor to start from. Returns the
    identity of this training, for a later one to start from it."""
    from vsbench.training.profiles import get_profile
    from vsbench.training.train import train

    schedule = get_profile(profile) if isinstance(profile, str) else profile
    identity = {
        "kind": "pose",
        "encoder": encoder,
        "data": dataset_key(data),
        "profile": schedule.to_dict(),
        "seed": seed,
        "settings": {k: str(v) if isinstance(v, Path) else v for k, v in settings.items()},
        "init_from": None if init_from is None else init_from[1],
    }
    start = None if init_from is None else init_from[0]

    def run(folder: Path) -> None:
        train(
            encoder,
            data,
            folder,
            profile=schedule,
            seed=seed,
            progress=False,
            init_from=start,
            **settings,
        )

    shared_training(identity, out, run)
    return identity


def _lsd_then_ssd(
    encoder: str,
    data: dict[str, Path],
    out: Path,
    profile: Any,
    seed: int,
    ssd_from_lsd: bool,
    ssd_epochs: int | None,
    settings: dict[str, Any],
) -> None:
    """The two regressors of a switch: ``lsd/`` on LSD pairs, then ``ssd/`` on SSD pairs,
    fine-tuned from the LSD one when ``ssd_from_lsd`` (from scratch at CPU scale, the SSD
    regressor barely learns: its small labels carry little signal), for ``ssd_epochs``
    (default: the schedule's)."""
    lsd = _train_pose(encoder, data["lsd"], out / "lsd", profile, seed, **settings)
    start = (out / "lsd", lsd) if ssd_from_lsd else None
    ssd_settings = _without_none({**settings, "epochs": ssd_epochs or settings.get("epochs")})
    _train_pose(encoder, data["ssd"], out / "ssd", profile, seed + 1, start, **ssd_settings)


def combined(lsd: Path, ssd: Path) -> Path:
    """LSD + SSD in one dataset, in the dataset cache (made once per pair of sources)."""
    from vsbench.data import format as fmt
    from vsbench.data.cache import content_key, datasets_dir
    from vsbench.data.combine import combine_datasets

    keys = [fmt.read_manifest(Path(p))["key"] for p in (lsd, ssd)]
    return combine_datasets([lsd, ssd], datasets_dir() / f"combined-{content_key(keys)}")


def _networks(artifact: Path, names: list[str], precision: str) -> dict[str, Network]:
    return {name: Network(artifact / name, precision) for name in names}


# --------------------------------------------------------------------------- methods


class LsdOnly(Method):
    """One CNN trained on LSD pairs (the paper's "LSD only")."""

    name = "lsd_only"
    datasets = ("lsd",)

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        encoder: str = DEFAULT_ENCODER,
        profile: Any = "quick",
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        _need(self.name, data, self.datasets)
        out = Path(out)
        _train_pose(encoder, data["lsd"], out / "lsd", profile, seed, **_recipe(settings))
        return self.write_artifact(out, {"encoder": encoder, "networks": ["lsd"]})

    def policy(
        self,
        artifact: Path | None,
        *,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "32-true",
    ) -> CnnPolicy:
        self.read_artifact(artifact)
        nets = _networks(Path(artifact), ["lsd"], precision)
        nets["lsd"].require("pose", "pose regressor")
        return SinglePolicy(nets, calibrate_bias, symmetric)


class Comb(Method):
    """One CNN trained on LSD and SSD pairs together (the paper's "Comb")."""

    name = "comb"
    datasets = ("lsd", "ssd")

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        encoder: str = DEFAULT_ENCODER,
        profile: Any = "quick",
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        _need(self.name, data, self.datasets)
        out = Path(out)
        both = combined(data["lsd"], data["ssd"])
        _train_pose(encoder, both, out / "comb", profile, seed, **_recipe(settings))
        return self.write_artifact(out, {"encoder": encoder, "networks": ["comb"]})

    def policy(
        self,
        artifact: Path | None,
        *,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "32-true",
    ) -> CnnPolicy:
        self.read_artifact(artifact)
        nets = _networks(Path(artifact), ["comb"], precision)
        nets["comb"].require("pose", "pose regressor")
        return SinglePolicy(nets, calibrate_bias, symmetric)


def calibrate_threshold(lsd: Path, ssd: Path, max_pairs: int = 4000) -> dict[str, float]:
    """The photometric-error threshold that best separates SSD from LSD training pairs.

    For up to ``max_pairs`` pairs of each training set, the photometric error of (I, I*) is
    computed; the threshold maximizes the balanced accuracy of "error below the threshold ⇔
    an SSD pair". Returns the threshold, that accuracy and the two sets' median errors.
    """
    from vsbench.data.dataset import load_dataset
    from vsbench.servo.metrics import photometric_error

    def errors(path: Path) -> np.ndarray:
        ds = load_dataset(path)
        picks = np.linspace(0, len(ds) - 1, min(len(ds), max_pairs)).round().astype(int)
        pairs = np.stack([ds.pair(int(i)) for i in np.unique(picks)])
        return photometric_error(pairs[:, 0], pairs[:, 1])

    small, large = errors(ssd), errors(lsd)
    candidates = np.unique(np.concatenate([small, large]))
    cuts = np.concatenate([candidates, [candidates[-1] * 1.0001 + 1e-12]])
    # Balanced accuracy of "SSD ⇔ error < cut" for every cut, from sorted counts.
    below_small = np.searchsorted(np.sort(small), cuts, side="left") / len(small)
    below_large = np.searchsorted(np.sort(large), cuts, side="left") / len(large)
    accuracy = 0.5 * (below_small + (1.0 - below_large))
    best = int(np.argmax(accuracy))
    return {
        "threshold": float(cuts[best]),
        "balanced_accuracy": float(accuracy[best]),
        "median_ssd": float(np.median(small)),
        "median_lsd": float(np.median(large)),
    }


class VanillaSwitch(Method):
    """Two CNNs (LSD, SSD): the SSD one takes over below a photometric-error threshold.

    The paper's "Vanilla-switch". ``fit`` calibrates the threshold with ``calibrate_threshold`` and stores it in
    ``method.json``; ``policy(threshold=...)`` overrides it. The switch latches by default.
    """

    name = "vanilla_switch"
    datasets = ("lsd", "ssd")

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        encoder: str = DEFAULT_ENCODER,
        profile: Any = "quick",
        seed: int = 0,
        ssd_from_lsd: bool = True,
        ssd_epochs: int | None = None,
        **settings: Any,
    ) -> Path:
        _need(self.name, data, self.datasets)
        out = Path(out)
        _lsd_then_ssd(
            encoder, data, out, profile, seed, ssd_from_lsd, ssd_epochs, _recipe(settings)
        )
        calibration = calibrate_threshold(data["lsd"], data["ssd"])
        return self.write_artifact(
            out, {"encoder": encoder, "networks": ["lsd", "ssd"], "calibration": calibration}
        )

    def policy(
        self,
        artifact: Path | None,
        *,
        threshold: float | None = None,
        latch: bool = True,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "32-true",
    ) -> CnnPolicy:
        contents = self.read_artifact(artifact)
        if threshold is None:
            threshold = contents.get("calibration", {}).get("threshold")
        if not isinstance(threshold, (int, float)) or not threshold > 0:
            raise UsageError(
                f"vanilla_switch threshold must be a positive number, got {threshold!r}"
            )
        nets = _networks(Path(artifact), ["lsd", "ssd"], precision)
        for net in nets.values():
            net.require("pose", "pose regressor")

        def decide(observation: Observation) -> np.ndarray:
            return observation.photometric < threshold

        return SwitchPolicy(
            nets, decide, bool(latch), calibrate_bias, symmetric, threshold=float(threshold)
        )


class CnnSwitch(Method):
    """Three CNNs: an LSD/SSD classifier picks one of two regressors at every step.

    The paper's "CNN-switch"."""

    name = "cnn_switch"
    datasets = ("lsd", "ssd")

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        encoder: str = DEFAULT_ENCODER,
        profile: Any = "quick",
        seed: int = 0,
        classifier_weight: float = 1.0,
        classifier_epochs: int | None = None,
        classifier_pairs: int | None = None,
        ssd_from_lsd: bool = True,
        ssd_epochs: int | None = None,
        **settings: Any,
    ) -> Path:
        """``classifier_epochs`` and ``classifier_pairs`` (``max_train_pairs``) apply to the
        classifier alone; ``ssd_epochs`` to the SSD regressor alone."""
        from vsbench_methods.joint import train_joint

        _need(self.name, data, self.datasets)
        out = Path(out)
        _lsd_then_ssd(
            encoder, data, out, profile, seed, ssd_from_lsd, ssd_epochs, _recipe(settings)
        )
        train_joint(
            encoder,
            combined(data["lsd"], data["ssd"]),
            out / "classifier",
            with_pose=False,
            classifier_weight=classifier_weight,
            profile=profile,
            seed=seed + 2,
            **_recipe(
                _without_none(
                    {
                        **settings,
                        "epochs": classifier_epochs or settings.get("epochs"),
                        "max_train_pairs": classifier_pairs or settings.get("max_train_pairs"),
                    }
                )
            ),
        )
        return self.write_artifact(
            out, {"encoder": encoder, "networks": ["lsd", "ssd", "classifier"]}
        )

    def policy(
        self,
        artifact: Path | None,
        *,
        latch: bool = False,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "32-true",
    ) -> CnnPolicy:
        self.read_artifact(artifact)
        nets = _networks(Path(artifact), ["lsd", "ssd", "classifier"], precision)
        nets["lsd"].require("pose", "LSD regressor")
        nets["ssd"].require("pose", "SSD regressor")
        classifier = nets.pop("classifier")
        classifier.require("mode", "classifier")

        def decide(observation: Observation) -> np.ndarray:
            logits = classifier.outputs(observation.current, observation.reference)["mode"]
            return logits.argmax(axis=1) == MODE_SSD

        policy = SwitchPolicy(
            nets, decide, bool(latch), calibrate_bias, symmetric, classifier=str(classifier.run)
        )
        return policy


class ImplicitSwitch(Method):
    """One CNN on LSD + SSD with an auxiliary 2-way domain head, trained jointly.

    The paper's "Implicit-switch": no explicit switch at run time; the domain head's answer is
    reported as the mode."""

    name = "implicit_switch"
    datasets = ("lsd", "ssd")

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        encoder: str = DEFAULT_ENCODER,
        profile: Any = "quick",
        seed: int = 0,
        classifier_weight: float = 0.1,
        **settings: Any,
    ) -> Path:
        from vsbench_methods.joint import train_joint

        _need(self.name, data, self.datasets)
        out = Path(out)
        train_joint(
            encoder,
            combined(data["lsd"], data["ssd"]),
            out / "joint",
            with_pose=True,
            classifier_weight=classifier_weight,
            profile=profile,
            seed=seed,
            **_recipe(settings),
        )
        return self.write_artifact(out, {"encoder": encoder, "networks": ["joint"]})

    def policy(
        self,
        artifact: Path | None,
        *,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "32-true",
    ) -> CnnPolicy:
        self.read_artifact(artifact)
        nets = _networks(Path(artifact), ["joint"], precision)
        nets["joint"].require("pose", "pose head")
        nets["joint"].require("mode", "auxiliary domain head")

        return ImplicitPolicy(nets, calibrate_bias, symmetric)
