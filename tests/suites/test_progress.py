"""``train(progress=callable)`` reports epochs, batches, speed and its own ETA as it goes."""

from vsbench.profiles import get_profile
from vsbench.training.data import SyntheticPairs
from vsbench.training.progress import TrainProgress, clock
from vsbench.training.train import train


def test_train_reports_its_progress_to_a_callable(tmp_path):
    reports: list[TrainProgress] = []
    train(
        "ours_resnet18",
        SyntheticPairs(40, size=32),
        tmp_path / "run",
        schedule=get_profile("smoke").training,
        val_data=SyntheticPairs(8, size=32, seed=1),
        epochs=2,
        finetune_epochs=0,
        batch_size=8,
        progress=reports.append,
    )
    assert reports, "no progress reported"
    last = reports[-1]
    assert last.done and (last.epoch, last.epochs, last.batch, last.batches) == (2, 2, 5, 5)
    assert last.samples_per_s and last.samples_per_s > 0
    assert all(not r.done for r in reports[:-1])
    # Every epoch's last batch is reported, whatever the throttle let through before it.
    assert {(r.epoch, r.batch) for r in reports} >= {(1, 5), (2, 5)}
    assert [r.fraction for r in reports] == sorted(r.fraction for r in reports)
    assert any(r.eta_s is not None and r.eta_s > 0 for r in reports if not r.done)
    assert str(last).startswith("train epoch 2/2 batch 5/5 ") and str(last).endswith(" done")


def test_clock_reads_hours_minutes_seconds():
    assert clock(None) == "-:--:--"
    assert clock(95.4) == "0:01:35"
    assert clock(3 * 3600 + 61) == "3:01:01"
