"""``pbvs_features``: position-based visual servoing from feature matches (OpenCV).

Each step matches keypoints of the current image against those of the reference image, lifts
the matched reference keypoints to 3-D with the reference depth, and solves PnP with RANSAC
for the current camera's pose; the PBVS law then drives that pose to the goal. It trains
nothing: the classical baseline beside the learned pose regressors.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.api import (
    NO_MODE,
    Estimate,
    Method,
    Observation,
    Policy,
    Profile,
    Recipe,
    UsageError,
)

if TYPE_CHECKING:
    import numpy as np

DETECTORS = ("orb", "akaze", "sift")
CONTRASTS = ("stretch", "clahe", "none")


def _cv2() -> Any:
    import cv2

    return cv2


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UsageError(f"pbvs_features {name} must be an integer >= {low}, got {value!r}")
    return value


def _check_number(
    name: str, value: Any, low: float, high: float = math.inf, *, closed: bool = False
) -> float:
    """``value`` as a float in ``(low, high]`` (``[low, high]`` when ``closed``), else a
    one-line UsageError naming the option."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not (ok and (low <= value if closed else low < value) and value <= high):
        bound = f"{'[' if closed else '('}{low:g}, {high:g}]" if math.isfinite(high) else ""
        text = f"in {bound}" if bound else f"> {low:g}"
        raise UsageError(f"pbvs_features {name} must be a number {text}, got {value!r}")
    return float(value)


def orb_patch(size: int) -> int:
    """ORB's patch (and border) side for ``size``² images: its default, 31 px, from 224² up;
    scaled with the side below that (odd, at least 7), so that a small image is not mostly
    the border where ORB detects nothing."""
    return max(7, min(31, round(31 * size / 224) | 1))


class FeaturePolicy(Policy):
    """PnP with RANSAC on feature matches between the current and the reference image.

    The reference keypoints and descriptors of each episode are computed once, in ``start``;
    the matched ones are lifted to 3-D with the reference depth at every step.
    """

    needs_depth = True
    image_size = None

    def __init__(
        self,
        *,
        detector: str,
        features: int,
        ratio: float,
        min_matches: int,
        min_inliers: int,
        min_inlier_share: float,
        min_spread: float,
        max_offset: float,
        ransac_px: float,
        iterations: int,
        refine: bool,
        patch_size: int | None,
        fast_threshold: int,
        contrast: str,
        upscale: float,
    ) -> None:
        self.detector = detector
        self.features = features
        self.ratio = ratio
        self.min_matches = min_matches
        self.min_inliers = min_inliers
        self.min_inlier_share = min_inlier_share
        self.min_spread = min_spread
        self.max_offset = max_offset
        self.ransac_px = ransac_px
        self.iterations = iterations
        self.refine = refine
        self.patch_size = patch_size
        self.fast_threshold = fast_threshold
        self.contrast = contrast
        self.upscale = upscale
        self._references: dict[int, tuple[Any, Any]] = {}
        self._extractors: dict[int, Any] = {}

    # ----------------------------------------------------------------- features and matching

    def _extractor(self, size: int) -> Any:
        """The detector for ``size``² images (ORB's patch depends on the size)."""
        if size not in self._extractors:
            cv2 = _cv2()
            if self.detector == "orb":
                patch = self.patch_size or orb_patch(size)
                self._extractors[size] = cv2.ORB_create(
                    nfeatures=self.features,
                    edgeThreshold=patch,
                    patchSize=patch,
                    fastThreshold=self.fast_threshold,
                )
            elif self.detector == "sift":
                # Even stretched, the blurred and noisy scenes are low in contrast: with SIFT's
                # default threshold (0.04) half of the 64² tabletop pairs found too few matches.
                self._extractors[size] = cv2.SIFT_create(
                    nfeatures=self.features, contrastThreshold=0.01
                )
            else:
                self._extractors[size] = _akaze(cv2)
        return self._extractors[size]

    def _describe_image(self, image: np.ndarray) -> tuple[Any, Any]:
        """``(points (n, 2) float64, descriptors)`` of one uint8 RGB image; ``n`` may be 0."""
        import numpy as np

        cv2 = _cv2()
        grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
        grey = self._contrast(grey)
        up = self.upscale
        if up != 1:
            # Detected on an enlarged image, keypoints land between pixels and a small image
            # keeps enough of them: on 64² tabletop images this halved the pose error and
            # turned most of the lost steps into good ones.
            grey = cv2.resize(grey, None, fx=up, fy=up, interpolation=cv2.INTER_LINEAR)
        keypoints, descriptors = self._extractor(grey.shape[0]).detectAndCompute(grey, None)
        if self.detector == "akaze" and self.features and len(keypoints) > self.features:
            # AKAZE has no cap of its own: keep the strongest, as ORB and SIFT do.
            order = np.argsort([-k.response for k in keypoints])[: self.features]
            keypoints = [keypoints[i] for i in order]
            descriptors = descriptors[order]
        points = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2)
        if up != 1:
            points = (points + 0.5) / up - 0.5  # cv2.resize's pixel-centre mapping
        return points, descriptors

    def _contrast(self, grey: np.ndarray) -> np.ndarray:
        """The grey image with its contrast set as ``contrast`` says."""
        cv2 = _cv2()
        # The detectors' thresholds are in absolute grey levels, and many randomized scenes
        # are dark and low in contrast: stretching makes the thresholds relative.
        if self.contrast == "stretch":
            return cv2.normalize(grey, None, 0, 255, cv2.NORM_MINMAX)
        if self.contrast == "clahe":
            return cv2.createCLAHE(clipLimit=2.0, tileGridSize=(4, 4)).apply(grey)
        return grey

    def _match(self, query: Any, train: Any) -> list[tuple[int, int]]:
        """``(query index, train index)`` pairs that pass Lowe's ratio test."""
        cv2 = _cv2()
        if query is None or train is None or len(query) < 2 or len(train) < 2:
            return []
        norm = cv2.NORM_L2 if self.detector == "sift" else cv2.NORM_HAMMING
        pairs = cv2.BFMatcher(norm).knnMatch(query, train, k=2)
        return [
            (p[0].queryIdx, p[0].trainIdx)
            for p in pairs
            if len(p) == 2 and p[0].distance < self.ratio * p[1].distance
        ]

    # ------------------------------------------------------------------------ the policy

    def start(self, references: np.ndarray) -> None:
        self._references = {e: self._describe_image(image) for e, image in enumerate(references)}

    def estimate(self, observation: Observation) -> Estimate:
        import numpy as np

        if observation.intrinsics is None or observation.reference_depth is None:
            raise UsageError(
                "pbvs_features needs the camera matrix and the reference depth "
                "(a scene with intrinsics() and render_depth())"
            )
        b = len(observation.current)
        pose = np.zeros((b, 6), dtype=np.float64)
        lost = [""] * b
        for i in range(b):
            episode = int(observation.episodes[i])
            if episode not in self._references:
                # A caller that skipped start(): describe the reference it passes instead.
                self._references[episode] = self._describe_image(observation.reference[i])
            label, reason = self._pose(
                self._references[episode],
                observation.current[i],
                np.asarray(observation.intrinsics[i], dtype=np.float64),
                np.asarray(observation.reference_depth[i], dtype=np.float64),
            )
            if reason:
                lost[i] = reason
            else:
                pose[i] = label
        return Estimate(pose, np.full(b, NO_MODE), lost=lost)

    def _pose(
        self, reference: tuple[Any, Any], current: np.ndarray, K: np.ndarray, depth: np.ndarray
    ) -> tuple[np.ndarray | None, str]:
        """The label of one pair, or ``(None, why not)``."""
        import numpy as np

        cv2 = _cv2()
        ref_points, ref_descriptors = reference
        cur_points, cur_descriptors = self._describe_image(current)
        if len(ref_points) == 0:
            return None, "no keypoints in the reference image"
        if len(cur_points) == 0:
            return None, "no keypoints in the current image"
        matches = self._match(cur_descriptors, ref_descriptors)
        if len(matches) < self.min_matches:
            return None, f"too few matches ({len(matches)} < {self.min_matches})"
        cur_index, ref_index = np.array(matches, dtype=np.int64).T
        uv = ref_points[ref_index]
        h, w = depth.shape
        cols = np.clip(np.rint(uv[:, 0]).astype(np.int64), 0, w - 1)
        rows = np.clip(np.rint(uv[:, 1]).astype(np.int64), 0, h - 1)
        z = depth[rows, cols]
        valid = np.isfinite(z) & (z > 0)
        if valid.sum() < self.min_matches:
            return None, f"too few matches with depth ({int(valid.sum())} < {self.min_matches})"
        uv, z = uv[valid], z[valid]
        rays = np.linalg.solve(K, np.column_stack([uv, np.ones(len(uv))]).T).T
        object_points = rays * z[:, None]
        image_points = cur_points[cur_index[valid]]
        try:
            ok, rvec, tvec, inliers = cv2.solvePnPRansac(
                object_points,
                image_points,
                K,
                None,
                iterationsCount=self.iterations,
                reprojectionError=self.ransac_px,
                confidence=0.999,
                flags=cv2.SOLVEPNP_EPNP,
            )
        except cv2.error:
            # A point set OpenCV refuses is, for the servo, one more step without a pose.
            return None, "PnP found no pose"
        if not ok or rvec is None or inliers is None:
            return None, "PnP found no pose"
        inliers = inliers.ravel()
        if len(inliers) < self.min_inliers:
            return None, f"too few inliers ({len(inliers)} < {self.min_inliers})"
        # A small consensus among many matches is, on these scenes, mostly a wrong pose
        # that happens to fit a few of them.
        share = len(inliers) / len(object_points)
        if share < self.min_inlier_share:
            return None, (
                f"too few inliers ({len(inliers)} of {len(object_points)} matches, "
                f"{share:.0%} < {self.min_inlier_share:.0%})"
            )
        # Inliers bunched on one or two small objects (a bare, blurred table) fit a far-off
        # pose as well as the true one: PnP is ill-conditioned there.
        spread = _narrowest_spread(image_points[inliers]) / max(current.shape[:2])
        if spread < self.min_spread:
            return None, (
                f"inliers too clustered (spread {spread:.3f} < {self.min_spread:g} of the image)"
            )
        if self.refine:
            rvec, tvec = cv2.solvePnPRefineLM(
                object_points[inliers], image_points[inliers], K, None, rvec, tvec
            )
        # PnP gives T_current_ref (x_current = R X_ref + t); the label is T_ref_current.
        R, _ = cv2.Rodrigues(rvec)
        translation = -R.T @ tvec.ravel()
        rotation, _ = cv2.Rodrigues(R.T)
        label = np.concatenate([translation, rotation.ravel()])
        if not np.isfinite(label).all():
            return None, "PnP gave a non-finite pose"
        problem = implausible_pose(R, tvec.ravel(), object_points[inliers], self.max_offset)
        if problem:
            return None, problem
        return label, ""

    def describe(self) -> dict[str, Any]:
        return {
            "detector": self.detector,
            "features": self.features,
            "ratio": self.ratio,
            "min_matches": self.min_matches,
            "min_inliers": self.min_inliers,
            "min_inlier_share": self.min_inlier_share,
            "min_spread": self.min_spread,
            "max_offset": self.max_offset,
            "ransac_px": self.ransac_px,
            "iterations": self.iterations,
            "refine": self.refine,
            "patch_size": self.patch_size,
            "fast_threshold": self.fast_threshold,
            "contrast": self.contrast,
            "upscale": self.upscale,
        }


def implausible_pose(R: np.ndarray, t: np.ndarray, inliers: np.ndarray, max_offset: float) -> str:
    """Why the pose ``x_current = R X_ref + t`` cannot be the camera's, or "": it puts an
    inlier (reference-frame points ``inliers``) behind the current camera, or the camera
    farther from the reference than ``max_offset`` times the inliers' median depth (0: no
    limit)."""
    import numpy as np

    # RANSAC on mismatched points (changed light, an occluder) can fit a degenerate pose
    # kilometres away, which the PBVS law would then fly the camera to.
    depths = inliers @ R.T[:, 2] + t[2]
    if (depths <= 0).any():
        return f"implausible pose ({int((depths <= 0).sum())} inliers behind the camera)"
    offset = float(np.linalg.norm(R.T @ t))
    reach = max_offset * float(np.median(inliers[:, 2]))
    if max_offset and offset > reach:
        return f"implausible pose (offset {offset:.3g} m > {reach:.3g} m)"
    return ""


def _narrowest_spread(points: np.ndarray) -> float:
    """The standard deviation (pixels) of 2-D points along their narrowest direction."""
    import numpy as np

    centred = points - points.mean(axis=0)
    return float(np.sqrt(max(np.linalg.eigvalsh(centred.T @ centred / len(points))[0], 0.0)))


def _akaze(cv2: Any) -> Any:
    """AKAZE, from the main module (OpenCV 4) or the contrib one (OpenCV 5 moved it there)."""
    for module in (cv2, getattr(cv2, "xfeatures2d", None)):
        create = getattr(module, "AKAZE_create", None)
        if create is not None:
            return create()
    raise UsageError(
        f"pbvs_features detector akaze: this OpenCV ({cv2.__version__}) has no AKAZE "
        "(OpenCV 5 moved it to opencv-contrib-python); use orb or sift"
    )


class PbvsFeatures(Method):
    """Classical PBVS from feature matches: ORB (or AKAZE, SIFT) keypoints of the current
    image matched against the reference image's, lifted to 3-D with the reference depth,
    and PnP with RANSAC for the current camera's pose. Trains nothing; needs a scene that
    renders depth and has intrinsics. A step without enough matches or inliers is lost: the
    camera holds still for it."""

    name = "pbvs_features"
    needs_depth = True
    datasets = ()
    recipes = {
        "vsbench": Recipe("ORB features, PnP with RANSAC on the reference depth"),
        "paper": Recipe("not in the paper: the same as vsbench"),
    }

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
        """Nothing to train: writes an artifact folder that only names the method."""
        return self.write_artifact(Path(out), {"models": {}})

    def policy(
        self,
        artifact: Path | None = None,
        *,
        detector: str = "orb",
        features: int = 1000,
        ratio: float = 0.8,
        min_matches: int = 8,
        min_inliers: int = 6,
        min_inlier_share: float = 0.0,
        min_spread: float = 0.0,
        max_offset: float = 1.0,
        ransac_px: float = 2.0,
        iterations: int = 200,
        refine: bool = True,
        patch_size: int | None = None,
        fast_threshold: int = 5,
        contrast: str = "stretch",
        upscale: float = 2.0,
    ) -> FeaturePolicy:
        """``detector``: orb, akaze (where the installed OpenCV has it: 5.x only with contrib)
        or sift; ``features``: the most keypoints kept per image; ``ratio``: Lowe's ratio test
        on the two nearest descriptors; ``ransac_px``: RANSAC's reprojection threshold (pixels
        of the image as rendered) over at most ``iterations`` iterations; ``refine``:
        Levenberg-Marquardt on the inliers after RANSAC.

        A step is lost (the camera holds still) with fewer than ``min_matches`` matches with
        depth, fewer than ``min_inliers`` RANSAC inliers, an inlier share of the matches below
        ``min_inlier_share``, or inliers whose spread (standard deviation along their
        narrowest direction) is below ``min_spread`` of the image side, where PnP is
        ill-conditioned (0 turns either of these two off), or a pose that cannot be the
        camera's: an inlier behind it, or the camera farther from the reference than
        ``max_offset`` times the inliers' median depth (0: no such limit).

        The images go grey, then ``contrast``: ``stretch`` (min-max to 0-255), ``clahe`` or
        ``none``, and are enlarged ``upscale`` times (bilinear) for detection. ``patch_size``:
        ORB's patch and border side (default: 31 px on a detection image of 224² or more,
        scaled down on smaller ones); ``fast_threshold``: ORB's FAST threshold (grey levels)."""
        if artifact is not None:
            self.read_artifact(artifact)
        if detector not in DETECTORS:
            raise UsageError(
                f"pbvs_features detector must be one of {', '.join(DETECTORS)}, got {detector!r}"
            )
        if detector == "akaze":
            _akaze(_cv2())  # fails now, not at the first step, where OpenCV lacks it
        if contrast not in CONTRASTS:
            raise UsageError(
                f"pbvs_features contrast must be one of {', '.join(CONTRASTS)}, got {contrast!r}"
            )
        if not isinstance(refine, bool):
            raise UsageError(f"pbvs_features refine must be true or false, got {refine!r}")
        if patch_size is not None:
            _check_int("patch_size", patch_size, 3)
        return FeaturePolicy(
            detector=detector,
            features=_check_int("features", features, 1),
            ratio=_check_number("ratio", ratio, 0.0, 1.0),
            min_matches=_check_int("min_matches", min_matches, 4),
            min_inliers=_check_int("min_inliers", min_inliers, 4),
            min_inlier_share=_check_number(
                "min_inlier_share", min_inlier_share, 0.0, 1.0, closed=True
            ),
            min_spread=_check_number("min_spread", min_spread, 0.0, 1.0, closed=True),
            max_offset=_check_number("max_offset", max_offset, 0.0, closed=True),
            ransac_px=_check_number("ransac_px", ransac_px, 0.0),
            iterations=_check_int("iterations", iterations, 1),
            refine=refine,
            patch_size=patch_size,
            fast_threshold=_check_int("fast_threshold", fast_threshold, 1),
            contrast=contrast,
            upscale=_check_number("upscale", upscale, 1.0, 8.0, closed=True),
        )
