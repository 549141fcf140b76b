"""Pretrained weights: from a file, from the local caches, or a clear failure; never the net."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from vsbench import notices
from vsbench.models.backbone import WeightsNotFoundError
from vsbench.models.factory import create_encoder, create_model


@pytest.fixture
def empty_caches(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hf"))
    notices.forget()
    return tmp_path


def random_resnet18_file(folder: Path) -> tuple[Path, dict[str, torch.Tensor]]:
    import timm

    torch.manual_seed(1)
    state = timm.create_model("resnet18").state_dict()
    path = folder / "resnet18-random.safetensors"
    save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    return path, state


def test_weights_from_a_file_fill_and_freeze_the_stem(tmp_path: Path) -> None:
    path, state = random_resnet18_file(tmp_path)
    encoder = create_encoder("ours_resnet18", pretrained=path)
    assert torch.equal(encoder.stem.conv1.weight, state["conv1.weight"])
    assert torch.equal(encoder.stem.layer1[1].conv2.weight, state["layer1.1.conv2.weight"])
    assert all(not p.requires_grad for p in encoder.stem.parameters())
    assert all(p.requires_grad for p in encoder.trunk.parameters())
    assert encoder.provenance["weights"] == f"file:{path}"
    assert encoder.provenance["stem_frozen"] is True
    encoder.train()
    assert not encoder.stem.training and encoder.trunk.training


def test_single_fusion_copies_and_halves_the_first_conv(tmp_path: Path) -> None:
    path, state = random_resnet18_file(tmp_path)
    single = create_encoder("single_resnet18", pretrained=path).eval()
    weight = single.stem.conv1.weight
    assert weight.shape == (64, 6, 7, 7)
    assert torch.allclose(weight[:, :3], state["conv1.weight"] / 2)
    assert torch.allclose(weight[:, 3:], state["conv1.weight"] / 2)
    ours = create_encoder("ours_resnet18", pretrained=path).eval()
    image = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        stacked = single.stem(torch.cat([image, image], dim=1))
        alone = ours.stem(image)
    assert torch.allclose(stacked, alone, atol=1e-5)


def test_googlenet_weights_from_a_torch_file(tmp_path: Path) -> None:
    from torchvision.models import googlenet

    torch.manual_seed(2)
    state = googlenet(weights=None, aux_logits=False, init_weights=True).state_dict()
    path = tmp_path / "googlenet-random.pth"
    torch.save(state, path)
    encoder = create_encoder("ours_googlenet", pretrained=path)
    assert torch.equal(encoder.stem.conv1.conv.weight, state["conv1.conv.weight"])
    wide = encoder.trunk.inception3a.branch1.conv.weight
    assert wide.shape[1] == 384
    assert torch.allclose(wide[:, :192], state["inception3a.branch1.conv.weight"] / 2)
    assert torch.equal(
        encoder.trunk.inception5b.branch1.conv.weight, state["inception5b.branch1.conv.weight"]
    )


def test_wrong_architecture_file_is_refused(tmp_path: Path) -> None:
    from vsbench.errors import UsageError

    path = tmp_path / "other.safetensors"
    save_file({"something.weight": torch.zeros(2, 2)}, str(path))
    with pytest.raises(UsageError, match="lacks .* tensors this backbone needs"):
        create_encoder("ours_resnet18", pretrained=path)


def test_missing_weights_file_is_a_usage_error(tmp_path: Path) -> None:
    from vsbench.errors import UsageError

    with pytest.raises(UsageError, match="does not exist"):
        create_encoder("ours_resnet18", pretrained=tmp_path / "nope.safetensors")


def test_no_cached_weights_fails_clearly(empty_caches: Path) -> None:
    with pytest.raises(WeightsNotFoundError, match="no local ImageNet weights") as info:
        create_encoder("ours_resnet18", pretrained=True)
    assert "\n" not in str(info.value)
    assert "fetch them with: vsbench weights fetch resnet18" in str(info.value)


def test_random_init_fallback_is_one_notice_and_is_recorded(
    empty_caches: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a vsbench notice, not a Python warning
        model = create_model("ours_resnet18", pretrained=True, allow_random_init=True)
        create_encoder("single_resnet18", pretrained=True, allow_random_init=True)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines  # once per backbone, not once per encoder
    assert lines == [
        "vsbench: no local ImageNet weights for backbone resnet18 (timm:resnet18.a1_in1k): "
        "starting it from random init (fetch them with: vsbench weights fetch resnet18)"
    ]
    assert model.provenance["weights"].startswith("random (no local weights")
    assert model.provenance["stem_frozen"] is False
    assert all(p.requires_grad for p in model.parameters())


def test_cached_weights_are_found_in_torch_hub_and_hf_caches(empty_caches: Path) -> None:
    from vsbench_backbones.googlenet import GoogLeNet
    from vsbench_backbones.resnet import ResNet18
    from vsbench_backbones.vgg import Vgg16

    assert ResNet18.find_local_weights() is None
    hub = empty_caches / "torch" / "hub" / "checkpoints"
    hub.mkdir(parents=True)
    (hub / "googlenet-1378be20.pth").write_bytes(b"x")
    (hub / "resnet18-f37072fd.pth").write_bytes(b"x")
    snapshot = empty_caches / "hf" / "models--timm--vgg16.tv_in1k" / "snapshots" / "abc"
    snapshot.mkdir(parents=True)
    (snapshot / "model.safetensors").write_bytes(b"x")
    assert GoogLeNet.find_local_weights() == hub / "googlenet-1378be20.pth"
    assert ResNet18.find_local_weights() == hub / "resnet18-f37072fd.pth"
    assert Vgg16.find_local_weights() == snapshot / "model.safetensors"


def test_cached_weights_load_with_pretrained_true(empty_caches: Path) -> None:
    folder = empty_caches / "hf" / "models--timm--resnet18.a1_in1k" / "snapshots" / "abc"
    folder.mkdir(parents=True)
    path, state = random_resnet18_file(folder)
    path.rename(folder / "model.safetensors")
    encoder = create_encoder("siamese_resnet18", pretrained=True)
    assert encoder.provenance["weights"] == f"cache:{folder / 'model.safetensors'}"
    assert torch.equal(encoder.stem.bn1.running_var, state["bn1.running_var"])


def test_weights_source_alone_tells_the_lookup_where_to_look(empty_caches: Path) -> None:
    from vsbench.models.backbone import Backbone

    class FromTimm(Backbone):
        weights_source = "timm:tinynet_a.in1k"

    class FromUrl(Backbone):
        weights_source = f"url:https://example.org/files/tiny-[1].pth#sha256={'0' * 64}"

    class Labelled(Backbone):
        weights_source = "none published"

    assert FromTimm.find_local_weights() is None and FromUrl.find_local_weights() is None
    snapshot = empty_caches / "hf" / "models--timm--tinynet_a.in1k" / "snapshots" / "abc"
    snapshot.mkdir(parents=True)
    (snapshot / "model.safetensors").write_bytes(b"x")
    hub = empty_caches / "torch" / "hub" / "checkpoints"
    hub.mkdir(parents=True)
    (hub / "tiny-1.pth").write_bytes(b"x")  # the URL's name is matched as it is, not as a glob
    assert FromUrl.find_local_weights() is None
    (hub / "tiny-[1].pth").write_bytes(b"x")
    assert FromTimm.find_local_weights() == snapshot / "model.safetensors"
    assert FromUrl.find_local_weights() == hub / "tiny-[1].pth"
    assert Labelled.find_local_weights() is None


def test_pretrained_single_encoder_learns_the_order_of_the_pair(tmp_path: Path) -> None:
    # [W/2, W/2] sees only I + I*: frozen, no training could tell (I, I*) from (I*, I).
    path, _ = random_resnet18_file(tmp_path)
    single = create_encoder("single_resnet18", pretrained=path)
    first = single.stem.conv1
    assert first.weight.requires_grad
    others = [p for name, p in single.stem.named_parameters() if not name.startswith("conv1.")]
    assert others and not any(p.requires_grad for p in others)

    torch.manual_seed(0)
    current, reference = torch.rand(4, 3, 32, 32), torch.rand(4, 3, 32, 32)
    single.eval()
    with torch.no_grad():
        before = single(current, reference) - single(reference, current)
    assert before.abs().max() < 1e-5  # symmetric as initialised

    optimizer = torch.optim.SGD([p for p in single.parameters() if p.requires_grad], lr=0.1)
    single.train()
    loss = (single(current, reference) - 1.0).square().mean()
    loss.backward()
    optimizer.step()
    single.eval()
    with torch.no_grad():
        after = single(current, reference) - single(reference, current)
    assert after.abs().max() > 1e-3
