"""Checkpoints round-trip through safetensors + JSON, and refuse what does not fit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from vsbench.errors import VsbenchError
from vsbench.models.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_weights,
    save_checkpoint,
)
from vsbench.models.factory import create_model


@pytest.fixture
def saved(tmp_path: Path) -> tuple[Path, torch.nn.Module]:
    torch.manual_seed(0)
    model = create_model("ours_resnet18", {"pose": "pose", "mode": "classifier"}).eval()
    model.set_normalization([0.1, 0.2, 0.3], [0.4, 0.5, 0.6])
    save_checkpoint(model, tmp_path / "best", {"label_mean": [0.0] * 6})
    return tmp_path / "best", model


def test_round_trip_gives_the_same_outputs(saved: tuple[Path, torch.nn.Module]) -> None:
    path, model = saved
    assert path.with_suffix(".safetensors").is_file() and path.with_suffix(".json").is_file()
    loaded, meta = load_checkpoint(path.parent)  # a run folder means its best checkpoint
    assert meta["encoder"] == "ours_resnet18" and meta["label_mean"] == [0.0] * 6
    assert meta["input_mean"] == pytest.approx([0.1, 0.2, 0.3])
    images = torch.rand(2, 3, 32, 32), torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        expected, got = model(*images), loaded(*images)
    for name in ("pose", "mode"):
        assert torch.equal(expected[name], got[name])


def test_safetensors_file_names_its_encoder(saved: tuple[Path, torch.nn.Module]) -> None:
    from safetensors import safe_open

    with safe_open(str(saved[0].with_suffix(".safetensors")), framework="pt") as handle:
        assert handle.metadata()["encoder"] == "ours_resnet18"


def test_checkpoint_of_another_encoder_is_refused(saved: tuple[Path, torch.nn.Module]) -> None:
    path, _ = saved
    other = create_model("single_resnet18")
    with pytest.raises(
        CheckpointError, match="saved from encoder 'ours_resnet18', not 'single_resnet18'"
    ) as info:
        load_weights(other, path)
    assert "\n" not in str(info.value)
    with pytest.raises(CheckpointError, match="not 'siamese_resnet18'"):
        load_checkpoint(path, encoder="siamese_resnet18")


def test_other_heads_are_refused(saved: tuple[Path, torch.nn.Module]) -> None:
    path, _ = saved
    with pytest.raises(CheckpointError, match="does not fit"):
        load_weights(create_model("ours_resnet18", ["pose"]), path)


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_corrupted_weights_give_one_line(saved: tuple[Path, torch.nn.Module], damage: str) -> None:
    path, _ = saved
    weights = path.with_suffix(".safetensors")
    data = weights.read_bytes()
    weights.write_bytes(data[: len(data) // 2] if damage == "truncate" else b"\x00" * 64)
    with pytest.raises(CheckpointError, match="corrupted or not safetensors") as info:
        load_checkpoint(path)
    assert "\n" not in str(info.value)


def test_corrupted_metadata_gives_one_line(saved: tuple[Path, torch.nn.Module]) -> None:
    path, _ = saved
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(VsbenchError, match="metadata .* is corrupted") as info:
        load_checkpoint(path)
    assert "\n" not in str(info.value)
    path.with_suffix(".json").write_text(json.dumps({"hello": 1}))
    with pytest.raises(CheckpointError, match="not a vsbench checkpoint"):
        load_checkpoint(path)
