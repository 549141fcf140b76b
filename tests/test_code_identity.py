"""Code identities: what runs counts, comments and formatting do not; closures follow imports."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from vsbench import code_identity as identities
from vsbench.code_identity import CodeIdentityError, code_identity, module_identity

ROOT = Path(__file__).parents[1]

BASE = '''"""A module."""

import math

WIDTH = 16


def area(side):
    """The area."""
    return side * side + math.pi * 0
'''

SAME_CODE = [
    # a comment, a changed docstring, blank lines and another layout of the same code
    BASE.replace("WIDTH = 16", "WIDTH = 16  # the feature width"),
    BASE.replace('"""The area."""', '"""The area of a square, in square metres."""'),
    BASE.replace('"""A module."""', '"""Another description."""\n\n\n'),
    BASE.replace(
        "return side * side + math.pi * 0",
        "return (\n        side * side\n        + math.pi * 0\n    )",
    ),
    BASE.replace('    """The area."""\n', ""),
]
OTHER_CODE = [
    BASE.replace("WIDTH = 16", "WIDTH = 17"),
    BASE.replace("side * side", "side * side * 1"),
    BASE.replace("import math", "import math as maths").replace("math.pi", "maths.pi"),
    BASE.replace('"""The area."""', "_ = 'The area.'"),
]


@pytest.fixture
def package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A package ``idpkg`` on sys.path: ``idpkg.a`` imports ``idpkg.b`` and, inside a function,
    ``vsbench.geometry`` through ``vsbench.api``; ``idpkg.c`` is imported by no one."""
    root = tmp_path / "site"
    folder = root / "idpkg"
    folder.mkdir(parents=True)
    (folder / "__init__.py").write_text("")
    (folder / "a.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "from idpkg import b\n\n"
        "if TYPE_CHECKING:\n    from idpkg import c\n\n"
        "def f():\n    from vsbench.api import relative_pose_label\n\n"
        "    return relative_pose_label, b\n"
    )
    (folder / "b.py").write_text("DEPTH = 2\n")
    (folder / "c.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(root))
    yield folder
    for name in [n for n in sys.modules if n == "idpkg" or n.startswith("idpkg.")]:
        del sys.modules[name]
    identities.clear_cache()


def identity_of(path: Path, text: str) -> str:
    path.write_text(text)
    identities.clear_cache()
    return module_identity("idpkg.b")


@pytest.mark.parametrize("text", SAME_CODE)
def test_comments_docstrings_blank_lines_and_layout_keep_the_identity(package, text) -> None:
    first = identity_of(package / "b.py", BASE)
    assert identity_of(package / "b.py", text) == first


@pytest.mark.parametrize("text", OTHER_CODE)
def test_any_change_to_what_runs_is_another_identity(package, text) -> None:
    first = identity_of(package / "b.py", BASE)
    assert identity_of(package / "b.py", text) != first
    assert identity_of(package / "b.py", BASE) == first  # the content counts, not file times


def test_a_closure_follows_imports_in_functions_and_through_the_api(package) -> None:
    found = code_identity(["idpkg.a"])
    assert {"idpkg.a", "idpkg.b", "vsbench.geometry"} <= set(found)
    # Never run: imports under TYPE_CHECKING. Only re-exports: vsbench.api itself.
    assert "idpkg.c" not in found
    assert "vsbench.api" not in found
    # Outside vsbench and the roots' packages nothing is followed.
    assert not [name for name in found if name.split(".")[0] not in ("idpkg", "vsbench")]


def test_an_edit_in_an_imported_module_changes_the_code_identity(package) -> None:
    first = code_identity(["idpkg.a"])
    (package / "b.py").write_text("DEPTH = 3\n")
    identities.clear_cache()
    assert code_identity(["idpkg.a"]) != first
    (package / "c.py").write_text("X = 2\n")  # not imported by a
    identities.clear_cache()
    second = code_identity(["idpkg.a"])
    (package / "c.py").write_text("X = 3\n")
    identities.clear_cache()
    assert code_identity(["idpkg.a"]) == second


def test_orchestrating_core_modules_are_left_out_and_not_followed() -> None:
    found = code_identity(["vsbench.suites.regression_task"])
    assert "vsbench.training.train" in found  # computes what the cell reports
    assert "vsbench.suites.results" not in found  # the schema results are written in
    assert "vsbench.training.progress" not in found  # the live display
    assert "vsbench.servo.runner" not in found  # a regression cell servos nothing


def test_a_module_that_cannot_be_parsed_is_one_line_naming_it(package) -> None:
    (package / "b.py").write_text("def broken(:\n")
    identities.clear_cache()
    with pytest.raises(CodeIdentityError) as raised:
        code_identity(["idpkg.a"])
    message = str(raised.value)
    assert "b.py line 1" in message and "\n" not in message


def test_a_module_that_cannot_be_found_is_one_line_naming_it() -> None:
    with pytest.raises(CodeIdentityError, match="cannot find the code of module idpkg_missing"):
        module_identity("idpkg_missing")


def core_modules_on_disk() -> set[str]:
    names = set()
    for path in (ROOT / "vsbench").rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        names.add(name.removesuffix(".__init__"))
    return names


def test_every_core_module_is_in_exactly_one_list() -> None:
    from vsbench.core_modules import COMPUTING, ORCHESTRATING

    on_disk = core_modules_on_disk()
    assert not COMPUTING & ORCHESTRATING
    assert sorted(on_disk - COMPUTING - ORCHESTRATING) == [], "add them to vsbench.core_modules"
    assert sorted((COMPUTING | ORCHESTRATING) - on_disk) == [], "listed but not there"


def test_a_core_module_in_neither_list_is_refused_by_name(monkeypatch) -> None:
    from vsbench import core_modules

    monkeypatch.setattr(core_modules, "COMPUTING", core_modules.COMPUTING - {"vsbench.losses"})
    with pytest.raises(CodeIdentityError, match="core module vsbench.losses is in neither list"):
        code_identity(["vsbench.training.train"])


def test_the_architecture_page_lists_both_lists() -> None:
    import re

    from vsbench.core_modules import COMPUTING, ORCHESTRATING

    page = (ROOT / "docs" / "architecture.md").read_text()
    section = page.split("## What counts as code that computes", 1)[1].split("\n## ", 1)[0]
    computing, orchestrating = section.split("### Orchestrating", 1)
    listed = {
        name: set(re.findall(r"`(vsbench[\w.]*)`", text))
        for name, text in (("c", computing), ("o", orchestrating))
    }
    assert listed["c"] == set(COMPUTING)
    assert listed["o"] == set(ORCHESTRATING)
