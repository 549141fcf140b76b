"""``vsbench models list``."""

from __future__ import annotations

import argparse
import json

import pytest

from vsbench.cli import Parser
from vsbench.commands.models import add_commands


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    parser = Parser(prog="vsbench")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args: argparse.Namespace = parser.parse_args(argv)
    assert args.handler(args) == 0
    return capsys.readouterr().out


def test_list_names_every_encoder_with_the_papers_count(capsys: pytest.CaptureFixture[str]) -> None:
    rows = json.loads(run(["models", "list", "--json"], capsys))
    by_name = {row["encoder"]: row for row in rows}
    assert len(by_name) == 9
    assert by_name["ours_resnet18"]["paper_params"] == 10_500_000
    assert by_name["single_googlenet"]["paper_params"] is None
    assert "params" not in by_name["ours_resnet18"]


def test_list_params_counts_and_compares(capsys: pytest.CaptureFixture[str]) -> None:
    rows = json.loads(run(["models", "list", "*_resnet18", "--params", "--json"], capsys))
    assert [row["encoder"] for row in rows] == [
        "ours_resnet18",
        "siamese_resnet18",
        "single_resnet18",
    ]
    # The real count of ours_resnet18 (pose head included) is within 5 % of the paper's 10.5 M.
    assert 9_975_000 < rows[0]["params"] < 11_025_000


def test_vs_paper_is_the_relative_difference_to_the_papers_count(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from vsbench.models import factory

    # Known counts against the paper's 10.5 M, 14.4 M and 10.4 M: +20 %, −50 %, 0 %;
    # single_googlenet has no paper figure.
    counts = {
        "ours_resnet18": 12_600_000,
        "siamese_resnet18": 7_200_000,
        "single_resnet18": 10_400_000,
        "single_googlenet": 1_234_567,
    }
    monkeypatch.setattr(factory, "parameter_count", lambda name: counts[name])
    rows = json.loads(
        run(["models", "list", "*_resnet18", "--params", "--json"], capsys)
    ) + json.loads(run(["models", "list", "single_googlenet", "--params", "--json"], capsys))
    by_name = {row["encoder"]: row for row in rows}
    assert by_name["ours_resnet18"]["params"] == 12_600_000
    assert by_name["ours_resnet18"]["vs_paper"] == pytest.approx(0.2, abs=1e-12)
    assert by_name["siamese_resnet18"]["vs_paper"] == pytest.approx(-0.5, abs=1e-12)
    assert by_name["single_resnet18"]["vs_paper"] == pytest.approx(0.0, abs=1e-12)
    assert by_name["single_googlenet"]["vs_paper"] is None
    # The table: counts and paper figures in millions, the difference in percent.
    table = run(["models", "list", "*_resnet18", "--params"], capsys)
    lines = {line.split()[0]: line.split() for line in table.splitlines() if "_resnet18" in line}
    assert lines["ours_resnet18"][-4:] == ["12.60", "10.50", "+20.0", "%"]
    assert lines["siamese_resnet18"][-4:] == ["7.20", "14.40", "-50.0", "%"]
    assert lines["single_resnet18"][-4:] == ["10.40", "10.40", "+0.0", "%"]
    table = run(["models", "list", "single_googlenet", "--params"], capsys)
    row = next(line.split() for line in table.splitlines() if "single_googlenet" in line)
    assert row[-3:] == ["1.23", "—", "—"]
