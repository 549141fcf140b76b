"""Suite tests: a servo cell of a builtin suite prepared to run on its own."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

SUITES = Path(__file__).parents[2] / "suites"


@pytest.fixture
def prepare_servo_cell(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> Callable[[str, str], Any]:
    """``prepare_servo_cell(suite, cell_id)``: that cell under the smoke profile, its training
    set generated, its folder ``tmp_path``, with a private VSBENCH_HOME."""
    from vsbench.profiles import get_profile
    from vsbench.suites import datasets
    from vsbench.suites.keys import cell_config
    from vsbench.suites.runner import PreparedCell
    from vsbench.suites.spec import load_spec

    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "home"))

    def prepare(suite: str, cell_id: str) -> PreparedCell:
        spec = load_spec(SUITES / f"{suite}.yaml")
        profile = get_profile("smoke")
        cell = next(c for c in spec.all_cells() if c.id == cell_id)
        train = datasets.ensure(spec.datasets[cell.train], profile).path
        config = cell_config(spec, profile, cell)
        return PreparedCell(suite, 1, profile, cell, "key", tmp_path, {"train": train}, config)

    return prepare
