"""The datasets of a suite: resolved against a profile and generated through the data cache."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vsbench.errors import UsageError
from vsbench.profiles import Profile
from vsbench.suites.spec import SuiteDataset


@dataclass(frozen=True)
class ReadyDataset:
    path: Path
    data_hash: str  # a hash of the shard checksums: changes whenever a byte does


def generation_spec(dataset: SuiteDataset, profile: Profile):  # -> vsbench.data DatasetSpec
    from vsbench.data.generate import make_spec

    return make_spec(
        scene=dataset.scene,
        preset=dataset.preset,
        n=profile.pairs[dataset.role],
        size=profile.image_size,
        seed=dataset.seed,
        randomization=dataset.randomization or None,
    )


def check(dataset: SuiteDataset, profile: Profile) -> list[str]:
    """What is wrong with a dataset's names and settings, without generating anything."""
    try:
        generation_spec(dataset, profile)
    except UsageError as exc:
        return [str(exc)]
    return []


def ensure(dataset: SuiteDataset, profile: Profile) -> ReadyDataset:
    """The dataset in the cache, generated (or resumed) first where needed."""
    from vsbench.data import format as fmt
    from vsbench.data.cache import content_key
    from vsbench.data.generate import generate_dataset

    path = generate_dataset(generation_spec(dataset, profile), workers=profile.data_workers)
    manifest = fmt.read_manifest(path)
    return ReadyDataset(path, content_key(manifest["shards"]))
