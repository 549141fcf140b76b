"""``vsbench weights fetch|list`` and ``pretrained="fetch"``, against a local HTTP server.

Nothing here reaches the internet: url: sources download from a server on 127.0.0.1, and the
timm and torchvision sources run with their library's download function replaced by one that
writes a file where the library would (and the hub's reachability check replaced by a pass), or
against a hub endpoint on a closed port of 127.0.0.1.
"""

from __future__ import annotations

import hashlib
import http.server
import io
import os
import socket
import subprocess
import sys
import threading
import types
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import torch
from torch import nn

from vsbench import cli, hookimpl, notices, weights
from vsbench.errors import PluginError, UsageError
from vsbench.models.backbone import (
    Backbone,
    WeightsNotFoundError,
    hf_hub_cache,
    load_part,
    load_weights_file,
    parse_weights_source,
    torch_hub_dir,
    widen_conv,
)
from vsbench.models.factory import create_encoder
from vsbench.weights import backbones_to_fetch, fetch_weights, human_size

AddPlugin = Callable[[object, str], None]


# ------------------------------------------------------------------------- a tiny backbone


def tiny_parts() -> tuple[nn.Module, nn.Module]:
    stem = nn.Sequential(nn.Conv2d(3, 4, 3, stride=2, padding=1), nn.ReLU())
    trunk = nn.Sequential(nn.Conv2d(4, 8, 3, padding=1), nn.AdaptiveAvgPool2d(1), nn.Flatten(1))
    return stem, trunk


class Tiny(Backbone):
    """A two-conv backbone whose weights a test server hosts."""

    stem_channels = 4
    feature_channels = 8

    def build(
        self,
        pretrained: bool | str | Path = False,
        *,
        image_channels: int = 3,
        trunk_in_channels: int | None = None,
    ) -> tuple[Any, Any]:
        path = self.resolve_weights(pretrained)
        stem, trunk = tiny_parts()
        if path is not None:
            state = load_weights_file(path)
            load_part(stem, state, {"stem.": ""}, path)
            load_part(trunk, state, {"trunk.": ""}, path)
        copy = path is not None
        stem[0] = widen_conv(stem[0], image_channels, copy_weights=copy)
        trunk[0] = widen_conv(trunk[0], trunk_in_channels or 4, copy_weights=copy)
        return stem, trunk


def tiny_weights() -> tuple[bytes, dict[str, torch.Tensor]]:
    """A state dict of the tiny backbone (seeded), and its bytes as torch.save writes them."""
    torch.manual_seed(3)
    stem, trunk = tiny_parts()
    state = {f"stem.{k}": v for k, v in stem.state_dict().items()}
    state |= {f"trunk.{k}": v for k, v in trunk.state_dict().items()}
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue(), state


def register(add_plugin: AddPlugin, name: str, **attributes: Any) -> type[Backbone]:
    """Register a subclass of ``Tiny`` with ``attributes`` (e.g. weights_source) as ``name``."""
    cls = type("Tiny", (Tiny,), attributes)

    @hookimpl
    def register_backbones(register):
        register(name, cls)

    add_plugin(types.SimpleNamespace(register_backbones=register_backbones), f"{name}_plugin")
    return cls


# ------------------------------------------------------------------------------- fixtures


class WeightsServer:
    """Serves ``files`` (path -> bytes) on 127.0.0.1 and records each requested path."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}
        self.requests: list[str] = []
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                server.requests.append(self.path)
                body = server.files.get(self.path)
                if body is None:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: Any) -> None:
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}{path}"


@pytest.fixture
def server(monkeypatch: pytest.MonkeyPatch) -> Iterator[WeightsServer]:
    # A proxy from the environment must not see requests to this machine.
    for variable in ("http_proxy", "HTTP_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(variable, raising=False)
    serving = WeightsServer()
    serving.thread.start()
    yield serving
    serving.httpd.shutdown()
    serving.httpd.server_close()


@pytest.fixture
def caches(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Empty torch hub and Hugging Face caches under ``tmp_path``; the CLI knows `weights`."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hf"))
    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "home"))
    if "weights" not in cli.COMMAND_GROUPS:
        monkeypatch.setattr(cli, "COMMAND_GROUPS", (*cli.COMMAND_GROUPS, "weights"))
    notices.forget()
    return tmp_path


@pytest.fixture
def tiny(add_plugin: AddPlugin, server: WeightsServer, caches: Path) -> type[Backbone]:
    """Backbone ``tinyweights`` whose url: source is the server's /tiny.pth."""
    body, _ = tiny_weights()
    server.files["/tiny.pth"] = body
    sha256 = hashlib.sha256(body).hexdigest()
    return register(
        add_plugin, "tinyweights", weights_source=f"url:{server.url('/tiny.pth')}#sha256={sha256}"
    )


def checkpoints() -> Path:
    return torch_hub_dir() / "checkpoints"


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if not p.is_dir())


def error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("vsbench:")]


# -------------------------------------------------------------------------- url: sources


def test_fetch_stores_the_file_and_a_second_run_downloads_nothing(
    tiny: type[Backbone], server: WeightsServer, capsys: pytest.CaptureFixture[str]
) -> None:
    body, state = tiny_weights()
    assert tiny.find_local_weights() is None
    assert cli.main(["weights", "fetch", "tinyweights"]) == 0
    path = checkpoints() / "tiny.pth"
    size = human_size(len(body))
    assert capsys.readouterr().out.splitlines() == [f"fetched: tinyweights {path} ({size})"]
    assert path.read_bytes() == body
    assert files_under(checkpoints()) == ["tiny.pth"]  # no temporary file left
    assert server.requests == ["/tiny.pth"]

    assert cli.main(["weights", "fetch", "tinyweights"]) == 0
    assert capsys.readouterr().out.startswith(f"cached: tinyweights {path} ")
    assert server.requests == ["/tiny.pth"]  # not downloaded again

    assert tiny.find_local_weights() == path
    encoder = create_encoder("siamese_tinyweights", pretrained=True)
    assert torch.equal(encoder.stem[0].weight, state["stem.0.weight"])
    assert torch.equal(encoder.trunk[0].bias, state["trunk.0.bias"])
    assert encoder.provenance["weights"] == f"cache:{path}"


def test_pretrained_fetch_downloads_where_nothing_is_cached(
    tiny: type[Backbone], server: WeightsServer
) -> None:
    from vsbench.commands.training import _pretrained

    assert _pretrained("fetch") == "fetch" and _pretrained("Fetch") == "fetch"
    _, state = tiny_weights()
    encoder = create_encoder("ours_tinyweights", pretrained="fetch")
    assert server.requests == ["/tiny.pth"]
    assert torch.equal(encoder.stem[0].weight, state["stem.0.weight"])
    assert encoder.provenance["weights"] == f"cache:{checkpoints() / 'tiny.pth'}"
    create_encoder("single_tinyweights", pretrained="fetch")
    assert server.requests == ["/tiny.pth"]  # the second encoder finds the cached file


def test_pretrained_true_does_not_download_and_names_the_command(
    tiny: type[Backbone], server: WeightsServer
) -> None:
    with pytest.raises(WeightsNotFoundError) as info:
        create_encoder("ours_tinyweights", pretrained=True)
    assert "fetch them with: vsbench weights fetch tinyweights" in str(info.value)
    assert "\n" not in str(info.value)
    assert server.requests == []


def test_refused_connection_names_the_url_and_keeps_nothing(
    add_plugin: AddPlugin, caches: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A bound socket that does not listen: connecting to it is refused at once.
    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))
        url = f"http://127.0.0.1:{closed.getsockname()[1]}/tiny.pth"
        register(add_plugin, "tinyweights", weights_source=f"url:{url}#sha256={'0' * 64}")
        assert cli.main(["weights", "fetch", "tinyweights"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert lines == [f"vsbench: error: cannot download {url}: Connection refused"]
    assert files_under(caches) == []


def test_missing_file_on_the_server_is_named(
    add_plugin: AddPlugin, server: WeightsServer, caches: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = server.url("/gone.pth")
    register(add_plugin, "tinyweights", weights_source=f"url:{url}#sha256={'0' * 64}")
    assert cli.main(["weights", "fetch", "tinyweights"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert lines == [f"vsbench: error: cannot download {url}: HTTP 404 Not Found"]
    assert files_under(caches) == []


def test_wrong_checksum_keeps_nothing(
    add_plugin: AddPlugin, server: WeightsServer, caches: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    body, _ = tiny_weights()
    server.files["/tiny.pth"] = body
    wrong = hashlib.sha256(b"other bytes").hexdigest()
    url = server.url("/tiny.pth")
    register(add_plugin, "tinyweights", weights_source=f"url:{url}#sha256={wrong}")
    assert cli.main(["weights", "fetch", "tinyweights"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1
    assert lines[0].startswith(f"vsbench: error: wrong checksum for {url}: ")
    assert wrong in lines[0] and hashlib.sha256(body).hexdigest() in lines[0]
    assert server.requests == ["/tiny.pth"]
    assert files_under(checkpoints()) == []


def test_cache_folder_that_cannot_be_written(
    tiny: type[Backbone],
    server: WeightsServer,
    caches: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    blocker = caches / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("TORCH_HOME", str(blocker))
    assert cli.main(["weights", "fetch", "tinyweights"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1
    assert lines[0].startswith(
        f"vsbench: error: cannot write to torch hub's checkpoints folder {blocker / 'hub'}"
    )
    assert server.requests == []


def test_unknown_backbone_gives_did_you_mean(
    tiny: type[Backbone], server: WeightsServer, capsys: pytest.CaptureFixture[str]
) -> None:
    # The bad name comes last: nothing is fetched before every name is checked.
    assert cli.main(["weights", "fetch", "tinyweights", "tinyweight"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1
    assert "unknown backbone 'tinyweight'; did you mean tinyweights" in lines[0]
    assert server.requests == []


def test_backbone_without_a_source(
    add_plugin: AddPlugin, caches: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    register(add_plugin, "unsourced", weights_source="none published")
    assert cli.main(["weights", "fetch", "unsourced"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1
    assert "backbone 'unsourced' declares no weights source to fetch from" in lines[0]
    # Without names, fetch takes every backbone that has a source, and only those.
    names = [name for name, _ in backbones_to_fetch([])]
    assert names == ["googlenet", "resnet18", "vgg16"]


def test_url_source_needs_a_sha256(add_plugin: AddPlugin, caches: Path) -> None:
    cls = register(add_plugin, "tinyweights", weights_source="url:http://127.0.0.1:9/tiny.pth")
    with pytest.raises(PluginError, match=r"must end in #sha256="):
        fetch_weights("tinyweights", cls)


def test_parse_weights_source() -> None:
    parsed = parse_weights_source(f"url:https://host/a/b-1.pth#sha256={'AB' * 32}")
    assert parsed is not None
    assert (parsed.kind, parsed.name, parsed.sha256) == ("url", "https://host/a/b-1.pth", "ab" * 32)
    assert parsed.file_name == "b-1.pth"
    timm_source = parse_weights_source("timm:resnet18.a1_in1k")
    assert timm_source is not None and (timm_source.kind, timm_source.name) == (
        "timm",
        "resnet18.a1_in1k",
    )
    assert parse_weights_source("none published") is None
    assert parse_weights_source("") is None
    assert parse_weights_source("ftp:somewhere") is None


def test_sizes_read_as_people_write_them() -> None:
    assert [human_size(n) for n in (16, 3869, 46_830_571, 553_433_881)] == [
        "16 B",
        "3.9 kB",
        "46.8 MB",
        "553.4 MB",
    ]


def test_list_shows_source_and_cached_file(
    tiny: type[Backbone], capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    assert cli.main(["weights", "list", "--json"]) == 0
    rows = {row["backbone"]: row for row in json.loads(capsys.readouterr().out)}
    assert rows["tinyweights"]["file"] is None
    assert rows["resnet18"]["source"] == "timm:resnet18.a1_in1k"
    assert cli.main(["weights", "list"]) == 0
    text = capsys.readouterr().out
    assert "not cached" in text
    assert "vsbench weights fetch googlenet resnet18 tinyweights vgg16" in text
    assert cli.main(["weights", "fetch", "tinyweights"]) == 0
    capsys.readouterr()
    assert cli.main(["weights", "list", "--json"]) == 0
    rows = {row["backbone"]: row for row in json.loads(capsys.readouterr().out)}
    assert rows["tinyweights"]["file"] == str(checkpoints() / "tiny.pth")


def test_doctor_names_the_fetch_command(caches: Path, fresh_plugins: None) -> None:
    from vsbench.doctor import check_weights

    checks = {check.name: check for check in check_weights()}
    warning = checks["weights"]
    assert warning.status == "warn"
    assert warning.detail == (
        "no local ImageNet weights for googlenet, resnet18, vgg16 (pretrained=True will fail); "
        "fetch them with: vsbench weights fetch googlenet resnet18 vgg16"
    )


# ------------------------------------------------------------------- timm and torchvision


@pytest.fixture(autouse=True)
def hub_answers(monkeypatch: pytest.MonkeyPatch) -> None:
    """In this process the hub always answers: its reachability check sends nothing."""
    monkeypatch.setattr(weights, "check_hub_answers", lambda url: None)


# Imports done before the clock starts, so that only the fetch is timed.
FETCH_TIMED = """
import sys, time
import huggingface_hub, timm
from vsbench import cli
started = time.perf_counter()
code = cli.main(["weights", "fetch", "resnet18"])
print(f"{time.perf_counter() - started:.3f}")
sys.exit(code)
"""


def test_an_unreachable_hub_fails_within_seconds_in_one_line(tmp_path: Path) -> None:
    # Bound but not listening: a connection to it is refused at once, as offline.
    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))
        endpoint = f"http://127.0.0.1:{closed.getsockname()[1]}"
        env = {
            name: value
            for name, value in os.environ.items()
            if "proxy" not in name.lower() and not name.startswith("HF_")
        }
        env.update(
            HF_ENDPOINT=endpoint,
            HF_HUB_CACHE=str(tmp_path / "hf"),
            TORCH_HOME=str(tmp_path / "torch"),
            VSBENCH_HOME=str(tmp_path / "home"),
        )
        done = subprocess.run(
            [sys.executable, "-c", FETCH_TIMED],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert done.returncode == 2, done.stderr
    # Before: 5 retries over about 25 s, each logged on stderr.
    assert float(done.stdout.strip()) < 5.0
    lines = done.stderr.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(
        f"vsbench: error: cannot download {endpoint}/timm/resnet18.a1_in1k/resolve/main/"
        "model.safetensors: the Hugging Face hub cannot be reached ("
    )
    assert "Connection refused" in lines[0]
    assert not (tmp_path / "hf" / "models--timm--resnet18.a1_in1k").exists()


def fake_hub_download(
    calls: list[tuple[str, str, Path]],
    body: bytes = b"resnet18 weights",
    missing: tuple[str, ...] = (),
    blob_name: str | None = None,
) -> Callable[..., str]:
    """A stand-in for ``hf_hub_download`` that lays the file out as the hub's cache does:
    ``models--ORG--NAME/blobs/<sha256>`` and a snapshot symlink to it."""
    from huggingface_hub.errors import EntryNotFoundError

    def download(repo_id: str, filename: str, *, revision: Any = None, cache_dir: Any) -> str:
        calls.append((repo_id, filename, Path(cache_dir)))
        if filename in missing:
            raise EntryNotFoundError(f"{filename} is not in {repo_id}")
        repo = Path(cache_dir) / f"models--{repo_id.replace('/', '--')}"
        blob = repo / "blobs" / (blob_name or hashlib.sha256(body).hexdigest())
        blob.parent.mkdir(parents=True, exist_ok=True)
        blob.write_bytes(body)
        snapshot = repo / "snapshots" / ("c0ffee" * 6 + "1234") / filename
        snapshot.parent.mkdir(parents=True, exist_ok=True)
        os.symlink(os.path.relpath(blob, snapshot.parent), snapshot)
        return str(snapshot)

    return download


def test_timm_source_downloads_through_timm_into_the_hub_cache_the_lookup_reads(
    caches: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import timm.models._hub
    from vsbench_backbones.resnet import ResNet18

    calls: list[tuple[str, str, Path]] = []
    monkeypatch.setattr(timm.models._hub, "hf_hub_download", fake_hub_download(calls))
    assert cli.main(["weights", "fetch", "resnet18"]) == 0
    assert calls == [("timm/resnet18.a1_in1k", "model.safetensors", hf_hub_cache())]
    found = ResNet18.find_local_weights()
    assert found is not None and found.read_bytes() == b"resnet18 weights"
    assert found.parent.parent.parent == hf_hub_cache() / "models--timm--resnet18.a1_in1k"
    assert capsys.readouterr().out.splitlines() == [f"fetched: resnet18 {found} (16 B)"]


def test_timm_source_falls_back_to_the_pytorch_file(
    caches: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import timm.models._hub
    from vsbench_backbones.vgg import Vgg16

    calls: list[tuple[str, str, Path]] = []
    download = fake_hub_download(calls, missing=("model.safetensors",))
    monkeypatch.setattr(timm.models._hub, "hf_hub_download", download)
    fetched = fetch_weights("vgg16", Vgg16)
    assert [call[:2] for call in calls] == [
        ("timm/vgg16.tv_in1k", "model.safetensors"),
        ("timm/vgg16.tv_in1k", "pytorch_model.bin"),
    ]
    assert fetched.downloaded and fetched.path.name == "pytorch_model.bin"
    assert Vgg16.find_local_weights() == fetched.path


def test_timm_download_with_a_wrong_checksum_keeps_nothing(
    caches: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import timm.models._hub

    calls: list[tuple[str, str, Path]] = []
    download = fake_hub_download(calls, blob_name="0" * 64)
    monkeypatch.setattr(timm.models._hub, "hf_hub_download", download)
    assert cli.main(["weights", "fetch", "resnet18"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1
    assert lines[0].startswith(
        "vsbench: error: wrong checksum for "
        "https://huggingface.co/timm/resnet18.a1_in1k/resolve/main/model.safetensors"
    )
    assert files_under(caches) == []


def test_unreachable_hub_is_one_line_naming_the_url(
    caches: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import timm.models._hub
    from huggingface_hub.errors import LocalEntryNotFoundError

    def offline(*args: Any, **kwargs: Any) -> str:
        cause = ConnectionError("[Errno -2] Name or service not known")
        raise LocalEntryNotFoundError("cannot reach the hub\nand nothing is cached") from cause

    monkeypatch.setattr(timm.models._hub, "hf_hub_download", offline)
    assert cli.main(["weights", "fetch", "vgg16"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert lines == [
        "vsbench: error: cannot download "
        "https://huggingface.co/timm/vgg16.tv_in1k/resolve/main/model.safetensors: "
        "the Hugging Face hub cannot be reached "
        "(ConnectionError: [Errno -2] Name or service not known)"
    ]
    assert files_under(caches) == []


def fake_load_state_dict_from_url(calls: list[dict[str, Any]]) -> Callable[..., dict[str, Any]]:
    """A stand-in for ``torch.hub.load_state_dict_from_url`` that writes the file it would."""

    def load(url: str, model_dir: str | None = None, **kwargs: Any) -> dict[str, Any]:
        calls.append({"url": url, "model_dir": model_dir, **kwargs})
        assert model_dir is not None
        Path(model_dir, url.rsplit("/", 1)[1]).write_bytes(b"googlenet weights")
        return {}

    return load


def test_torchvision_source_downloads_through_the_weights_enum_into_torch_hub(
    caches: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import torch.hub
    from torchvision.models import GoogLeNet_Weights
    from vsbench_backbones.googlenet import GoogLeNet

    calls: list[dict[str, Any]] = []
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", fake_load_state_dict_from_url(calls))
    assert cli.main(["weights", "fetch", "googlenet"]) == 0
    assert len(calls) == 1
    assert calls[0]["url"] == GoogLeNet_Weights.IMAGENET1K_V1.url
    assert calls[0]["model_dir"] == str(checkpoints())
    assert calls[0]["check_hash"] is True and calls[0]["progress"] is True
    path = checkpoints() / "googlenet-1378be20.pth"
    assert GoogLeNet.find_local_weights() == path
    assert capsys.readouterr().out.splitlines() == [f"fetched: googlenet {path} (17 B)"]


def test_torchvision_source_alone_is_enough_for_the_lookup(
    add_plugin: AddPlugin, caches: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch.hub

    cls = register(add_plugin, "tvnet", weights_source="torchvision:ResNet18_Weights.IMAGENET1K_V1")
    calls: list[dict[str, Any]] = []
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", fake_load_state_dict_from_url(calls))
    assert cls.find_local_weights() is None
    fetched = fetch_weights("tvnet", cls)
    assert fetched.path == checkpoints() / "resnet18-f37072fd.pth"
    assert cls.find_local_weights() == fetched.path


def test_unknown_torchvision_weights_are_a_usage_error(add_plugin: AddPlugin, caches: Path) -> None:
    cls = register(add_plugin, "tvnet", weights_source="torchvision:GoogLeNet_Weights.NOPE")
    with pytest.raises(UsageError, match=r"torchvision has no weights 'GoogLeNet_Weights.NOPE'"):
        fetch_weights("tvnet", cls)
