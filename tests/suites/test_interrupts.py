"""An interrupted ``vsbench suite run`` exits 128 + N, records nothing for the cells it stopped,
and resumes on the next run.

Each test starts a suite whose training is long enough to be interrupted, waits until that
training is inside Lightning's ``fit`` (its first checkpoint exists), then sends the signal.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsbench.suites.results import read_result

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

# The constant baseline, which finishes at once, and a training of many short epochs: one
# batch each, so that the signal comes with 7 epochs to go and a resumed run is cheap.
SUITE = """
include: SMOKE
name: NAME
cells:
  - {id: constant, task: constant}
  - id: ours_resnet18
    encoder: ours_resnet18
    params: {epochs: 8, finetune_epochs: 0, train_pairs: 16}
matrix: null
"""

STOPPED = "ours_resnet18"
MESSAGE = (
    "vsbench: interrupted by {signal} while cell ours_resnet18 was training; "
    "finished cells are kept, run the same command again to resume it"
)


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    """One vsbench home for the module, so the smoke datasets are rendered once."""
    return tmp_path_factory.mktemp("home")


@pytest.fixture
def env(home) -> dict[str, str]:
    return {**os.environ, "VSBENCH_HOME": str(home)}


def write_suite(folder: Path, name: str) -> Path:
    smoke = Path(__file__).parents[2] / "suites" / "smoke.yaml"
    path = folder / f"{name}.yaml"
    path.write_text(SUITE.replace("SMOKE", str(smoke)).replace("NAME", name))
    return path


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(argv: list[str], env: dict[str, str]) -> subprocess.Popen:
    """Start the run ``argv`` in a process group of its own, as a terminal or a scheduler does."""
    # Tests started in the background of a shell ignore SIGINT, and so would the run (vsbench
    # leaves an ignored signal ignored): give it the default action of a foreground command.
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    return subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_default_sigint if ignored else None,
    )


def wait_until_training(process: subprocess.Popen, home: Path, before: set[Path]) -> Path:
    """The run folder of the training that ``process`` started, once it is inside ``fit``."""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        new = set(home.glob("cells/*/run/best.safetensors")) - before
        if new:
            return new.pop().parent
        if process.poll() is not None:
            pytest.fail(f"the run ended before its training started:\n{process.stderr.read()}")
        time.sleep(0.02)
    process.kill()
    pytest.fail("the training did not start within 300 s")


def descendants(pid: int) -> set[int]:
    """The processes below ``pid`` (Linux: from /proc)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier}
        found |= frontier
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited; only its parent has yet to reap it


def check_interrupted(
    process: subprocess.Popen, signum: int, run: Path, results: Path
) -> tuple[str, str]:
    """Wait for the interrupted run; check its exit status, its one line and what it left."""
    stdout, stderr = process.communicate(timeout=120)
    name = signal.Signals(signum).name
    assert process.returncode == 128 + signum, stderr
    own = [line for line in stderr.splitlines() if line.startswith("vsbench:")]
    assert own == [MESSAGE.format(signal=name)], stderr
    assert "Traceback" not in stderr and "Warning" not in stderr
    assert "Received SIGTERM" not in stdout + stderr
    assert not (run.parent / "result.json").exists()  # the cache holds nothing for it
    assert not (results / f"{STOPPED}.json").exists()
    assert read_result(results / "constant.json").status == "ok"
    return stdout, stderr


# Both signals stop a run through the same handler (``vsbench.interrupts``) and leave the state
# that ``check_interrupted`` checks for each; resuming one of them shows that state resumes.
@pytest.mark.parametrize(
    ("signum", "resume"),
    [(signal.SIGTERM, True), (signal.SIGINT, False)],
    ids=["SIGTERM", "SIGINT"],
)
def test_interrupted_run_exits_128_plus_the_signal_and_resumes(
    env, home, tmp_path, smoke_command, signum, resume
):
    name = f"stopped_{signal.Signals(signum).name.lower()}"
    suite = write_suite(tmp_path, name)
    results = home / "results" / name / "smoke"
    before = set(home.glob("cells/*/run/best.safetensors"))
    process = start(smoke_command(suite), env)
    run = wait_until_training(process, home, before)
    process.send_signal(signum)
    check_interrupted(process, signum, run, results)
    if signum == signal.SIGTERM:
        # Lightning's own line is kept, in the run's log rather than the terminal.
        assert "Received SIGTERM" in (run / "logs" / "lightning.log").read_text()
    if not resume:
        return

    rerun = subprocess.run(smoke_command(suite), env=env, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    assert "2 cells (1 ran, 1 cached)" in rerun.stdout
    assert read_result(run.parent / "result.json").status == "ok"
    assert read_result(results / f"{STOPPED}.json").status == "ok"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupt_ends_the_process_pool(env, home, tmp_path, smoke_command, signum):
    """As a scheduler or a terminal does: the signal goes to every process of the run."""
    name = f"pool_{signal.Signals(signum).name.lower()}"
    suite = write_suite(tmp_path, name)
    before = set(home.glob("cells/*/run/best.safetensors"))
    process = start(smoke_command(suite, "--jobs", "2"), env)
    run = wait_until_training(process, home, before)
    workers = descendants(process.pid)
    assert workers, "a pool of --jobs 2 has worker processes"
    os.killpg(process.pid, signum)
    check_interrupted(process, signum, run, home / "results" / name / "smoke")
    deadline = time.monotonic() + 30
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in workers if alive(pid)], "worker processes outlived the run"


@pytest.mark.parametrize("handlers", [False, True], ids=["lightning_alone", "vsbench_handlers"])
@pytest.mark.parametrize("when", ["mid_training", "at_the_end"])
def test_training_cut_short_by_sigterm_is_never_finished(tmp_path, datasets, handlers, when):
    """Lightning alone ends fit with a SystemExit of status 0 (mid-training) or lets it
    return (after the last batch, from on_train_end); ``train`` raises instead."""
    import contextlib

    from vsbench.interrupts import Interrupted, raise_on_signals
    from vsbench.profiles import get_profile
    from vsbench.training.module import PoseRegression
    from vsbench.training.train import train

    class SignalsItself(PoseRegression):
        def training_step(self, batch, batch_idx):
            if when == "mid_training" and self.current_epoch == 1:
                os.kill(os.getpid(), signal.SIGTERM)
            return super().training_step(batch, batch_idx)

        def on_train_end(self):
            if when == "at_the_end":
                os.kill(os.getpid(), signal.SIGTERM)

    def make_module(model, settings):
        return SignalsItself(model, loss=settings.loss, lr=settings.lr)

    run = tmp_path / "run"
    handled = raise_on_signals() if handlers else contextlib.nullcontext()
    with handled, pytest.raises(Interrupted) as raised:
        train(
            "ours_resnet18",
            datasets["lsd"],
            run,
            schedule=get_profile("smoke").training,
            epochs=3,
            finetune_epochs=0,
            batch_size=16,
            progress=False,
            make_module=make_module,
        )
    assert raised.value.exit_code == 143
    assert not (run / "train.json").exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # every handler was put back
