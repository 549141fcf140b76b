"""Download a backbone's pretrained weights into the cache folders that the lookup reads.

``vsbench weights fetch`` and ``pretrained="fetch"`` land here; nothing else downloads. Each
source kind goes through its library's own download code, into the folder
``Backbone.find_local_weights`` reads:

- ``timm:TAG``: timm's Hugging Face hub download, into the HF hub cache; the file's SHA-256 is
  checked against the one the hub names it by. One HEAD request without retries comes first,
  so that an unreachable hub fails in seconds rather than after the library's backoff.
- ``torchvision:Enum.MEMBER``: ``torch.hub.load_state_dict_from_url`` with the weights enum's
  URL and ``check_hash``, into torch hub's checkpoints folder.
- ``url:URL#sha256=HEX``: ``torch.hub.download_url_to_file`` with the declared SHA-256, into
  torch hub's checkpoints folder under the URL's file name.

The libraries download into a temporary file in the cache folder and rename it only when it is
complete and its checksum is right. Every failure is a one-line ``UsageError`` that names what
to fix (the URL, the folder, the checksum), and leaves no partial file behind.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import socket
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

from vsbench.errors import PluginError, UsageError
from vsbench.models.backbone import (
    SHA256,
    Backbone,
    WeightsSource,
    hf_hub_cache,
    parse_weights_source,
    torch_hub_dir,
)

# Seconds without an answer before a download gives up (urllib waits forever otherwise).
TIMEOUT_S = 60.0
# Seconds the one request that checks the Hugging Face hub answers may take: a HEAD is one
# round trip, so a hub that takes longer is as good as unreachable.
HUB_CHECK_TIMEOUT_S = 5.0
# The hub library's logger: it prints each retry of an unreachable hub on stderr.
HUB_LOGGER = "huggingface_hub"
# timm's weight files on the Hugging Face hub, in timm's order of preference.
HF_FILES = ("model.safetensors", "pytorch_model.bin")


@dataclass(frozen=True)
class Fetched:
    """The outcome of one fetch: the file the lookup finds, its size, and whether it was
    downloaded now (False: it was already cached)."""

    backbone: str
    path: Path
    size: int
    downloaded: bool

    def line(self) -> str:
        """``fetched: resnet18 PATH (46.8 MB)`` or ``cached: ...``."""
        state = "fetched" if self.downloaded else "cached"
        return f"{state}: {self.backbone} {self.path} ({human_size(self.size)})"


def human_size(size: int) -> str:
    """``46.8 MB``-style sizes (powers of 1000)."""
    value = float(size)
    for unit in ("B", "kB", "MB", "GB"):
        if value < 1000 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1000
    raise AssertionError("unreachable")


def fetchable_source(name: str, cls: type[Backbone]) -> WeightsSource:
    """The parsed, checked ``weights_source`` of backbone ``name``; a one-line error where it
    declares none that can be downloaded."""
    source = parse_weights_source(cls.weights_source)
    if source is None:
        declared = f" (weights_source = {cls.weights_source!r})" if cls.weights_source else ""
        raise UsageError(
            f"backbone '{name}' declares no weights source to fetch from{declared}; "
            "sources are timm:TAG, torchvision:Enum.MEMBER or url:URL#sha256=HEX; "
            "pass a weights file instead (--pretrained PATH)"
        )
    if source.kind == "url":
        if not SHA256.match(source.sha256):
            raise PluginError(
                f"backbone '{name}': weights_source {cls.weights_source!r} must end in "
                "#sha256=<the file's 64 hex digit SHA-256>"
            )
        if not source.file_name:
            raise PluginError(
                f"backbone '{name}': weights_source URL {source.name} names no file "
                "(it is stored under the last part of its path)"
            )
    return source


def backbones_to_fetch(names: list[str]) -> list[tuple[str, type[Backbone]]]:
    """``(name, class)`` of the named backbones, checked before anything downloads; with no
    names, every registered backbone whose ``weights_source`` can be downloaded."""
    from vsbench import plugins

    registry = plugins.registries()["backbone"]
    if not names:
        return [
            (entry.name, entry.obj)
            for entry in registry
            if parse_weights_source(entry.obj.weights_source) is not None
        ]
    picked = []
    for name in dict.fromkeys(names):  # each once, in the order given
        cls = registry.get(name).obj  # an unknown name raises with did-you-mean
        fetchable_source(name, cls)
        picked.append((name, cls))
    return picked


def fetch_weights(name: str, cls: type[Backbone]) -> Fetched:
    """Download the pretrained weights of backbone ``name`` (class ``cls``) where the lookup
    finds none, then confirm that ``cls.find_local_weights()`` finds the file."""
    found = cls.find_local_weights()
    if found is not None:
        return Fetched(name, found, found.stat().st_size, downloaded=False)
    source = fetchable_source(name, cls)
    # Library chatter ("Downloading: ...") goes to stderr with the progress bars, so that
    # stdout is one line per backbone.
    with _timeout(TIMEOUT_S), contextlib.redirect_stdout(sys.stderr):
        if source.kind == "timm":
            path = _fetch_timm(name, source)
        elif source.kind == "torchvision":
            path = _fetch_torchvision(name, source)
        else:
            path = _fetch_url(name, source)
    found = cls.find_local_weights()
    if found is None or found.resolve() != path.resolve():
        raise PluginError(
            f"backbone '{name}': downloaded {path}, but its find_local_weights() finds "
            f"{found or 'nothing'}; declare where this file lies with hf_repos or hub_patterns"
        )
    return Fetched(name, found, found.stat().st_size, downloaded=True)


@contextlib.contextmanager
def _timeout(seconds: float) -> Iterator[None]:
    previous = socket.getdefaulttimeout()
    socket.setdefaulttimeout(seconds)
    try:
        yield
    finally:
        socket.setdefaulttimeout(previous)


def _writable(folder: Path, what: str) -> Path:
    """``folder``, created where missing; a one-line error where it cannot be written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UsageError(
            f"cannot write to {what} {folder}: {exc.strerror or exc} "
            "(set TORCH_HOME or HF_HUB_CACHE to a folder you can write)"
        ) from None
    return folder


def _one_line(exc: BaseException) -> str:
    text = (str(exc).strip().splitlines() or [""])[0]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _download_error(url: str, exc: Exception) -> UsageError:
    """The one-line error for a download of ``url`` that failed with ``exc``."""
    from urllib.error import HTTPError, URLError

    if isinstance(exc, HTTPError):
        reason = f"HTTP {exc.code} {exc.reason}"
    elif isinstance(exc, URLError):
        # e.g. ConnectionRefusedError(111, "Connection refused"): its strerror reads best.
        reason = getattr(exc.reason, "strerror", None) or str(exc.reason)
    elif isinstance(exc, TimeoutError):
        reason = f"no answer within {TIMEOUT_S:.0f} s"
    elif isinstance(exc, RuntimeError) and str(exc).startswith("invalid hash value"):
        return UsageError(f"wrong checksum for {url}: {exc}; nothing was kept")
    else:
        reason = _one_line(exc)
    return UsageError(f"cannot download {url}: {reason}")


def _torch_download(url: str, destination: Path, sha256: str) -> None:
    import torch.hub

    try:
        torch.hub.download_url_to_file(url, str(destination), hash_prefix=sha256, progress=True)
    except (OSError, RuntimeError, ValueError) as exc:
        raise _download_error(url, exc) from None


def _fetch_url(name: str, source: WeightsSource) -> Path:
    folder = _writable(torch_hub_dir() / "checkpoints", "torch hub's checkpoints folder")
    destination = folder / source.file_name
    _torch_download(source.name, destination, source.sha256)
    return destination


def _fetch_torchvision(name: str, source: WeightsSource) -> Path:
    import torch.hub
    from torchvision.models import get_weight

    try:
        weights = get_weight(source.name)
    except (ValueError, KeyError):
        raise UsageError(
            f"backbone '{name}': torchvision has no weights {source.name!r} "
            "(weights_source torchvision:Enum.MEMBER, e.g. GoogLeNet_Weights.IMAGENET1K_V1)"
        ) from None
    folder = _writable(torch_hub_dir() / "checkpoints", "torch hub's checkpoints folder")
    url = weights.url
    try:
        # torchvision's own path (WeightsEnum.get_state_dict) with the folder made explicit:
        # check_hash verifies the SHA-256 prefix in the file name before the file is kept.
        torch.hub.load_state_dict_from_url(
            url, model_dir=str(folder), progress=True, check_hash=True, weights_only=True
        )
    except (OSError, RuntimeError, ValueError) as exc:
        raise _download_error(url, exc) from None
    return folder / Path(urlparse(url).path).name


def _fetch_timm(name: str, source: WeightsSource) -> Path:
    import timm
    from huggingface_hub import hf_hub_url
    from huggingface_hub.errors import EntryNotFoundError, LocalEntryNotFoundError
    from timm.models import _hub

    config = timm.models.get_pretrained_cfg(source.name)
    if config is None:
        raise UsageError(
            f"backbone '{name}': timm has no pretrained weights {source.name!r} "
            "(weights_source timm:TAG, e.g. timm:resnet18.a1_in1k)"
        )
    if not config.hf_hub_id:
        raise UsageError(
            f"backbone '{name}': timm keeps no Hugging Face hub copy of {source.name}; "
            "declare its file as weights_source url:URL#sha256=HEX instead"
        )
    # The folder is passed explicitly: huggingface_hub reads HF_HUB_CACHE once, at import,
    # and the lookup reads it on every call.
    cache = _writable(hf_hub_cache(), "the Hugging Face hub cache")
    repo, _, revision = config.hf_hub_id.partition("@")
    folder_name = f"models--{repo.replace('/', '--')}"
    repo_folders = [cache / folder_name, cache / ".locks" / folder_name]
    new_folders = [folder for folder in repo_folders if not folder.exists()]
    files = [config.hf_hub_filename] if config.hf_hub_filename else list(HF_FILES)
    url = ""
    try:
        for filename in files:
            url = hf_hub_url(repo, filename, revision=revision or None)
            check_hub_answers(url)
            try:
                with _quiet_logger(HUB_LOGGER):
                    path = Path(_hub.download_from_hf(config.hf_hub_id, filename, cache_dir=cache))
            except LocalEntryNotFoundError as exc:  # the hub cannot be reached
                # The hub's own message is generic; the error under it says what went wrong.
                cause = _one_line(exc.__cause__ or exc)
                raise UsageError(
                    f"cannot download {url}: the Hugging Face hub cannot be reached ({cause})"
                ) from None
            except EntryNotFoundError:  # the repo has no such file: try the next one
                continue
            except Exception as exc:  # noqa: BLE001 (HTTP client errors vary by version)
                raise _download_error(url, exc) from None
            _check_hub_checksum(path, url)
            return path
        raise UsageError(
            f"backbone '{name}': the Hugging Face hub repo {repo} has none of {', '.join(files)}"
        )
    except BaseException:
        # The hub keeps its partial downloads to resume them; a failed fetch keeps nothing
        # in folders it created.
        for folder in new_folders:
            shutil.rmtree(folder, ignore_errors=True)
        raise


def check_hub_answers(url: str) -> None:
    """One HEAD request for ``url``, without retries; a one-line error where the hub does not
    answer it. An answer of any status passes: the download says what it means.

    Where the hub cannot be reached, huggingface_hub's download tries again five times over
    about 25 s (its backoff), logging each try; offline that is only a slower way to fail."""
    from huggingface_hub import get_hf_file_metadata
    from huggingface_hub.errors import EntryNotFoundError, HfHubHTTPError

    try:
        with _quiet_logger(HUB_LOGGER):
            get_hf_file_metadata(url, timeout=HUB_CHECK_TIMEOUT_S)
    except (HfHubHTTPError, EntryNotFoundError):
        return
    except Exception as exc:  # noqa: BLE001 (the HTTP client and its errors vary by version)
        raise UsageError(
            f"cannot download {url}: the Hugging Face hub cannot be reached ({_one_line(exc)})"
        ) from None


@contextlib.contextmanager
def _quiet_logger(name: str) -> Iterator[None]:
    """Inside, logger ``name`` (and those under it) logs errors only: the fetch reports its
    own outcome, in one line."""
    import logging

    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _check_hub_checksum(path: Path, url: str) -> None:
    """Compare the file's SHA-256 with its hub blob name (the hub's checksum of the file);
    remove both the file and its blob where they differ."""
    blob = path.resolve()
    if blob.parent.name != "blobs" or not SHA256.match(blob.name):
        return  # not a large (LFS) file, or a cache without symlinks: the hub gave no SHA-256
    digest = hashlib.sha256()
    with open(blob, "rb") as file:
        for chunk in iter(lambda: file.read(1 << 20), b""):
            digest.update(chunk)
    if digest.hexdigest() != blob.name:
        for stale in (path, blob):
            with contextlib.suppress(FileNotFoundError):
                os.remove(stale)
        raise UsageError(
            f"wrong checksum for {url}: SHA-256 {digest.hexdigest()}, the hub says {blob.name}; "
            "nothing was kept"
        )
