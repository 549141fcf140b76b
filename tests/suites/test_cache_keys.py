"""A cell's cache key follows the code of the plugins it uses: edit or upgrade one, it reruns."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

SMOKE = Path(__file__).parents[2] / "suites" / "smoke.yaml"

PLUGIN = '''"""A third-party backbone installed from a local folder, for the cache-key tests."""

from vsbench.api import Backbone, hookimpl

WIDTH = {width}


class KeyNet(Backbone):
    """Two convolutions; its feature width is WIDTH."""

    stem_channels = 4
    feature_channels = WIDTH

    def build(self, pretrained=False, *, image_channels=3, trunk_in_channels=None):
        from torch import nn

        stem = nn.Sequential(nn.Conv2d(image_channels, 4, 3, stride=4), nn.ReLU())
        trunk = nn.Sequential(
            nn.Conv2d(trunk_in_channels or 4, WIDTH, 3), nn.AdaptiveAvgPool2d(1), nn.Flatten()
        )
        return stem, trunk


@hookimpl
def register_backbones(register):
    register("keynet", KeyNet)
'''

SUITE = f"""
include: {SMOKE}
name: keys
cells:
  - {{id: constant, task: constant}}
  - {{id: keynet, encoder: ours_keynet, params: {{epochs: 1, finetune_epochs: 0}}}}
matrix: null
"""


def install(root: Path, width: int, version: str) -> None:
    """The plugin as pip leaves a local install: its package and a dist-info entry point."""
    package = root / "vsbench_keytest"
    package.mkdir(parents=True, exist_ok=True)
    (package / "__init__.py").write_text(PLUGIN.format(width=width))
    for old in root.glob("*.dist-info"):
        for file in old.iterdir():
            file.unlink()
        old.rmdir()
    info = root / f"vsbench_keytest-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: vsbench-keytest\nVersion: {version}\n"
    )
    (info / "entry_points.txt").write_text("[vsbench]\nkeytest = vsbench_keytest\n")


def run(suite: Path, env: dict[str, str]) -> tuple[int, int]:
    done = subprocess.run(
        [sys.executable, "-m", "vsbench.cli", "suite", "run", str(suite), "--profile", "smoke"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    counts = re.search(r"\((\d+) ran, (\d+) cached\)", done.stdout)
    assert counts, done.stdout
    return int(counts[1]), int(counts[2])


@pytest.fixture
def setup(tmp_path: Path) -> tuple[Path, Path, dict[str, str]]:
    site = tmp_path / "site"
    suite = tmp_path / "keys.yaml"
    suite.write_text(SUITE)
    env = {
        **os.environ,
        "VSBENCH_HOME": str(tmp_path / "home"),
        "VSBENCH_PLUGINS": "builtin,keytest",
        "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]),
    }
    return site, suite, env


def test_editing_or_upgrading_a_plugin_reruns_the_cells_that_use_it(setup) -> None:
    site, suite, env = setup
    install(site, width=16, version="0.1")
    assert run(suite, env) == (2, 0)
    assert run(suite, env) == (0, 2)  # nothing changed: everything cached
    install(site, width=24, version="0.1")  # an edited local install, same version
    assert run(suite, env) == (1, 1)  # the keynet cell reran; the constant baseline did not
    install(site, width=24, version="0.2")  # a new release of the same code
    assert run(suite, env) == (1, 1)
    assert run(suite, env) == (0, 2)


# In-process checks of the identities the cache key is built from (vsbench.provenance):
# ``plugin_code`` for a plugin's code, ``git_commit`` for the vsbench tree.

MODULE = "vsbench_provtest"


def load_package(folder: Path, name: str = MODULE):  # noqa: ANN201
    """Import the package in ``folder`` as a fresh module object (not kept in sys.modules)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        name, folder / "__init__.py", submodule_search_locations=[str(folder)]
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def code_of(name: str) -> str:
    """``plugin_code`` as a new process computes it (it is cached for a process's life)."""
    from vsbench import provenance

    provenance.plugin_code.cache_clear()
    return provenance.plugin_code(name)


@pytest.fixture
def package(tmp_path: Path) -> Path:
    folder = tmp_path / "site" / MODULE
    folder.mkdir(parents=True)
    (folder / "__init__.py").write_text('"""A throwaway plugin package."""\nWIDTH = 16\n')
    (folder / "layers.py").write_text("DEPTH = 2\n")
    return folder


def test_plugin_code_is_a_hash_of_every_source_file_of_the_package(add_plugin, package) -> None:
    add_plugin(load_package(package), "provtest")
    first = code_of("provtest")
    assert re.fullmatch(r"in process, source [0-9a-f]{16}", first)
    assert code_of("provtest") == first  # the same files, the same identity
    # An edit anywhere in the package, a submodule included, is another identity ...
    (package / "layers.py").write_text("DEPTH = 3\n")
    edited = code_of("provtest")
    assert edited != first
    # ... and undoing it gives the first one back: the content counts, not the file times.
    (package / "layers.py").write_text("DEPTH = 2\n")
    assert code_of("provtest") == first
    # The file names count too: the same code moved to another module is other code.
    (package / "layers.py").rename(package / "blocks.py")
    assert code_of("provtest") not in (first, edited)
    (package / "blocks.py").rename(package / "layers.py")
    # Compiled caches and files that are not Python do not.
    (package / "__pycache__").mkdir()
    (package / "__pycache__" / "layers.cpython-312.pyc").write_bytes(b"\0compiled")
    (package / "README.md").write_text("notes")
    assert code_of("provtest") == first


def test_a_one_module_plugin_hashes_only_its_own_file(add_plugin, tmp_path: Path) -> None:
    import importlib.util

    folder = tmp_path / "loose"
    folder.mkdir()
    (folder / "provtest_module.py").write_text("WIDTH = 16\n")
    (folder / "neighbour.py").write_text("X = 1\n")
    spec = importlib.util.spec_from_file_location("provtest_module", folder / "provtest_module.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    add_plugin(module, "provtest_module")
    first = code_of("provtest_module")
    (folder / "neighbour.py").write_text("X = 2\n")  # not the plugin's code
    assert code_of("provtest_module") == first
    (folder / "provtest_module.py").write_text("WIDTH = 24\n")
    assert code_of("provtest_module") != first


def test_plugin_code_names_the_installed_distribution_and_its_version(
    add_plugin, package, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def installed(version: str) -> Path:
        site = tmp_path / f"dist-{version}"
        info = site / f"vsbench_provtest-{version}.dist-info"
        info.mkdir(parents=True)
        (info / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: vsbench-provtest\nVersion: {version}\n"
        )
        (info / "entry_points.txt").write_text(f"[vsbench]\nprovtest = {MODULE}\n")
        return site

    add_plugin(load_package(package), "provtest")
    in_process = code_of("provtest")
    source = in_process.split(", ")[1]
    monkeypatch.syspath_prepend(str(installed("0.1")))
    released = code_of("provtest")
    assert released == f"vsbench-provtest 0.1, {source}"
    monkeypatch.syspath_prepend(str(installed("0.2")))  # found first: the upgrade
    upgraded = code_of("provtest")
    assert upgraded == f"vsbench-provtest 0.2, {source}"
    assert len({in_process, released, upgraded}) == 3


def test_git_commit_names_the_checkout_and_marks_local_edits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import types

    from vsbench import provenance

    def git(*args: str) -> str:
        command = ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args]
        return subprocess.run(command, cwd=tree, capture_output=True, text=True, check=True).stdout

    def commit_of_tree() -> str | None:
        provenance.git_commit.cache_clear()
        return provenance.git_commit()

    tree = tmp_path / "tree"
    (tree / "vsbench").mkdir(parents=True)
    (tree / "vsbench" / "__init__.py").write_text("")
    # git_commit looks at the tree holding the vsbench package: point it at this one.
    monkeypatch.setattr(
        provenance, "vsbench", types.SimpleNamespace(__file__=str(tree / "vsbench" / "__init__.py"))
    )
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    try:
        assert commit_of_tree() is None  # not a checkout (yet)
        git("init", "-q")
        git("add", ".")
        git("commit", "-q", "-m", "first")
        head = git("rev-parse", "HEAD").strip()
        assert commit_of_tree() == head
        (tree / "notes.txt").write_text("untracked")  # untracked files are not edits
        assert commit_of_tree() == head
        (tree / "vsbench" / "__init__.py").write_text("X = 1\n")
        assert commit_of_tree() == f"{head}-dirty"
        git("commit", "-q", "-am", "second")
        second = commit_of_tree()
        assert second == git("rev-parse", "HEAD").strip() and second != head
    finally:
        provenance.git_commit.cache_clear()  # the real tree's commit for the other tests
