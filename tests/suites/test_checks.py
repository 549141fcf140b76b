"""A suite is checked whole before anything renders or trains: misspelt training settings and
the ImageNet weights a profile cannot do without."""

from __future__ import annotations

from pathlib import Path

import pytest

from vsbench.errors import UsageError
from vsbench.profiles import get_profile
from vsbench.suites.runner import check, run_suite
from vsbench.suites.spec import load_spec

SUITES = Path(__file__).parents[2] / "suites"


def write_suite(folder: Path, cells: str) -> Path:
    path = folder / "checked.yaml"
    path.write_text(
        f"include: {SUITES / 'smoke.yaml'}\nname: checked\nmatrix: null\ncells:\n{cells}"
    )
    return path


@pytest.fixture
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("VSBENCH_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def test_a_misspelt_regression_setting_stops_the_run_before_any_data(home, tmp_path) -> None:
    suite = write_suite(tmp_path, "  - {id: tiny, encoder: ours_resnet18, params: {epoch: 2}}\n")
    with pytest.raises(UsageError) as raised:
        run_suite(str(suite), "smoke", estimate=False)
    message = str(raised.value)
    assert message.startswith("cell tiny: unknown regression param 'epoch'; did you mean epochs?")
    assert "\n" not in message
    assert not (home / "datasets").exists()  # nothing rendered


def test_a_setting_of_another_profile_is_checked_too(tmp_path) -> None:
    suite = write_suite(
        tmp_path,
        "  - {id: tiny, encoder: ours_resnet18, profile_params: {paper: {batch_sise: 8}}}\n",
    )
    problems = check(load_spec(suite), get_profile("smoke"))
    assert [p.split(";")[0] for p in problems] == [
        "cell tiny: unknown regression param 'batch_sise'"
    ]


def test_known_settings_pass(tmp_path) -> None:
    suite = write_suite(
        tmp_path,
        "  - {id: tiny, encoder: ours_resnet18, params: {epochs: 1, train_pairs: 8, "
        "swap_fraction: 0.4}}\n",
    )
    assert check(load_spec(suite), get_profile("smoke")) == []


@pytest.fixture
def no_weights(monkeypatch: pytest.MonkeyPatch) -> None:
    """No backbone has ImageNet weights on this machine."""
    from vsbench import plugins

    for entry in plugins.registries()["backbone"]:
        monkeypatch.setattr(entry.obj, "find_local_weights", classmethod(lambda cls: None))


def test_the_paper_profile_without_weights_says_so_before_it_renders(
    home, no_weights, tmp_path
) -> None:
    suite = write_suite(
        tmp_path,
        "  - {id: constant, task: constant}\n"
        "  - {id: resnet, encoder: ours_resnet18}\n"
        "  - {id: vgg, encoder: single_vgg16}\n"
        "  - {id: switch, task: servo, val: null, test: null, params: {method: lsd_only}}\n",
    )
    with pytest.raises(UsageError) as raised:
        run_suite(str(suite), "paper", estimate=False)
    message = str(raised.value)
    assert "\n" not in message
    assert (
        "no local weights for backbone resnet18 (cells resnet, switch), vgg16 (cells vgg)"
        in message
    )
    assert message.endswith("fetch them first with: vsbench weights fetch resnet18 vgg16")
    assert not (home / "datasets").exists()


def test_weights_are_not_asked_for_where_the_profile_or_the_cell_does_without(
    no_weights, tmp_path
) -> None:
    suite = write_suite(
        tmp_path,
        "  - {id: resnet, encoder: ours_resnet18, params: {pretrained: false}}\n"
        "  - {id: oracle, task: servo, val: null, test: null, params: {method: oracle}}\n",
    )
    assert check(load_spec(suite), get_profile("paper")) == []
    assert (
        check(
            load_spec(write_suite(tmp_path, "  - {id: r, encoder: ours_resnet18}\n")),
            get_profile("quick"),
        )
        == []
    )  # quick allows random init


MISSING = (
    "  - {id: constant, task: constant}\n"
    "  - {id: blend, task: servo, val: null, test: null, params: {method: mnv3_blend}}\n"
)


def stored_result(home: Path, cell: str, plugins: dict[str, str]) -> None:
    """A result of ``cell`` as a run with those plugins installed left it."""
    from vsbench.suites.results import CellResult, write_result

    folder = home / "results" / "checked" / "smoke"
    folder.mkdir(parents=True)
    result = CellResult(
        suite="checked",
        suite_version=1,
        cell=cell,
        profile="smoke",
        status="ok",
        versions={"vsbench": "0.1.0", "plugins": {"builtin": "vsbench 0.1.0", **plugins}},
    )
    write_result(folder / f"{cell}.json", result)


def test_a_cell_of_a_missing_plugin_names_it_and_stops_before_anything(home, tmp_path) -> None:
    suite = write_suite(tmp_path, MISSING)
    stored_result(home, "blend", {"mnv3": "vsbench-mnv3 0.1.0"})
    with pytest.raises(UsageError) as raised:
        run_suite(str(suite), "smoke", estimate=False)
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith("cell blend: unknown method 'mnv3_blend'")
    assert "computed with plugin mnv3 (vsbench-mnv3 0.1.0), not installed here" in message
    assert "pip install vsbench-mnv3" in message and "--skip-missing" in message
    assert not (home / "datasets").exists()


def test_skip_missing_runs_the_other_cells_and_reports_the_skipped_ones(home, tmp_path) -> None:
    suite = write_suite(tmp_path, MISSING)
    outcome = run_suite(str(suite), "smoke", estimate=False, skip_missing=True)
    assert [r.cell for r in outcome.results] == ["constant"]
    assert outcome.results[0].status == "ok"
    assert list(outcome.skipped) == ["blend"]
    assert "unknown method 'mnv3_blend'" in outcome.skipped["blend"]
    assert "install the plugin that provides it" in outcome.skipped["blend"]  # no stored result
