import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from vsbench.allocator import OPT_OUT, TUNABLES, describe, runs_on_glibc, tuned_environment

needs_glibc = pytest.mark.skipif(not runs_on_glibc(), reason="glibc's malloc settings only")


def test_the_settings_are_added_where_none_are_set() -> None:
    tuned = tuned_environment({"PATH": "/bin"}, glibc=True)
    assert tuned == {"PATH": "/bin", "GLIBC_TUNABLES": TUNABLES}


def test_the_users_other_tunables_are_kept_in_front() -> None:
    tuned = tuned_environment({"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX512F"}, glibc=True)
    assert tuned is not None
    assert tuned["GLIBC_TUNABLES"] == f"glibc.cpu.hwcaps=-AVX512F:{TUNABLES}"


@pytest.mark.parametrize(
    "environ",
    [
        {"GLIBC_TUNABLES": "glibc.malloc.arena_max=2"},  # the user's own malloc settings
        {"GLIBC_TUNABLES": TUNABLES},  # after the re-execution: no second one
        {OPT_OUT: "1"},
    ],
)
def test_nothing_changes_where_malloc_is_already_decided(environ: dict[str, str]) -> None:
    assert tuned_environment(environ, glibc=True) is None


def test_an_opt_out_of_0_does_not_opt_out() -> None:
    assert tuned_environment({OPT_OUT: "0"}, glibc=True) is not None


def test_nothing_changes_without_glibc() -> None:
    assert tuned_environment({}, glibc=False) is None


def test_describe_names_the_settings_in_force() -> None:
    assert "keeps freed memory" in describe({"GLIBC_TUNABLES": TUNABLES}, glibc=True)
    assert "arena_max=2" in describe({"GLIBC_TUNABLES": "glibc.malloc.arena_max=2"}, glibc=True)
    assert OPT_OUT in describe({OPT_OUT: "1"}, glibc=True)
    assert "did not start through the vsbench command" in describe({}, glibc=True)
    assert describe({"GLIBC_TUNABLES": TUNABLES}, glibc=False).startswith("not glibc")


# Allocates, writes and frees 64 MiB twenty times and prints the page faults that took. With
# glibc's defaults each round is a fresh mmap whose every page faults in; with vsbench's
# settings the freed block stays in the heap and later rounds fault nothing.
CHILD = """
import json, os, resource, sys
from vsbench.allocator import restart_with_tuned_malloc
restart_with_tuned_malloc()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    block = bytearray(64 << 20)
    block[::4096] = b"x" * len(block[::4096])
    del block
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(json.dumps([os.environ.get("GLIBC_TUNABLES", ""), sys.argv[1:], faults]))
"""


def run_child(tmp_path: Path, environ: dict[str, str]) -> tuple[str, list[str], int]:
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(CHILD))
    env = {k: v for k, v in os.environ.items() if k not in ("GLIBC_TUNABLES", OPT_OUT)}
    done = subprocess.run(
        [sys.executable, str(script), "--flag", "value"],
        env={**env, **environ},
        capture_output=True,
        text=True,
        check=True,
    )
    tunables, args, faults = json.loads(done.stdout)
    return tunables, args, faults


@needs_glibc
def test_the_process_restarts_with_the_settings_and_its_arguments(tmp_path: Path) -> None:
    tunables, args, _ = run_child(tmp_path, {})
    assert tunables == TUNABLES
    assert args == ["--flag", "value"]


@needs_glibc
def test_the_settings_stop_the_kernel_refaulting_freed_memory(tmp_path: Path) -> None:
    *_, tuned = run_child(tmp_path, {})
    *_, defaults = run_child(tmp_path, {OPT_OUT: "1"})
    # 20 rounds of 16,384 pages: the defaults fault them all, the settings about one round's.
    assert defaults > 15 * 16_384
    assert tuned < 3 * 16_384
