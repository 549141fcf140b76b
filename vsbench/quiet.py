"""Keep library chatter out of the terminal: Lightning's info lines and known-harmless warnings.

Inside ``library_output(log_file)`` the libraries' log lines ("GPU available: ...", tips, "fit
stopped") and the warnings listed in ``HARMLESS_WARNINGS`` go to ``log_file`` (a run keeps
them in ``RUN/logs/lightning.log``) instead of the terminal. Their log warnings and errors,
and every other warning, still reach the terminal (and the file): nothing real is hidden.
"""

from __future__ import annotations

import logging
import re
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# The loggers of Lightning, under the names of its packages (``lightning`` or the standalone
# ``pytorch_lightning`` and ``lightning_fabric``); an unused name costs nothing.
LIBRARY_LOGGERS = ("lightning.pytorch", "lightning.fabric", "pytorch_lightning", "lightning_fabric")

# Warnings that come with training runs and say nothing about them (regular expressions,
# searched in the message).
HARMLESS_WARNINGS = (
    # Lightning calls torch APIs that torch has deprecated; nothing a user can change.
    r"`isinstance\(treespec, LeafSpec\)` is deprecated",
    r"torch\.distributed\.nn\.functional\.all_gather is deprecated",
    # Under DDP: PoseRegression gathers the validation predictions itself, so these metrics
    # are already the same on every process.
    r"use `self\.log\('val_(rl|median_t_m|median_r_rad)', \.\.\., sync_dist=True\)`",
    # Lightning's hint to raise num_workers: on a few shared cores, workers only add cost.
    r"does not have many workers",
    # vsbench keeps the TensorBoard logs and lightning.log beside metrics.csv.
    r"Experiment logs directory .* exists and is not empty",
    # The model summary's size estimate under mixed precision.
    r"Precision .* is not supported by the model summary",
    # deterministic="warn" on purpose: runs are as reproducible as the device allows.
    r"does not have a deterministic implementation",
    # A frozen part (an encoder under heads-only fine-tuning) is held in eval mode on purpose.
    r"module\(s\) in eval mode at the start of training",
)
_HARMLESS = re.compile("|".join(HARMLESS_WARNINGS))

# Where warnings go in the log file.
_WARNINGS_LOGGER = "vsbench.warnings"


def is_harmless(message: str) -> bool:
    """Whether a warning's message is one of ``HARMLESS_WARNINGS``."""
    return _HARMLESS.search(message) is not None


@contextmanager
def library_output(log_file: Path | None = None) -> Iterator[None]:
    """Inside, library log lines and harmless warnings go to ``log_file`` (or nowhere), not the
    terminal; library log warnings and errors, and all other warnings, still show."""
    handlers: list[logging.Handler] = []
    if log_file is not None:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        # delay: no empty file where nothing was logged.
        to_file = logging.FileHandler(log_file, encoding="utf-8", delay=True)
        to_file.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        handlers.append(to_file)
    to_terminal = logging.StreamHandler(sys.stderr)
    to_terminal.setLevel(logging.WARNING)
    to_terminal.setFormatter(logging.Formatter("%(name)s: %(levelname)s: %(message)s"))

    saved = []
    for name in LIBRARY_LOGGERS:
        logger = logging.getLogger(name)
        saved.append((logger, logger.handlers[:], logger.level, logger.propagate))
        logger.handlers = [*handlers, to_terminal]
        logger.setLevel(logging.INFO)
        logger.propagate = False
    recorded = logging.getLogger(_WARNINGS_LOGGER)
    # A logger without handlers would fall back to printing on stderr.
    recorded.handlers = handlers[:] or [logging.NullHandler()]
    recorded.setLevel(logging.INFO)
    recorded.propagate = False

    with warnings.catch_warnings():
        show = warnings.showwarning  # whatever shows warnings now (Python's, a test runner's)

        def divert(
            message: Warning | str,
            category: type[Warning],
            filename: str,
            lineno: int,
            file: Any = None,
            line: str | None = None,
        ) -> None:
            recorded.warning("%s: %s (%s:%d)", category.__name__, message, filename, lineno)
            if not is_harmless(str(message)):
                show(message, category, filename, lineno, file, line)

        warnings.showwarning = divert
        try:
            yield
        finally:
            for logger, old_handlers, level, propagate in saved:
                logger.handlers = old_handlers
                logger.setLevel(level)
                logger.propagate = propagate
            recorded.handlers = []
            for handler in handlers:
                handler.close()
