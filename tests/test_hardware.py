import subprocess
import sys
import time

import pytest

from vsbench import hardware

pytestmark = pytest.mark.skipif(hardware.cpu_sample() is None, reason="needs /proc/stat")

BURN = "import time\nend = time.monotonic() + {s}\nwhile time.monotonic() < end: pass"


@pytest.fixture
def quiet_machine() -> None:
    """Skip where other processes already keep the CPUs busy: what these tests measure is
    the difference one burning process makes."""
    before = hardware.cpu_sample()
    time.sleep(1.0)
    busy = hardware.cpus_busy_elsewhere(before, hardware.cpu_sample())
    if busy > 0.2:
        pytest.skip(f"other processes keep {busy:.1f} CPUs busy: needs a quiet machine")


def test_another_process_burning_a_core_counts_as_busy_elsewhere(quiet_machine):
    before = hardware.cpu_sample()
    subprocess.Popen([sys.executable, "-c", BURN.format(s=1.5)]).wait()
    after = hardware.cpu_sample()
    # A child this process waited for counts as its own CPU time (os.times' children); one
    # still running while the samples are taken is another process.
    assert hardware.cpus_busy_elsewhere(before, after) < 0.5
    burner = subprocess.Popen([sys.executable, "-c", BURN.format(s=3)])
    time.sleep(0.5)  # let it start
    before = hardware.cpu_sample()
    time.sleep(1.5)
    after = hardware.cpu_sample()
    burner.wait()
    assert hardware.cpus_busy_elsewhere(before, after) > 0.7


def test_this_process_burning_a_core_is_not_busy_elsewhere(quiet_machine):
    before = hardware.cpu_sample()
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        pass
    after = hardware.cpu_sample()
    assert after.own_s - before.own_s > 1.0
    assert hardware.cpus_busy_elsewhere(before, after) < 0.5
