"""The memory allocator settings that the ``vsbench`` command starts with.

glibc's malloc serves each allocation above its mmap threshold (128 KiB, rising with use to at
most 32 MiB) with a fresh ``mmap`` and unmaps it on ``free``, and it hands a heap's free top
back to the kernel once that passes its trim threshold. A training step allocates and frees
tens of MiB of activations, so each step faults all their pages in again: on a 2-core virtual
machine that was an eighth to a fifth of the CPU spent in the kernel. With both thresholds at
1 GiB, freed memory stays in the process and the next step reuses it
(benchmarks/bench_allocator.py measures both ways). glibc reads these settings only when a
process starts, so the command re-executes itself once with them in ``GLIBC_TUNABLES``. Results
do not depend on them: they move no number, only how fast it comes.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping

THRESHOLD_BYTES = 1 << 30
TUNABLES = (
    f"glibc.malloc.mmap_threshold={THRESHOLD_BYTES}:glibc.malloc.trim_threshold={THRESHOLD_BYTES}"
)
# Set to 1 to keep glibc's own defaults.
OPT_OUT = "VSBENCH_SYSTEM_MALLOC"


def runs_on_glibc() -> bool:
    try:
        return os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (AttributeError, ValueError, OSError):  # no confstr, or no such name here
        return False


def opted_out(environ: Mapping[str, str]) -> bool:
    return environ.get(OPT_OUT, "") not in ("", "0")


def tuned_environment(environ: Mapping[str, str], glibc: bool) -> dict[str, str] | None:
    """``environ`` with vsbench's malloc settings added to ``GLIBC_TUNABLES``, or None where
    the process should keep what it has: not glibc, opted out, or malloc already set (by the
    user, or by this function before the re-execution)."""
    current = environ.get("GLIBC_TUNABLES", "")
    if not glibc or opted_out(environ) or "glibc.malloc." in current:
        return None
    tuned = dict(environ)
    tuned["GLIBC_TUNABLES"] = f"{current}:{TUNABLES}" if current else TUNABLES
    return tuned


def describe(environ: Mapping[str, str], glibc: bool) -> str:
    """Which allocator settings a process with ``environ`` runs with, for ``vsbench doctor``."""
    current = environ.get("GLIBC_TUNABLES", "")
    if not glibc:
        return "not glibc: the system allocator's defaults"
    if TUNABLES in current:
        return f"glibc malloc keeps freed memory for reuse (GLIBC_TUNABLES={TUNABLES})"
    if "glibc.malloc." in current:
        return f"glibc malloc as GLIBC_TUNABLES sets it: {current}"
    if opted_out(environ):
        return f"glibc malloc defaults ({OPT_OUT} is set)"
    return "glibc malloc defaults (this process did not start through the vsbench command)"


def restart_with_tuned_malloc() -> None:
    """Re-execute this process with the settings where it lacks them; return where it keeps
    its own (or where the re-execution cannot start: the command then runs as it is)."""
    tuned = tuned_environment(os.environ, runs_on_glibc())
    if tuned is None or not sys.orig_argv:
        return
    # orig_argv keeps how Python was started: the console script's path, or -m and a module.
    argv = [sys.executable, *sys.orig_argv[1:]]
    try:
        os.execve(sys.executable, argv, tuned)
    except OSError:
        return
