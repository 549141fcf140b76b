"""``vsbench cache list / gc / verify`` on a home that a real smoke run filled."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from vsbench.cli import main

SMOKE = Path(__file__).parents[2] / "suites" / "smoke.yaml"
SUITE = f"""
include: {SMOKE}
name: cachetest
cells:
  - {{id: constant, task: constant}}
  - {{id: tiny, encoder: ours_resnet18, params: {{epochs: 1, finetune_epochs: 0}}}}
matrix: null
"""


@pytest.fixture(scope="module")
def filled(tmp_path_factory: pytest.TempPathFactory, smoke_run) -> Path:
    """A home after one smoke run of a two-cell suite; each test gets its own copy."""
    root = tmp_path_factory.mktemp("cache")
    suite = root / "cachetest.yaml"
    suite.write_text(SUITE)
    smoke_run(suite, {**os.environ, "VSBENCH_HOME": str(root / "home")})
    return root / "home"


@pytest.fixture
def home(filled: Path, private_home: Path) -> Path:
    shutil.copytree(filled, private_home)
    return private_home


def cache(*args: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(["cache", *args])
    out, err = capsys.readouterr()
    return code, out, err


def rows(out: str) -> list[list[str]]:
    """The table's rows, cut at the header's column starts: kind, state, size, age, what, key."""
    lines = out.splitlines()
    head = lines[0]
    starts = [head.index(name) for name in ("kind", "state", "size", "age", "what", "key", "why")]
    return [
        [line[a:b].strip() for a, b in zip(starts, [*starts[1:], None], strict=True)]
        for line in lines[1:-1]
    ]


def make_stale_cell(home: Path) -> Path:
    """A cell whose identity no current code computes: a copy of one with its code edited."""
    cell = next(p for p in (home / "cells").iterdir() if (p / "result.json").is_file())
    stale = cell.with_name("0" * 20)
    shutil.copytree(cell, stale)
    result = json.loads((stale / "result.json").read_text())
    module = next(iter(result["identity"]["code"]))
    result["identity"]["code"][module] = "f" * 16
    (stale / "result.json").write_text(json.dumps(result))
    return stale


def test_list_shows_every_cell_and_dataset_as_current(home, capsys) -> None:
    code, out, _ = cache("list", capsys=capsys)
    assert code == 0
    listed = rows(out)
    cells = [r for r in listed if r[0] == "cell"]
    assert sorted(r[4] for r in cells) == ["cachetest/smoke/constant", "cachetest/smoke/tiny"]
    assert {r[1] for r in listed} == {"current"}
    assert len([r for r in listed if r[0] == "dataset"]) == 3  # train, val, test
    assert "entries in" in out.splitlines()[-1] and "current" in out.splitlines()[-1]


def test_gc_is_a_dry_run_without_yes_then_removes_what_is_stale(home, capsys) -> None:
    stale = make_stale_cell(home)
    partial = home / "cells" / ("1" * 20)
    (partial / "run").mkdir(parents=True)  # a killed run's leftover: no result.json
    code, out, _ = cache("list", capsys=capsys)
    states = {r[5]: r[1] for r in rows(out) if r[0] == "cell"}
    assert states[stale.name] == "stale" and states[partial.name] == "partial"
    code, out, _ = cache("gc", capsys=capsys)
    assert code == 0 and "would remove cell" in out and "add --yes" in out
    assert stale.exists() and partial.exists()
    code, out, _ = cache("gc", "--yes", capsys=capsys)
    assert code == 0
    assert "removed 2 entries" in out and "freed" in out
    assert not stale.exists() and not partial.exists()
    code, out, _ = cache("list", capsys=capsys)
    assert {r[1] for r in rows(out)} == {"current"}  # everything current is kept
    assert len([r for r in rows(out) if r[0] == "cell"]) == 2


def test_a_suite_no_plugin_registers_stays_current_with_its_results_elsewhere(home, capsys) -> None:
    # As after ``vsbench suite run FILE --results DIR``: the home holds none of its results.
    shutil.rmtree(home / "results")
    code, out, _ = cache("list", capsys=capsys)
    assert code == 0
    assert sorted(r[1] for r in rows(out) if r[0] == "cell") == ["current", "current"]
    code, out, _ = cache("gc", "--yes", capsys=capsys)
    assert out.splitlines() == ["removed 0 entries, 0 B freed"]
    assert len([p for p in (home / "cells").iterdir() if (p / "result.json").is_file()]) == 2


def test_gc_refuses_while_a_run_uses_the_cache(home, capsys) -> None:
    make_stale_cell(home)
    with open(home / ".in-use.lock", "a") as handle:  # as a running suite holds it
        fcntl.flock(handle, fcntl.LOCK_SH)
        code, out, err = cache("gc", "--yes", capsys=capsys)
    assert code == 2
    assert err.count("\n") == 1 and "another vsbench run is using the cache" in err
    assert len(list((home / "cells").iterdir())) == 3  # nothing deleted


def test_a_gc_killed_while_deleting_leaves_no_cell_a_run_takes_as_done(home) -> None:
    from vsbench.suites import cache_store

    stale = make_stale_cell(home)
    env = {**os.environ, "VSBENCH_HOME": str(home)}
    # Stop the deletion between its two steps: the folder is moved aside, not yet deleted.
    script = (
        "import os, signal, shutil\n"
        "shutil.rmtree = lambda *a, **k: os.kill(os.getpid(), signal.SIGKILL)\n"
        "from vsbench.cli import main\n"
        "main(['cache', 'gc', '--yes'])\n"
    )
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True)
    assert done.returncode == -signal.SIGKILL
    assert not stale.exists()  # no result under its key any more
    leftovers = cache_store.leftover_trash()
    assert [p.name.startswith(f".trash-{stale.name}") for p in leftovers] == [True]
    assert main(["cache", "gc", "--yes"]) == 0  # the next gc finishes the job
    assert cache_store.leftover_trash() == []


def test_verify_passes_then_names_a_checkpoint_that_does_not_load(home, capsys) -> None:
    code, out, _ = cache("verify", capsys=capsys)
    assert code == 0 and out.startswith("ok:")
    checkpoint = next((home / "cells").rglob("best.safetensors"))
    checkpoint.write_bytes(checkpoint.read_bytes()[:100])
    code, out, err = cache("verify", capsys=capsys)
    assert code == 1
    assert f"FAIL {checkpoint}: does not load" in out
    assert "cache verify: 1 problem(s)" in err


def test_verify_names_a_dataset_shard_whose_checksum_does_not_match(home, capsys) -> None:
    shard = next((home / "datasets").rglob("labels.npy"))
    data = bytearray(shard.read_bytes())
    data[-1] ^= 0xFF
    shard.write_bytes(bytes(data))
    code, out, _ = cache("verify", "--kind", "dataset", capsys=capsys)
    assert code == 1 and "FAIL" in out


def test_a_shared_network_is_current_while_its_code_is(home) -> None:
    from vsbench.suites import cache_store

    network = home / "networks" / ("2" * 20)
    (network / "run").mkdir(parents=True)
    (network / "run" / "best.json").write_text("{}")
    identity = {"kind": "pose", "code": {"vsbench.losses": "0" * 16}}
    (network / "identity.json").write_text(json.dumps(identity))
    states = {e.key: e.state for e in cache_store.entries(sizes=False)}
    assert states[network.name] == "stale"
    from vsbench.code_identity import module_identity

    identity["code"]["vsbench.losses"] = module_identity("vsbench.losses")
    (network / "identity.json").write_text(json.dumps(identity))
    states = {e.key: e.state for e in cache_store.entries(sizes=False)}
    assert states[network.name] == "current"
