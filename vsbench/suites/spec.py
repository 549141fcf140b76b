"""Suite specs: YAML files validated with pydantic, with `include:` inheritance."""

from __future__ import annotations

import itertools
import math
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vsbench.errors import UsageError, did_you_mean


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SuiteDataset(Strict):
    """One dataset a suite needs. Its size comes from the profile's count for its role."""

    scene: str = "tabletop"
    preset: str = "lsd"
    role: Literal["train", "val", "test"] = "train"
    seed: int = 0
    randomization: dict[str, Any] = Field(default_factory=dict)


# The success rules a servo board can count converged episodes by; what each counts is in
# ``vsbench.leaderboard.success`` (suites may not import the leaderboard).
SUCCESS_RULES = ("vsbench", "cns", "vitvs")


def _seed_count(value: object) -> object:
    """``seeds`` is a count of trainings: a positive integer written as one (not 2.5, not
    true), or None where a cell takes the suite's."""
    if value is not None and (type(value) is not int or value < 1):
        raise ValueError("must be a positive integer, the trainings per row")
    return value


class CellSpec(Strict):
    """One row of the leaderboard: what to train and evaluate, and on which data."""

    id: str
    task: str = "regression"
    encoder: str | None = None
    loss: str = "mse"
    # The recipe of a servo cell's method (``vsbench.recipes``; None: ``vsbench``).
    recipe: str | None = None
    train: str = "train"
    val: str | None = "val"
    test: str | None = "test"  # servo cells score in closed loop and need none
    seed: int = 0
    # The seed of the cell's training (its fit and fine-tunes) where it is not ``seed``, which
    # also seeds the scene and the servo episodes: so trainings of one row under other seeds
    # servo the same episodes. None (the default) leaves the cell's key as it was without it.
    training_seed: int | None = None
    # Independent trainings of this row (None: the suite's ``seeds``); a row that trains
    # nothing (a classical method, the oracle) needs one.
    seeds: int | None = None
    params: dict[str, Any] = Field(default_factory=dict)
    # Per profile, params laid over ``params``: a cost the profile cannot afford for this cell.
    profile_params: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @property
    def fit_seed(self) -> int:
        """The seed its training runs with: ``training_seed`` where set, else ``seed``."""
        return self.seed if self.training_seed is None else self.training_seed

    def params_for(self, profile: str) -> dict[str, Any]:
        """The cell's params under ``profile``."""
        return {**self.params, **self.profile_params.get(profile, {})}

    _seeds = field_validator("seeds", mode="before")(_seed_count)

    @field_validator("id")
    @classmethod
    def _snake_case(cls, value: str) -> str:
        if not value.replace("_", "").isalnum() or value.lower() != value:
            raise ValueError("cell ids are lowercase letters, digits and underscores")
        return value


@dataclass(frozen=True)
class SeedRun:
    """One training of a row. Index 0 is the row's cell itself, the very cell a one-seed run
    computes (the same key); index k > 0 is that cell with ``training_seed`` its seed + k, so
    it trains anew and servos the same episodes (or is scored on the same test pairs)."""

    row: str
    index: int
    cell: CellSpec

    @property
    def label(self) -> str:
        """The run's name in results and messages: the row's id, ``<row>.seed<k>`` for k > 0."""
        return self.row if self.index == 0 else f"{self.row}.seed{self.index}"


class MatrixSpec(Strict):
    """Cells made from every combination of the listed encoders and losses."""

    encoder: list[str]
    loss: list[str] = Field(default_factory=lambda: ["mse"])
    task: str = "regression"
    train: str = "train"
    val: str | None = "val"
    test: str = "test"


class MetricSpec(Strict):
    """A metric column: its label, whether lower or higher is better, how to print it."""

    label: str
    direction: Literal["down", "up"] = "down"
    format: str = ".4g"
    scale: float = 1.0
    unit: str = ""
    # Presentation only (not part of a cell's cache key): the LaTeX table heads the columns of
    # one group with the group's name over them, each column with its ``short`` label beneath
    # (``group: proximal``, ``short: PE``); empty ``short``: the label.
    group: str = ""
    short: str = ""


class BinEdges(Strict):
    """A scenario's difficulty bins (``vsbench.leaderboard.bins``): the edges of its start
    translation (m) and start rotation (rad) bins; an axis left out is cut into thirds of the
    scenario's limits."""

    translation: list[float] | None = None
    rotation: list[float] | None = None

    @field_validator("translation", "rotation")
    @classmethod
    def _increasing(cls, edges: list[float] | None) -> list[float] | None:
        if edges is None:
            return edges
        rising = all(b > a for a, b in zip(edges, edges[1:], strict=False))
        if len(edges) < 2 or not rising or any(not math.isfinite(e) or e < 0 for e in edges):
            raise ValueError("bin edges are two or more increasing numbers >= 0 (m or rad)")
        return edges


class SuiteSpec(Strict):
    name: str
    description: str = ""
    version: int = 1
    primary_metric: str
    datasets: dict[str, SuiteDataset]
    cells: list[CellSpec] = Field(default_factory=list)
    matrix: MatrixSpec | None = None
    metrics: dict[str, MetricSpec]
    columns: list[str]
    paper: dict[str, dict[str, float]] = Field(default_factory=dict)
    paper_source: str = ""
    # Presentation only: the columns of the LaTeX table a paper shows (None: ``columns``; the
    # rest with ``--latex-columns all``), and whether its cells show ``mean ± spread``.
    latex_columns: list[str] | None = None
    latex_spread: bool = True
    # Independent trainings of every row that does not set its own ``seeds``.
    seeds: int = 1
    # Presentation only: the success rules a servo board shows a converged share for, beside
    # the scenario's own (``vsbench.leaderboard.success``).
    success_rules: list[str] = Field(default_factory=lambda: ["vsbench"])
    # Presentation only: scenario -> the edges of its difficulty bins (default: thirds).
    bins: dict[str, BinEdges] = Field(default_factory=dict)

    _seeds = field_validator("seeds", mode="before")(_seed_count)

    @field_validator("bins")
    @classmethod
    def _known_scenarios(cls, bins: dict[str, BinEdges]) -> dict[str, BinEdges]:
        from vsbench.offsets import PRESETS

        unknown = [name for name in bins if name not in PRESETS]
        if unknown:
            raise ValueError(f"unknown scenario {unknown[0]!r} (allowed: {', '.join(PRESETS)})")
        return bins

    @field_validator("success_rules")
    @classmethod
    def _known_rules(cls, rules: list[str]) -> list[str]:
        unknown = [rule for rule in rules if rule not in SUCCESS_RULES]
        if unknown:
            allowed = ", ".join(SUCCESS_RULES)
            raise ValueError(f"unknown success rule {unknown[0]!r} (allowed: {allowed})")
        return rules

    @model_validator(mode="after")
    def _consistent(self) -> SuiteSpec:
        unknown = [c for c in [self.primary_metric, *self.columns] if c not in self.metrics]
        if unknown:
            raise ValueError(f"metric {unknown[0]!r} is not defined under metrics:")
        outside = [c for c in self.latex_columns or [] if c not in self.columns]
        if outside:
            raise ValueError(f"latex_columns: {outside[0]!r} is not one of columns:")
        for field in ("columns", "latex_columns"):
            problem = group_problem(getattr(self, field) or [], self.metrics)
            if problem:
                raise ValueError(f"{field}: {problem}")
        for cell in self.all_cells():
            for role in ("train", "val", "test"):
                name = getattr(cell, role)
                if name is not None and name not in self.datasets:
                    allowed = ", ".join(self.datasets)
                    raise ValueError(
                        f"cell {cell.id!r} uses dataset {name!r} as {role}; defined: {allowed}"
                    )
        ids = [cell.id for cell in self.all_cells()]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"cell id {duplicates[0]!r} appears more than once")
        return self

    def all_cells(self) -> list[CellSpec]:
        """The listed cells followed by the matrix's, in a stable order."""
        cells = list(self.cells)
        if self.matrix is not None:
            m = self.matrix
            for encoder, loss in itertools.product(m.encoder, m.loss):
                cell_id = encoder if len(m.loss) == 1 else f"{encoder}_{loss}"
                cells.append(
                    CellSpec(
                        id=cell_id,
                        task=m.task,
                        encoder=encoder,
                        loss=loss,
                        train=m.train,
                        val=m.val,
                        test=m.test,
                    )
                )
        return cells

    def seed_runs(self, seeds: int | None = None) -> list[SeedRun]:
        """Every training the suite asks for: each row ``seeds`` times (the cell's own count,
        else ``seeds`` given here, as ``vsbench suite run --seeds``, else the suite's). Seed 0 of
        every row comes first, then seed 1 of every row, and so on, so that a one-seed board is
        complete first."""
        _seed_count(seeds)
        counts = {cell.id: cell.seeds or seeds or self.seeds for cell in self.all_cells()}
        runs = []
        for index in range(max(counts.values(), default=0)):
            for cell in self.all_cells():
                if index >= counts[cell.id]:
                    continue
                if index == 0:
                    runs.append(SeedRun(cell.id, 0, cell))
                    continue
                retrained = cell.model_copy(update={"training_seed": cell.fit_seed + index})
                runs.append(SeedRun(cell.id, index, retrained))
        return runs


def group_problem(columns: list[str], metrics: dict[str, MetricSpec]) -> str | None:
    """Why ``columns`` cannot be headed by their metrics' groups (the columns of a group must
    stand side by side), or None."""
    closed: set[str] = set()
    previous = ""
    for key in columns:
        group = metrics[key].group
        if group != previous:
            closed.add(previous)
            if group in closed and group:
                return f"the columns of group {group!r} are not side by side (at {key!r})"
        previous = group
    return None


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``override`` on top of ``base``; nested mappings merge, everything else replaces."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = value
    return merged


# Top-level keys that ``read_yaml`` consumes before validation.
INCLUDE_KEY = "include"
# A paper figure belongs to the suite file that states it: an including suite may change the
# encoder or the recipe of a row, so it restates the figures that still apply.
NOT_INHERITED = ("paper", "paper_source")


def resolve_include(including: Path, include: object) -> Path:
    """The file an ``include:`` entry of ``including`` names: a path relative to the including
    file (or absolute), else the name of a registered suite (``cnn_design`` or
    ``cnn_design.yaml``)."""
    if not isinstance(include, str) or not include.strip():
        raise UsageError(
            f"{including}: include {include!r}: expected a file name or a suite name "
            "(or a list of them)"
        )
    candidate = including.parent / include
    if candidate.is_file():
        return candidate
    tried = f"no file {candidate}"
    if Path(include).name != include:
        # A path that does not exist is a typo, not a suite name: do not guess another file.
        raise UsageError(f"{including}: include {include!r}: {tried}")
    name = include.removesuffix(".yaml").removesuffix(".yml")
    # Imported here: the runner imports this module.
    from vsbench.suites.runner import suite_files

    known = suite_files()
    if name in known:
        return known[name][0]
    hint = did_you_mean(name, sorted(known))
    raise UsageError(
        f"{including}: include {include!r}: {tried} and no registered suite {name!r}{hint} "
        "(list them with: vsbench suite list)"
    )


def read_yaml(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A spec file as a mapping, with its ``include:`` (one name or a list) resolved.

    Included files are merged in order, then this file on top; the ``paper`` figures and
    ``paper_source`` of an included file are not inherited (see ``NOT_INHERITED``)."""
    resolved = path.resolve()  # to recognise a cycle; messages show the path as given
    if resolved in seen:
        raise UsageError(
            f"{path.name}: include cycle: {' -> '.join(p.name for p in (*seen, resolved))}"
        )
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise UsageError(f"suite file not found: {path}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise UsageError(f"{path}:{where}: malformed YAML: {problem}") from None
    if not isinstance(data, dict):
        raise UsageError(f"{path}: a suite spec is a mapping, got {type(data).__name__}")
    includes = data.pop(INCLUDE_KEY, [])
    includes = [includes] if not isinstance(includes, list) else includes
    merged: dict[str, Any] = {}
    for include in includes:
        inherited = read_yaml(resolve_include(path, include), (*seen, resolved))
        for key in NOT_INHERITED:
            inherited.pop(key, None)
        merged = merge(merged, inherited)
    return merge(merged, data)


def _model_at(loc: tuple[int | str, ...]) -> type[BaseModel] | None:
    """The spec class that holds the field at ``loc`` (a pydantic error location), if any."""
    current: Any = SuiteSpec
    for part in loc[:-1]:
        if isinstance(current, type) and issubclass(current, BaseModel):
            field = current.model_fields.get(part) if isinstance(part, str) else None
            if field is None:
                return None
            current = field.annotation
        else:  # a list or a mapping of specs: step into its items
            args = typing.get_args(current)
            current = args[-1] if args else None
        # ``X | None`` stands for X.
        options = [a for a in typing.get_args(current) if a is not type(None)]
        if typing.get_origin(current) in (typing.Union, types.UnionType) and len(options) == 1:
            current = options[0]
    if isinstance(current, type) and issubclass(current, BaseModel):
        return current
    return None


def _unknown_field(path: Path, loc: tuple[int | str, ...]) -> str:
    """One line for a field no spec class allows, with the closest allowed name."""
    field = str(loc[-1])
    where = f" in {'.'.join(str(part) for part in loc[:-1])}" if len(loc) > 1 else ""
    model = _model_at(loc)
    allowed = list(model.model_fields) if model is not None else []
    if model is SuiteSpec:
        allowed.insert(0, INCLUDE_KEY)
    hint = did_you_mean(field, allowed)
    listing = f" (allowed: {', '.join(allowed)})" if allowed else ""
    return f"{path}: unknown field {field!r}{where}{hint}{listing}"


def describe_validation_error(path: Path, error: ValidationError) -> str:
    """The first problem of a validation error as one line: file, field path, value, rule.

    An unknown field comes first: a misspelt name is also a missing one, and the spelling is
    the problem to fix."""
    problems = sorted(error.errors(), key=lambda p: p["type"] != "extra_forbidden")
    first = problems[0]
    more = f" [+{len(problems) - 1} more]" if len(problems) > 1 else ""
    if first["type"] == "extra_forbidden":
        return _unknown_field(path, first["loc"]) + more
    field = ".".join(str(part) for part in first["loc"]) or "(top level)"
    value = first.get("input")
    shown = "" if isinstance(value, dict) else f" (got {value!r})"
    message = first["msg"].removeprefix("Value error, ")
    return f"{path}: field {field}: {message}{shown}{more}"


def load_spec(path: Path) -> SuiteSpec:
    """Read and validate a suite spec file."""
    data = read_yaml(path)
    try:
        return SuiteSpec.model_validate(data)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(path, exc)) from None
