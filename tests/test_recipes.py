"""Recipes: every method's named training choices and run-time corrections."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from vsbench import plugins, recipes
from vsbench.api import Method, Policy, Recipe, hookimpl
from vsbench.errors import UsageError
from vsbench.methods import policy_options


def methods() -> list[type[Method]]:
    return [entry.obj for entry in plugins.registries()["method"].entries()]


@pytest.mark.parametrize("method", methods(), ids=lambda m: m.name)
def test_every_method_has_both_recipes_and_takes_what_they_set(method: type[Method]) -> None:
    assert {"vsbench", "paper"} <= set(method.recipes)
    for name in method.recipes:
        fit, options = recipes.resolve(method, name)
        assert set(fit) <= set(recipes.fit_settings(method))
        allowed = policy_options(method)
        assert allowed is None or set(options) <= set(allowed)


def test_settings_fit_passes_on_are_allowed_and_its_own_arguments_are_not() -> None:
    """cnn_switch hands its settings to train_switch_networks: that function's keyword-only
    arguments are settings; ``classifier``, which cnn_switch passes itself, is not."""
    cnn_switch = plugins.get("method", "cnn_switch").obj
    recipes.check_fit_settings(cnn_switch, {"classifier_epochs": 1, "ssd_epochs": 1, "lr": 0.1})
    with pytest.raises(UsageError, match="cnn_switch takes no fit setting 'classifier'"):
        recipes.check_fit_settings(cnn_switch, {"classifier": False})
    lsd_only = plugins.get("method", "lsd_only").obj
    with pytest.raises(UsageError, match="lsd_only takes no fit setting 'classifier_epochs'"):
        recipes.check_fit_settings(lsd_only, {"classifier_epochs": 1})


def test_the_learned_methods_paper_recipe_is_the_papers_text() -> None:
    for name in ("lsd_only", "comb", "vanilla_switch", "cnn_switch", "implicit_switch"):
        method = plugins.get("method", name).obj
        fit, options = recipes.resolve(method, "paper")
        assert fit["loss"] == "eq1" and fit["swap_fraction"] == fit["zero_fraction"] == 0
        assert options == {"calibrate_bias": False, "symmetric": False}
        assert fit.get("ssd_from_lsd", False) is False  # each regressor on its own data
        vsbench_fit, vsbench_options = recipes.resolve(method, "vsbench")
        assert vsbench_options == {"calibrate_bias": True, "symmetric": True}
        assert vsbench_fit["swap_fraction"] > 0 and vsbench_fit["loss"] == "mse"


def test_cell_settings_lie_over_the_recipe() -> None:
    method = plugins.get("method", "lsd_only").obj
    fit, options = recipes.resolve(
        method, "paper", {"epochs": 4, "swap_fraction": 0.4}, {"calibrate_bias": True}
    )
    assert fit == {"loss": "eq1", "swap_fraction": 0.4, "zero_fraction": 0.0, "epochs": 4}
    assert options == {"calibrate_bias": True, "symmetric": False}
    # No recipe named: vsbench.
    assert recipes.resolve(method, None) == recipes.resolve(method, "vsbench")


def test_unknown_recipe_and_unknown_setting_are_one_line_errors() -> None:
    method = plugins.get("method", "lsd_only").obj
    with pytest.raises(UsageError) as info:
        recipes.resolve(method, "papr")
    assert str(info.value) == (
        "method lsd_only: unknown recipe 'papr'; did you mean paper? (allowed: vsbench, paper)"
    )
    with pytest.raises(UsageError, match="takes no fit setting 'swap_fractoin'") as info:
        recipes.resolve(method, "paper", {"swap_fractoin": 0.4})
    assert "did you mean swap_fraction?" in str(info.value)
    assert "\n" not in str(info.value)
    with pytest.raises(UsageError, match="has no option 'calibrate'"):
        recipes.resolve(method, "paper", None, {"calibrate": True})
    # The oracle trains nothing: no training setting is taken.
    with pytest.raises(UsageError, match="oracle takes no fit setting 'epochs'"):
        recipes.resolve(plugins.get("method", "oracle").obj, "paper", {"epochs": 2})


class RecordingPolicy(Policy):
    def __init__(self, **options: Any) -> None:
        self.options = options


class RecordingMethod(Method):
    """A method that records what it was asked to train and run with."""

    name = "recording"
    datasets = ("lsd",)
    recipes = {
        "vsbench": Recipe("defaults", fit={"lr": 1e-3}, policy={"gain": 1.0}),
        "paper": Recipe("as published", fit={"lr": 1e-4}, policy={"gain": 0.5}),
    }
    fitted: dict[str, Any] = {}

    def fit(self, data, out, *, profile, encoder="", seed=0, **settings):  # noqa: ANN001, ANN003, ANN201
        RecordingMethod.fitted = settings
        return self.write_artifact(Path(out), {})

    def policy(self, artifact, *, gain: float = 1.0) -> RecordingPolicy:  # noqa: ANN001
        return RecordingPolicy(gain=gain)


class RecordingPlugin:
    @hookimpl
    def register_methods(self, register: Any) -> None:
        register("recording", RecordingMethod)


def test_a_servo_cell_names_its_recipe(add_plugin: Any) -> None:
    from vsbench.suites.servo_task import check_servo
    from vsbench.suites.spec import CellSpec

    add_plugin(RecordingPlugin(), "recording")
    cell = CellSpec(id="a", task="servo", recipe="paper", params={"method": "recording"})
    assert check_servo(cell) == []
    wrong = cell.model_copy(update={"recipe": "vsbenh"})
    [problem] = check_servo(wrong)
    assert "vsbenh" in problem and "vsbench, paper" in problem
    typo = cell.model_copy(update={"params": {"method": "recording", "fit": {"lrr": 1}}})
    [problem] = check_servo(typo)
    assert "takes no fit setting 'lrr'" in problem and "did you mean lr?" in problem


def test_servo_command_refuses_an_unknown_recipe_with_exit_code_2() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "vsbench.cli", "servo", "--method", "oracle", "--recipe", "nope"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    [line] = done.stderr.strip().splitlines()
    assert "nope" in line and "vsbench, paper" in line
