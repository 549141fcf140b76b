from pathlib import Path

import pytest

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


def test_cnn_design_has_the_papers_nine_rows_and_the_constant_baseline():
    spec = load_spec(SUITES / "cnn_design.yaml")
    ids = [cell.id for cell in spec.all_cells()]
    assert ids[0] == "constant"
    assert sorted(ids[1:]) == sorted(spec.paper)
    assert len(spec.paper) == 9
    eq2 = next(c for c in spec.all_cells() if c.id == "ours_resnet18_eq2")
    assert (eq2.encoder, eq2.loss) == ("ours_resnet18", "auto")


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
        (("{id: constant, task: constant}", "{id: constant, tsk: constant}"), "cells.0.tsk"),
        (("{preset: lsd}", "{preset: lsd}\n  extra: {role: nope}"), "datasets.extra.role"),
        (("task: constant}", "task: constant, train: nowhere}"), "dataset 'nowhere' as train"),
        (("{id: constant,", "{id: Constant,"), "cells.0.id"),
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


def test_include_cycle_is_reported(tmp_path):
    write(tmp_path, "a.yaml", "include: b.yaml\n")
    write(tmp_path, "b.yaml", "include: a.yaml\n")
    with pytest.raises(UsageError, match=r"include cycle: a.yaml -> b.yaml -> a.yaml"):
        load_spec(tmp_path / "a.yaml")


def test_missing_file(tmp_path):
    with pytest.raises(UsageError, match=r"suite file not found"):
        load_spec(tmp_path / "absent.yaml")
