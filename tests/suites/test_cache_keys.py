"""The cache recomputes exactly what changed: edits to what runs recompute the cells and shared
networks that run it, and nothing else; comments, docstrings and blank lines recompute
nothing; a new release of the same code recomputes nothing."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from vsbench import code_identity

SMOKE = Path(__file__).parents[2] / "suites" / "smoke.yaml"
SUITES = Path(__file__).parents[2] / "suites"

# A third-party plugin as its author writes it: a backbone, a method that trains a shared
# pose regressor on that backbone, and a classifier trained through ``shared_training``.
INIT = '''"""A plugin installed from a local folder, for the cache-key tests."""

from vsbench.api import hookimpl


@hookimpl
def register_backbones(register):
    from vsbench_keytest.backbone import KeyNet

    register("keynet", KeyNet)


@hookimpl
def register_methods(register):
    from vsbench_keytest.method import KeyMethod

    register("keymethod", KeyMethod)
'''

BACKBONE = '''"""A tiny backbone."""

from vsbench.api import Backbone


class KeyNet(Backbone):
    """Two convolutions."""

    stem_channels = 4
    feature_channels = 16

    def build(self, pretrained=False, *, image_channels=3, trunk_in_channels=None):
        from torch import nn

        stem = nn.Sequential(nn.Conv2d(image_channels, 4, 3, stride=4), nn.ReLU())
        trunk = nn.Sequential(
            nn.Conv2d(trunk_in_channels or 4, 16, 3), nn.AdaptiveAvgPool2d(1), nn.Flatten()
        )
        return stem, trunk
'''

METHOD = '''"""A method: one shared pose regressor; its policy scales the true pose by GAIN."""

from pathlib import Path

from vsbench.api import NO_MODE, Estimate, Method, Policy

GAIN = 1.0


class ScaledTruth(Policy):
    def estimate(self, observation):
        import numpy as np

        truth = np.asarray(observation.truth, dtype=np.float64)
        return Estimate(truth * GAIN, np.full(len(truth), NO_MODE))


class KeyMethod(Method):
    """Trains a regressor, servos on the scaled truth."""

    name = "keymethod"
    datasets = ("lsd",)

    def fit(self, data, out, *, profile, encoder="ours_keynet", seed=0, **settings):
        from vsbench.api import shared_pose_training

        out = Path(out)
        shared_pose_training(encoder, data["lsd"], out / "lsd", profile, seed, epochs=1,
                             finetune_epochs=0)
        return self.write_artifact(out, {"encoder": encoder})

    def policy(self, artifact):
        self.read_artifact(artifact)
        return ScaledTruth()
'''

CLASSIFIER = '''"""How the plugin trains its own classifier, through shared_training."""

from vsbench_keytest.losses import classifier_loss


def train_classifier(folder):
    folder.mkdir(parents=True)
    (folder / "best.json").write_text(repr(classifier_loss()))
'''

LOSSES = '''"""The classifier's loss."""


def classifier_loss():
    from torch import nn

    return nn.CrossEntropyLoss()
'''

SUITE = f"""
include: {SMOKE}
name: keys
cells:
  - {{id: constant, task: constant}}
  - {{id: keynet, encoder: ours_keynet, params: {{epochs: 1, finetune_epochs: 0}}}}
  - {{id: servo, task: servo, val: null, test: null, params: {{method: keymethod, scenarios: [proximal]}}}}
matrix: null
"""

FILES = {
    "__init__.py": INIT,
    "backbone.py": BACKBONE,
    "method.py": METHOD,
    "classifier.py": CLASSIFIER,
    "losses.py": LOSSES,
}

# Edits that change nothing that runs, per module.
COSMETIC = {
    "backbone.py": [
        ('"""Two convolutions."""', '"""Two convolutions, then a pooling."""'),
        ("stem_channels = 4", "stem_channels = 4  # the stem's width\n\n"),
    ],
    "method.py": [
        ("GAIN = 1.0", "# How much of the truth the policy passes on.\nGAIN = 1.0\n\n"),
        ('"""Trains a regressor, servos on the scaled truth."""', ""),
    ],
}


def install(root: Path, version: str = "0.1", files: dict[str, str] | None = None) -> Path:
    """The plugin as pip leaves a local install: its package and a dist-info entry point."""
    package = root / "vsbench_keytest"
    package.mkdir(parents=True, exist_ok=True)
    for name, text in (files or FILES).items():
        (package / name).write_text(text)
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
    return package


def edit(package: Path, module: str, old: str, new: str) -> None:
    path = package / module
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new))
    code_identity.clear_cache()


def counts(done: subprocess.CompletedProcess) -> tuple[int, int]:
    """(cells that ran, cells reused) of a finished suite run."""
    found = re.search(r"\((\d+) ran, (\d+) cached\)", done.stdout)
    assert found, done.stdout
    return int(found[1]), int(found[2])


def networks(home: Path) -> set[str]:
    folder = home / "networks"
    return {p.name for p in folder.iterdir()} if folder.is_dir() else set()


def test_a_run_recomputes_exactly_what_an_edit_touches(tmp_path: Path, smoke_run) -> None:
    site, home = tmp_path / "site", tmp_path / "home"
    suite = tmp_path / "keys.yaml"
    suite.write_text(SUITE)
    env = {
        **os.environ,
        "VSBENCH_HOME": str(home),
        "VSBENCH_PLUGINS": "builtin,keytest",
        "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]),
    }
    package = install(site)
    assert counts(smoke_run(suite, env)) == (3, 0)
    trained = networks(home)
    assert len(trained) == 1  # the method's shared regressor
    # Comments, docstrings and blank lines in both modules, and a new release of the same
    # code: every cell and network reused. One run for both: either alone recomputing would
    # show in its counts.
    for module, changes in COSMETIC.items():
        for old, new in changes:
            edit(package, module, old, new)
    install(site, version="0.2", files={})
    assert counts(smoke_run(suite, env)) == (0, 3)
    assert networks(home) == trained
    # One token of the method's policy: its cell reruns, on the same shared network.
    edit(package, "method.py", "GAIN = 1.0", "GAIN = 0.5")
    assert counts(smoke_run(suite, env)) == (1, 2)
    assert networks(home) == trained
    # The backbone pools by max instead of average: both cells on it rerun and the
    # regressor is trained again; the constant baseline is kept.
    edit(package, "backbone.py", "nn.AdaptiveAvgPool2d(1)", "nn.AdaptiveMaxPool2d(1)")
    assert counts(smoke_run(suite, env)) == (2, 1)
    assert len(networks(home) - trained) == 1


# In-process: the keys themselves, with modules edited on disk (the code identity reads the
# files, not the loaded modules).


@pytest.fixture
def keytest(tmp_path: Path, add_plugin: Callable[[object, str], None]) -> Iterator[Path]:
    """The plugin imported from a folder on sys.path and registered; its package folder."""
    import importlib

    site = tmp_path / "site"
    package = install(site)
    sys.path.insert(0, str(site))
    try:
        add_plugin(importlib.import_module("vsbench_keytest"), "keytest")
        yield package
    finally:
        sys.path.remove(str(site))
        for name in [n for n in sys.modules if n.startswith("vsbench_keytest")]:
            del sys.modules[name]
        code_identity.clear_cache()


@pytest.fixture
def lsd_set(datasets: dict[str, Path]) -> Path:
    return datasets["lsd"]


def pose_key(lsd: Path, encoder: str = "ours_keynet", **settings: object) -> str:
    from vsbench.profiles import get_profile
    from vsbench.training.shared import pose_training_key

    return pose_training_key(encoder, lsd, get_profile("smoke"), 0, **settings)


def classifier_key(lsd: Path) -> str:
    from vsbench_keytest.classifier import train_classifier

    from vsbench.api import dataset_key
    from vsbench.training.shared import training_key

    return training_key({"kind": "classifier", "data": dataset_key(lsd)}, train_classifier)[0]


def test_a_backbone_edit_retrains_its_shared_regressor(keytest: Path, lsd_set: Path) -> None:
    first = pose_key(lsd_set)
    resnet = pose_key(lsd_set, "ours_resnet18")
    for old, new in COSMETIC["backbone.py"]:
        edit(keytest, "backbone.py", old, new)
    assert pose_key(lsd_set) == first
    edit(keytest, "backbone.py", "nn.AdaptiveAvgPool2d(1)", "nn.AdaptiveMaxPool2d(1)")
    assert pose_key(lsd_set) != first
    assert pose_key(lsd_set, "ours_resnet18") == resnet  # another backbone's training


def test_label_smoothing_in_a_plugins_classifier_retrains_it(keytest: Path, lsd_set: Path) -> None:
    first = classifier_key(lsd_set)
    edit(keytest, "losses.py", '"""The classifier\'s loss."""', "# the loss\n")
    assert classifier_key(lsd_set) == first
    # The loss lives in a module the training function imports: its edit counts.
    edit(keytest, "losses.py", "nn.CrossEntropyLoss()", "nn.CrossEntropyLoss(label_smoothing=0.1)")
    assert classifier_key(lsd_set) != first


def test_a_callable_passed_to_a_shared_training_is_part_of_its_identity(
    keytest: Path, lsd_set: Path
) -> None:
    from vsbench_keytest.losses import classifier_loss

    first = pose_key(lsd_set, make_module=classifier_loss)
    assert first != pose_key(lsd_set)
    edit(keytest, "losses.py", "nn.CrossEntropyLoss()", "nn.CrossEntropyLoss(reduction='sum')")
    assert pose_key(lsd_set, make_module=classifier_loss) != first


@pytest.fixture
def edited_core(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Callable[[str, str, str], None]:
    """``edit(module, old, new)``: the code identity reads core module ``module`` from a copy
    with ``old`` replaced by ``new`` (an empty ``old``: ``new`` added at the end)."""
    real = code_identity.source_file
    copies: dict[str, Path] = {}

    def source_file(name: str) -> Path:
        return copies.get(name) or real(name)

    def edit_core(module: str, old: str, new: str) -> None:
        text = real(module).read_text()
        assert old in text, old
        copy = tmp_path / f"{module}.py"
        copy.write_text(text.replace(old, new, 1) if old else text + new)
        copies[module] = copy
        code_identity.clear_cache()

    monkeypatch.setattr(code_identity, "source_file", source_file)
    yield edit_core
    code_identity.clear_cache()


def suite_keys(name: str) -> dict[str, str]:
    from vsbench.profiles import get_profile
    from vsbench.suites import keys
    from vsbench.suites.spec import load_spec
    from vsbench.suites.work import cell_identities

    spec = load_spec(SUITES / f"{name}.yaml")
    identities = cell_identities(spec, get_profile("quick"))
    return {cell: keys.cell_key(identity, {}) for cell, identity in identities.items()}


def test_a_core_training_edit_recomputes_training_cells_and_shared_networks(
    edited_core: Callable[[str, str, str], None], lsd_set: Path
) -> None:
    design, switching = suite_keys("cnn_design"), suite_keys("switching")
    network = pose_key(lsd_set, "ours_resnet18")
    data_key = _dataset_key()
    # A comment and a docstring in the trainer: nothing changes.
    edited_core("vsbench.training.train", "def train(", "# trains\ndef train(")
    edited_core(
        "vsbench.training.train",
        '"""Train encoder ``encoder``',
        '"""Train (the docstring reworded) encoder ``encoder``',
    )
    assert (suite_keys("cnn_design"), suite_keys("switching")) == (design, switching)
    assert pose_key(lsd_set, "ours_resnet18") == network
    # One token of what it runs: every cell that trains, and the shared network.
    edited_core("vsbench.training.train", "seed: int = 0,", "seed: int = 1,")
    after_design, after_switching = suite_keys("cnn_design"), suite_keys("switching")
    assert after_design["constant"] == design["constant"]  # trains nothing
    trains = [c for c in design if c != "constant"]
    assert all(after_design[c] != design[c] for c in trains)
    # Every servo cell, the oracle's too: the servo task may fine-tune (params.transfer).
    assert all(after_switching[c] != switching[c] for c in switching)
    assert pose_key(lsd_set, "ours_resnet18") != network
    assert _dataset_key() == data_key  # rendering does not train


def test_a_servo_core_edit_leaves_regression_cells_alone(
    edited_core: Callable[[str, str, str], None],
) -> None:
    design, switching = suite_keys("cnn_design"), suite_keys("switching")
    edited_core("vsbench.servo.control", "", "\n\ndef _unused():\n    return 1\n")
    assert suite_keys("cnn_design") == design
    after = suite_keys("switching")
    assert all(after[c] != switching[c] for c in switching)


def test_a_scene_edit_is_a_new_dataset(edited_core: Callable[[str, str, str], None]) -> None:
    first = _dataset_key()
    edited_core(
        "vsbench_mujoco.tabletop",
        '"""',
        '"""Reworded. ',
    )
    assert _dataset_key() == first
    edited_core("vsbench_mujoco.tabletop", "", "\n\ndef _unused():\n    return 1\n")
    assert _dataset_key() != first


def _dataset_key() -> str:
    from vsbench.data.generate import make_spec

    return make_spec(preset="lsd", n=10, size=32).key
