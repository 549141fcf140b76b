"""The live view of a suite run: cells done of the total, each running cell's stage and
progress, and an ETA that follows the run's estimate.

On a terminal it is a rich live display: one row for the run and one per running cell (a
training's epoch, batch, samples/s and its own ETA). Elsewhere (a log file, a pipe) it prints
plain lines: one per stage, a running training's progress at most every ``plain_every_s``
seconds and when it ends, and one per finished cell.

The ETA is the estimated seconds of what is left (``vsbench.suites.estimate``), scaled by how
the run's measured speed compares with the estimate's: the cells and datasets that finished
against their estimates, and each running training's samples/s against the rate the estimate
assumed for it (so an estimate measured while other processes slowed the probe corrects itself
within a training's first reports, not only when a cell ends); a running training counts with
its own ETA. Without an estimate (``--no-estimate``) each cell left counts the mean time of
those that ran.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.progress import BarColumn, Progress, ProgressColumn, TaskID, TextColumn
from rich.text import Text

from vsbench.training.progress import TrainProgress, clock

if TYPE_CHECKING:
    from vsbench.suites.estimate import RunEstimate

DATA = "data"  # the pseudo-cell that prepares the suite's datasets
TRAIN = "train"  # the stage in which a cell trains its networks
# Seconds of "the estimate was right" blended into the actual/estimated ratio, so that one short
# cell (the constant baseline takes a fraction of a second) does not rescale the whole run.
PRIOR_S = 30.0


@dataclass
class _Running:
    """A running cell (or the data stage): what it does and since when."""

    stage: str
    started: float
    stage_started: float
    task: TaskID | None = None
    progress: TrainProgress | None = None
    printed: float = 0.0  # when its last plain progress line was printed
    trained_s: float = 0.0  # seconds in its ``train`` stage, once that stage ended


class _Detail(ProgressColumn):
    """The text right of a row's bar, worked out at each refresh so that ETAs keep moving."""

    def __init__(self, display: Display) -> None:
        super().__init__()
        self.display = display

    def render(self, task: Any) -> Text:
        return Text(self.display.detail(task.id))


class Display:
    """A rich live display on a terminal; plain lines when the output is not a terminal."""

    def __init__(
        self,
        suite: str,
        profile: str,
        total: int,
        console: Console | None = None,
        jobs: int = 1,
        plain_every_s: float = 30.0,
    ):
        self.console = console or Console(stderr=True)
        self.terminal = self.console.is_terminal
        self.total = total
        self.jobs = max(1, jobs)  # cells at once: the cells left share the time left
        self.plain_every_s = plain_every_s
        self.estimate: RunEstimate | None = None
        self.running: dict[str, _Running] = {}
        self.done = 0
        self.finished_cells: set[str] = set()
        self.data_done: set[str] = set()
        self.data_finished = False
        # Over the finished cells that ran (not cached) and the datasets rendered: their
        # seconds, and their estimates.
        self.actual_s = 0.0
        self.estimated_s = 0.0
        self.ran = 0
        self._status = ""
        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(bar_width=24),
            _Detail(self),
            console=self.console,
            disable=not self.terminal,
        )
        self.task = self.bar.add_task(f"[bold]{suite}[/] ({profile})", total=total)

    def __enter__(self) -> Display:
        self.bar.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.bar.stop()

    def _line(self, text: str) -> None:
        if not self.terminal:
            print(text, file=sys.stderr, flush=True)

    # ------------------------------------------------------------------ what the runner says

    def status(self, text: str) -> None:
        """What the run does before its first cell (the estimate's probe): terminal only."""
        self._status = text
        self.bar.refresh()

    def note(self, text: str) -> None:
        """One line of vsbench's own (the estimate), above the live rows or on stderr."""
        if self.terminal:
            # One line, however wide: the terminal wraps it, a copy-paste gets it whole.
            self.console.print(text, highlight=False, markup=False, soft_wrap=True)
        else:
            print(text, file=sys.stderr, flush=True)

    def set_estimate(self, estimate: RunEstimate) -> None:
        self.estimate = estimate
        self._status = ""

    def stage(self, cell: str, stage: str) -> None:
        """Cell ``cell`` entered ``stage`` (``train``, ``evaluate``, ...; ``data`` prepares
        ``dataset NAME``)."""
        now = time.perf_counter()
        state = self.running.get(cell)
        if state is not None and state.stage == stage:
            return
        if cell == DATA and state is not None:
            self._dataset_done(state, now)
        if state is None:
            task = self.bar.add_task(f"  {cell}", total=None)
            self.running[cell] = _Running(stage, now, now, task, printed=now)
        else:
            if state.stage == TRAIN:
                state.trained_s += now - state.stage_started
            state.stage, state.stage_started, state.progress, state.printed = stage, now, None, now
            if state.task is not None:
                self.bar.update(state.task, total=None, completed=0)
        self._line(f"[{cell}] {stage}")

    def progress(self, cell: str, progress: TrainProgress) -> None:
        """A running training's report: shown live, or as a plain line at most every
        ``plain_every_s`` seconds and once when it ends."""
        state = self.running.get(cell)
        if state is None:
            return
        now = time.perf_counter()
        state.progress = progress
        if state.task is not None:
            total = progress.epochs * progress.batches
            self.bar.update(state.task, total=total, completed=progress.fraction * total)
        if progress.done or now - state.printed >= self.plain_every_s:
            state.printed = now
            self._line(f"[{cell}] {progress}")

    def finished_data(self) -> None:
        """Every dataset is ready: the data row goes."""
        state = self.running.pop(DATA, None)
        if state is not None:
            self._dataset_done(state, time.perf_counter())
            if state.task is not None:
                self.bar.remove_task(state.task)
        self.data_finished = True

    def finished(self, cell: str, status: str, reused: bool = False) -> None:
        now = time.perf_counter()
        state = self.running.pop(cell, None)
        if state is not None and state.task is not None:
            self.bar.remove_task(state.task)
        elapsed = now - state.started if state is not None else 0.0
        self.done += 1
        self.finished_cells.add(cell)
        how = "cached" if reused else f"{status} in {elapsed:.0f} s"
        estimated = self._cell_estimate(cell)
        if not reused:
            self.ran += 1
            self.actual_s += elapsed
            if estimated is not None:
                self.estimated_s += estimated
                how += f", estimated {estimated:.0f} s"
            how += self._training_clause(cell, state, now)
        self.bar.update(self.task, completed=self.done)
        left = self.remaining_s() if self.done < self.total else None
        eta = f"; eta {clock(left)}" if left is not None else ""
        self._line(f"[{cell}] {how} ({self.done}/{self.total}){eta}")
        if self.terminal:
            self.console.print(f"  {cell}: {how}", highlight=False)

    def _training_clause(self, cell: str, state: _Running | None, now: float) -> str:
        """``; training 410 s, estimated 380 s`` for a cell that trained: the time of its
        ``train`` stage beside the part of its estimate up to the end of its training, so a
        cell's line says whether the training or what came after it was mispriced."""
        if state is None:
            return ""
        trained = state.trained_s + (now - state.stage_started if state.stage == TRAIN else 0.0)
        estimate = self.estimate.cells.get(cell) if self.estimate is not None else None
        if estimate is None or not estimate.train_s or not trained:
            return ""
        return f"; training {trained:.0f} s, estimated {estimate.train_s:.0f} s"

    def _dataset_done(self, state: _Running, now: float) -> None:
        """The data stage's dataset is ready: one more measure of how the estimate is going,
        where it estimated rendering (a dataset found in the cache tells nothing)."""
        name = _dataset_name(state.stage)
        self.data_done.add(name)
        estimated = self.estimate.data.get(name, 0.0) if self.estimate is not None else 0.0
        if estimated > 0:
            self.actual_s += now - state.stage_started
            self.estimated_s += estimated

    # ------------------------------------------------------------------ the ETA

    def _cell_estimate(self, cell: str) -> float | None:
        if self.estimate is None or cell not in self.estimate.cells:
            return None
        return self.estimate.cells[cell].total_s

    def ratio(self) -> float:
        """Actual over estimated seconds: how the estimate is going. Over the cells that ran and
        the datasets rendered, and over the training time of each running training, counted at
        what the estimate's rate would have made of it (its measured samples/s over the rate
        the estimate assumed): the time it has trained, had it run at the estimate's rate, would
        have done ``measured / assumed`` times less."""
        actual, estimated = self.actual_s, self.estimated_s
        now = time.perf_counter()
        for cell, state in list(self.running.items()):
            progress = state.progress
            assumed = self.estimate.cells.get(cell) if self.estimate is not None else None
            if (
                progress is None
                or progress.done
                or not progress.samples_per_s
                or assumed is None
                or not assumed.samples_per_s
            ):
                continue
            trained = now - state.stage_started
            actual += trained
            estimated += trained * progress.samples_per_s / assumed.samples_per_s
        return (actual + PRIOR_S) / (estimated + PRIOR_S)

    def _left_in_cell(self, cell: str, state: _Running, now: float, fallback: float) -> float:
        """Seconds a running cell still needs."""
        estimate = self.estimate.cells.get(cell) if self.estimate is not None else None
        ratio = self.ratio()
        progress = state.progress
        if progress is not None and not progress.done and progress.eta_s is not None:
            after = estimate.after_s * ratio if estimate is not None else 0.0
            return progress.eta_s + after
        if estimate is None:
            return max(fallback - (now - state.started), 0.0)
        if progress is not None and progress.done:  # training ended: scoring is left
            return max(estimate.after_s * ratio - (now - state.stage_started), 0.0)
        return max(estimate.total_s * ratio - (now - state.started), 0.0)

    def remaining_s(self) -> float | None:
        """Seconds until the run ends, or None where nothing tells yet."""
        now = time.perf_counter()
        running = {c: s for c, s in list(self.running.items()) if c != DATA}
        cells_left = self.total - self.done
        if cells_left <= 0:
            return 0.0
        parallel = max(1, min(self.jobs, cells_left))
        if self.estimate is None:
            if not self.ran:
                return None
            mean = self.actual_s / self.ran
            pending = (cells_left - len(running)) * mean
            busy = sum(self._left_in_cell(c, s, now, mean) for c, s in running.items())
            return (pending + busy) / parallel
        data_left = 0.0
        if not self.data_finished:
            current = self.running.get(DATA)
            for name, seconds in self.estimate.data.items():
                if name in self.data_done:
                    continue
                if current is not None and _dataset_name(current.stage) == name:
                    seconds = max(seconds - (now - current.stage_started), 0.0)
                data_left += seconds
        pending = sum(
            e.total_s
            for c, e in self.estimate.cells.items()
            if c not in running and c not in self.finished_cells
        )
        busy = sum(self._left_in_cell(c, s, now, 0.0) for c, s in running.items())
        return data_left + (pending * self.ratio() + busy) / parallel

    # ------------------------------------------------------------------ the rows' text

    def detail(self, task: TaskID) -> str:
        """The text of a row: the run's cells and ETA, or a running cell's stage."""
        if task == self.task:
            text = f"{self.done}/{self.total} cells  eta {clock(self.remaining_s())}"
            return f"{text}  estimating: {self._status}" if self._status else text
        for cell, state in list(self.running.items()):
            if state.task == task:
                return self._row(cell, state)
        return ""

    def _row(self, cell: str, state: _Running) -> str:
        now = time.perf_counter()
        progress = state.progress
        if progress is not None and not progress.done:
            return f"{state.stage}  {progress.describe()}"
        if cell == DATA:
            left = None
            if self.estimate is not None:
                seconds = self.estimate.data.get(_dataset_name(state.stage))
                if seconds is not None:
                    left = max(seconds - (now - state.stage_started), 0.0)
            return f"{state.stage}  eta {clock(left)}"
        left = None
        if self.estimate is not None:
            left = self._left_in_cell(cell, state, now, 0.0)
        return f"{state.stage}  {clock(now - state.stage_started)} elapsed  eta {clock(left)}"


def _dataset_name(stage: str) -> str:
    return stage.removeprefix("dataset ")
