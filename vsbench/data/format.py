"""The on-disk dataset format: a manifest plus shards of numpy arrays, with checksums.

A dataset is a directory::

    manifest.json
    shard-00000/images.npy   (n, 2, H, W, 3) uint8; [:, 0] current image I, [:, 1] reference I*
               /labels.npy   (n, 6) float32 [c*t_c, θu(c*R_c)]
               /domains.npy  (n,) uint8, 0 = lsd, 1 = ssd
               /poses.npy    (n, 2, 4, 4) float64 T_world_cam (OpenCV) of current and reference
    shard-00001/...

Shard folders appear only complete: each is written under a temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from vsbench import atomic
from vsbench.data.cache import LOCK
from vsbench.errors import UsageError, VsbenchError

FORMAT = "vsbench-pairs"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
ARRAYS = ("images", "labels", "domains", "poses")
DOMAINS = {"lsd": 0, "ssd": 1}
TEMP_PREFIX = ".tmp-"


def shard_name(index: int) -> str:
    return f"shard-{index:05d}"


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def shard_record(folder: Path, n: int) -> dict[str, Any]:
    """A shard's manifest entry: its name, pair count, the sha256 of each array file and one
    sha256 for the whole shard (over the file digests, in a fixed order)."""
    files = {name: file_sha256(folder / f"{name}.npy") for name in ARRAYS}
    combined = "\n".join(f"{name}.npy:{digest}" for name, digest in files.items())
    return {
        "name": folder.name,
        "n": int(n),
        "sha256": hashlib.sha256(combined.encode()).hexdigest(),
        "files": files,
    }


def _save_npy(path: Path, array: np.ndarray) -> None:
    # np.save writes a header that depends only on dtype and shape: same arrays, same bytes.
    with open(path, "wb") as handle:
        np.save(handle, np.ascontiguousarray(array), allow_pickle=False)


def write_shard(
    folder: Path,
    images: np.ndarray,
    labels: np.ndarray,
    domains: np.ndarray,
    poses: np.ndarray,
) -> dict[str, Any]:
    """Write one shard atomically (temp folder, then rename) and return its manifest entry."""
    n = len(images)
    expected = {
        "images": (images, np.uint8, (n, 2, *images.shape[2:])),
        "labels": (labels, np.float32, (n, 6)),
        "domains": (domains, np.uint8, (n,)),
        "poses": (poses, np.float64, (n, 2, 4, 4)),
    }
    for name, (array, dtype, shape) in expected.items():
        if array.dtype != dtype or array.shape != shape:
            raise ValueError(
                f"{name}: expected {np.dtype(dtype)} {shape}, got {array.dtype} {array.shape}"
            )
    temp = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{folder.name}-", dir=folder.parent))
    try:
        for name, (array, _, _) in expected.items():
            _save_npy(temp / f"{name}.npy", array)
        record = shard_record(temp, n)
        try:
            os.replace(temp, folder)
        except OSError:
            if not (folder / "images.npy").exists():
                raise
            # Another writer (a worker left over from a killed run) finished this shard
            # first; generation is deterministic, so its files are these very bytes.
            shutil.rmtree(temp, ignore_errors=True)
            return shard_record(folder, n)
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    return {**record, "name": folder.name}


def write_json_atomic(path: Path, data: Any) -> None:
    """Write a manifest atomically; a killed write leaves a temporary that
    ``remove_temporaries`` clears."""
    atomic.write_json_atomic(path, data, sort_keys=True, prefix=f"{TEMP_PREFIX}{path.name}-")


def read_manifest(folder: Path) -> dict[str, Any]:
    """The manifest of the dataset in ``folder``; a clear error if it is not one."""
    path = Path(folder) / MANIFEST
    if not Path(folder).is_dir():
        raise UsageError(f"{folder}: no such dataset directory")
    if not path.is_file():
        raise UsageError(f"{folder}: not a vsbench dataset (no {MANIFEST})")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise VsbenchError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise UsageError(f"{path}: not a vsbench dataset manifest (format is not '{FORMAT}')")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise UsageError(
            f"{path}: format_version {manifest.get('format_version')!r} is not supported "
            f"(this vsbench reads {FORMAT_VERSION})"
        )
    return manifest


def dataset_key(folder: Path) -> str:
    """The content key a dataset folder's manifest records."""
    return str(read_manifest(Path(folder))["key"])


def copy_shard(source: Path, folder: Path) -> None:
    """Copy a shard folder atomically (temp folder, then rename)."""
    temp = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{folder.name}-", dir=folder.parent))
    try:
        for name in ARRAYS:
            shutil.copyfile(source / f"{name}.npy", temp / f"{name}.npy")
        os.replace(temp, folder)
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise


def remove_temporaries(folder: Path) -> None:
    """Delete what an interrupted write left behind; finished shards stay."""
    for path in Path(folder).glob(f"{TEMP_PREFIX}*"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def is_empty_dir(folder: Path) -> bool:
    """True for a folder with nothing in it but a lock file and leftover temporaries."""
    return all(p.name == LOCK or p.name.startswith(TEMP_PREFIX) for p in Path(folder).iterdir())


def require_complete(folder: Path, manifest: dict[str, Any]) -> None:
    if not manifest.get("complete"):
        raise UsageError(
            f"{folder}: the dataset is incomplete (generation was interrupted); run the same "
            "`vsbench data generate` command again to finish it"
        )


def verify(folder: Path) -> list[str]:
    """Re-check every shard of a complete dataset; return one line per problem found."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    require_complete(folder, manifest)
    problems = []
    size = manifest["size"]
    for shard in manifest["shards"]:
        path = folder / shard["name"]
        missing = [f"{a}.npy" for a in ARRAYS if not (path / f"{a}.npy").is_file()]
        if missing:
            problems.append(f"{shard['name']}: missing {', '.join(missing)}")
            continue
        actual = shard_record(path, shard["n"])
        if actual["sha256"] != shard["sha256"]:
            changed = [f"{a}.npy" for a in ARRAYS if actual["files"][a] != shard["files"].get(a)]
            problems.append(
                f"{shard['name']}: checksum mismatch in {', '.join(changed) or 'shard'} "
                f"(expected {shard['sha256'][:12]}, found {actual['sha256'][:12]})"
            )
            continue
        images = np.load(path / "images.npy", mmap_mode="r")
        if images.shape != (shard["n"], 2, size, size, 3):
            problems.append(
                f"{shard['name']}: images have shape {images.shape}, "
                f"expected {(shard['n'], 2, size, size, 3)}"
            )
    total = sum(s["n"] for s in manifest["shards"])
    if total != manifest["n"]:
        problems.append(f"manifest: shards hold {total} pairs but n is {manifest['n']}")
    return problems
