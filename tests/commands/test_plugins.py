"""``vsbench plugins show``: a method's datasets, fit settings and policy options."""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from vsbench import hookimpl
from vsbench.api import Method
from vsbench.cli import main


def show(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(["plugins", "show", *argv]) == 0
    return capsys.readouterr().out


def by_name(params: list[dict[str, str]]) -> dict[str, tuple[str, str]]:
    return {p["name"]: (p["type"], p["default"]) for p in params}


def test_vanilla_switch_lists_its_policy_options_with_types_and_defaults(capsys) -> None:
    info = json.loads(show(capsys, "method", "vanilla_switch", "--json"))
    assert info["datasets"] == ["lsd", "ssd"]
    assert by_name(info["policy_options"]) == {
        "threshold": ("float | None", "None"),
        "latch": ("bool", "True"),
        "calibrate_bias": ("bool", "True"),
        "symmetric": ("bool", "True"),
        "precision": ("str", "'auto'"),
        "fast": ("bool", "True"),
    }
    assert by_name(info["fit_settings"]) == {
        "ssd_from_lsd": ("bool", "True"),
        "ssd_epochs": ("int | None", "None"),
    }


def test_cnn_switch_lists_its_fit_settings_but_not_what_the_runner_passes(capsys) -> None:
    info = json.loads(show(capsys, "method", "cnn_switch", "--json"))
    assert by_name(info["fit_settings"]) == {
        "classifier_weight": ("float", "1.0"),
        "classifier_epochs": ("int | None", "None"),
        "classifier_pairs": ("int | None", "None"),
        "ssd_from_lsd": ("bool", "True"),
        "ssd_epochs": ("int | None", "None"),
    }
    # Other params.fit keys go to the training schedule.
    assert {"epochs", "lr", "batch_size"} <= set(info["training_settings"])
    assert "classifier alone" in info["fit_doc"]
    assert "threshold" not in by_name(info["policy_options"])
    assert by_name(info["policy_options"])["latch"] == ("bool", "False")


def test_text_shows_datasets_fit_settings_and_policy_options(capsys) -> None:
    text = show(capsys, "method", "vanilla_switch")
    lines = text.splitlines()
    assert lines[0] == "method vanilla_switch  (plugin methods)"
    fit = lines.index("fit settings (a servo cell's params.fit):")
    assert lines[fit - 1].startswith("datasets: lsd, ssd (the training sets fit needs")
    policy = lines.index("policy options (a servo cell's params.options):")
    assert fit < policy
    assert "  ssd_epochs: int | None = None" in lines[fit:policy]
    assert any(line.startswith("  any training setting: swap_fraction,") for line in lines)
    recipes = lines.index("recipes (a servo cell's recipe:, vsbench servo --recipe):")
    assert lines[policy + 1 : recipes] == [
        "  threshold: float | None = None",
        "  latch: bool = True",
        "  calibrate_bias: bool = True",
        "  symmetric: bool = True",
        "  precision: str = 'auto'",
        "  fast: bool = True",
    ]
    # Each recipe with what it sets; the paper's trains each regressor on its own data.
    paper = next(i for i, line in enumerate(lines) if line.startswith("  paper: "))
    assert paper > recipes
    assert (
        lines[paper + 1]
        == "    fit: loss=eq1, swap_fraction=0.0, zero_fraction=0.0, ssd_from_lsd=False"
    )
    assert lines[paper + 2] == "    policy: calibrate_bias=False, symmetric=False"


def test_oracle_trains_nothing_and_lists_its_noise_options(capsys) -> None:
    info = json.loads(show(capsys, "method", "oracle", "--json"))
    assert info["datasets"] == [] and info["fit_settings"] == []
    assert info["training_settings"] == []
    assert [o["name"] for o in info["policy_options"]] == ["noise_t", "noise_r", "seed"]
    text = show(capsys, "method", "oracle")
    assert "datasets: none (it trains nothing)" in text
    assert "  noise_t: float = 0.0" in text


class Tuned(Method):
    """A method for tests."""

    name = "tuned"
    datasets = ("lsd",)

    def fit(self, data, out, *, profile, encoder="x", seed=0, rounds=3) -> Path:  # type: ignore[override]
        return Path(out)

    def policy(self, artifact, *, gain: float = 0.5, mode="fast") -> Any:  # type: ignore[override]
        """``gain``: how hard to steer."""


def test_a_plugin_method_without_annotations_or_catch_alls(add_plugin, capsys) -> None:
    @hookimpl
    def register_methods(register):
        register("tuned", Tuned)

    add_plugin(types.SimpleNamespace(register_methods=register_methods), "tuning")
    info = json.loads(show(capsys, "method", "tuned", "--json"))
    assert by_name(info["fit_settings"]) == {"rounds": ("int", "3")}
    assert info["fit_settings_more"] is None and info["training_settings"] == []
    assert by_name(info["policy_options"]) == {"gain": ("float", "0.5"), "mode": ("str", "'fast'")}
    assert info["policy_doc"] == "``gain``: how hard to steer."
    assert info["fit_doc"] == ""  # Method.fit's docstring is not this method's


def test_show_imports_nothing_heavy() -> None:
    code = (
        "import sys; from vsbench.cli import main; "
        "assert main(['plugins', 'show', 'method', 'cnn_switch', '--json']) == 0; "
        "print(sorted(m for m in ('torch', 'numpy', 'lightning') if m in sys.modules), "
        "file=sys.stderr)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stderr.strip() == "[]"
    assert json.loads(done.stdout)["name"] == "cnn_switch"
