"""benchmarks/servo_numerics.py: its step-by-step replay finds a difference where there is one,
and a run on a tiny artifact reports the fast path within tolerance."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from vsbench.api import create_model, save_checkpoint

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "servo_numerics.py"
SIZE = 32


@pytest.fixture(scope="module")
def numerics() -> ModuleType:
    spec = importlib.util.spec_from_file_location("servo_numerics", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    from vsbench import plugins

    out = tmp_path_factory.mktemp("lsd_only")
    torch.manual_seed(0)
    model = create_model("ours_resnet18", {"pose": "pose"}, pretrained=False)
    save_checkpoint(model, out / "lsd" / "best", {"image_size": SIZE})
    method = plugins.get("method", "lsd_only").obj()
    return method.write_artifact(out, {"encoder": "ours_resnet18", "networks": ["lsd"]})


@pytest.fixture(scope="module")
def recording(numerics, artifact):
    recording = numerics.Recording(numerics.make_policy(artifact, fast=False))
    numerics.servo(recording, 2, 4, "tabletop")
    return recording


def test_replay_measures_the_difference_of_a_rescaled_policy(numerics, artifact, recording):
    assert len(recording.calls) == 4
    recorded = [pose for _, pose in recording.calls]
    same = numerics.replay(recording, numerics.make_policy(artifact, fast=False))
    assert numerics.largest_difference(same, recorded) == 0.0
    rescaled = numerics.Scaled(numerics.make_policy(artifact, fast=False), 1.01)
    # Every estimate is 1 % larger: the largest difference is 1 % of the largest estimate.
    difference = numerics.largest_difference(numerics.replay(recording, rescaled), recorded)
    assert difference / numerics.largest_value(recorded) == pytest.approx(0.01, rel=1e-6)


def test_a_wrong_fast_path_is_over_tolerance(numerics, artifact, recording, monkeypatch):
    from vsbench.hardware import cpu_has_fast_bf16

    precision, name = ("bf16-mixed", "bf16") if cpu_has_fast_bf16() else ("32-true", "fp32")
    plain_answers = numerics.replay(
        recording,
        numerics.make_policy(
            artifact, fast=False, precision="32-true", calibrate_bias=False, symmetric=False
        ),
    )
    right = numerics.step_differences(artifact, recording, plain_answers, precision)
    assert right.within(numerics.STEP_TOLERANCE[name]), right

    make_policy = numerics.make_policy

    def scaled_fast_path(artifact, **options):
        policy = make_policy(artifact, **options)
        return policy if options.get("fast") is False else numerics.Scaled(policy, 1.2)

    monkeypatch.setattr(numerics, "make_policy", scaled_fast_path)
    wrong = numerics.step_differences(artifact, recording, plain_answers, precision)
    # Answers 20 % too large are 20 % of the largest answer off, whatever bf16's rounding.
    assert wrong.answers == pytest.approx(0.2, abs=0.02)
    assert not wrong.within(numerics.STEP_TOLERANCE[name])


def test_a_run_reports_the_fast_path_within_tolerance(numerics, artifact, monkeypatch, capsys):
    monkeypatch.setattr(
        sys, "argv", ["servo_numerics.py", str(artifact), "--episodes", "2", "--steps", "3"]
    )
    assert numerics.main() == 0
    out = capsys.readouterr().out
    last = out.strip().splitlines()[-1]
    assert last.startswith("numerics ") and last.endswith(": ok"), last
    assert "over 6 estimates" in out
    for label in ("plain fp32", "optimized fp32", "plain x(1+1e-06)"):
        assert label in out


def test_a_folder_without_an_artifact_is_refused(numerics, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["servo_numerics.py", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        numerics.main()
    assert exit_info.value.code == 2
    assert "holds no method.json" in capsys.readouterr().err
