"""The live view of a suite run: cells done of the total, the running cells and stages, ETA."""

from __future__ import annotations

import sys
import time
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


class Display:
    """A rich progress bar on a terminal; plain lines when the output is not a terminal."""

    def __init__(self, suite: str, profile: str, total: int, console: Console | None = None):
        self.console = console or Console(stderr=True)
        self.total = total
        self.running: dict[str, str] = {}
        self.started: dict[str, float] = {}
        self.progress = Progress(
            TextColumn(f"[bold]{suite}[/] ({profile})"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("cells"),
            TimeRemainingColumn(),
            TextColumn("{task.fields[now]}"),
            console=self.console,
            disable=not self.console.is_terminal,
        )
        self.task = self.progress.add_task("cells", total=total, now="")

    def __enter__(self) -> Display:
        self.progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.stop()

    def _line(self, text: str) -> None:
        if not self.console.is_terminal:
            print(text, file=sys.stderr, flush=True)

    def stage(self, cell: str, stage: str) -> None:
        """Cell ``cell`` entered ``stage`` (``data``, ``train``, ``evaluate``, ...)."""
        if self.running.get(cell) == stage:
            return
        self.running[cell] = stage
        self.started.setdefault(cell, time.perf_counter())
        now = ", ".join(f"{c}: {s}" for c, s in self.running.items())
        self.progress.update(self.task, now=now)
        self._line(f"[{cell}] {stage}")

    def finished(self, cell: str, status: str, reused: bool = False) -> None:
        self.running.pop(cell, None)
        elapsed = time.perf_counter() - self.started.pop(cell, time.perf_counter())
        how = "cached" if reused else f"{status} in {elapsed:.0f} s"
        self.progress.update(
            self.task,
            advance=1,
            now=", ".join(f"{c}: {s}" for c, s in self.running.items()),
        )
        done = int(self.progress.tasks[0].completed)
        self._line(f"[{cell}] {how} ({done}/{self.total})")
        if self.console.is_terminal:
            self.console.print(f"  {cell}: {how}", highlight=False)
