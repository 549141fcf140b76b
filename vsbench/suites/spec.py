"""Suite specs: YAML files validated with pydantic, with `include:` inheritance."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vsbench.errors import UsageError


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SuiteDataset(Strict):
    """One dataset a suite needs. Its size comes from the profile's count for its role."""

    scene: str = "tabletop"
    preset: str = "lsd"
    role: Literal["train", "val", "test"] = "train"
    seed: int = 0
    randomization: dict[str, Any] = Field(default_factory=dict)


class CellSpec(Strict):
    """One row of the leaderboard: what to train and evaluate, and on which data."""

    id: str
    task: str = "regression"
    encoder: str | None = None
    loss: str = "mse"
    train: str = "train"
    val: str | None = "val"
    test: str | None = "test"  # servo cells score in closed loop and need none
    seed: int = 0
    params: dict[str, Any] = Field(default_factory=dict)
    # Per profile, params laid over ``params``: a cost the profile cannot afford for this cell.
    profile_params: dict[str, dict[str, Any]] = Field(default_factory=dict)

    def params_for(self, profile: str) -> dict[str, Any]:
        """The cell's params under ``profile``."""
        return {**self.params, **self.profile_params.get(profile, {})}

    @field_validator("id")
    @classmethod
    def _snake_case(cls, value: str) -> str:
        if not value.replace("_", "").isalnum() or value.lower() != value:
            raise ValueError("cell ids are lowercase letters, digits and underscores")
        return value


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

    @model_validator(mode="after")
    def _consistent(self) -> SuiteSpec:
        unknown = [c for c in [self.primary_metric, *self.columns] if c not in self.metrics]
        if unknown:
            raise ValueError(f"metric {unknown[0]!r} is not defined under metrics:")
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


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``override`` on top of ``base``; nested mappings merge, everything else replaces."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def read_yaml(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A spec file as a mapping, with its ``include:`` (a path or a list) resolved."""
    path = path.resolve()
    if path in seen:
        raise UsageError(
            f"{path.name}: include cycle: {' -> '.join(p.name for p in (*seen, path))}"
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
    includes = data.pop("include", [])
    includes = [includes] if isinstance(includes, str) else includes
    merged: dict[str, Any] = {}
    for include in includes:
        merged = merge(merged, read_yaml(path.parent / include, (*seen, path)))
    return merge(merged, data)


def describe_validation_error(path: Path, error: ValidationError) -> str:
    """The first problem of a validation error as one line: file, field path, value, rule."""
    problems = error.errors()
    first = problems[0]
    field = ".".join(str(part) for part in first["loc"]) or "(top level)"
    value = first.get("input")
    shown = "" if isinstance(value, dict) else f" (got {value!r})"
    more = f" [+{len(problems) - 1} more]" if len(problems) > 1 else ""
    message = first["msg"].removeprefix("Value error, ")
    return f"{path}: field {field}: {message}{shown}{more}"


def load_spec(path: Path) -> SuiteSpec:
    """Read and validate a suite spec file."""
    data = read_yaml(path)
    try:
        return SuiteSpec.model_validate(data)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(path, exc)) from None
