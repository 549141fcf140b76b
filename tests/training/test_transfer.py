"""Transfer: a method's pose heads fine-tuned on pairs collected through an arm scene."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from safetensors.torch import load_file

from vsbench.cli import main
from vsbench.errors import UsageError
from vsbench.methods import ARTIFACT_FILE
from vsbench.profiles import get_profile
from vsbench.training.data import SyntheticPairs
from vsbench.training.train import train
from vsbench.training.transfer import TransferSettings, minimum_pairs, transfer_heads

SIZE = 32


@pytest.fixture(scope="module")
def artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An lsd_only artifact whose network trained on synthetic pairs: two batches, since what
    the tests check is which weights a transfer changes and what it writes, not how well the
    network it starts from had learned."""
    folder = tmp_path_factory.mktemp("artifact")
    train(
        "ours_resnet18",
        SyntheticPairs(32, SIZE, seed=1),
        folder / "lsd",
        schedule=get_profile("smoke").training,
        epochs=1,
        finetune_epochs=0,
        progress=False,
    )
    (folder / ARTIFACT_FILE).write_text(
        json.dumps({"method": "lsd_only", "encoder": "ours_resnet18", "networks": ["lsd"]})
    )
    return folder


@pytest.fixture(scope="module")
def arm_pairs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 pairs collected through the UR10e from the paper's real-world offsets."""
    folder = tmp_path_factory.mktemp("data") / "ur10e"
    code = main(
        ["data", "generate", "--scene", "ur10e", "--preset", "real", "--n", "40", "--size",
         str(SIZE), "--out", str(folder), "--quiet"]
    )  # fmt: skip
    assert code == 0
    return folder


def test_only_the_heads_change_and_the_result_servos(
    artifact: Path, arm_pairs: Path, tmp_path: Path
) -> None:
    out = tmp_path / "transferred"
    record = transfer_heads(artifact, arm_pairs, out, settings=TransferSettings(epochs=3))
    assert record["fine_tuned"] == ["lsd"] and record["pairs"] == 40
    before = load_file(str(artifact / "lsd" / "best.safetensors"))
    after = load_file(str(out / "lsd" / "best.safetensors"))
    assert before.keys() == after.keys()
    changed = {name for name in before if not before[name].equal(after[name])}
    assert changed and all(name.startswith("heads.pose.") for name in changed)
    # Every weight of the head's FC layers moved; the encoder's BatchNorm statistics did not.
    head_weights = {n for n in before if n.startswith("heads.pose.") and n.endswith("weight")}
    assert head_weights <= changed
    written = json.loads((out / ARTIFACT_FILE).read_text())
    assert written["method"] == "lsd_only" and written["transfer"]["data"] == str(arm_pairs)
    provenance = json.loads((out / "lsd" / "train.json").read_text())["provenance"]
    assert provenance["heads_only"] and provenance["init_from"] == str(artifact / "lsd")

    from vsbench.servo.runner import load_policy

    assert load_policy("lsd_only", out).image_size == SIZE


def test_a_transfer_set_smaller_than_the_heads_need_is_refused(
    artifact: Path, arm_pairs: Path, tmp_path: Path
) -> None:
    settings = TransferSettings(batch_size=64)
    needed = minimum_pairs(64, get_profile("quick").training.val_fraction)
    assert needed > 64
    with pytest.raises(UsageError, match=rf"holds 40 pairs; .* needs at least {needed} \("):
        transfer_heads(artifact, arm_pairs, tmp_path / "out", settings=settings)
    assert not (tmp_path / "out").exists()


def test_the_command_writes_the_new_artifact_and_says_so(
    artifact: Path, arm_pairs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cli"
    argv = ["transfer", str(artifact), "--data", str(arm_pairs), "--out", str(out)]
    assert main([*argv, "--epochs", "1", "--quiet"]) == 0
    assert capsys.readouterr().out.startswith("fine-tuned the heads of lsd on 40 pairs (1 epochs)")
    assert main(["transfer", str(tmp_path), "--data", str(arm_pairs), "--out", str(out)]) == 2
    assert "is not a method artifact" in capsys.readouterr().err


def test_the_commands_take_the_warmup_they_are_given(
    artifact: Path, arm_pairs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cold"
    argv = ["transfer", str(artifact), "--data", str(arm_pairs), "--out", str(out), "--quiet"]
    assert main([*argv, "--epochs", "1", "--warmup-steps", "0"]) == 0
    tuned = json.loads((out / "lsd" / "train.json").read_text())["provenance"]
    assert tuned["warmup_steps"] == 0 and tuned["heads_only"] is True
    run = tmp_path / "heads"
    train_argv = ["train", "--encoder", "ours_resnet18", "--data", str(arm_pairs), "--out",
                  str(run), "--profile", "smoke", "--init-from", str(artifact / "lsd"),
                  "--heads-only", "--epochs", "1", "--finetune-epochs", "0", "--quiet"]  # fmt: skip
    assert main([*train_argv, "--warmup-steps", "7"]) == 0
    assert json.loads((run / "train.json").read_text())["provenance"]["warmup_steps"] == 7
    capsys.readouterr()
    for bad in ("-1", "1.5"):
        assert main([*train_argv, "--warmup-steps", bad]) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert (
            len(error) == 1 and f"--warmup-steps must be an integer >= 0, got '{bad}'" in error[0]
        )
