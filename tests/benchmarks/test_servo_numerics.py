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


def test_replay_measures_the_difference_of_a_rescaled_policy(numerics, artifact) -> None:
    recording = numerics.Recording(numerics.make_policy(artifact, fast=False))
    numerics.servo(recording, 2, 4, "tabletop")
    assert len(recording.calls) == 4
    same = numerics.make_policy(artifact, fast=False)
    assert numerics.replay(recording, same) == (0.0, 0.0)
    rescaled = numerics.Scaled(numerics.make_policy(artifact, fast=False), 1.01)
    # Every estimate is 1 % larger: the largest difference is 1 % of the largest estimate.
    absolute, relative = numerics.replay(recording, rescaled)
    assert relative == pytest.approx(0.01, rel=1e-6)
    assert absolute > 0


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
