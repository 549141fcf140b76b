"""What a running training reports about itself: epoch, batch, speed and its own ETA.

``train(..., progress=callback)`` calls ``callback(TrainProgress(...))`` as batches finish
(``vsbench.training.module.ReportProgress`` sends them). This module imports nothing heavy:
the suite display reads these records without loading torch or Lightning.
"""

from __future__ import annotations

from dataclasses import dataclass


def clock(seconds: float | None) -> str:
    """``H:MM:SS``, or ``-:--:--`` where the time is unknown."""
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "-:--:--"
    seconds = max(int(round(seconds)), 0)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


@dataclass(frozen=True)
class TrainProgress:
    """One report of a running training; epochs and batches count from 1.

    ``batches`` is the number of training batches of one epoch; ``samples_per_s`` the
    training speed so far (None before it can be measured); ``eta_s`` the seconds the
    training still needs, its validation passes included; ``done``: the last report, sent
    when the training has finished.
    """

    epoch: int
    epochs: int
    batch: int
    batches: int
    samples_per_s: float | None
    eta_s: float | None
    done: bool = False
    stage: str = "train"

    @property
    def fraction(self) -> float:
        """The share of all training batches done."""
        total = self.epochs * self.batches
        return ((self.epoch - 1) * self.batches + self.batch) / total if total else 0.0

    def describe(self) -> str:
        """``epoch 1/2 batch 40/375 186 samples/s eta 0:01:10``."""
        speed = f"{self.samples_per_s:.0f} samples/s" if self.samples_per_s else "... samples/s"
        eta = "done" if self.done else f"eta {clock(self.eta_s)}"
        return f"epoch {self.epoch}/{self.epochs} batch {self.batch}/{self.batches} {speed} {eta}"

    def __str__(self) -> str:
        # Where an executor passes reports on as text, they still read as a stage.
        return f"{self.stage} {self.describe()}"
