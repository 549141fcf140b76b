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
    ours = rows[0]
    assert abs(ours["vs_paper"]) < 0.05
    assert ours["params"] == round(ours["paper_params"] * (1 + ours["vs_paper"]))
    table = run(["models", "list", "ours_*", "--params"], capsys)
    assert "ours_resnet18" in table and "10.50" in table and "%" in table
