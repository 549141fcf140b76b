"""The run estimate: the pure arithmetic on known numbers, the plan of a suite, the line."""

import dataclasses

import pytest

from vsbench.suites import estimate as est
from vsbench.suites.estimate import (
    CellWork,
    DataWork,
    Design,
    DesignRates,
    Rates,
    RenderRates,
    RunEstimate,
    RunPlan,
    TrainingWork,
    estimate_seconds,
)

DESIGN = Design("ours_resnet18", batch_size=32, precision="bf16-mixed")
RATES = Rates(
    designs={
        DESIGN: DesignRates(
            train_batch_s=0.5,
            eval_sample_s=0.01,
            build_s=2.0,
            parameters=100_000_000,  # 400 MB of fp32 weights to write and read
            single_forward_s=0.1,
        )
    },
    render={"scene": RenderRates(pair_s=0.01, scene_s=1.0)},
)


def test_a_regression_cell_is_its_batches_samples_and_builds():
    work = CellWork(
        "ours",
        "regression",
        design=DESIGN,
        trainings=(TrainingWork(DESIGN, epochs=2, batches=100, eval_samples=1000),),
        test_samples=2000,
    )
    cell = estimate_seconds(RunPlan([work], []), RATES).cells["ours"]
    checkpoint = 4e8 / est.CHECKPOINT_BYTES_PER_S
    # 100 steps of 0.5 s (and Lightning's share), 1,000 validation samples of 0.01 s, a build,
    # two checkpoints...
    steps = 100 * (0.5 + est.STEP_OVERHEAD_S)
    assert cell.train_s == pytest.approx(steps + 10 + 2 + 2 * checkpoint + est.CELL_OVERHEAD_S)
    # ...then 2,000 test samples, a build, a checkpoint read and the single-pair timings.
    assert cell.after_s == pytest.approx(20 + 2 + checkpoint + est.SINGLE_FORWARDS * 0.1)


def test_cached_cells_and_rendered_datasets_are_free():
    cells = [
        CellWork("cached", "regression", True, DESIGN, (TrainingWork(DESIGN, 1, 10**6),)),
        CellWork("constant", "constant"),
    ]
    data = [DataWork("train", "scene", pairs=0)]
    estimate = estimate_seconds(RunPlan(cells, data), RATES)
    assert estimate.cells["cached"].total_s == 0
    assert estimate.cells["constant"].total_s == est.CONSTANT_CELL_S
    assert estimate.data == {"train": 0.0}
    assert estimate.cached == ("cached",)


def test_a_dataset_renders_over_its_workers(monkeypatch):
    monkeypatch.setattr(est.os, "cpu_count", lambda: 2)
    data = [
        DataWork("big", "scene", pairs=1000, shards=4, workers=2),
        DataWork("one_shard", "scene", pairs=100, shards=1, workers=2),
    ]
    estimate = estimate_seconds(RunPlan([], data), RATES)
    # 1,000 pairs of 10 ms on two workers, the manifest's scene and starting the workers.
    assert estimate.data["big"] == pytest.approx(1000 * 0.01 / 2 + 1.0 + est.WORKER_START_S)
    # A single shard renders in this process: no workers to start, one more scene.
    assert estimate.data["one_shard"] == pytest.approx(100 * 0.01 + 2 * 1.0)
    assert estimate.total_s == pytest.approx(sum(estimate.data.values()))


def test_a_servo_cell_adds_its_steps_and_extra_data():
    work = CellWork(
        "lsd_only",
        "servo",
        design=DESIGN,
        trainings=(TrainingWork(DESIGN, batches=10),),
        servo_steps=4000,
        render_key="scene",
        render_pairs=500,
    )
    cell = estimate_seconds(RunPlan([work], []), RATES).cells["lsd_only"]
    steps = 10 * (0.5 + est.STEP_OVERHEAD_S)
    assert cell.train_s == pytest.approx(steps + 2.0 + est.CELL_OVERHEAD_S + 500 * 0.01)
    # Each step: one render (half a pair) and both orders at the batched forward time of a
    # pair; one scene.
    assert cell.after_s == pytest.approx(4000 * (0.005 + 2 * 0.01) + 1.0)
    # Two render workers halve the render part, not the forwards.
    parallel = dataclasses.replace(work, render_workers=2)
    cell = estimate_seconds(RunPlan([parallel], []), RATES).cells["lsd_only"]
    assert cell.after_s == pytest.approx(4000 * (0.0025 + 2 * 0.01) + 1.0)


def test_the_oracle_servo_cell_only_renders():
    work = CellWork("oracle", "servo", servo_steps=1000, render_key="scene")
    cell = estimate_seconds(RunPlan([work], []), RATES).cells["oracle"]
    assert cell.train_s == 0 and cell.after_s == pytest.approx(1000 * 0.005 + 1.0)


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(0, "0 s"), (45.4, "45 s"), (89, "89 s"), (2460, "41 min"), (7800, "2 h 10 min")],
)
def test_durations_read_as_a_person_would_say_them(seconds, text):
    assert est.duration(seconds) == text


def test_the_line_says_what_is_cached_and_what_was_measured():
    cells = {"a": est.CellEstimate(600, 60), "b": est.CellEstimate(), "c": est.CellEstimate(1800)}
    line = RunEstimate(
        cells, {"train": 0.0, "test": 60.0}, cached=("b",), measured="2 designs", probe_s=12
    ).line()
    assert line == (
        "vsbench: estimated 42 min for 3 cells (1 cached) and 1 dataset to render; "
        "measured in 12 s: 2 designs"
    )
    everything = RunEstimate({"a": est.CellEstimate(), "b": est.CellEstimate()}, {}, ("a", "b"))
    assert everything.line() == "vsbench: estimated 0 s: all 2 cells cached"


def test_the_line_warns_when_other_processes_were_busy_while_it_measured(monkeypatch):
    monkeypatch.setattr(est.os, "cpu_count", lambda: 2)
    cells = {"a": est.CellEstimate(600)}

    def line(busy: float | None) -> str:
        return RunEstimate(cells, {}, measured="1 design", probe_s=3, busy_elsewhere=busy).line()

    quiet = "vsbench: estimated 10 min for 1 cell (0 cached); measured in 3 s: 1 design"
    assert line(None) == line(0.1) == quiet
    assert line(1.46) == quiet + (
        " (other processes kept 1.5 of 2 CPUs busy while it measured: the run takes less if"
        " they stop)"
    )


def test_the_plan_of_the_smoke_suite(tmp_path, monkeypatch):
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import find_suite
    from vsbench.suites.spec import load_spec

    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path))
    profile = get_profile("smoke")
    plan = est.plan_run(load_spec(find_suite("smoke")), profile)
    assert [(c.cell, c.cached) for c in plan.cells] == [
        ("constant", False),
        ("ours_resnet18", False),
    ]
    trained = plan.cells[1]
    t = profile.training
    epochs = t.epochs + t.finetune_epochs
    (training,) = trained.trainings
    assert training.batches == epochs * -(-profile.pairs["train"] // t.batch_size)
    assert training.eval_samples == epochs * profile.pairs["val"]
    assert training.shared is None  # a regression cell's training is its own
    assert trained.test_samples == est.TEST_PASSES * profile.pairs["test"]
    assert trained.design.batch_size == t.batch_size and not trained.design.frozen_stem
    assert {d.name: d.pairs for d in plan.data} == profile.pairs  # nothing rendered yet
    assert len(plan.render_specs) == 1  # one scene size to time for all three


def test_cells_that_share_a_training_pay_for_it_once():
    def servo(cell: str, *shared: str | None) -> CellWork:
        trainings = tuple(TrainingWork(DESIGN, 1, 10, shared=s) for s in shared)
        return CellWork(cell, "servo", design=DESIGN, trainings=trainings)

    plan = RunPlan(
        [
            servo("a", "lsd"),
            servo("b", "lsd"),
            servo("c", "other"),
            servo("switch", "lsd", "ssd"),  # pays for its SSD regressor alone
            servo("own", None),
            servo("own_again", None),  # a cell's own training is never shared
        ],
        [],
    )
    cells = estimate_seconds(plan, RATES).cells
    one = cells["a"].train_s
    assert one > 0
    assert cells["b"].train_s == 0.0
    assert cells["c"].train_s == one
    assert cells["switch"].train_s == pytest.approx(one)
    assert cells["own"].train_s == cells["own_again"].train_s == one


def test_the_plan_of_servo_recipe_follows_its_recipes_and_episodes(tmp_path, monkeypatch):
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import find_suite
    from vsbench.suites.spec import load_spec

    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path))
    profile = get_profile("quick")
    cells = {c.cell: c for c in est.plan_run(load_spec(find_suite("servo_recipe")), profile).cells}
    # 100 episodes of the profile's steps each, from the cells' profile_params.
    assert {c.servo_steps for c in cells.values()} == {100 * profile.steps}
    # Rendered over as many workers as the servo cell starts: one per core, at most one per
    # episode.
    monkeypatch.setattr("vsbench.servo.render_pool.default_workers", lambda: 3)
    smoke = est.plan_run(load_spec(find_suite("servo_recipe")), get_profile("smoke")).cells
    assert {c.render_workers for c in smoke} == {min(3, get_profile("smoke").episodes)}
    cells3 = est.plan_run(load_spec(find_suite("servo_recipe")), profile).cells
    assert {c.render_workers for c in cells3} == {3}
    # The two run-time corrections change the policy, not the training: one training.
    (paper,) = cells["paper"].trainings
    assert paper.shared is not None
    assert cells["bias_calibration"].trainings == cells["symmetric_estimate"].trainings == (paper,)
    assert len({c.trainings for c in cells.values()}) == 4
    # The longer schedule: 4 epochs and the profile's fine-tune epoch.
    t = profile.training
    assert paper.epochs == t.epochs + t.finetune_epochs
    assert cells["longer_schedule"].trainings[0].epochs == 4 + t.finetune_epochs


def test_the_plan_of_switching_prices_each_shared_network_once(tmp_path, monkeypatch):
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import find_suite
    from vsbench.suites.spec import load_spec

    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path))
    profile = get_profile("quick")
    spec = load_spec(find_suite("switching"))
    cells = {c.cell: c for c in est.plan_run(spec, profile, seeds=2).cells}

    def shared(cell: str) -> list[str | None]:
        return [t.shared for t in cells[cell].trainings]

    lsd = shared("lsd_only")[0]
    # The LSD regressor of lsd_only (4 epochs) is the switches', meta_switch's warm start and
    # cnn_dvs's far expert; the SSD regressor is both switches'.
    assert shared("vanilla_switch")[0] == shared("cnn_switch")[0] == lsd
    assert shared("meta_switch")[0] == shared("cnn_dvs")[0] == lsd
    assert shared("vanilla_switch")[1] == shared("cnn_switch")[1] != lsd
    assert shared("meta_switch")[1] is None  # its meta-training is its own
    assert len(cells["cnn_switch"].trainings) == 3 and not cells["dvs"].trainings
    # comb and implicit_switch train their own networks on LSD + SSD, for 2 epochs.
    assert len({*shared("comb"), *shared("implicit_switch"), lsd}) == 3
    # A second seed trains its own networks, shared again among its rows.
    assert shared("lsd_only.seed1")[0] not in {lsd, None}
    assert shared("cnn_switch.seed1")[0] == shared("lsd_only.seed1")[0]
    signatures = {t.shared for c in cells.values() for t in c.trainings if t.shared}
    # Per seed: LSD, SSD, classifier, comb, joint.
    assert len(signatures) == 2 * 5
    # pbvs_features_224 renders its episodes at 224², the other rows at the profile's 64².
    assert cells["pbvs_features_224"].render_key.startswith("tabletop@224:")
    assert cells["pbvs_features"].render_key.startswith("tabletop@64:")


class _Clock:
    """perf_counter for the probe: each step advances it by the next of ``durations``."""

    def __init__(self, durations: list[float]) -> None:
        self.now, self.durations, self.calls = 0.0, list(durations), 0

    def perf_counter(self) -> float:
        return self.now

    def step(self) -> None:
        self.now += self.durations[self.calls]
        self.calls += 1


def test_probe_skips_its_warm_up_batches_and_times_at_least_the_minimum(monkeypatch) -> None:
    # A VGG16-like warm-up: the first batches are slow and each already exceeds the budget.
    clock = _Clock([6.0, 3.7, 3.1, 3.0, 3.0, 3.0])
    monkeypatch.setattr(est, "time", clock)
    seconds = est._median_time(clock.step, batches=4, budget_s=2.0, warmup=2, min_batches=2)
    assert clock.calls == 4  # two untimed, then two timed although the first took the budget
    assert seconds == pytest.approx(3.05)


def test_probe_stops_timing_once_the_budget_is_spent_after_the_minimum(monkeypatch) -> None:
    clock = _Clock([0.9, 0.5, 0.4, 0.4, 0.4, 0.4, 0.4])
    monkeypatch.setattr(est, "time", clock)
    seconds = est._median_time(clock.step, batches=4, budget_s=1.0, warmup=2, min_batches=2)
    assert clock.calls == 5  # 0.4 + 0.4 < 1.0, so a third timed batch; then 1.2 >= 1.0
    assert seconds == pytest.approx(0.4)
