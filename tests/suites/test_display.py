"""The live display: an ETA that follows the estimate, each cell's own progress, no stale rows."""

import io

import pytest
from rich.console import Console

from vsbench.suites import display as display_module
from vsbench.suites.display import PRIOR_S, Display
from vsbench.suites.estimate import CellEstimate, RunEstimate
from vsbench.training.progress import TrainProgress


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch) -> Clock:
    clock = Clock()
    monkeypatch.setattr(display_module.time, "perf_counter", clock)
    return clock


def plain(total: int) -> Display:
    """A display that is not on a terminal: it prints plain lines on stderr."""
    return Display("suite", "quick", total, console=Console(file=io.StringIO()))


def estimate(**cells: float) -> RunEstimate:
    return RunEstimate({c: CellEstimate(train_s=s) for c, s in cells.items()}, {})


def test_the_eta_is_the_estimate_scaled_by_the_finished_cells(clock):
    shown = plain(3)
    shown.set_estimate(estimate(a=100, b=100, c=100))
    assert shown.remaining_s() == pytest.approx(300)
    shown.stage("a", "train")
    clock.now += 200  # twice as long as estimated
    assert shown.remaining_s() == pytest.approx(200)  # b and c; a is past its estimate
    shown.finished("a", "ok")
    ratio = (200 + PRIOR_S) / (100 + PRIOR_S)
    assert shown.ratio() == pytest.approx(ratio)
    assert shown.remaining_s() == pytest.approx(200 * ratio)


def test_a_running_training_counts_with_its_own_eta(clock):
    shown = plain(2)
    shown.set_estimate(RunEstimate({"a": CellEstimate(100, 10, 30.0), "b": CellEstimate(50)}, {}))
    shown.stage("a", "train")
    clock.now += 5
    shown.progress("a", TrainProgress(1, 2, 10, 100, 30.0, eta_s=400.0))
    # a: its training's 400 s and 10 s of scoring after it; b: 50 s. It trains at the rate the
    # estimate assumed, so nothing is rescaled.
    assert shown.ratio() == pytest.approx(1.0)
    assert shown.remaining_s() == pytest.approx(400 + 10 + 50)


def test_a_training_faster_than_the_probe_said_rescales_what_is_left_while_it_runs(clock):
    # As when other processes slowed the probe: the estimate assumed 25 samples/s, the
    # training runs at 100.
    shown = plain(3)
    shown.set_estimate(RunEstimate({c: CellEstimate(400, 0, 25.0) for c in ("a", "b", "c")}, {}))
    assert shown.remaining_s() == pytest.approx(1200)
    shown.stage("a", "train")
    clock.now += 90
    shown.progress("a", TrainProgress(1, 1, 90, 100, 100.0, eta_s=10.0))
    ratio = (90 + PRIOR_S) / (4 * 90 + PRIOR_S)
    assert shown.ratio() == pytest.approx(ratio)
    assert shown.remaining_s() == pytest.approx(10 + 2 * 400 * ratio)
    # Its last report: the finished cells tell from then on.
    shown.progress("a", TrainProgress(1, 1, 100, 100, 100.0, eta_s=0.0, done=True))
    assert shown.ratio() == pytest.approx(1.0)


def test_a_dataset_rendered_faster_than_estimated_rescales_the_cells(clock):
    shown = plain(2)
    shown.set_estimate(
        RunEstimate({"a": CellEstimate(300), "b": CellEstimate(300)}, {"lsd": 400, "cached": 0})
    )
    shown.stage("data", "dataset cached")
    clock.now += 1  # found in the cache: tells nothing
    shown.stage("data", "dataset lsd")
    clock.now += 100
    assert shown.remaining_s() == pytest.approx(300 + 600)  # lsd's 400 s less 100 elapsed
    shown.finished_data()
    ratio = (100 + PRIOR_S) / (400 + PRIOR_S)
    assert shown.ratio() == pytest.approx(ratio)
    assert shown.remaining_s() == pytest.approx(600 * ratio)


def test_without_an_estimate_each_cell_left_counts_the_mean_so_far(clock):
    shown = plain(3)
    assert shown.remaining_s() is None
    shown.stage("a", "train")
    clock.now += 60
    shown.finished("a", "ok")
    assert shown.remaining_s() == pytest.approx(120)


def test_plain_progress_lines_come_at_most_every_30_s_and_at_the_end(clock, capsys):
    shown = plain(1)
    shown.stage("a", "train")
    for batch in range(1, 101):  # a report a second
        clock.now += 1
        shown.progress("a", TrainProgress(1, 1, batch, 100, 32.0, 100.0 - batch))
    shown.progress("a", TrainProgress(1, 1, 100, 100, 32.0, 0.0, done=True))
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "[a] train"
    progress = lines[1:]
    assert progress == [
        "[a] train epoch 1/1 batch 30/100 32 samples/s eta 0:01:10",
        "[a] train epoch 1/1 batch 60/100 32 samples/s eta 0:00:40",
        "[a] train epoch 1/1 batch 90/100 32 samples/s eta 0:00:10",
        "[a] train epoch 1/1 batch 100/100 32 samples/s done",
    ]


def test_the_finished_line_gives_the_estimate_and_the_eta(clock, capsys):
    shown = plain(2)
    shown.set_estimate(estimate(a=100, b=100))
    shown.stage("a", "train")
    clock.now += 130
    shown.finished("a", "ok")
    assert capsys.readouterr().err.splitlines()[-1] == (
        "[a] ok in 130 s, estimated 100 s; training 130 s, estimated 100 s (1/2); eta 0:02:03"
    )


def test_the_finished_line_sets_the_training_beside_its_share_of_the_estimate(clock, capsys):
    shown = plain(3)
    shown.set_estimate(
        RunEstimate(
            {"a": CellEstimate(60, 40), "oracle": CellEstimate(0, 50), "b": CellEstimate(1)}, {}
        )
    )
    shown.stage("a", "train")
    clock.now += 90
    shown.stage("a", "servo proximal")
    clock.now += 30
    shown.stage("a", "servo distal")
    clock.now += 10
    shown.finished("a", "ok")
    shown.stage("oracle", "servo proximal")  # trains nothing: no training clause
    clock.now += 50
    shown.finished("oracle", "ok")
    lines = capsys.readouterr().err.splitlines()
    assert lines[3].startswith("[a] ok in 130 s, estimated 100 s; training 90 s, estimated 60 s (")
    assert lines[5].startswith("[oracle] ok in 50 s, estimated 50 s (2/3)")


def test_the_terminal_rows_show_the_cell_progress_and_drop_the_finished_data(clock):
    console = Console(file=io.StringIO(), force_terminal=True, width=140)
    shown = Display("cnn_design", "quick", 2, console=console)
    shown.set_estimate(RunEstimate({"a": CellEstimate(100), "b": CellEstimate(100)}, {"test": 5}))
    shown.stage("data", "dataset test")
    assert any("dataset test" in shown.detail(task.id) for task in shown.bar.tasks)
    clock.now += 5  # as long as estimated: the ETA below is the estimate's
    shown.finished_data()
    shown.stage("a", "train")
    shown.progress("a", TrainProgress(1, 2, 40, 375, 186.0, 95.0))
    rows = [shown.detail(task.id) for task in shown.bar.tasks]
    assert rows[0] == "0/2 cells  eta 0:03:15"
    assert rows[1:] == ["train  epoch 1/2 batch 40/375 186 samples/s eta 0:01:35"]
    assert not any("data" in row for row in rows)
