"""The typed result of one suite cell, and atomic reading and writing of result files."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from vsbench.atomic import write_json_atomic
from vsbench.errors import UsageError

SCHEMA_VERSION = 1


class MetricValue(BaseModel):
    """A measured figure: its value, its spread (a standard deviation) and the sample count."""

    model_config = ConfigDict(extra="forbid")

    value: float | None
    spread: float | None = None
    n: int = 1


class CellResult(BaseModel):
    """Everything one cell produced, with what is needed to trace it back."""

    model_config = ConfigDict(extra="forbid")

    schema_version: int = SCHEMA_VERSION
    suite: str
    suite_version: int
    cell: str
    profile: str
    status: Literal["ok", "failed"]
    error: str | None = None
    metrics: dict[str, MetricValue] = Field(default_factory=dict)
    config: dict[str, Any] = Field(default_factory=dict)
    versions: dict[str, Any] = Field(default_factory=dict)
    git_commit: str | None = None
    seed: int = 0
    hardware: dict[str, Any] = Field(default_factory=dict)
    wall_time_s: float = 0.0
    provenance: dict[str, Any] = Field(default_factory=dict)
    cache_key: str = ""
    finished_at: str = ""


def write_result(path: Path, result: CellResult) -> None:
    write_json_atomic(path, result.model_dump(mode="json"))


def read_result(path: Path) -> CellResult:
    try:
        return CellResult.model_validate_json(path.read_text())
    except (ValidationError, ValueError) as exc:
        raise UsageError(
            f"{path}: not a vsbench cell result ({str(exc).splitlines()[0]})"
        ) from None


def load_results(folder: Path) -> list[CellResult]:
    """Every cell result in a folder (one ``<cell>.json`` each), sorted by cell id."""
    if not folder.is_dir():
        raise UsageError(f"no results folder {folder} (run the suite first: vsbench suite run ...)")
    files = [p for p in folder.glob("*.json") if p.name != "suite.json"]
    return sorted((read_result(p) for p in files), key=lambda r: r.cell)
