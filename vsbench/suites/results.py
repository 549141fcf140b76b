"""The typed result of one suite cell, and atomic reading and writing of result files."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    ValidationError,
    model_serializer,
    model_validator,
)

from vsbench.atomic import write_json_atomic
from vsbench.errors import UsageError

SCHEMA_VERSION = 1


class MetricValue(BaseModel):
    """A measured figure: its value, its spread (a standard deviation), the sample count and,
    where one was computed, a confidence interval ``[ci_low, ci_high]`` of the value (95 %,
    percentile bootstrap: ``vsbench.metrics.bootstrap_mean_ci``).

    An interval is written to JSON only where there is one, so a value without it reads and
    writes exactly as before the interval existed."""

    model_config = ConfigDict(extra="forbid")

    value: float | None
    spread: float | None = None
    n: int = 1
    ci_low: float | None = None
    ci_high: float | None = None

    @model_validator(mode="after")
    def _interval_is_whole(self) -> MetricValue:
        if (self.ci_low is None) != (self.ci_high is None):
            raise ValueError("a confidence interval needs both ci_low and ci_high")
        if self.ci_low is not None and self.ci_low > self.ci_high:
            raise ValueError(f"ci_low {self.ci_low} is above ci_high {self.ci_high}")
        return self

    @model_serializer(mode="wrap")
    def _without_absent_interval(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        data = handler(self)
        if self.ci_low is None and self.ci_high is None:
            data.pop("ci_low", None)
            data.pop("ci_high", None)
        return data

    @property
    def interval(self) -> tuple[float, float] | None:
        """``(ci_low, ci_high)``, or None where no interval was computed."""
        if self.ci_low is None or self.ci_high is None:
            return None
        return self.ci_low, self.ci_high


class CellResult(BaseModel):
    """Everything one cell produced, with what is needed to trace it back."""

    model_config = ConfigDict(extra="forbid")

    schema_version: int = SCHEMA_VERSION
    suite: str
    suite_version: int
    cell: str
    # Which training of the row (``vsbench.suites.spec.SeedRun``): 0, the one a one-seed run
    # computes, in every result from before seeds existed.
    seed_index: int = 0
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
    # What the key holds but the data's bytes (vsbench.suites.keys), and the shared networks
    # the cell used: ``vsbench cache`` tells from them whether the current code reaches it.
    identity: dict[str, Any] = Field(default_factory=dict)
    networks: list[str] = Field(default_factory=list)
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
    """Every cell result in a folder (``<cell>.json``, and ``<cell>.seed<k>.json`` for a row's
    other trainings), sorted by cell id, then seed."""
    if not folder.is_dir():
        raise UsageError(f"no results folder {folder} (run the suite first: vsbench suite run ...)")
    files = [p for p in folder.glob("*.json") if p.name != "suite.json"]
    return sorted((read_result(p) for p in files), key=lambda r: (r.cell, r.seed_index))
