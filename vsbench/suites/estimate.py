"""How long a suite run will take, worked out before its first cell.

Three steps, each its own function:

1. ``plan_run``: the runner's work items (``vsbench.suites.work``: the datasets it prepares,
   the runs it executes, with their cache keys) in units that can be timed: per run the training
   batches, the forward-only samples (validation passes and the test set) and the servo
   steps; per dataset the pairs still to render. Cells whose result is already cached cost
   nothing, and so do datasets already rendered.
2. ``measure``: time those units on this machine: for every distinct encoder design a few
   training batches (forward, backward and optimizer step, at the profile's image size and
   batch size, in the precision training will use) and a few forward-only batches; for every
   scene size to render, a few pairs.
3. ``estimate_seconds``: a pure function from the plan and the measured rates to seconds.

The constants below turn measured rates into a run's wall time; they were fitted to a run of
``cnn_design`` on the quick profile (a 2-core CPU). The live display scales what is left by
how the finished cells' actual times compare with their estimates, so a constant that is a
little off on another machine corrects itself as the run goes.
"""

from __future__ import annotations

import gc
import json
import math
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from vsbench.plans import PlannedTraining, training_signatures

if TYPE_CHECKING:
    from vsbench.profiles import Profile
    from vsbench.suites.spec import CellSpec, SuiteSpec
    from vsbench.suites.work import RunWork

# Per training batch, beyond the probe's step: Lightning's loop, its logging and callbacks, and
# loading the batch (measured: ~10 ms of loop and ~3 ms of loading at 64², batch 32).
STEP_OVERHEAD_S = 0.012
# Per trained cell, beyond its batches and its model: Lightning's set-up, the input statistics
# over a few thousand pairs, the result files.
CELL_OVERHEAD_S = 1.0
# Writing or reading a checkpoint (fp32 weights, safetensors): training writes one after each
# epoch that improved (counted as every epoch), scoring reads one into a model built again.
CHECKPOINT_BYTES_PER_S = 500e6
# ``evaluate`` times this many single-pair forward passes (inference time at batch 1).
SINGLE_FORWARDS = 21
# The regression task scores the test set three times: ``evaluate`` as it is and with every
# reference image taken from another pair (the shuffled-reference RL), then each pair's loss
# for the board (``vsbench.training.pair_scores``).
TEST_PASSES = 3
# The constant baseline reads two label arrays.
CONSTANT_CELL_S = 0.5
# Starting generation workers (spawned processes, their imports and renderers), beyond what
# the first shards overlap with.
WORKER_START_S = 1.0
# A learned policy's closed-loop step, per episode: both orders of the symmetric estimate, each
# one pair in the batch of every active episode (the runner steps a cell's episodes in
# lock-step). Policies with several networks run more (cnn_switch about twice this).
SERVO_FORWARDS = 2

# Other processes busy on this many CPUs or more during the probe slowed what it timed (on a
# 2-core CPU, one other training made VGG16's batches 2–45× slower): the line says so.
BUSY_ELSEWHERE_CPUS = 0.25

# The probe: PROBE_WARMUP_BATCHES untimed training batches (they pay one-off allocations and
# kernel choices), then PROBE_MIN_BATCHES to PROBE_BATCHES timed ones, fewer once they took
# PROBE_BUDGET_S; the median of what was timed is the rate. One warm-up batch was too few:
# VGG16's second and third batches still ran 1.2x (fp32, AVX2) to 3x (bf16, AMX) slower than
# its steady rate, and with one timed batch the estimate of a VGG16 cell came out 2.7x long.
PROBE_WARMUP_BATCHES = 2
PROBE_MIN_BATCHES = 2
PROBE_BATCHES = 4
PROBE_BUDGET_S = 2.0
# Rendered pairs timed per scene size, after PROBE_WARM_PAIRS: the first pairs of a renderer
# are slower (its first by far).
PROBE_PAIRS = 12
PROBE_WARM_PAIRS = 2


@dataclass(frozen=True)
class Design:
    """What decides the speed of a training step: the encoder, the batch, the precision, and
    whether the stem is frozen (it is where ImageNet weights are loaded)."""

    encoder: str
    batch_size: int
    precision: str
    frozen_stem: bool = False


@dataclass(frozen=True)
class DesignRates:
    """Measured costs of one design: a training step, one sample's forward pass in a batch
    and alone (inference mode), building the model; and its parameter count (its
    checkpoint's size)."""

    train_batch_s: float
    eval_sample_s: float
    build_s: float
    parameters: int = 0
    single_forward_s: float = 0.0

    @property
    def checkpoint_s(self) -> float:
        return 4 * self.parameters / CHECKPOINT_BYTES_PER_S


@dataclass(frozen=True)
class RenderRates:
    """Measured costs of rendering at one scene size: a pair, and creating the scene."""

    pair_s: float
    scene_s: float


@dataclass(frozen=True)
class Rates:
    designs: dict[Design, DesignRates] = field(default_factory=dict)
    render: dict[str, RenderRates] = field(default_factory=dict)  # by ``render_key``


@dataclass(frozen=True)
class TrainingWork:
    """One network a cell trains, in the units the probe times."""

    design: Design
    epochs: int = 0
    batches: int = 0  # optimizer steps over all epochs
    eval_samples: int = 0  # forward-only samples during training (validation passes)
    # What decides the network (``vsbench.plans.training_signatures``): the trainings of one
    # run with the same signature are one shared training, paid for once. None: the cell's own.
    shared: str | None = None


@dataclass(frozen=True)
class CellWork:
    """What one cell does, in the units the probe times."""

    cell: str
    task: str
    cached: bool = False
    design: Design | None = None  # the design of its forward passes (scoring, servo steps)
    trainings: tuple[TrainingWork, ...] = ()
    test_samples: int = 0  # forward-only samples after training (the test set)
    servo_steps: int = 0  # closed-loop steps: scenarios × episodes × steps
    render_key: str | None = None  # the scene size its servo steps and extra data render at
    render_pairs: int = 0  # pairs of its own extra datasets still to render
    render_workers: int = 1  # processes its servo steps render in

    @property
    def train_batches(self) -> int:
        """Optimizer steps over all its trainings, shared ones included."""
        return sum(t.batches for t in self.trainings)


@dataclass(frozen=True)
class DataWork:
    """A dataset of the suite: the pairs still to render and the workers that render them."""

    name: str
    render_key: str
    pairs: int
    shards: int = 1
    workers: int = 1


@dataclass(frozen=True)
class RunPlan:
    cells: list[CellWork]
    data: list[DataWork]
    # One dataset spec per render key that needs rendering, for the probe.
    render_specs: dict[str, Any] = field(default_factory=dict)

    def designs(self) -> list[Design]:
        """The distinct designs of the cells that will run, in order of first use."""
        seen: dict[Design, None] = {}
        for work in self.cells:
            if work.cached:
                continue
            for design in (work.design, *(t.design for t in work.trainings)):
                if design is not None:
                    seen.setdefault(design, None)
        return list(seen)


@dataclass(frozen=True)
class CellEstimate:
    """A cell's estimated seconds: up to the end of its training, and after it (scoring on the
    test set, or the servo episodes)."""

    train_s: float = 0.0
    after_s: float = 0.0
    # The training speed this assumed (the probe's, Lightning's loop included), where the cell
    # trains: the live ETA compares a running training's measured speed with it.
    samples_per_s: float | None = None

    @property
    def total_s(self) -> float:
        return self.train_s + self.after_s


@dataclass(frozen=True)
class RunEstimate:
    cells: dict[str, CellEstimate]
    data: dict[str, float]
    cached: tuple[str, ...] = ()
    measured: str = ""  # what the probe measured, for the printed line
    probe_s: float = 0.0
    # CPUs that other processes kept busy while the probe ran (None: not known on this OS).
    busy_elsewhere: float | None = None

    @property
    def total_s(self) -> float:
        return sum(self.data.values()) + sum(c.total_s for c in self.cells.values())

    def line(self) -> str:
        """The one line ``vsbench suite run`` prints before its first cell."""
        n, cached = len(self.cells), len(self.cached)
        if cached == n and not any(self.data.values()):
            return f"vsbench: estimated 0 s: all {n} cells cached"
        data = sum(1 for s in self.data.values() if s > 0)
        rendering = f" and {data} dataset{'s' * (data != 1)} to render" if data else ""
        text = f"vsbench: estimated {duration(self.total_s)} for {n} cell{'s' * (n != 1)}"
        text += f" ({cached} cached)"
        text += rendering
        if self.measured:
            text += f"; measured in {self.probe_s:.0f} s: {self.measured}"
        if self.busy_elsewhere is not None and self.busy_elsewhere >= BUSY_ELSEWHERE_CPUS:
            text += (
                f" (other processes kept {self.busy_elsewhere:.1f} of {os.cpu_count()} CPUs"
                " busy while it measured: the run takes less if they stop)"
            )
        return text


def duration(seconds: float) -> str:
    """``45 s``, ``41 min``, ``2 h 10 min``: a whole run's time, rounded as a person would."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    minutes = round(seconds / 60)
    if minutes < 90:
        return f"{minutes} min"
    return f"{minutes // 60} h {minutes % 60:02d} min"


# --------------------------------------------------------------------------- the pure part


def estimate_seconds(plan: RunPlan, rates: Rates) -> RunEstimate:
    """Seconds per dataset and per cell, from what they do and the measured rates.

    - a dataset: its pairs at the measured seconds per pair over its parallel workers, plus
      starting them (a worker process each where more than one, the scene for the manifest);
    - a regression cell: its training batches at the design's step time, its validation and
      test samples at the design's forward time, building the model and writing a checkpoint
      each epoch, then building it again, reading the checkpoint and ``SINGLE_FORWARDS``
      single-pair forwards to score, and ``CELL_OVERHEAD_S``;
    - a servo cell: the same for each training of its fit, plus each closed-loop step (one
      render over its render workers, and ``SERVO_FORWARDS`` pairs at the batched forward
      time) and its extra datasets' pairs; a shared training that an earlier cell of the plan
      has (the same signature) is not counted again;
    - a cached cell, or a dataset already rendered: nothing.
    """
    data: dict[str, float] = {}
    for work in plan.data:
        if work.pairs <= 0:
            data[work.name] = 0.0
            continue
        render = rates.render[work.render_key]
        parallel = max(1, min(work.workers, work.shards, os.cpu_count() or 1))
        start = render.scene_s + (WORKER_START_S if parallel > 1 else render.scene_s)
        data[work.name] = work.pairs * render.pair_s / parallel + start

    cells: dict[str, CellEstimate] = {}
    trained: set[str] = set()
    for work in plan.cells:
        if work.cached:
            cells[work.cell] = CellEstimate()
            continue
        if work.task == "constant":
            cells[work.cell] = CellEstimate(after_s=CONSTANT_CELL_S)
            continue
        train_s = after_s = 0.0
        samples_per_s = None
        for training in work.trainings:
            if training.shared is not None and training.shared in trained:
                continue
            if training.shared is not None:
                trained.add(training.shared)
            rate = rates.designs.get(training.design)
            if rate is None or not training.batches:
                continue
            train_s += (
                training.batches * (rate.train_batch_s + STEP_OVERHEAD_S)
                + training.eval_samples * rate.eval_sample_s
                + rate.build_s
                + training.epochs * rate.checkpoint_s
                + CELL_OVERHEAD_S
            )
            if samples_per_s is None:
                samples_per_s = training.design.batch_size / (rate.train_batch_s + STEP_OVERHEAD_S)
        design = rates.designs.get(work.design) if work.design is not None else None
        if design is not None and work.test_samples:
            after_s += (
                work.test_samples * design.eval_sample_s
                + design.build_s
                + design.checkpoint_s
                + SINGLE_FORWARDS * design.single_forward_s
            )
        if work.servo_steps or work.render_pairs:
            render = rates.render[work.render_key] if work.render_key else None
            pair_s = render.pair_s if render else 0.0
            render_s = pair_s / 2 / max(1, work.render_workers)
            step_s = render_s + (SERVO_FORWARDS * design.eval_sample_s if design else 0.0)
            train_s += work.render_pairs * pair_s
            after_s += work.servo_steps * step_s + (render.scene_s if render else 0.0)
        cells[work.cell] = CellEstimate(train_s, after_s, samples_per_s)
    cached = tuple(w.cell for w in plan.cells if w.cached)
    return RunEstimate(cells=cells, data=data, cached=cached)


# --------------------------------------------------------------------------- the plan


def render_key(scene: str, size: int, randomization: Any) -> str:
    """What decides rendering speed: the scene, the image size and its randomization."""
    return f"{scene}@{size}:{json.dumps(randomization, sort_keys=True, default=str)}"


def _pairs_left(spec: Any) -> tuple[int, int]:
    """(pairs, shards) of a dataset's generation spec not yet rendered in the cache."""
    from vsbench.data import format as fmt
    from vsbench.data.generate import cached_path
    from vsbench.errors import VsbenchError

    folder = cached_path(spec)
    try:
        if fmt.read_manifest(folder).get("complete"):
            return 0, 0
    except (VsbenchError, OSError):  # no folder or no manifest yet: nothing rendered
        return spec.n, spec.shard_count
    # An interrupted generation resumes from its finished shards (as generation tells them).
    left = [
        i
        for i in range(spec.shard_count)
        if not (folder / fmt.shard_name(i) / "images.npy").exists()
    ]
    pairs = sum(spec.shard_bounds(i)[1] - spec.shard_bounds(i)[0] for i in left)
    return pairs, len(left)


def _existing_hash(generation: Any) -> str | None:
    """The data hash of a dataset already complete in the cache (as ``datasets.ensure`` gives
    it), or None where it is not rendered yet."""
    from vsbench.data import format as fmt
    from vsbench.data.cache import content_key
    from vsbench.data.generate import cached_path
    from vsbench.errors import VsbenchError

    try:
        manifest = fmt.read_manifest(cached_path(generation))
    except (VsbenchError, OSError):  # not rendered (or not readable): the run renders it
        return None
    return content_key(manifest["shards"]) if manifest.get("complete") else None


def cached_runs(work: RunWork) -> set[str]:
    """The runs (labels: cell ids, ``<cell>.seed<k>``) whose result the run will reuse: their
    data is rendered and a result is stored under their key. (A run whose data is not rendered
    yet counts as not cached: its key depends on the data's bytes.)"""
    from vsbench.suites import cache

    hashes = {item.name: _existing_hash(item.generation) for item in work.datasets}
    found = set()
    for item in work.runs:
        key = item.key(hashes)
        if key is not None and (cache.cells_dir() / key / "result.json").exists():
            found.add(item.label)
    return found


def _frozen_stem(encoder: str, pretrained: Any) -> bool:
    """Whether training will freeze the stem: it does where it loads ImageNet weights."""
    from vsbench import plugins

    if pretrained is False or pretrained is None:
        return False
    if pretrained is True or pretrained == "fetch":
        backbone = plugins.get("encoder", encoder).backbone.obj
        return backbone.find_local_weights() is not None
    return True  # a weights file


def _regression_work(spec: SuiteSpec, profile: Profile, cell: CellSpec, cached: bool) -> CellWork:
    from vsbench.training.precision import resolve_precision

    params = cell.params_for(profile.name)
    schedule = profile.training
    epochs = params.get("epochs", schedule.epochs) + params.get(
        "finetune_epochs", schedule.finetune_epochs
    )
    batch = int(params.get("batch_size", schedule.batch_size))
    n_train = profile.pairs[spec.datasets[cell.train].role]
    if params.get("train_pairs") is not None:
        n_train = min(n_train, int(params["train_pairs"]))
    if cell.val:
        n_val = profile.pairs[spec.datasets[cell.val].role]
    else:  # the schedule's seeded split of the training pairs
        fraction = params.get("val_fraction", schedule.val_fraction)
        n_val = min(n_train - 1, max(1, round(n_train * fraction)))
        n_train -= n_val
    if params.get("max_train_pairs") is not None:
        n_train = min(n_train, int(params["max_train_pairs"]))
    n_test = profile.pairs[spec.datasets[cell.test].role] if cell.test else 0
    design = Design(
        encoder=str(cell.encoder),
        batch_size=batch,
        precision=resolve_precision(params.get("precision", "auto"), "auto"),
        frozen_stem=_frozen_stem(str(cell.encoder), params.get("pretrained", schedule.pretrained)),
    )
    training = TrainingWork(design, epochs, epochs * math.ceil(n_train / batch), epochs * n_val)
    return CellWork(
        cell=cell.id,
        task=cell.task,
        cached=cached,
        design=design,
        trainings=(training,),
        test_samples=TEST_PASSES * n_test,
    )


def _training_work(
    planned: PlannedTraining, encoder: str, profile: Profile, shared: str | None
) -> TrainingWork:
    """A planned training in the probe's units: its epochs (and the schedule's fine-tune
    epochs) over the profile's training pairs of each set it sees, less the validation split
    and at most ``max_train_pairs``."""
    from vsbench.training.precision import resolve_precision

    settings, schedule = planned.settings, profile.training
    epochs = settings.get("epochs", schedule.epochs) + settings.get(
        "finetune_epochs", schedule.finetune_epochs
    )
    batch = int(settings.get("batch_size", schedule.batch_size))
    pairs = len(planned.datasets) * profile.pairs["train"]
    n_val = round(pairs * schedule.val_fraction)
    n_train = pairs - n_val
    if settings.get("max_train_pairs") is not None:
        n_train = min(n_train, int(settings["max_train_pairs"]))
    design = Design(
        encoder=encoder,
        batch_size=batch,
        precision=resolve_precision(settings.get("precision", "auto"), "auto"),
        frozen_stem=_frozen_stem(encoder, settings.get("pretrained", schedule.pretrained)),
    )
    return TrainingWork(design, epochs, epochs * math.ceil(n_train / batch), epochs * n_val, shared)


def _fit_settings(cell: CellSpec, profile: Profile) -> dict[str, Any]:
    """What a servo cell's fit receives besides ``profile``, ``encoder`` and ``seed``: its
    recipe with its ``fit`` laid over it (as ``run_servo`` passes them)."""
    from vsbench import plugins, recipes
    from vsbench.suites.servo_task import _params

    params = _params(cell, profile.name)
    method = plugins.get("method", params["method"]).obj
    fit, _ = recipes.resolve(method, cell.recipe, params.get("fit"), params.get("options"))
    return {k: v for k, v in fit.items() if k != "encoder"}


def planned_trainings(cell: CellSpec, profile: Profile) -> list[PlannedTraining] | None:
    """The trainings a servo cell's fit does, as its method's training plan lists them
    (``vsbench.plans``); None where the method registered no plan."""
    from vsbench import plugins
    from vsbench.suites.servo_task import _params

    make_plan = plugins.training_plan(_params(cell, profile.name)["method"])
    if make_plan is None:
        return None
    return list(make_plan(_fit_settings(cell, profile), profile=profile, seed=cell.fit_seed))


def _servo_work(
    spec: SuiteSpec, profile: Profile, cell: CellSpec, cached: bool
) -> tuple[CellWork, dict[str, Any]]:
    """A servo cell: the trainings of its fit (the cell's recipe with its ``fit`` laid over
    it), as its method's training plan lists them (``vsbench.plans``; without one, one network
    on every training set the method names), each at the profile's pair count per set; then
    scenarios × episodes × steps closed-loop steps, each one render (in the training set's
    randomization, over as many render workers as a servo cell starts) and the policy's
    batched forwards. A method's own training (MAML's meta-training, say) is priced as a pose
    training of its epochs, which it only roughly is; the live ETA corrects the rest."""
    import inspect

    from vsbench import plugins
    from vsbench.data.generate import make_spec
    from vsbench.servo.render_pool import default_workers
    from vsbench.suites.datasets import generation_spec
    from vsbench.suites.servo_task import DEFAULT_SCENARIOS, SERVO_SCENE, _params, transfer_plan
    from vsbench.suites.spec import SuiteDataset

    params = _params(cell, profile.name)
    method = plugins.get("method", params["method"]).obj
    roles = tuple(getattr(method, "datasets", ()))
    encoder = cell.encoder
    if encoder is None and roles:
        default = inspect.signature(method.fit).parameters.get("encoder")
        encoder = default.default if default is not None else None
    # The cell's trainings: as the method's plan lists them, or one network on all its
    # training sets, shared only by cells of the same method, fit settings, data and seed.
    planned = planned_trainings(cell, profile)
    if planned is None:
        own = {**_fit_settings(cell, profile), "method": params["method"]}
        planned = [PlannedTraining(params["method"], "pose", roles, cell.fit_seed, own)]
        planned = planned if roles else []
    # Each training set by its spec, as the servo task makes them (``_training_data``).
    train = spec.datasets[cell.train] if cell.train else None
    randomization = train.randomization if train is not None else None
    data = {"lsd": train.model_dump() if train is not None else None}
    for role, extra in params.get("data", {}).items():
        extra = {"role": "train", "randomization": randomization, **extra}
        data[role] = SuiteDataset(**extra).model_dump()
    trainings: tuple[TrainingWork, ...] = ()
    if isinstance(encoder, str):
        signatures = training_signatures(planned, data, encoder)
        trainings = tuple(
            _training_work(t, encoder, profile, signatures.get(t.name)) for t in planned
        )
    design = trainings[0].design if trainings else None
    extra_pairs, specs = 0, {}
    for extra in params.get("data", {}).values():
        dataset = SuiteDataset(**{"role": "train", **extra})
        gen = generation_spec(dataset, profile)
        left, _ = _pairs_left(gen)
        extra_pairs += left
        if left:
            specs[render_key(gen.scene, gen.size, gen.randomization.to_dict())] = gen
    # A transfer set renders its pairs (its fine-tuning of the heads alone is left out: a few
    # thousand forward passes).
    plan = transfer_plan(cell, params, profile)
    if plan is not None:
        left, _ = _pairs_left(plan[0])
        extra_pairs += left
        if left:
            specs[render_key(plan[0].scene, plan[0].size, plan[0].randomization.to_dict())] = plan[
                0
            ]
    # The servo scene renders one image a step, at the profile's size (the cell's ``size``
    # where it sets one, as the servo task renders a method without a trained size),
    # randomized as the cell's training set is (as the transfer set is, where it has one).
    servo_randomization = train.randomization if train is not None else None
    if plan is not None:
        servo_randomization = params["transfer"].get("randomization") or None
    servo_spec = make_spec(
        scene=SERVO_SCENE if plan is None else plan[0].scene,
        n=PROBE_WARM_PAIRS + PROBE_PAIRS,
        size=int(params.get("size", profile.image_size)),
        randomization=servo_randomization,
    )
    key = render_key(servo_spec.scene, servo_spec.size, servo_spec.randomization.to_dict())
    specs.setdefault(key, servo_spec)
    scenarios = len(params.get("scenarios", DEFAULT_SCENARIOS))
    episodes = int(params.get("episodes", profile.episodes))
    work = CellWork(
        cell=cell.id,
        task=cell.task,
        cached=cached,
        design=design,
        trainings=trainings,
        servo_steps=scenarios * episodes * profile.steps,
        render_key=key,
        render_pairs=extra_pairs,
        render_workers=min(default_workers(), episodes),
    )
    return work, specs


def plan_run(
    spec: SuiteSpec, profile: Profile, seeds: int | None = None, work: RunWork | None = None
) -> RunPlan:
    """What a run of ``spec`` under ``profile`` will do, from what the cache holds now: the
    runner's work items (``vsbench.suites.work``; planned here from ``seeds`` where not given),
    each priced."""
    from vsbench.suites.work import plan_work

    work = plan_work(spec, profile, seeds) if work is None else work
    cached = cached_runs(work)
    cells: list[CellWork] = []
    render_specs: dict[str, Any] = {}
    for item in work.runs:
        cell, done = item.cell, item.label in cached
        if cell.task == "regression":
            priced = _regression_work(spec, profile, cell, done)
        elif cell.task == "servo":
            priced, specs = _servo_work(spec, profile, cell, done)
            if not priced.cached:
                for key, gen in specs.items():
                    render_specs.setdefault(key, gen)
        else:
            priced = CellWork(cell=cell.id, task=cell.task, cached=done)
        cells.append(replace(priced, cell=item.label))
    data = []
    for item in work.datasets:
        gen = item.generation
        key = render_key(gen.scene, gen.size, gen.randomization.to_dict())
        pairs, shards = _pairs_left(gen)
        data.append(DataWork(item.name, key, pairs, shards, profile.data_workers))
        if pairs:
            render_specs.setdefault(key, gen)
    return RunPlan(cells=cells, data=data, render_specs=render_specs)


# --------------------------------------------------------------------------- the probe


def _median_time(
    step: Callable[[], None],
    batches: int,
    budget_s: float,
    warmup: int = 1,
    min_batches: int = 1,
) -> float:
    """The median seconds of ``step`` over up to ``batches`` timed calls after ``warmup``
    untimed ones, fewer where they took ``budget_s`` (at least ``min_batches``)."""
    for _ in range(warmup):
        step()
    times: list[float] = []
    while len(times) < batches and (len(times) < min_batches or sum(times) < budget_s):
        started = time.perf_counter()
        step()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def measure_design(design: Design, image_size: int) -> DesignRates:
    """Time ``design``: training steps as ``train`` runs them (the same model, channels-last
    layout, Lightning module, fused Adam and autocast precision) on random images, then
    forward passes in inference mode as ``evaluate`` runs them."""
    import torch

    from vsbench.models.factory import create_model
    from vsbench.training.module import PoseRegression, make_adam

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dtype = {"bf16-mixed": torch.bfloat16, "16-mixed": torch.float16}.get(design.precision)

    def autocast() -> Any:
        import contextlib

        if dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(device.type, dtype=dtype)

    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize()

    started = time.perf_counter()
    # Random init: the weights do not change the speed, and loading ImageNet files would.
    model = create_model(design.encoder, ("pose",), pretrained=False, allow_random_init=True)
    if design.frozen_stem:
        model.encoder.freeze_stem()
    model = model.to(device, memory_format=torch.channels_last)
    module = PoseRegression(model).to(device)
    optimizer = make_adam([p for p in module.parameters() if p.requires_grad], 1e-4, 4e-5)
    build_s = time.perf_counter() - started

    generator = torch.Generator().manual_seed(0)
    shape = (design.batch_size, image_size, image_size, 3)
    current = torch.randint(0, 256, shape, dtype=torch.uint8, generator=generator).to(device)
    reference = torch.randint(0, 256, shape, dtype=torch.uint8, generator=generator).to(device)
    label = (0.05 * torch.randn(design.batch_size, 6, generator=generator)).to(device)

    def train_step() -> None:
        with autocast():
            prediction = module(current, reference).float()
        module.loss_fn(prediction, label).backward()
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        sync()

    module.train()
    train_batch_s = _median_time(
        train_step, PROBE_BATCHES, PROBE_BUDGET_S, PROBE_WARMUP_BATCHES, PROBE_MIN_BATCHES
    )

    def forward(n: int) -> Callable[[], None]:
        def run() -> None:
            with autocast():
                module(current[:n], reference[:n])
            sync()

        return run

    module.eval()
    with torch.inference_mode():
        eval_sample_s = _median_time(forward(design.batch_size), 1, 0.0) / design.batch_size
        single_forward_s = _median_time(forward(1), 3, 0.2)
    parameters = sum(p.numel() for p in model.parameters())
    return DesignRates(train_batch_s, eval_sample_s, build_s, parameters, single_forward_s)


def measure_render(spec: Any) -> RenderRates:
    """Time rendering pairs of a dataset's generation spec, as generation renders them."""
    from vsbench.data.generate import dataset_offsets, render_pairs, sample_seed, scene_class

    started = time.perf_counter()
    scene = scene_class(spec.scene)(
        seed=spec.seed, randomization=spec.randomization, size=spec.size
    )
    scene_s = time.perf_counter() - started
    try:
        warm = PROBE_WARM_PAIRS
        n = min(warm + PROBE_PAIRS, spec.n)
        offsets = dataset_offsets(spec)[:n]
        seeds = [sample_seed(spec.seed, i) for i in range(n)]
        render_pairs(scene, offsets[:warm], seeds[:warm])  # sets up the renderer
        started = time.perf_counter()
        render_pairs(scene, offsets[warm:], seeds[warm:])
        pair_s = (time.perf_counter() - started) / max(n - warm, 1)
    finally:
        scene.close()
    return RenderRates(pair_s=pair_s, scene_s=scene_s)


def measure(
    plan: RunPlan, profile: Profile, status: Callable[[str], None] | None = None
) -> tuple[Rates, str]:
    """Time every design and scene size ``plan`` needs; returns the rates and a short account
    of what was measured. ``status(text)`` is told what is being timed."""
    from vsbench.quiet import library_output

    designs: dict[Design, DesignRates] = {}
    render: dict[str, RenderRates] = {}
    todo = plan.designs()
    with library_output():
        for i, design in enumerate(todo, 1):
            if status:
                status(f"timing {design.encoder} ({i}/{len(todo)})")
            designs[design] = measure_design(design, profile.image_size)
            gc.collect()  # VGG16 and its Adam state hold GBs: free them before the next
        for key, gen in plan.render_specs.items():
            if status:
                status(f"timing renders at {gen.size}²")
            render[key] = measure_render(gen)
    parts = []
    if designs:
        speeds = sorted(d.batch_size / r.train_batch_s for d, r in designs.items())
        precisions = sorted({d.precision for d in designs})
        batches = sorted({d.batch_size for d in designs})
        span = f"{speeds[0]:.0f}" if len(speeds) == 1 else f"{speeds[0]:.0f}–{speeds[-1]:.0f}"
        parts.append(
            f"{len(designs)} design{'s' * (len(designs) != 1)} train at {span} samples/s "
            f"({profile.image_size}², batch {'/'.join(map(str, batches))}, "
            f"{'/'.join(precisions)})"
        )
    if render:
        rate = min(1 / r.pair_s for r in render.values())
        parts.append(f"rendering {rate:.0f} pairs/s")
    return Rates(designs=designs, render=render), ", ".join(parts)


def estimate_run(
    spec: SuiteSpec,
    profile: Profile,
    status: Callable[[str], None] | None = None,
    seeds: int | None = None,
    work: RunWork | None = None,
) -> RunEstimate:
    """Price the run's work items (``work``, or those of ``seeds``), time what they need on
    this machine, and estimate its seconds."""
    from vsbench.hardware import cpu_sample, cpus_busy_elsewhere

    started, before = time.perf_counter(), cpu_sample()
    plan = plan_run(spec, profile, seeds, work)
    rates, measured = measure(plan, profile, status)
    estimate = estimate_seconds(plan, rates)
    after = cpu_sample()
    return RunEstimate(
        cells=estimate.cells,
        data=estimate.data,
        cached=estimate.cached,
        measured=measured,
        probe_s=time.perf_counter() - started,
        busy_elsewhere=cpus_busy_elsewhere(before, after) if before and after else None,
    )
