"""The switching methods: two regressors and a switch between them (``vanilla_switch``,
``cnn_switch``), or one network with an auxiliary domain head (``implicit_switch``).

Every ``fit`` writes its networks as run folders under the artifact folder (``lsd/``, ``ssd/``,
``classifier/``, ``joint/``) beside ``method.json``, which names the method and holds any
calibrated setting (``vanilla_switch``: ``["calibration"]["threshold"]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.api import (
    DEFAULT_ENCODER,
    MODE_SSD,
    POSE_RECIPES,
    SWITCH_RECIPES,
    Method,
    Observation,
    Profile,
    UsageError,
    combined,
    train_switch_networks,
    with_recipe,
)

if TYPE_CHECKING:
    import numpy as np

    from vsbench.api import NetworkPolicy


def calibrate_threshold(lsd: Path, ssd: Path, max_pairs: int = 4000) -> dict[str, float]:
    """The photometric-error threshold that best separates SSD from LSD training pairs.

    For up to ``max_pairs`` pairs of each training set, the photometric error of (I, I*) is
    computed; the threshold maximizes the balanced accuracy of "error below the threshold ⇔
    an SSD pair". Returns the threshold, that accuracy and the two sets' median errors.
    """
    import numpy as np

    from vsbench.api import load_dataset, photometric_error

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

    The paper's "Vanilla-switch". ``fit`` calibrates the threshold with
    ``calibrate_threshold`` and stores it in ``method.json``; ``policy(threshold=...)``
    overrides it. The switch latches by default.
    """

    name = "vanilla_switch"
    recipes = SWITCH_RECIPES
    datasets = ("lsd", "ssd")

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile,
        encoder: str = DEFAULT_ENCODER,
        seed: int = 0,
        ssd_from_lsd: bool = True,
        ssd_epochs: int | None = None,
        **settings: Any,
    ) -> Path:
        self.require_data(data)
        networks = train_switch_networks(
            encoder,
            data,
            Path(out),
            profile,
            seed,
            ssd_from_lsd=ssd_from_lsd,
            ssd_epochs=ssd_epochs,
            **settings,
        )
        calibration = calibrate_threshold(data["lsd"], data["ssd"])
        return self.write_artifact(
            out, {"encoder": encoder, "networks": networks, "calibration": calibration}
        )

    def policy(
        self,
        artifact: Path | None,
        *,
        threshold: float | None = None,
        latch: bool = True,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "auto",
        fast: bool = True,
    ) -> NetworkPolicy:
        from vsbench.api import load_networks
        from vsbench_methods.policies import SwitchPolicy

        contents = self.read_artifact(artifact)
        if threshold is None:
            threshold = contents.get("calibration", {}).get("threshold")
        if not isinstance(threshold, (int, float)) or not threshold > 0:
            raise UsageError(
                f"vanilla_switch threshold must be a positive number, got {threshold!r}"
            )
        nets = load_networks(Path(artifact), ["lsd", "ssd"], precision, fast)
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
    recipes = SWITCH_RECIPES
    datasets = ("lsd", "ssd")
    fit_passes_settings_to = train_switch_networks

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile,
        encoder: str = DEFAULT_ENCODER,
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        """The settings of ``train_switch_networks``: ``classifier_epochs`` and
        ``classifier_pairs`` (``max_train_pairs``) apply to the classifier alone,
        ``ssd_epochs`` to the SSD regressor alone."""
        self.require_data(data)
        networks = train_switch_networks(encoder, data, Path(out), profile, seed, True, **settings)
        return self.write_artifact(out, {"encoder": encoder, "networks": networks})

    def policy(
        self,
        artifact: Path | None,
        *,
        latch: bool = False,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "auto",
        fast: bool = True,
    ) -> NetworkPolicy:
        from vsbench.api import load_networks
        from vsbench_methods.policies import SwitchPolicy

        self.read_artifact(artifact)
        nets = load_networks(Path(artifact), ["lsd", "ssd", "classifier"], precision, fast)
        nets["lsd"].require("pose", "LSD regressor")
        nets["ssd"].require("pose", "SSD regressor")
        classifier = nets.pop("classifier")
        classifier.require("mode", "classifier")

        def decide(observation: Observation) -> np.ndarray:
            logits = classifier.outputs(
                observation.current, observation.reference, observation.episodes
            )["mode"]
            return logits.argmax(axis=1) == MODE_SSD

        policy = SwitchPolicy(
            nets,
            decide,
            bool(latch),
            calibrate_bias,
            symmetric,
            auxiliary={"classifier": classifier},
            classifier=str(classifier.run),
        )
        return policy


class ImplicitSwitch(Method):
    """One CNN on LSD + SSD with an auxiliary 2-way domain head, trained jointly.

    The paper's "Implicit-switch": no explicit switch at run time; the domain head's answer is
    reported as the mode."""

    name = "implicit_switch"
    recipes = POSE_RECIPES
    datasets = ("lsd", "ssd")

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile,
        encoder: str = DEFAULT_ENCODER,
        seed: int = 0,
        classifier_weight: float = 0.1,
        **settings: Any,
    ) -> Path:
        from vsbench.api import shared_joint_training

        self.require_data(data)
        out = Path(out)
        shared_joint_training(
            encoder,
            combined(data["lsd"], data["ssd"]),
            out / "joint",
            profile,
            seed,
            with_pose=True,
            classifier_weight=classifier_weight,
            **with_recipe(settings),
        )
        return self.write_artifact(out, {"encoder": encoder, "networks": ["joint"]})

    def policy(
        self,
        artifact: Path | None,
        *,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "auto",
        fast: bool = True,
    ) -> NetworkPolicy:
        from vsbench.api import load_networks
        from vsbench_methods.policies import ImplicitPolicy

        self.read_artifact(artifact)
        nets = load_networks(Path(artifact), ["joint"], precision, fast)
        nets["joint"].require("pose", "pose head")
        nets["joint"].require("mode", "auxiliary domain head")

        return ImplicitPolicy(nets, calibrate_bias, symmetric)
