"""Combining datasets, e.g. LSD + SSD for the methods that train on both."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vsbench.data import format as fmt
from vsbench.data.cache import content_key
from vsbench.errors import UsageError


def combine_datasets(sources: Sequence[str | Path], out: str | Path) -> Path:
    """Write the pairs of every source, in order, into a new dataset at ``out``.

    Shards are copied as they are (renumbered), so domains and labels keep their values. All
    sources must have the same image size. ``out`` must be new or empty, or already hold this
    very combination (then nothing is done).
    """
    if len(sources) < 2:
        raise UsageError("combine needs at least two datasets")
    folders = [Path(s) for s in sources]
    manifests = []
    for folder in folders:
        manifest = fmt.read_manifest(folder)
        fmt.require_complete(folder, manifest)
        manifests.append(manifest)
    sizes = {m["size"] for m in manifests}
    if len(sizes) > 1:
        listing = ", ".join(
            f"{f} has size {m['size']}" for f, m in zip(folders, manifests, strict=True)
        )
        raise UsageError(f"cannot combine datasets of different image sizes: {listing}")
    key = content_key({"combine": [m["key"] for m in manifests]})
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise UsageError(f"--out {out}: exists and is not a directory")
        if (out / fmt.MANIFEST).exists():
            existing = fmt.read_manifest(out)
            if existing.get("key") == key and existing.get("complete"):
                return out
            raise UsageError(
                f"--out {out}: holds a different dataset (key {existing.get('key')}); "
                "choose another --out or delete it"
            )
        if not fmt.is_empty_dir(out):
            raise UsageError(f"--out {out}: holds files that are not a vsbench dataset")
    out.mkdir(parents=True, exist_ok=True)
    fmt.remove_temporaries(out)
    shards: list[dict[str, Any]] = []
    for folder, manifest in zip(folders, manifests, strict=True):
        for shard in manifest["shards"]:
            name = fmt.shard_name(len(shards))
            if not (out / name).exists():
                fmt.copy_shard(folder / shard["name"], out / name)
            record = fmt.shard_record(out / name, shard["n"])
            if record["sha256"] != shard["sha256"]:
                raise UsageError(
                    f"{folder}: {shard['name']} does not match its checksum "
                    "(check it with: vsbench data verify)"
                )
            shards.append(record)
    counts = {"pairs": 0, **{name: 0 for name in fmt.DOMAINS}}
    for manifest in manifests:
        for name, value in manifest["counts"].items():
            counts[name] = counts.get(name, 0) + value
    combined = {
        "format": fmt.FORMAT,
        "format_version": fmt.FORMAT_VERSION,
        "key": key,
        "complete": True,
        # The code that rendered the sources (their keys, and so this one, hold it already);
        # None where a source predates code identities.
        "code": _sources_code(manifests),
        "combined_from": [
            {
                "name": folder.name,
                "key": m["key"],
                "n": m["n"],
                "domain": m.get("domain"),
                "preset": m.get("preset"),
                "scene": m.get("scene"),
                "randomization": m.get("randomization"),
                "ranges": m.get("ranges"),
                "seed": m.get("seed"),
            }
            for folder, m in zip(folders, manifests, strict=True)
        ],
        "n": sum(m["n"] for m in manifests),
        "size": manifests[0]["size"],
        "image_shape": manifests[0]["image_shape"],
        "counts": counts,
        "arrays": manifests[0]["arrays"],
        "shards": shards,
        "versions": manifests[0].get("versions", {}),
    }
    fmt.write_json_atomic(out / fmt.MANIFEST, combined)
    return out


def _sources_code(manifests: list[dict[str, Any]]) -> dict[str, str] | None:
    code: dict[str, str] = {}
    for manifest in manifests:
        if not manifest.get("code"):
            return None
        code.update(manifest["code"])
    return code
