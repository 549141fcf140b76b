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
