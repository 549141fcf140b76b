import gc
import json
import os
import signal
import subprocess
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import pytorch_lightning as pl
import torch

from vsbench.errors import UsageError
from vsbench.hardware import cpu_has_fast_bf16
from vsbench.suites.results import read_result
from vsbench.suites.runner import run_suite

# The cnn_design machinery cut to the bone: the constant baseline and one tiny training run.
TINY = """
include: {smoke}
name: tiny
cells:
  - {{id: constant, task: constant}}
  - {{id: ours_resnet18, encoder: ours_resnet18, params: {{epochs: 1, finetune_epochs: 0}}}}
matrix: null
"""
# TINY with one batch per epoch (16 of the 64 smoke training pairs): the tests that only need a
# training to run, or to be running, need no more.
ONE_BATCH = TINY.replace("finetune_epochs: 0}}", "finetune_epochs: 0, train_pairs: 16}}")


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    """One vsbench home for the module, so the smoke datasets are rendered once."""
    return tmp_path_factory.mktemp("home")


@pytest.fixture
def env(home, monkeypatch) -> dict[str, str]:
    monkeypatch.setenv("VSBENCH_HOME", str(home))
    return {**os.environ, "VSBENCH_HOME": str(home)}


def write_suite(folder: Path, text: str, name: str = "tiny") -> Path:
    smoke = Path(__file__).parents[2] / "suites" / "smoke.yaml"
    path = folder / f"{name}.yaml"
    path.write_text(text.format(smoke=smoke))
    return path


def smoke_labels(suite: Path, dataset: str) -> np.ndarray:
    """The float64 labels of a suite dataset at the smoke profile, from the data cache."""
    from vsbench.data.dataset import load_dataset
    from vsbench.profiles import get_profile
    from vsbench.suites import datasets
    from vsbench.suites.spec import load_spec

    spec = load_spec(suite)
    path = datasets.ensure(spec.datasets[dataset], get_profile("smoke")).path
    return np.asarray(load_dataset(path).labels, dtype=np.float64)


def vsbench(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "vsbench.cli", *args], capture_output=True, text=True, env=env
    )


def planned(suite: Path, seeds: int | None = None) -> tuple[list[str], list[str], int]:
    """What the estimate prices for a run of ``suite`` now: (the runs it counts as cached, the
    runs still to execute, the pairs still to render)."""
    from vsbench.profiles import get_profile
    from vsbench.suites.estimate import plan_run
    from vsbench.suites.spec import load_spec

    plan = plan_run(load_spec(suite), get_profile("smoke"), seeds)
    cached = [c.cell for c in plan.cells if c.cached]
    return cached, [c.cell for c in plan.cells if not c.cached], sum(d.pairs for d in plan.data)


def test_suite_runs_then_reuses_every_cell(env, tmp_path):
    suite = write_suite(tmp_path, TINY)
    cached, to_run, _ = planned(suite)
    gc.disable()  # only what the runner collects itself is collected
    try:
        first = run_suite(str(suite), "smoke")
        # The trained cell's model and trainer are freed when it ends, not cells later.
        assert not [o for o in gc.get_objects() if isinstance(o, pl.LightningModule)]
    finally:
        gc.enable()
    assert [r.cell for r in first.results] == ["constant", "ours_resnet18"]
    assert all(r.status == "ok" for r in first.results)
    assert first.reused == []
    # The runner executed the very runs the estimate priced, and now the estimate counts
    # every one as cached and nothing left to render.
    assert (cached, to_run) == ([], ["constant", "ours_resnet18"])
    assert planned(suite) == (["constant", "ours_resnet18"], [], 0)
    constant, trained = first.results
    # The constant cell scores the training set's mean label on the test set: RL by hand,
    # (MSE(t) + 0.2·MSE(θu)) / 1.2 over every test pair and component.
    train_labels, test_labels = smoke_labels(suite, "train"), smoke_labels(suite, "test")
    mean = train_labels.mean(axis=0)
    assert constant.provenance["label_mean"] == pytest.approx(mean.tolist(), rel=1e-12)
    error = test_labels - mean.astype(np.float32)  # the prediction is float32
    rl = (np.mean(error[:, :3] ** 2) + 0.2 * np.mean(error[:, 3:] ** 2)) / 1.2
    assert constant.metrics["rl"].value == pytest.approx(rl, rel=1e-6)
    assert constant.metrics["rl"].n == len(test_labels) == 32  # the smoke profile's test set
    assert constant.metrics["params"].value == 0.0
    # The median translation error over the 32 pairs: the mean of the two middle values
    # (docs/conventions.md).
    distances = np.sort(np.linalg.norm(error[:, :3], axis=1))
    assert constant.metrics["median_t"].value == pytest.approx(
        (distances[15] + distances[16]) / 2, rel=1e-9
    )
    # The trained cell: a model's RL on the same test set, not the baseline's; one epoch of
    # the 64 smoke training pairs (the cell's params, not the profile's 4 + 1 epochs).
    assert trained.metrics["rl"].n == 32
    assert trained.metrics["rl"].value != pytest.approx(constant.metrics["rl"].value, rel=1e-3)
    assert trained.metrics["train_samples"].value == 64.0
    assert trained.metrics["params"].value > 1e7
    # "auto": bf16 autocast where training ran on a CPU with native bf16, fp32 elsewhere.
    on_fast_bf16_cpu = cpu_has_fast_bf16() and not torch.cuda.is_available()
    assert trained.provenance["precision"] == ("bf16-mixed" if on_fast_bf16_cpu else "32-true")
    assert trained.versions["vsbench"] and trained.hardware["cpu_count"]
    assert trained.config["profile"]["training"]["epochs"] == 4  # params override, not profile
    assert trained.config["cell"]["params"] == {"epochs": 1, "finetune_epochs": 0}
    for result in first.results:
        stored = read_result(first.results_folder / f"{result.cell}.json")
        assert stored == result
    again = run_suite(str(suite), "smoke")
    assert again.reused == ["constant", "ours_resnet18"]
    assert [r.model_dump() for r in again.results] == [r.model_dump() for r in first.results]


def test_failing_cell_is_recorded_and_the_rest_go_on(env, tmp_path):
    text = TINY.replace(
        "params: {{epochs: 1, finetune_epochs: 0}}", "params: {{epochs: 0}}"
    ).replace("name: tiny", "name: failing")
    suite = write_suite(tmp_path, text, "failing")
    # No estimate: its probe trains the failing cell's design, which tells nothing here.
    done = vsbench("suite", "run", str(suite), "--profile", "smoke", "--no-estimate", env=env)
    assert done.returncode == 1
    assert "failed: ours_resnet18: UsageError: epochs must be >= 1" in done.stderr
    folder = Path(env["VSBENCH_HOME"]) / "results" / "failing" / "smoke"
    assert read_result(folder / "constant.json").status == "ok"
    failed = read_result(folder / "ours_resnet18.json")
    assert failed.status == "failed" and "epochs must be >= 1" in failed.error
    # A failed cell is not cached: the next run tries it again.
    rerun = vsbench("suite", "run", str(suite), "--profile", "smoke", "--no-estimate", env=env)
    assert rerun.returncode == 1 and "1 ran, 1 cached" in rerun.stdout


def wait_for(
    happened: Callable[[], bool], what: str, process: subprocess.Popen, log: Path, timeout_s: float
) -> None:
    """Poll until ``happened()``; fail, with the run's stderr, where ``process`` ends first or
    ``timeout_s`` pass."""
    deadline = time.monotonic() + timeout_s
    while not happened():
        if process.poll() is not None:
            pytest.fail(f"the run ended ({process.returncode}) before {what}:\n{log.read_text()}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"no {what} within {timeout_s:.0f} s:\n{log.read_text()}")
        time.sleep(0.1)


def test_killed_run_keeps_finished_cells_and_resumes(env, tmp_path, smoke_command):
    text = ONE_BATCH.replace("name: tiny", "name: killed").replace("epochs: 1,", "epochs: 10,")
    suite = write_suite(tmp_path, text, "killed")
    home = Path(env["VSBENCH_HOME"])
    folder = home / "results" / "killed" / "smoke"
    # A training writes best.json after its first epoch; earlier tests' runs left theirs.
    earlier_checkpoints = set(home.glob("cells/*/run/best.json"))
    log = tmp_path / "stderr.txt"
    with open(log, "w") as stderr:
        process = subprocess.Popen(
            smoke_command(suite),
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=stderr,
        )
    wait_for(lambda: (folder / "constant.json").exists(), "constant.json", process, log, 300)
    wait_for(
        lambda: bool(set(home.glob("cells/*/run/best.json")) - earlier_checkpoints),
        "first epoch of the trained cell",
        process,
        log,
        300,
    )
    os.kill(process.pid, signal.SIGKILL)  # 9 of its 10 epochs still to go
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the run ended before it was killed"
    assert read_result(folder / "constant.json").status == "ok"
    assert not (folder / "ours_resnet18.json").exists()
    assert not list(folder.glob(".*.tmp"))
    resumed = run_suite(str(suite), "smoke")
    assert resumed.reused == ["constant"]
    assert [r.status for r in resumed.results] == ["ok", "ok"]


def test_a_results_folder_carried_to_another_cache_resumes_the_run(env, tmp_path, monkeypatch):
    from vsbench.suites import cache_store

    text = ONE_BATCH.replace("name: tiny", "name: carried")
    suite = write_suite(tmp_path, text, "carried")
    carried = tmp_path / "results"
    first = run_suite(str(suite), "smoke", results_root=carried, estimate=False)
    assert first.reused == []
    folder = carried / "carried" / "smoke"
    stored = [read_result(folder / f"{r.cell}.json").model_dump(mode="json") for r in first.results]
    # Another machine: an empty cache, the results folder copied over.
    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "elsewhere"))
    again = run_suite(str(suite), "smoke", results_root=carried, estimate=False)
    assert again.reused == ["constant", "ours_resnet18"]
    assert [r.model_dump(mode="json") for r in again.results] == stored
    cells = [entry for entry in cache_store.entries() if entry.kind == "cell"]
    assert sorted(entry.key for entry in cells) == sorted(r.cache_key for r in first.results)
    assert [entry.state for entry in cells] == ["current", "current"]
    # Its run folder stayed behind, and verify does not count that against it.
    assert not (cells[1].path / "run").exists() and not (cells[0].path / "run").exists()
    assert [cache_store.verify(entry) for entry in cells] == [[], []]
    # A row whose spec changed since is not taken from the folder: it trains again, and the
    # cache holds no entry for its old result.
    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "third"))
    changed = write_suite(tmp_path, text.replace("epochs: 1,", "epochs: 2,"), "carried")
    third = run_suite(str(changed), "smoke", results_root=carried, estimate=False)
    assert third.reused == ["constant"]
    assert third.results[1].metrics["train_samples"].value == 32.0  # two epochs of 16 pairs
    held = sorted(entry.key for entry in cache_store.entries() if entry.kind == "cell")
    assert held == sorted(r.cache_key for r in third.results)


def test_jobs_run_cells_in_processes(env, tmp_path):
    suite = write_suite(tmp_path, ONE_BATCH.replace("name: tiny", "name: parallel"), "parallel")
    outcome = run_suite(str(suite), "smoke", jobs=2)
    assert [r.status for r in outcome.results] == ["ok", "ok"]


def test_ray_executor_runs_the_suite_on_a_local_ray(env, tmp_path):
    pytest.importorskip("ray")
    suite = write_suite(tmp_path, TINY.replace("name: tiny", "name: on_ray"), "on_ray")
    outcome = run_suite(str(suite), "smoke", executor_name="ray")
    assert [r.status for r in outcome.results] == ["ok", "ok"]
    assert outcome.reused == []


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["suite", "run", "cnn_desing"], "unknown suite 'cnn_desing'; did you mean cnn_design?"),
        (["suite", "run", "smoke", "--profile", "huge"], "unknown profile 'huge'"),
        (["suite", "run", "smoke", "--executor", "slurm"], "unknown executor 'slurm'"),
        (["suite", "run", "missing.yaml"], "suite file not found: missing.yaml"),
    ],
)
def test_bad_input_exits_2_in_one_line(env, args, expected):
    done = vsbench(*args, env=env)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().count("\n") == 0
    assert expected in done.stderr


def test_unknown_names_are_all_reported_before_anything_runs(env, tmp_path):
    text = TINY.replace("encoder: ours_resnet18", "encoder: ours_resnet81").replace(
        "{{id: constant, task: constant}}", "{{id: constant, task: konstant}}"
    )
    suite = write_suite(tmp_path, text.replace("name: tiny", "name: typos"), "typos")
    with pytest.raises(UsageError) as error:
        run_suite(str(suite), "smoke")
    message = str(error.value)
    assert "cell constant: unknown task 'konstant'" in message
    assert (
        "cell ours_resnet18: unknown encoder 'ours_resnet81'; did you mean ours_resnet18" in message
    )
    assert not (Path(env["VSBENCH_HOME"]) / "results" / "typos").exists()


def test_malformed_yaml_and_missing_field_exit_2(env, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    done = vsbench("suite", "run", str(bad), env=env)
    assert done.returncode == 2 and "malformed YAML" in done.stderr
    missing = tmp_path / "nameless.yaml"
    missing.write_text(
        "primary_metric: rl\ndatasets: {}\nmetrics: {rl: {label: RL}}\ncolumns: [rl]\n"
    )
    done = vsbench("suite", "run", str(missing), env=env)
    assert done.returncode == 2 and "field name: Field required" in done.stderr


def test_unwritable_output_exits_2(env, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    done = vsbench(
        "suite", "run", "smoke", "--profile", "smoke", "--results", str(blocker), env=env
    )
    assert done.returncode == 2
    assert "cannot write the results folder" in done.stderr


def test_suite_list_and_show(env):
    listing = vsbench("suite", "list", env=env)
    assert listing.returncode == 0
    assert "cnn_design" in listing.stdout and "smoke" in listing.stdout
    show = vsbench("suite", "show", "cnn_design", env=env)
    assert "ours_resnet18_eq2" in show.stdout and "loss=auto" in show.stdout


def test_leaderboard_publish_from_a_real_run(env, tmp_path):
    suite = write_suite(tmp_path, TINY.replace("name: tiny", "name: published"), "published")
    run_suite(str(suite), "smoke")
    out = tmp_path / "boards"
    done = vsbench(
        "leaderboard", "publish", "published", "--profile", "smoke", "--out", str(out), env=env
    )
    assert done.returncode == 0, done.stderr
    assert sorted(p.suffix for p in out.iterdir()) == sorted(
        [".md", ".csv", ".json", ".tex", ".html", ".png"]
    )
    board = json.loads((out / "published.json").read_text())
    assert [row["cell"] for row in board["rows"]] == ["constant", "ours_resnet18"]
    assert board["rows"][1]["provenance"]["cache_key"]
    shown = vsbench("leaderboard", "show", "published", "--profile", "smoke", env=env)
    assert "ours_resnet18" in shown.stdout and "RL ↓" in shown.stdout
    missing = vsbench("leaderboard", "show", "never_ran", env=env)
    assert missing.returncode == 2 and "run it first" in missing.stderr
    formats = vsbench(
        "leaderboard", "publish", "published", "--profile", "smoke", "--formats", "md,docx", env=env
    )
    assert formats.returncode == 2 and "unknown format 'docx'" in formats.stderr


def _prepared_servo(method: str, fit: dict | None = None):  # noqa: ANN202
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.spec import CellSpec

    params = {"method": method, **({"fit": fit} if fit else {})}
    cell = CellSpec(id="row", task="servo", train="lsd", params=params)
    return PreparedCell("suite", 1, get_profile("smoke"), cell, "key", Path("."), {}, {})


def test_a_fit_that_used_other_shared_trainings_than_its_plan_is_named(capsys, add_plugin):
    from vsbench import hookimpl, notices
    from vsbench.suites.runner import _check_plan

    notices.forget()
    # lsd_only's plan lists one shared training: its LSD regressor.
    _check_plan(_prepared_servo("lsd_only"), ["a", "a"])
    assert capsys.readouterr().err == ""
    _check_plan(_prepared_servo("lsd_only"), ["a", "b"])
    assert capsys.readouterr().err.splitlines() == [
        "vsbench: cell row: the training plan of method lsd_only lists 1 shared training, its "
        "fit used 2: the run's estimate counted the plan (see docs/plugins.md, A training plan "
        "for the estimate)"
    ]

    # A plugin's plan that raises is named; the finished cell stands.
    def broken(settings, *, profile, seed):
        raise KeyError("epochs")

    @hookimpl
    def register_training_plans(register):
        register("oracle", broken)

    add_plugin(types.SimpleNamespace(register_training_plans=register_training_plans), "broken")
    _check_plan(_prepared_servo("oracle"), [])
    assert capsys.readouterr().err.strip() == (
        "vsbench: cell row: the training plan of method oracle raised KeyError('epochs')"
    )
