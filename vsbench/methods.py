"""The Method interface: a training recipe plus its run-time switching policy.

A method trains whatever models it needs (``fit``) into an artifact folder and, at servo time,
turns that folder back into a ``Policy`` (``policy``). The servo runner steps B episodes in
lock-step and calls ``Policy.estimate`` once per step with every active episode, so a policy
runs one batched forward per model per step.

An artifact folder holds ``method.json`` (which method wrote it and what it holds) beside the
model checkpoints; ``read_artifact`` refuses a folder written by another method.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from vsbench.errors import UsageError, did_you_mean
from vsbench.recipes import NOTHING_TO_CHOOSE, Recipe

if TYPE_CHECKING:
    import numpy as np

    from vsbench.profiles import Profile

ARTIFACT_FILE = "method.json"

# Mode codes in a policy's estimate; the active pose regressor's domain (as in datasets).
NO_MODE = -1
MODE_LSD = 0
MODE_SSD = 1
MODE_NAMES = {NO_MODE: "none", MODE_LSD: "lsd", MODE_SSD: "ssd"}


@dataclass(frozen=True)
class Observation:
    """What a policy sees at one step, for the ``b`` active episodes of a batch.

    ``current`` / ``reference``: ``(b, H, W, 3)`` uint8 images. ``episodes``: ``(b,)`` indices
    of the episodes in the batch (stable while episodes drop out). ``photometric``: ``(b,)``
    mean squared intensity difference of the two images (in [0, 1] units). ``step``: the step
    number. ``truth``: ``(b, 6)`` the true label ``[c*t_c, θu]``; only an oracle may read it.

    The scene's geometry, for classical methods: ``intrinsics`` ``(b, 3, 3)``, each episode's
    pinhole camera matrix K (OpenCV: pixel centres at integer coordinates); and, for a policy
    whose ``needs_depth`` is true, ``reference_depth`` ``(b, H, W)`` float32, the depth in
    metres along the optical axis of every pixel of the reference image (``None`` otherwise).
    """

    current: np.ndarray
    reference: np.ndarray
    episodes: np.ndarray
    photometric: np.ndarray
    step: int
    truth: np.ndarray
    intrinsics: np.ndarray | None = None
    reference_depth: np.ndarray | None = None


@dataclass(frozen=True)
class Estimate:
    """A policy's answer: ``pose`` ``(b, 6)`` float64 ``[c*t_c, θu]`` and ``mode`` ``(b,)``
    int (``MODE_LSD``, ``MODE_SSD`` or ``NO_MODE`` for methods without modes).

    A policy that commands the camera directly gives ``velocity`` ``(b, 6)`` ``[v, ω]`` in
    the current camera frame for a gain of 1; the runner then applies ``gain × velocity``
    under the same limits and time step as the PBVS law, and ``pose`` is not used (pass
    zeros). ``lost`` ``(b,)`` str: a non-empty reason marks a step on which the policy has no
    answer for that episode (too few feature matches, say): the camera holds still and the
    episode counts the step. ``failed`` ``(b,)`` str: a non-empty reason ends that episode (a
    non-finite step, an image with no gradient), recorded in its result; the others go on.
    """

    pose: np.ndarray
    mode: np.ndarray
    velocity: np.ndarray | None = None
    lost: Sequence[str] | None = None
    failed: Sequence[str] | None = None


class Policy:
    """The run-time half of a method: pose estimates (and the active mode) from image pairs.

    ``start(references)`` begins a batch of episodes (one reference image each); a policy with
    per-episode state (a latched switch, a cached bias) keeps it indexed by episode.
    ``image_size`` is the side the policy's models were trained at (``None``: any).
    """

    image_size: int | None = None
    # A policy that reads ``Observation.reference_depth`` (a classical method): the runner
    # renders each reference's depth for it and refuses a scene that cannot render depth.
    needs_depth: bool = False

    def start(self, references: np.ndarray) -> None:
        """Begin ``len(references)`` episodes."""

    def estimate(self, observation: Observation) -> Estimate:
        raise NotImplementedError(f"{type(self).__name__}.estimate")

    def describe(self) -> dict[str, Any]:
        """What a result records about the policy (JSON-ready)."""
        return {}


class Method:
    """Base class of methods; register subclasses through ``register_methods``.

    ``name`` is the registered name, written into every artifact so that a checkpoint of
    another method is refused. ``datasets`` names the training sets ``fit`` needs (``lsd``,
    ``ssd``); an empty tuple means the method trains nothing (the oracle).
    """

    name = ""
    datasets: tuple[str, ...] = ()
    # What a subclass must define: a method that leaves one out is refused when it registers.
    required: ClassVar[tuple[str, ...]] = ("fit", "policy")
    # Named bundles of fit settings and policy options (``vsbench.recipes``); every method has
    # ``vsbench`` (its defaults) and ``paper`` (as the paper describes it). This default:
    # both empty, for a method with nothing to choose.
    recipes: ClassVar[Mapping[str, Recipe]] = NOTHING_TO_CHOOSE
    # The function ``fit`` passes its ``**settings`` on to, when not ``vsbench.api.train``
    # (``train_switch_networks``, say): its keyword-only arguments are settings too, and a
    # suite cell or recipe that names another setting is refused before anything runs.
    fit_passes_settings_to: ClassVar[Callable[..., Any] | None] = None
    # A method whose policy reads the reference image's depth (``Policy.needs_depth``): a
    # suite cell that servos it in a scene that cannot render depth is refused before it runs.
    needs_depth: ClassVar[bool] = False

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile,
        encoder: str = "ours_resnet18",
        seed: int = 0,
        **settings: Any,
    ) -> Path:
        """Train into folder ``out``; return ``out``.

        ``data`` maps each role in ``datasets`` to a dataset folder (``vsbench.api.load_dataset``
        reads one). ``profile`` is the run's profile: its ``training`` schedule is what to
        train with, and ``settings`` (a suite cell's ``params.fit``) override fields of that
        schedule or the method's own keyword arguments. ``seed`` seeds everything.

        Train networks through ``vsbench.api.shared_pose_training`` and
        ``shared_joint_training`` (a classifier head, alone or beside a pose head), so that
        methods asking for the same training share one network and the cache keys it by the
        code it runs; a custom Lightning module goes to ``train(..., make_module=...)`` and
        must log ``val_rl`` (see ``vsbench.api.train``).
        """
        raise NotImplementedError(f"{type(self).__name__}.fit")

    def policy(self, artifact: Path | None, **options: Any) -> Policy:
        """The run-time policy from an artifact folder that ``fit`` wrote."""
        raise NotImplementedError(f"{type(self).__name__}.policy")

    def require_data(self, data: Mapping[str, Path]) -> None:
        """A one-line UsageError unless ``data`` holds every role in ``datasets``."""
        missing = [role for role in self.datasets if role not in data]
        if missing:
            raise UsageError(
                f"method {self.name} trains on {', '.join(self.datasets)} data; "
                f"missing: {', '.join(missing)}"
            )

    # ------------------------------------------------------------------ artifact helpers

    def write_artifact(self, out: Path, contents: dict[str, Any]) -> Path:
        """Write ``method.json`` into ``out`` (atomically) with this method's name."""
        from vsbench.atomic import write_json_atomic

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / ARTIFACT_FILE, {"method": self.name, **contents})
        return out

    def read_artifact(self, artifact: Path | None) -> dict[str, Any]:
        """The ``method.json`` of an artifact folder written by this method, else a one-line
        UsageError naming what is wrong."""
        if artifact is None:
            raise UsageError(
                f"method {self.name} needs --checkpoint (a folder its fit wrote); make one "
                f"with: vsbench fit --method {self.name} --out DIR"
            )
        artifact = Path(artifact)
        path = artifact / ARTIFACT_FILE
        if not path.is_file():
            raise UsageError(
                f"checkpoint {artifact} is not a {self.name} artifact (no {ARTIFACT_FILE} in it)"
            )
        try:
            contents = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UsageError(f"checkpoint {path} is corrupted: {exc}") from None
        written_by = contents.get("method") if isinstance(contents, dict) else None
        if written_by != self.name:
            raise UsageError(
                f"checkpoint {artifact} was trained for method '{written_by}', not '{self.name}'"
            )
        return contents


def policy_options(method: type[Method]) -> list[str] | None:
    """The keyword options ``method.policy`` takes (None: it takes any, through ``**``)."""
    import inspect

    parameters = list(inspect.signature(method.policy).parameters.values())[2:]  # self, artifact
    if any(p.kind is p.VAR_KEYWORD for p in parameters):
        return None
    return [p.name for p in parameters if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]


def check_policy_options(method: type[Method], options: dict[str, Any]) -> None:
    """A one-line UsageError for the first option ``method.policy`` does not take."""
    allowed = policy_options(method)
    if allowed is None:
        return
    unknown = [name for name in options if name not in allowed]
    if unknown:
        raise UsageError(
            f"method {method.name} has no option '{unknown[0]}'{did_you_mean(unknown[0], allowed)} "
            f"(allowed: {', '.join(allowed) or 'none'})"
        )


def weights_bytes(artifact: Path) -> int:
    """Bytes of every saved weight file (``*.safetensors``) in an artifact folder."""
    return sum(p.stat().st_size for p in Path(artifact).rglob("*.safetensors"))
