"""``dvs``: photometric visual servoing (DVS) on grey images, with the Levenberg–Marquardt law
and an optional Gaussian pyramid, coarse to fine. It trains nothing."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.api import NO_MODE, Estimate, Method, Observation, Policy, Profile, Recipe, UsageError

if TYPE_CHECKING:
    import numpy as np

INTERACTIONS = ("reference", "current", "mean")
# The policy options' defaults, which cnn_dvs's near expert takes too.
INTERACTION, MU, BLUR, LEVELS = "reference", 0.01, 0.0, 3

DVS_RECIPES = {
    "vsbench": Recipe(
        "the interaction matrix at the reference, Levenberg–Marquardt, μ = 0.01, 3 pyramid levels"
    ),
    "paper": Recipe("not in the paper: as the vsbench recipe"),
}


class DvsPolicy(Policy):
    """Camera velocities from the intensity error of every pixel (``photometric.py``).

    Per episode and pyramid level, the reference's grey image, depth, camera matrix and (for
    ``interaction="reference"``) the Levenberg–Marquardt matrix are made once, on the first
    step that sees the episode. An episode starts at the coarsest level and moves one level
    finer when its error there fell below ``level_ratio`` of where it began, or stopped
    falling by 1 % for ``patience`` steps."""

    needs_depth = True

    def __init__(
        self,
        interaction: str = INTERACTION,
        mu: float = MU,
        blur: float = BLUR,
        levels: int = LEVELS,
        level_ratio: float = 0.05,
        patience: int = 5,
    ) -> None:
        self.interaction, self.mu, self.blur = interaction, mu, blur
        self.levels, self.level_ratio, self.patience = levels, level_ratio, patience
        self.references: Any = None
        self.cache: dict[tuple[int, int], dict[str, Any]] = {}
        self.level: dict[int, int] = {}
        self.progress: dict[int, list[float]] = {}  # start, best, steps since best

    def start(self, references: np.ndarray) -> None:
        from vsbench_classical.photometric import grey

        self.references = grey(references, self.blur)
        self.cache, self.level, self.progress = {}, {}, {}

    def _reference(self, episode: int, level: int, depth: Any, camera: Any) -> dict[str, Any]:
        """The episode's reference data at a pyramid level (level 0: full size)."""
        key = (episode, level)
        if key not in self.cache:
            import cv2
            import numpy as np

            from vsbench_classical.photometric import interaction_matrix, lm_matrix, valid_pixels

            image, depth = self.references[episode], np.asarray(depth, dtype=np.float32)
            camera = np.array(camera, dtype=np.float64)
            for _ in range(level):
                image = cv2.pyrDown(image)
                depth = cv2.resize(depth, image.shape[::-1], interpolation=cv2.INTER_NEAREST)
                camera[:2, :2] /= 2.0
                camera[:2, 2] = (camera[:2, 2] + 0.5) / 2.0 - 0.5
            mask = valid_pixels(depth)
            interaction = interaction_matrix(image, depth, camera, mask)
            self.cache[key] = {
                "image": image,
                "depth": depth,
                "camera": camera,
                "mask": mask,
                "interaction": interaction,
                "law": lm_matrix(interaction, self.mu),
            }
        return self.cache[key]

    def _velocity(self, episode: int, current: Any, depth: Any, camera: Any) -> Any:
        """The episode's velocity for λ = 1, or a failure reason (str)."""
        import cv2
        import numpy as np

        from vsbench_classical.photometric import interaction_matrix, lm_matrix

        level = self.level.setdefault(episode, self.levels - 1)
        ref = self._reference(episode, level, depth, camera)
        image = current
        for _ in range(level):
            image = cv2.pyrDown(image)
        error = (image - ref["image"])[ref["mask"]].astype(np.float64)
        if self.interaction == "reference":
            law = ref["law"]
        else:
            seen = interaction_matrix(image, ref["depth"], ref["camera"], ref["mask"])
            law = lm_matrix(
                seen if self.interaction == "current" else 0.5 * (seen + ref["interaction"]),
                self.mu,
            )
        if law is None:
            return "no image gradient to servo on (a blank image?)"
        velocity = -(law @ error)
        if not np.isfinite(velocity).all():
            return "non-finite Levenberg–Marquardt step"
        self._next_level(episode, float(error @ error) / max(len(error), 1))
        return velocity

    def _next_level(self, episode: int, cost: float) -> None:
        """Move the episode one pyramid level finer once its error there has settled."""
        if self.level[episode] == 0:
            return
        start, best, waited = self.progress.setdefault(episode, [cost, cost, 0])
        if cost < 0.99 * best:
            best, waited = cost, 0
        else:
            waited += 1
        if cost < self.level_ratio * start or waited >= self.patience:
            self.level[episode] -= 1
            self.progress.pop(episode)
        else:
            self.progress[episode] = [start, best, waited]

    def estimate(self, observation: Observation) -> Estimate:
        import numpy as np

        from vsbench_classical.photometric import grey

        b = len(observation.episodes)
        current = grey(observation.current, self.blur)
        velocity = np.zeros((b, 6))
        failed = [""] * b
        for i, episode in enumerate(observation.episodes):
            answer = self._velocity(
                int(episode),
                current[i],
                observation.reference_depth[i],
                observation.intrinsics[i],
            )
            if isinstance(answer, str):
                failed[i] = answer
            else:
                velocity[i] = answer
        return Estimate(np.zeros((b, 6)), np.full(b, NO_MODE), velocity=velocity, failed=failed)

    def describe(self) -> dict[str, Any]:
        return {
            "interaction": self.interaction,
            "mu": self.mu,
            "blur": self.blur,
            "levels": self.levels,
            "level_ratio": self.level_ratio,
            "patience": self.patience,
        }


class Dvs(Method):
    """Photometric visual servoing (Collewet & Marchand 2011): every pixel's intensity error
    through the interaction matrix, Levenberg–Marquardt control. Trains nothing; needs the
    reference image's depth from the scene."""

    name = "dvs"
    needs_depth = True
    datasets = ()
    recipes = DVS_RECIPES

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile | None = None,
        encoder: str = "",
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        return self.write_artifact(Path(out), {"models": {}})

    def policy(
        self,
        artifact: Path | None = None,
        *,
        interaction: str = INTERACTION,
        mu: float = MU,
        blur: float = BLUR,
        levels: int = LEVELS,
        level_ratio: float = 0.05,
        patience: int = 5,
    ) -> DvsPolicy:
        """``interaction``: where the interaction matrix is taken, ``reference`` (once per
        episode), ``current`` (the current image's gradients, the reference depth) or
        ``mean`` (of both, as ESM); ``mu``: the Levenberg–Marquardt damping; ``blur``: a
        Gaussian of that many pixels on both images; ``levels``: Gaussian pyramid levels,
        coarse to fine (1: the full image only; 3 took 20 distal starts at 64² from 10 % to
        85 % converged, docs/classical.md), each next level once the error fell below ``level_ratio``
        of its start or stalled for ``patience`` steps."""
        if artifact is not None:
            self.read_artifact(artifact)
        if interaction not in INTERACTIONS:
            raise UsageError(
                f"dvs interaction must be one of {', '.join(INTERACTIONS)}, got {interaction!r}"
            )
        for option, value, low in (("mu", mu, 0.0), ("blur", blur, 0.0)):
            if not isinstance(value, (int, float)) or not value >= low:
                raise UsageError(f"dvs {option} must be a number >= {low:g}, got {value!r}")
        for option, value in (("levels", levels), ("patience", patience)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise UsageError(f"dvs {option} must be an integer >= 1, got {value!r}")
        if not isinstance(level_ratio, (int, float)) or not 0 < level_ratio < 1:
            raise UsageError(f"dvs level_ratio must be in (0, 1), got {level_ratio!r}")
        return DvsPolicy(interaction, float(mu), float(blur), levels, float(level_ratio), patience)
