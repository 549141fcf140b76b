"""The public plugin API: plugins import nothing else of vsbench; importing it stays cheap."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import vsbench.api

PLUGINS = Path(__file__).resolve().parents[1] / "plugins"
HEAVY = ("torch", "numpy", "pydantic", "yaml")


def vsbench_imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every import of a vsbench module in a file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(node.lineno, n) for n in names if n == "vsbench" or n.startswith("vsbench.")]
    return found


def test_plugins_import_only_the_public_api() -> None:
    files = sorted(PLUGINS.rglob("*.py"))
    assert len(files) > 10  # the scan sees the builtin plugins
    offending = [
        f"{path.relative_to(PLUGINS.parent)}:{line} imports {module}"
        for path in files
        for line, module in vsbench_imports(path)
        if module != "vsbench.api" and not module.startswith("vsbench.api.")
    ]
    assert not offending, "\n".join(offending)


def test_the_scan_finds_internal_imports(tmp_path: Path) -> None:
    sample = tmp_path / "sample.py"
    sample.write_text(
        "from vsbench.api import Method\nimport vsbench.geometry\nfrom vsbench import plugins\n"
    )
    assert vsbench_imports(sample) == [(1, "vsbench.api"), (2, "vsbench.geometry"), (3, "vsbench")]


def test_every_public_name_resolves() -> None:
    missing = [name for name in vsbench.api.__all__ if not hasattr(vsbench.api, name)]
    assert not missing
    with pytest.raises(AttributeError, match="no attribute 'Train'"):
        vsbench.api.Train  # noqa: B018


def imported_after(code: str) -> list[str]:
    probe = (
        f"import sys\n{code}\nprint(' '.join(sorted(set(m.split('.')[0] for m in sys.modules))))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return [name for name in HEAVY if name in done.stdout.split()]


def test_importing_the_api_loads_nothing_heavy() -> None:
    assert imported_after("import vsbench.api") == []


@pytest.mark.parametrize("argv", [["--help"], ["plugins", "list"]], ids=["help", "plugins_list"])
def test_fast_commands_load_nothing_heavy(argv: list[str]) -> None:
    code = (
        "import contextlib, io\nfrom vsbench.cli import main\n"
        f"with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    try:\n        main({argv!r})\n    except SystemExit:\n        pass"
    )
    assert imported_after(code) == []


def test_a_lazy_name_loads_its_module_on_first_use() -> None:
    assert imported_after("from vsbench.api import inverse_label") == ["numpy"]
