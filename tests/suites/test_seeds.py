"""Training seeds: each row trained ``seeds`` times, each training its own cached cell, every
seed on the same episodes, and seed 0 the very cell a one-seed run computes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vsbench.cli import main
from vsbench.errors import UsageError
from vsbench.profiles import get_profile
from vsbench.suites.spec import SuiteSpec, load_spec

# Two oracle rows (it trains nothing, so a second seed must reproduce the first exactly): one
# takes the suite's two seeds, one sets its own single seed.
SEEDED = """
name: seeded
version: 1
primary_metric: proximal_pe
seeds: {seeds}
datasets:
  lsd: {{scene: tabletop, preset: lsd, role: train, seed: 0}}
cells:
  - {{id: oracle, task: servo, train: lsd, val: null, test: null,
     params: {{method: oracle, scenarios: [proximal]}}}}
  - {{id: once, task: servo, train: lsd, val: null, test: null, seeds: {once},
     params: {{method: oracle, scenarios: [proximal]}}}}
metrics:
  proximal_pe: {{label: proximal PE, direction: down}}
columns: [proximal_pe]
"""


def write_suite(folder: Path, seeds: object = 2, once: object = 1) -> Path:
    path = folder / "seeded.yaml"
    path.write_text(SEEDED.format(seeds=seeds, once=once))
    return path


@pytest.fixture
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def test_seed_runs_put_every_rows_first_seed_first_and_retrain_the_others(
    tmp_path: Path,
) -> None:
    spec = load_spec(write_suite(tmp_path, seeds=3))
    runs = spec.seed_runs()
    assert [r.label for r in runs] == ["oracle", "once", "oracle.seed1", "oracle.seed2"]
    assert [r.cell.training_seed for r in runs] == [None, None, 1, 2]
    assert all(r.cell.seed == 0 and r.cell.id == r.row for r in runs)
    # --seeds replaces the suite's count; a row's own count wins over both.
    assert [r.label for r in spec.seed_runs(1)] == ["oracle", "once"]
    assert [r.label for r in spec.seed_runs(2)] == ["oracle", "once", "oracle.seed1"]


def test_seed_zero_keeps_its_key_whatever_the_count(tmp_path: Path) -> None:
    from vsbench.suites.work import cell_identities

    quick = get_profile("quick")
    one = load_spec(write_suite(tmp_path, seeds=1))
    three = SuiteSpec.model_validate({**one.model_dump(), "seeds": 3})
    identities = {n: cell_identities(s, quick) for n, s in (("one", one), ("three", three))}
    assert identities["one"]["oracle"] == identities["three"]["oracle"]
    assert identities["one"]["once"] == identities["three"]["once"]
    seed1 = identities["three"]["oracle.seed1"]
    assert seed1 != identities["three"]["oracle"]
    assert seed1["config"]["cell"]["training_seed"] == 1
    assert seed1 != identities["three"]["oracle.seed2"]
    # A cell's own count is no part of its key either.
    twice = load_spec(write_suite(tmp_path, seeds=1, once=2))
    assert cell_identities(twice, quick)["once"] == identities["one"]["once"]


def test_every_seed_is_its_own_cached_cell_on_the_same_episodes(
    home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.suites.cache_store import CURRENT, cell_entries
    from vsbench.suites.estimate import plan_run
    from vsbench.suites.runner import run_suite

    suite = write_suite(tmp_path)
    first = run_suite(str(suite), "smoke", estimate=False)
    labels = [(r.cell, r.seed_index) for r in first.results]
    assert labels == [("oracle", 0), ("once", 0), ("oracle", 1)]
    folder = first.results_folder
    assert sorted(p.name for p in folder.glob("*.json")) == [
        "once.json",
        "oracle.json",
        "oracle.seed1.json",
        "suite.json",
    ]
    base, retrained = (
        json.loads((folder / f).read_text()) for f in ("oracle.json", "oracle.seed1.json")
    )
    assert retrained["seed_index"] == 1 and retrained["config"]["cell"]["training_seed"] == 1
    assert "training_seed" not in base["config"]["cell"]
    assert base["cache_key"] != retrained["cache_key"]
    # The same episodes: the oracle, which learns nothing, ends each one where seed 0 did.
    episodes = [r["provenance"]["episodes"]["proximal"] for r in (base, retrained)]
    assert episodes[0] == episodes[1]
    assert base["metrics"]["proximal_pe"] == retrained["metrics"]["proximal_pe"]
    # `vsbench cache` knows every seed's cell as current.
    states = {e.what: e.state for e in cell_entries()}
    assert states == {
        "seeded/smoke/oracle": CURRENT,
        "seeded/smoke/once": CURRENT,
        "seeded/smoke/oracle.seed1": CURRENT,
    }
    # One seed reuses seed 0; three run the third only.
    assert run_suite(str(suite), "smoke", estimate=False, seeds=1).reused == ["oracle", "once"]
    # The estimate of three seeds prices the third alone, as the run then does.
    plan = plan_run(load_spec(suite), get_profile("smoke"), seeds=3)
    assert [(w.cell, w.cached) for w in plan.cells] == [
        ("oracle", True),
        ("once", True),
        ("oracle.seed1", True),
        ("oracle.seed2", False),
    ]
    capsys.readouterr()
    assert (
        main(["suite", "run", str(suite), "--profile", "smoke", "--seeds", "3", "--no-estimate"])
        == 0
    )
    out = capsys.readouterr().out
    assert "4 cells (1 ran, 3 cached)" in out
    assert (folder / "oracle.seed2.json").is_file()


@pytest.mark.parametrize("bad", [0, -1, 2.5, "true", "'3'"])
@pytest.mark.parametrize("where", ["suite", "cell"])
def test_a_bad_seed_count_is_one_line_naming_the_field(
    tmp_path: Path, bad: object, where: str
) -> None:
    path = write_suite(tmp_path, **{"seeds" if where == "suite" else "once": bad})
    field = "seeds" if where == "suite" else "cells.1.seeds"
    with pytest.raises(UsageError) as error:
        load_spec(path)
    message = str(error.value)
    assert "\n" not in message
    assert f"field {field}: must be a positive integer, the trainings per row (got " in message


@pytest.mark.parametrize("bad", ["0", "-2", "1.5"])
def test_a_bad_seeds_flag_exits_2_in_one_line(
    tmp_path: Path, bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    suite = write_suite(tmp_path)
    assert main(["suite", "run", str(suite), "--profile", "smoke", "--seeds", bad]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and f"--seeds must be a positive integer, got '{bad}'" in error[0]


def test_the_estimate_plans_every_seed_as_its_own_training(home: Path) -> None:
    from vsbench.suites.estimate import plan_run

    spec = load_spec(Path(__file__).parents[2] / "suites" / "switching.yaml")
    plan = plan_run(spec, get_profile("smoke"), seeds=2)
    works = {w.cell: w for w in plan.cells}
    # The rows that train nothing keep their one seed.
    assert len(works) == sum(cell.seeds or 2 for cell in spec.all_cells()) == 20
    assert "dvs.seed1" not in works and "cnn_dvs.seed1" in works
    (seed0,), (seed1,) = works["lsd_only"].trainings, works["lsd_only.seed1"].trainings
    assert seed0.shared is not None and seed1.shared is not None
    assert seed0.shared != seed1.shared
    assert works["lsd_only.seed1"].train_batches == works["lsd_only"].train_batches > 0


def test_suite_show_gives_each_rows_seed_count(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["suite", "show", str(write_suite(tmp_path, seeds=3)), "--profile", "smoke"]) == 0
    lines = {
        line.split()[0]: line for line in capsys.readouterr().out.splitlines()[4:] if line.strip()
    }
    assert lines["oracle"].endswith("seeds=3") and lines["once"].endswith("seeds=1")
