import types
from pathlib import Path

import pytest

from vsbench import hookimpl
from vsbench.errors import UsageError
from vsbench.suites.spec import load_spec, merge

SUITES = Path(__file__).parents[2] / "suites"

MINIMAL = """
name: tiny
primary_metric: rl
datasets:
  train: {preset: lsd}
  val: {preset: lsd, role: val, seed: 1}
  test: {preset: lsd, role: test, seed: 2}
cells:
  - {id: constant, task: constant}
matrix:
  encoder: [ours_resnet18, single_vgg16]
metrics:
  rl: {label: RL}
columns: [rl]
"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_builtin_suites_validate():
    for path in SUITES.glob("*.yaml"):
        spec = load_spec(path)
        assert spec.name == path.stem
        assert spec.all_cells()


def test_cnn_design_has_all_nine_designs_on_one_schedule_and_the_constant_baseline():
    from itertools import product

    spec = load_spec(SUITES / "cnn_design.yaml")
    cells = spec.all_cells()
    assert cells[0].id == "constant"
    designs = {f"{f}_{b}" for f, b in product(("single", "siamese", "ours"), BACKBONES)}
    assert {c.encoder for c in cells[1:]} == designs
    # The paper has no figure for single_googlenet; every other row has one.
    assert set(spec.paper) == {c.id for c in cells[1:]} - {"single_googlenet"}
    # Every row trains on the same pairs with the profile's schedule: nothing per row.
    assert all(c.params == {} and c.profile_params == {} for c in cells)
    eq2 = next(c for c in cells if c.id == "ours_resnet18_eq2")
    assert (eq2.encoder, eq2.loss) == ("ours_resnet18", "auto")


BACKBONES = ("vgg16", "googlenet", "resnet18")


def test_matrix_expands_after_listed_cells(tmp_path):
    spec = load_spec(write(tmp_path, "tiny.yaml", MINIMAL))
    assert [c.id for c in spec.all_cells()] == ["constant", "ours_resnet18", "single_vgg16"]
    assert spec.all_cells()[1].encoder == "ours_resnet18"


def test_include_inherits_and_overrides(tmp_path):
    write(tmp_path, "base.yaml", MINIMAL)
    child = write(
        tmp_path,
        "child.yaml",
        "include: base.yaml\nname: child\nmatrix:\n  encoder: [ours_googlenet]\n"
        "datasets:\n  test: {seed: 9}\n",
    )
    spec = load_spec(child)
    assert spec.name == "child"
    assert [c.id for c in spec.all_cells()] == ["constant", "ours_googlenet"]
    assert spec.datasets["test"].seed == 9
    assert spec.datasets["test"].role == "test"  # nested mappings merge


def test_smoke_includes_cnn_design():
    smoke = load_spec(SUITES / "smoke.yaml")
    assert [c.id for c in smoke.all_cells()] == ["constant", "ours_resnet18"]
    assert smoke.metrics == load_spec(SUITES / "cnn_design.yaml").metrics


def test_merge_replaces_lists_and_merges_mappings():
    assert merge({"a": {"x": 1, "y": 2}, "b": [1]}, {"a": {"y": 3}, "b": [2]}) == {
        "a": {"x": 1, "y": 3},
        "b": [2],
    }


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("columns: [rl]", "columns: [rl, psnr]"), "metric 'psnr' is not defined"),
        (("{label: RL}", "{label: RL, direction: sideways}"), "field metrics.rl.direction"),
        (("name: tiny\n", ""), "field name: Field required"),
        (
            ("{id: constant, task: constant}", "{id: constant, tsk: constant}"),
            "unknown field 'tsk' in cells.0; did you mean task?",
        ),
        (("{preset: lsd}", "{preset: lsd}\n  extra: {role: nope}"), "datasets.extra.role"),
        (("task: constant}", "task: constant, train: nowhere}"), "dataset 'nowhere' as train"),
        (("{id: constant,", "{id: Constant,"), "cells.0.id"),
        (("{id: constant,", "{id: single_vgg16,"), "cell id 'single_vgg16' appears more than once"),
    ],
)
def test_wrong_field_is_one_line_naming_file_field_and_value(tmp_path, change, expected):
    path = write(tmp_path, "tiny.yaml", MINIMAL.replace(*change))
    with pytest.raises(UsageError) as error:
        load_spec(path)
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    assert expected in message


def test_wrong_value_is_quoted(tmp_path):
    path = write(tmp_path, "tiny.yaml", MINIMAL.replace("{label: RL}", "{label: RL, scale: big}"))
    with pytest.raises(UsageError, match=r"metrics\.rl\.scale: .* \(got 'big'\)"):
        load_spec(path)


def test_malformed_yaml_names_line(tmp_path):
    path = write(tmp_path, "bad.yaml", "name: x\ncells: [\n")
    with pytest.raises(UsageError, match=r"bad.yaml: line \d+, column \d+: malformed YAML"):
        load_spec(path)


def test_a_spec_that_is_not_a_mapping_is_one_line(tmp_path):
    path = write(tmp_path, "list.yaml", "- name: x\n")
    with pytest.raises(UsageError, match=r"list.yaml: a suite spec is a mapping, got list$"):
        load_spec(path)


def test_malformed_yaml_in_an_included_file_names_that_file(tmp_path):
    write(tmp_path, "base.yaml", "name: x\ncells: [\n")
    path = write(tmp_path, "child.yaml", "include: base.yaml\nname: child\n")
    with pytest.raises(UsageError, match=r"base.yaml: line \d+, column \d+: malformed YAML"):
        load_spec(path)


def test_include_cycle_is_reported(tmp_path):
    write(tmp_path, "a.yaml", "include: b.yaml\n")
    write(tmp_path, "b.yaml", "include: a.yaml\n")
    with pytest.raises(UsageError, match=r"include cycle: a.yaml -> b.yaml -> a.yaml"):
        load_spec(tmp_path / "a.yaml")


def test_missing_file(tmp_path):
    with pytest.raises(UsageError, match=r"suite file not found"):
        load_spec(tmp_path / "absent.yaml")


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            ("cells:", "cellz:"),
            "unknown field 'cellz'; did you mean cells? (allowed: include, name, description,",
        ),
        (
            ("{id: constant, task: constant}", "{id: constant, task: constant, encodr: x}"),
            "unknown field 'encodr' in cells.0; did you mean encoder? (allowed: id, task,",
        ),
        (
            ("matrix:\n  encoder:", "matrix:\n  encodr:"),
            "unknown field 'encodr' in matrix; did you mean encoder? (allowed: encoder, loss,",
        ),
        (
            ("{label: RL}", "{label: RL, fromat: .2f}"),
            "unknown field 'fromat' in metrics.rl; did you mean format? (allowed: label,",
        ),
        (
            ("{preset: lsd}", "{preset: lsd, sede: 3}"),
            "unknown field 'sede' in datasets.train; did you mean seed? (allowed: scene,",
        ),
    ],
)
def test_unknown_field_comes_first_with_did_you_mean(tmp_path, change, expected):
    # The misspelt top-level field also drops primary_metric: the spelling is what to report.
    text = MINIMAL.replace(*change)
    if "cellz" in text:
        text = text.replace("primary_metric: rl\n", "")
    path = write(tmp_path, "tiny.yaml", text)
    with pytest.raises(UsageError) as error:
        load_spec(path)
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {expected}")


def test_unknown_field_without_a_close_name_lists_the_allowed_ones(tmp_path):
    path = write(tmp_path, "tiny.yaml", MINIMAL.replace("{label: RL}", "{label: RL, zzz: 1}"))
    with pytest.raises(UsageError) as error:
        load_spec(path)
    assert str(error.value) == (
        f"{path}: unknown field 'zzz' in metrics.rl "
        "(allowed: label, direction, format, scale, unit, group, short)"
    )


def test_include_by_registered_suite_name(tmp_path):
    cnn_design = load_spec(SUITES / "cnn_design.yaml")
    for include in ("cnn_design", "cnn_design.yaml"):
        path = write(tmp_path, "mine.yaml", f"include: {include}\nname: mine\n")
        spec = load_spec(path)
        assert spec.name == "mine"
        assert spec.metrics == cnn_design.metrics
        assert spec.all_cells() == cnn_design.all_cells()


def test_include_resolves_a_suite_registered_by_a_plugin(add_plugin, tmp_path):
    folder = tmp_path / "registered"
    folder.mkdir()
    write(folder, "their_base.yaml", MINIMAL.replace("name: tiny", "name: their_base"))

    @hookimpl
    def register_suite_paths(register):
        register(folder)

    add_plugin(types.SimpleNamespace(register_suite_paths=register_suite_paths), "suites")
    spec = load_spec(write(tmp_path, "mine.yaml", "include: their_base\nname: mine\n"))
    assert [c.id for c in spec.all_cells()] == ["constant", "ours_resnet18", "single_vgg16"]


def test_include_relative_to_the_including_file_comes_before_a_suite_name(tmp_path):
    write(tmp_path, "cnn_design.yaml", MINIMAL.replace("name: tiny", "name: local"))
    (tmp_path / "nested").mkdir()
    path = write(tmp_path / "nested", "child.yaml", "include: ../cnn_design.yaml\nname: child\n")
    assert [c.id for c in load_spec(path).all_cells()][-1] == "single_vgg16"
    path = write(tmp_path, "child.yaml", "include: cnn_design.yaml\nname: child\n")
    assert [c.id for c in load_spec(path).all_cells()][-1] == "single_vgg16"


def test_include_of_nothing_names_the_file_the_include_and_what_was_tried(tmp_path):
    path = write(tmp_path, "mine.yaml", "include: cnn_desing\nname: mine\n")
    with pytest.raises(UsageError) as error:
        load_spec(path)
    assert str(error.value) == (
        f"{path}: include 'cnn_desing': no file {tmp_path / 'cnn_desing'} and no registered "
        "suite 'cnn_desing'; did you mean cnn_design? (list them with: vsbench suite list)"
    )


def test_include_of_a_missing_path_is_not_taken_for_a_suite_name(tmp_path):
    path = write(tmp_path, "mine.yaml", "include: elsewhere/cnn_design.yaml\nname: mine\n")
    with pytest.raises(UsageError) as error:
        load_spec(path)
    message = str(error.value)
    assert message == (
        f"{path}: include 'elsewhere/cnn_design.yaml': "
        f"no file {tmp_path / 'elsewhere' / 'cnn_design.yaml'}"
    )


@pytest.mark.parametrize("include", ["{base: 1}", "[base.yaml, 3]", "''"])
def test_include_that_is_not_a_name_is_one_line(tmp_path, include):
    write(tmp_path, "base.yaml", MINIMAL)
    path = write(tmp_path, "mine.yaml", f"include: {include}\nname: mine\n")
    with pytest.raises(UsageError) as error:
        load_spec(path)
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: include ")
    assert "expected a file name or a suite name" in message


def test_paper_figures_are_not_inherited(tmp_path):
    base = MINIMAL + "paper:\n  ours_resnet18: {rl: 0.5}\npaper_source: the base's table\n"
    write(tmp_path, "base.yaml", base)
    assert load_spec(tmp_path / "base.yaml").paper == {"ours_resnet18": {"rl": 0.5}}
    child = load_spec(write(tmp_path, "child.yaml", "include: base.yaml\nname: child\n"))
    assert (child.paper, child.paper_source) == ({}, "")
    restated = load_spec(
        write(
            tmp_path,
            "restated.yaml",
            "include: child.yaml\nname: restated\npaper:\n  single_vgg16: {rl: 0.25}\n",
        )
    )
    assert restated.paper == {"single_vgg16": {"rl": 0.25}}
    assert restated.paper_source == ""


def test_a_suite_outside_the_repo_includes_cnn_design_without_its_figures(tmp_path):
    path = write(
        tmp_path,
        "my_suite.yaml",
        "include: cnn_design\nname: my_suite\ncells:\n  - {id: constant, task: constant}\n"
        "  - {id: ours_resnet18, encoder: ours_resnet18}\n",
    )
    spec = load_spec(path)
    assert [c.id for c in spec.all_cells()] == ["constant", "ours_resnet18"]
    assert spec.paper == {} and spec.paper_source == ""
    assert spec.primary_metric == "rl"
