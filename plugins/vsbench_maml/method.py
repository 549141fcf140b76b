"""``meta_switch``: one CNN with three heads (an LSD / SSD classifier, an LSD pose head, an SSD
pose head) meta-trained with MAML, then each head fine-tuned alone; at run time the classifier
head picks the pose head (the paper's "Meta-switch").

The artifact is ``method.json`` beside one run folder, ``meta/`` (``best.safetensors``,
``best.json``, ``meta.json`` and the CSV logs of every stage under ``logs/``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsbench.api import (
    CORRECTIONS,
    NO_CORRECTIONS,
    PAPER_FIT,
    VSBENCH_FIT,
    Method,
    Profile,
    Recipe,
    UsageError,
)

if TYPE_CHECKING:
    from vsbench_maml.policy import MetaSwitchPolicy

DEFAULT_ENCODER = "ours_resnet18"
NETWORK = "meta"

# As the other learned methods: ``vsbench`` trains with the reference code's MSE loss and
# swapped + zero pairs and corrects at run time; ``paper`` follows the paper's text. The MAML
# order differs: first order at CPU scale, second order (the paper's equation) for ``paper``.
MAML_RECIPES = {
    "vsbench": Recipe(
        "first-order MAML, MSE loss, swapped + zero pairs; bias calibration and the symmetric "
        "estimate on the active pose head",
        fit={**VSBENCH_FIT, "first_order": True, "initial_s": "gradients"},
        policy=CORRECTIONS,
    ),
    "paper": Recipe(
        "second-order MAML as the paper's equation, Eq. 1 loss, pairs as rendered, no run-time "
        "corrections",
        fit={**PAPER_FIT, "first_order": False, "initial_s": "balanced"},
        policy=NO_CORRECTIONS,
    ),
}


class MetaSwitch(Method):
    """One CNN, three heads, trained with MAML on the LSD, SSD and classifier tasks."""

    name = "meta_switch"
    datasets = ("lsd", "ssd")
    recipes = MAML_RECIPES

    def fit(
        self,
        data: dict[str, Path],
        out: Path,
        *,
        profile: Profile,
        encoder: str = DEFAULT_ENCODER,
        seed: int = 0,
        meta_steps: int | None = None,
        alpha: float = 0.001,
        inner_steps: int = 1,
        first_order: bool = True,
        initial_s: str = "gradients",
        head_epochs: int | None = None,
        head_lr: float | None = None,
        swap_fraction: float = 0.4,
        zero_fraction: float = 0.1,
        max_train_pairs: int | None = None,
        precision: str = "auto",
        warm_start_epochs: int | None = None,
        **schedule: Any,
    ) -> Path:
        """Meta-train, fine-tune each head, write the artifact into ``out``.

        ``meta_steps``: meta steps (default: the schedule's ``epochs`` times the meta batches
        that cover the smallest task's support half once). ``alpha``: the inner SGD step size;
        ``inner_steps``: inner steps per task and meta step; ``first_order``: FOMAML (no
        second-order terms). ``initial_s``: the starting task weights sᵢ, ``gradients`` (the
        log of each task's gradient norm on the encoder at the start), ``balanced`` (the log
        of each task's loss when untrained), ``reference`` (the reference code's −6, −12, 0)
        or ``zero``. ``head_epochs``: epochs of each head's fine-tuning alone
        (default: the schedule's ``finetune_epochs``; 0 skips it), at ``head_lr`` (default:
        the schedule's ``lr``). ``swap_fraction`` / ``zero_fraction``: as in ``train``;
        ``max_train_pairs``: a seeded subset of each training set. ``warm_start_epochs``:
        start from the LSD regressor that lsd_only trains with ``epochs`` set to it (the same
        loss, pair fractions, seed and data; trained once and shared with lsd_only and the
        switches), its pose head on both pose heads; the meta learning rate and ``head_lr``
        then default to the schedule's ``finetune_lr``. ``schedule``: fields of the profile's
        training schedule (``batch_size`` is each support and query batch, per task; ``lr``
        the meta learning rate; ``loss`` the pose loss).
        """
        from vsbench_maml.training import (
            MetaSettings,
            check_settings,
            check_warm_start,
            meta_train,
            warm_start_regressor,
        )

        self.require_data(data)
        check_warm_start(warm_start_epochs)
        plan = profile.training.with_overrides(**schedule)
        if warm_start_epochs and schedule.get("lr") is None:
            # Adam's first steps move every weight by about lr: at 1e-4 one step took a trained
            # LSD regressor's training loss from 0.010 to 0.18; at 1e-5 it held (docs/servo.md).
            plan = plan.with_overrides(lr=plan.finetune_lr)
            head_lr = plan.finetune_lr if head_lr is None else head_lr
        settings = MetaSettings(
            meta_steps=meta_steps,
            batch_size=plan.batch_size,
            alpha=alpha,
            inner_steps=inner_steps,
            first_order=bool(first_order),
            lr=plan.lr,
            weight_decay=plan.weight_decay,
            head_epochs=plan.finetune_epochs if head_epochs is None else head_epochs,
            head_lr=plan.lr if head_lr is None else head_lr,
            loss=plan.loss,
            initial_s=initial_s,
            swap_fraction=swap_fraction,
            zero_fraction=zero_fraction,
            max_train_pairs=max_train_pairs,
            precision=precision,
        )
        check_settings(settings)
        out = Path(out)
        if not warm_start_epochs:
            meta_train(encoder, data, out / NETWORK, profile, seed, settings, plan)
        else:
            pose_settings = {
                "loss": plan.loss,
                "swap_fraction": swap_fraction,
                "zero_fraction": zero_fraction,
                "epochs": warm_start_epochs,
            }
            with warm_start_regressor(encoder, data["lsd"], out, profile, seed, pose_settings) as (
                start,
                identity,
            ):
                meta_train(
                    encoder, data, out / NETWORK, profile, seed, settings, plan, (start, identity)
                )
        return self.write_artifact(out, {"encoder": encoder, "networks": [NETWORK]})

    def policy(
        self,
        artifact: Path | None,
        *,
        latch: bool = False,
        calibrate_bias: bool = True,
        symmetric: bool = True,
        precision: str = "auto",
        fast: bool = True,
    ) -> MetaSwitchPolicy:
        """``latch``: once an episode's classifier chose SSD, it stays on the SSD head (off by
        default, as cnn_switch); ``calibrate_bias``: subtract the active pose head's answer on
        (I*, I*) of the episode; ``symmetric``: average the active head's estimate on (I, I*)
        with the inverse of its answer on (I*, I), from one encoder pass over both orders;
        ``precision``: ``32-true``, ``bf16-mixed`` or ``auto``; ``fast``: reference features
        cached per episode and bf16 weights (False: full forwards)."""
        from vsbench_maml.policy import MetaSwitchPolicy

        contents = self.read_artifact(artifact)
        networks = contents.get("networks")
        if networks != [NETWORK]:
            raise UsageError(
                f"checkpoint {artifact} lists networks {networks!r}; meta_switch has '{NETWORK}'"
            )
        return MetaSwitchPolicy(
            Path(artifact) / NETWORK,
            latch=latch,
            calibrate_bias=calibrate_bias,
            symmetric=symmetric,
            precision=precision,
            fast=fast,
        )
