"""``cnn_dvs``: lsd_only's CNN far from the goal (PBVS on its pose estimate), photometric
visual servoing near it: the learned method's convergence domain, the classical one's
precision."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.api import (
    DEFAULT_ENCODER,
    MODE_LSD,
    MODE_SSD,
    POSE_RECIPES,
    Estimate,
    Method,
    NetworkPolicy,
    Observation,
    Profile,
    UsageError,
    load_networks,
    with_recipe,
)
from vsbench_classical.dvs import BLUR, INTERACTION, LEVELS, MU

if TYPE_CHECKING:
    import numpy as np

    from vsbench.api import Network
    from vsbench_classical.dvs import DvsPolicy

SWITCH_RULES = ("pose", "photometric")


class CnnDvsPolicy(NetworkPolicy):
    """Per episode: the CNN's estimate through the PBVS law while far, DVS once near. ``near``
    by the CNN's estimated offset (``rule="pose"``: ‖t̂‖ < ``near_t`` m and ‖θ̂u‖ <
    ``near_r`` rad) or by the photometric error (``rule="photometric"``: below
    ``near_photometric``); with ``latch`` an episode that went near stays with DVS. The mode
    is ``lsd`` while the CNN leads and ``ssd`` once DVS does."""

    needs_depth = True

    def __init__(
        self,
        networks: dict[str, Network],
        dvs: DvsPolicy,
        corrections: dict[str, bool],
        render_size: int | None = None,
        **rule: Any,
    ) -> None:
        super().__init__(
            networks, **corrections, **rule, dvs=dvs.describe(), render_size=render_size
        )
        self.dvs = dvs
        self.rule = rule
        self.near: Any = None
        # The episodes render at ``render_size`` where given, so that DVS sees every pixel of
        # the larger image; the CNN sees them shrunk to the size it was trained at.
        self.network_size = self.image_size
        if render_size is not None:
            if self.network_size is not None and render_size < self.network_size:
                raise UsageError(
                    f"cnn_dvs render_size must be at least the CNN's {self.network_size}, "
                    f"got {render_size}"
                )
            self.image_size = render_size

    def _for_network(self, images: np.ndarray) -> np.ndarray:
        """``images`` at the CNN's size (area-averaged), or as they are where they already are."""
        import cv2
        import numpy as np

        size = self.network_size
        if size is None or images.shape[1:3] == (size, size):
            return images
        return np.stack([cv2.resize(i, (size, size), interpolation=cv2.INTER_AREA) for i in images])

    def start(self, references: np.ndarray) -> None:
        import numpy as np

        super().start(self._for_network(references))
        self.dvs.start(references)
        self.near = np.zeros(len(references), dtype=bool)

    def estimate(self, observation: Observation) -> Estimate:
        import numpy as np

        from vsbench.api import pbvs_velocity

        b = len(observation.episodes)
        near = self.near[observation.episodes].copy()
        velocity = np.zeros((b, 6))
        far_rows = np.nonzero(~near)[0]
        if far_rows.size:
            seen = _rows(observation, far_rows)
            seen = replace(
                seen,
                current=self._for_network(seen.current),
                reference=self._for_network(seen.reference),
            )
            pose = self.pose("lsd", seen)
            if self.rule["rule"] == "pose":
                close = (np.linalg.norm(pose[:, :3], axis=1) < self.rule["near_t"]) & (
                    np.linalg.norm(pose[:, 3:], axis=1) < self.rule["near_r"]
                )
            else:
                close = observation.photometric[far_rows] < self.rule["near_photometric"]
            near[far_rows[close]] = True
            v, w = pbvs_velocity(pose, 1.0)
            velocity[far_rows] = np.concatenate([v, w], axis=1)
        if self.rule["latch"]:
            self.near[observation.episodes] = near
        failed = [""] * b
        near_rows = np.nonzero(near)[0]
        if near_rows.size:
            answer = self.dvs.estimate(_rows(observation, near_rows))
            velocity[near_rows] = answer.velocity
            for i, reason in zip(near_rows, answer.failed, strict=True):
                failed[i] = reason
        mode = np.where(near, MODE_SSD, MODE_LSD)
        return Estimate(np.zeros((b, 6)), mode, velocity=velocity, failed=failed)


def _rows(observation: Observation, rows: np.ndarray) -> Observation:
    """The observation of the episodes at ``rows`` alone."""
    depth, camera = observation.reference_depth, observation.intrinsics
    return Observation(
        observation.current[rows],
        observation.reference[rows],
        observation.episodes[rows],
        observation.photometric[rows],
        observation.step,
        observation.truth[rows],
        intrinsics=None if camera is None else camera[rows],
        reference_depth=None if depth is None else depth[rows],
    )


class CnnDvs(Method):
    """lsd_only's CNN (the same shared training) leads from far; photometric visual
    servoing (``dvs``) takes over near the goal, by the CNN's estimated offset or the
    photometric error."""

    name = "cnn_dvs"
    needs_depth = True
    datasets = ("lsd",)
    recipes = POSE_RECIPES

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
        """Train (or reuse lsd_only's) ``lsd/`` on the LSD pairs; ``settings`` as lsd_only's."""
        from vsbench.api import shared_pose_training

        self.require_data(data)
        out = Path(out)
        shared_pose_training(
            encoder, data["lsd"], out / "lsd", profile, seed, **with_recipe(settings)
        )
        return self.write_artifact(out, {"encoder": encoder, "networks": ["lsd"]})

    def policy(
        self,
        artifact: Path | None,
        *,
        rule: str = "pose",
        near_t: float = 0.02,
        near_r: float = 0.035,
        near_photometric: float = 0.002,
        latch: bool = True,
        interaction: str = INTERACTION,
        mu: float = MU,
        blur: float = BLUR,
        levels: int = LEVELS,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "auto",
        fast: bool = True,
        render_size: int | None = None,
    ) -> CnnDvsPolicy:
        """``rule``: ``pose`` (DVS once the CNN's estimate is within ``near_t`` m and
        ``near_r`` rad) or ``photometric`` (once the photometric error is below
        ``near_photometric``); ``latch``: DVS keeps an episode it took; ``interaction``,
        ``mu``, ``blur``, ``levels``: DVS's options (``vsbench plugins show method dvs``);
        ``calibrate_bias``, ``symmetric``, ``precision``, ``fast``: the CNN's, as lsd_only's;
        ``render_size``: the side the episodes render at (default: the CNN's training size),
        which DVS servos on while the CNN sees each image shrunk to its own size."""
        from vsbench_classical.dvs import Dvs

        self.read_artifact(artifact)
        if rule not in SWITCH_RULES:
            raise UsageError(f"cnn_dvs rule must be one of {', '.join(SWITCH_RULES)}, got {rule!r}")
        for option, value in (
            ("near_t", near_t),
            ("near_r", near_r),
            ("near_photometric", near_photometric),
        ):
            if not isinstance(value, (int, float)) or not value > 0:
                raise UsageError(f"cnn_dvs {option} must be a number > 0, got {value!r}")
        if render_size is not None and (
            isinstance(render_size, bool) or not isinstance(render_size, int) or render_size < 16
        ):
            raise UsageError(f"cnn_dvs render_size must be an integer >= 16, got {render_size!r}")
        dvs = Dvs().policy(None, interaction=interaction, mu=mu, blur=blur, levels=levels)
        networks = load_networks(Path(artifact), ["lsd"], precision, fast)
        networks["lsd"].require("pose", "far expert")
        return CnnDvsPolicy(
            networks,
            dvs,
            {"calibrate_bias": calibrate_bias, "symmetric": symmetric},
            rule=rule,
            near_t=float(near_t),
            near_r=float(near_r),
            near_photometric=float(near_photometric),
            render_size=render_size,
            latch=bool(latch),
        )
