"""A suite run's work, item by item: the datasets it prepares and the runs (one training seed
of one cell) it executes, each run with the identity its cache key is made from.

The runner carries out exactly these items, and the run estimate (``vsbench.suites.estimate``)
prices the same ones, so neither can count work the other does not do."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vsbench.profiles import Profile
from vsbench.suites import keys
from vsbench.suites.spec import CellSpec, SeedRun, SuiteDataset, SuiteSpec


@dataclass(frozen=True)
class DatasetItem:
    """A dataset some cell of the run uses, with the generation spec the runner renders."""

    name: str
    dataset: SuiteDataset
    generation: Any  # vsbench.data DatasetSpec (``vsbench.suites.datasets.generation_spec``)


@dataclass(frozen=True)
class RunItem:
    """One run: a cell at one training seed, its datasets by role and its identity."""

    run: SeedRun
    roles: dict[str, str]  # role -> dataset name
    identity: dict[str, Any]  # ``vsbench.suites.keys.cell_identity``

    @property
    def label(self) -> str:
        return self.run.label

    @property
    def cell(self) -> CellSpec:
        return self.run.cell

    def key(self, data_hashes: Mapping[str, str | None]) -> str | None:
        """Its cache key, from the data hash of each dataset by name; None while one of its
        datasets is not rendered (the key holds the data's bytes)."""
        by_role = {role: data_hashes.get(name) for role, name in self.roles.items()}
        if any(h is None for h in by_role.values()):
            return None
        return keys.cell_key(self.identity, by_role)  # type: ignore[arg-type]


@dataclass(frozen=True)
class RunWork:
    datasets: list[DatasetItem]
    runs: list[RunItem]


def roles_of(cell: CellSpec) -> dict[str, str]:
    """Role -> dataset name, for the roles a cell fills."""
    return {role: getattr(cell, role) for role in keys.ROLES if getattr(cell, role)}


def cell_identities(
    spec: SuiteSpec, profile: Profile, runs: list[SeedRun] | None = None
) -> dict[str, dict[str, Any]]:
    """Run label -> identity (``vsbench.suites.keys``) of every run (default: the suite's
    ``seed_runs()``; with one seed a label is the cell's id); computed before anything runs,
    so that a module whose code cannot be read stops the run at once, in one line."""
    from vsbench.suites import datasets

    dataset_keys = {
        name: datasets.generation_spec(dataset, profile).key
        for name, dataset in spec.datasets.items()
    }
    identities = {}
    for run in spec.seed_runs() if runs is None else runs:
        by_role = {role: dataset_keys[name] for role, name in roles_of(run.cell).items()}
        identities[run.label] = keys.cell_identity(spec, profile, run.cell, by_role)
    return identities


def plan_work(spec: SuiteSpec, profile: Profile, seeds: int | None = None) -> RunWork:
    """The work of a run of ``spec`` under ``profile``: the datasets its cells use, in the
    spec's order, and every seed of every row (``seeds`` as ``run_suite`` takes it)."""
    from vsbench.suites import datasets

    runs = spec.seed_runs(seeds)
    identities = cell_identities(spec, profile, runs)
    used = {name for run in runs for name in roles_of(run.cell).values()}
    return RunWork(
        datasets=[
            DatasetItem(name, dataset, datasets.generation_spec(dataset, profile))
            for name, dataset in spec.datasets.items()
            if name in used
        ],
        runs=[RunItem(run, roles_of(run.cell), identities[run.label]) for run in runs],
    )
