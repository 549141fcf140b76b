"""The plugin author's guide, run as written.

The files of the example package in docs/plugins.md (each fenced block after a line that names
its file) are written to a temporary folder and put on ``sys.path`` with a dist-info entry
point, as ``pip install -e .`` would. Then: the package imports only ``vsbench.api`` and
nothing heavy at import time, its backbone's encoders forward, its method fits on tiny
datasets and its policy answers with the right shapes, its suite resolves, its own tests pass,
and the errors the guide shows are the ones vsbench raises.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
GUIDE = DOCS / "plugins.md"
FILE_LABEL = re.compile(r"^`([\w./-]+)`:$")
FENCE_OPEN = re.compile(r"^(\s*)```(\w*)\s*$")
PACKAGE = "vsbench_example"
PLUGIN = "example"
SIZE = 32
FAST = {"epochs": 1, "finetune_epochs": 0, "batch_size": 8, "pretrained": False}
BUILTIN_PLUGIN_MODULES = (
    "vsbench_builtin",
    "vsbench_backbones",
    "vsbench_methods",
    "vsbench_maml",
    "vsbench_classical",
    "vsbench_mujoco",
    "vsbench_suites",
)


@dataclass(frozen=True)
class Block:
    file: str | None  # the file a labelled block belongs to
    language: str
    code: str
    line: int  # 1-based line of the opening fence


def fenced_blocks(text: str) -> list[Block]:
    """Every fenced block of a Markdown text, dedented to its fence. A block is labelled with a
    file when the last non-empty line before its fence is that file's name in backticks and a
    colon, e.g. ``vsbench_example/backbone.py``:."""
    blocks: list[Block] = []
    lines = text.splitlines()
    previous = ""
    i = 0
    while i < len(lines):
        opening = FENCE_OPEN.match(lines[i])
        if not opening:
            if lines[i].strip():
                previous = lines[i].strip()
            i += 1
            continue
        indent, language = len(opening.group(1)), opening.group(2)
        body: list[str] = []
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            body.append(lines[j][indent:])
            j += 1
        label = FILE_LABEL.match(previous)
        code = "\n".join(body) + "\n"
        blocks.append(Block(label.group(1) if label else None, language, code, i + 1))
        previous = ""
        i = j + 1
    return blocks


def package_files(text: str) -> dict[str, str]:
    files: dict[str, str] = {}
    for block in fenced_blocks(text):
        if block.file is not None:
            assert block.file not in files, f"{block.file} is printed twice"
            files[block.file] = block.code
    return files


def tree_listing(text: str) -> list[str]:
    """The files of the layout block that starts with ``vsbench-example/``."""
    for block in fenced_blocks(text):
        if block.code.startswith("vsbench-example/\n"):
            return [line.split()[0] for line in block.code.splitlines()[1:] if line.strip()]
    raise AssertionError("the guide shows no layout of vsbench-example/")


def entry_points(pyproject: str) -> dict[str, str]:
    """``name = "module"`` pairs of the ``[project.entry-points.vsbench]`` table."""
    found: dict[str, str] = {}
    inside = False
    for line in pyproject.splitlines():
        if line.startswith("["):
            inside = line.strip() == "[project.entry-points.vsbench]"
            continue
        match = re.match(r'^\s*([\w-]+)\s*=\s*"([^"]+)"', line)
        if inside and match:
            found[match.group(1)] = match.group(2)
    return found


def vsbench_imports(code: str) -> list[tuple[int, str]]:
    """``(line, module)`` of every import of a vsbench module or a builtin plugin's module."""
    found = []
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            if top == "vsbench" or top in BUILTIN_PLUGIN_MODULES:
                found.append((node.lineno, name))
    return found


def not_public(code: str) -> list[str]:
    return [
        f"line {line}: {module}"
        for line, module in vsbench_imports(code)
        if module != "vsbench.api"
    ]


def one_line(text: str) -> str:
    return " ".join(text.split())


# --------------------------------------------------------------------------- the package


@pytest.fixture(scope="module")
def guide() -> str:
    return GUIDE.read_text()


@pytest.fixture(scope="module")
def example(guide: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The example package written out and 'installed': on sys.path, with its entry point,
    selected by VSBENCH_PLUGINS=builtin,example (here and in child processes)."""
    from vsbench import plugins

    root = tmp_path_factory.mktemp("vsbench-example")
    files = package_files(guide)
    for name, code in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(code)
    project = files["pyproject.toml"]
    name = re.search(r'^name = "([^"]+)"', project, re.M).group(1)
    version = re.search(r'^version = "([^"]+)"', project, re.M).group(1)
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = "".join(f"{key} = {value}\n" for key, value in entry_points(project).items())
    (info / "entry_points.txt").write_text(f"[vsbench]\n{lines}")
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(root))
        path = os.environ.get("PYTHONPATH")
        patch.setenv("PYTHONPATH", str(root) + (os.pathsep + path if path else ""))
        patch.setenv("VSBENCH_PLUGINS", f"builtin,{PLUGIN}")
        patch.setenv("VSBENCH_HOME", str(tmp_path_factory.mktemp("home")))
        plugins.reset()
        yield root
    plugins.reset()
    for module in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
        del sys.modules[module]


def test_the_guide_prints_every_file_of_the_package(guide: str) -> None:
    files = package_files(guide)
    assert sorted(files) == sorted(tree_listing(guide))
    assert {"pyproject.toml", f"{PACKAGE}/__init__.py", "tests/test_example.py"} <= set(files)
    assert entry_points(files["pyproject.toml"]) == {PLUGIN: PACKAGE}


def test_the_block_parser_finds_labels_and_indented_blocks() -> None:
    text = "`a/b.py`:\n\n```python\nx = 1\n```\n\n- item\n\n  ```\n  inner\n  ```\n"
    found = fenced_blocks(text)
    assert [(b.file, b.language, b.code) for b in found] == [
        ("a/b.py", "python", "x = 1\n"),
        (None, "", "inner\n"),
    ]


def test_every_python_block_imports_only_the_public_api(guide: str) -> None:
    python = [b for b in fenced_blocks(guide) if b.language == "python"]
    assert len(python) >= 6
    offending = [
        f"docs/plugins.md block at line {b.line}: {problem}"
        for b in python
        for problem in not_public(b.code)
    ]
    assert not offending, "\n".join(offending)
    assert all(
        any(module == "vsbench.api" for _, module in vsbench_imports(b.code))
        for b in python
        if b.file is not None and b.file.startswith(PACKAGE)
    )


SHELL_PYTHON = re.compile(r"""python3? -c (?:"([^"]*)"|'([^']*)')""")


def python_of(block: Block) -> list[str]:
    """The Python a block runs: a python block's code, and each ``python -c "..."`` of a shell
    block (its continued lines joined)."""
    if block.language == "python":
        return [block.code]
    if block.language in ("bash", "sh", "console", ""):
        joined = block.code.replace("\\\n", "")
        return [double or single for double, single in SHELL_PYTHON.findall(joined)]
    return []


def test_no_docs_page_imports_more_than_the_public_api() -> None:
    offending = []
    pages = sorted((ROOT / "docs").glob("*.md"))
    assert len(pages) >= 10
    for page in pages:
        for block in fenced_blocks(page.read_text()):
            for code in python_of(block):
                try:
                    offending += [
                        f"{page.name} block at line {block.line}: {p}" for p in not_public(code)
                    ]
                except SyntaxError:
                    continue  # an excerpt, not a program
    assert not offending, "\n".join(offending)


def test_python_in_a_shell_block_is_found() -> None:
    block = Block(None, "bash", 'python -c "from vsbench.servo.runner import x; \\\nprint(x)"\n', 1)
    assert python_of(block) == ["from vsbench.servo.runner import x; print(x)"]


def test_the_import_scan_finds_internal_modules() -> None:
    code = (
        "from vsbench.api import Method\nimport vsbench.plugins\nfrom vsbench import plugins\n"
        "from vsbench_methods.networks import CnnPolicy\nimport vsbench_example\n"
    )
    assert not_public(code) == [
        "line 2: vsbench.plugins",
        "line 3: vsbench",
        "line 4: vsbench_methods.networks",
    ]


def test_listing_plugins_loads_the_example_and_nothing_heavy(example: Path) -> None:
    probe = (
        "import contextlib, io, json, sys\n"
        "from vsbench.cli import main\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out):\n"
        "    main(['plugins', 'list', '--json'])\n"
        "heavy = [m for m in ('torch', 'numpy', 'pydantic', 'yaml') if m in sys.modules]\n"
        "print(json.dumps({'listing': json.loads(out.getvalue()), 'heavy': heavy}))\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    result = json.loads(done.stdout)
    plugin = {(e["kind"], e["name"]): e["plugin"] for e in result["listing"]["entries"]}
    assert plugin["backbone", "smallnet"] == PLUGIN
    assert plugin["method", "soft_switch"] == PLUGIN
    for design in ("single", "siamese", "ours"):
        assert plugin["encoder", f"{design}_smallnet"] == f"builtin+{PLUGIN}"
    assert result["listing"]["plugins"][PLUGIN] == PACKAGE
    assert result["heavy"] == []
    assert "registered nothing" not in done.stderr


# --------------------------------------------------------------------------- the backbone


def test_every_design_of_the_backbone_forwards(example: Path) -> None:
    import torch

    from vsbench import plugins
    from vsbench.api import create_encoder

    assert plugins.get("backbone", "smallnet").plugin == PLUGIN
    backbone = plugins.get("backbone", "smallnet").obj
    widths = {"single": 128, "siamese": 256, "ours": 128}
    assert backbone.feature_channels == 128 and backbone.stem_channels == 32
    for design, width in widths.items():
        encoder = create_encoder(f"{design}_smallnet")
        assert encoder.out_features == width
        for size in (SIZE, 64):
            pair = torch.rand(3, 3, size, size)
            assert tuple(encoder(pair, pair).shape) == (3, width)


def test_the_trunk_returns_a_flat_feature_vector(example: Path) -> None:
    import torch

    from vsbench import plugins

    cls = plugins.get("backbone", "smallnet").obj
    for image_channels, trunk_in in ((3, 32), (6, 32), (3, 64)):
        stem, trunk = cls().build(False, image_channels=image_channels, trunk_in_channels=trunk_in)
        maps = stem(torch.rand(2, image_channels, 64, 64))
        assert tuple(maps.shape) == (2, cls.stem_channels, 16, 16)
        if trunk_in == 2 * cls.stem_channels:
            maps = torch.cat([maps, maps], dim=1)
        assert tuple(trunk(maps).shape) == (2, cls.feature_channels)


def test_models_list_counts_the_new_encoders(example: Path) -> None:
    from vsbench.commands.models import model_rows

    rows = {row["encoder"]: row for row in model_rows("*_smallnet", params=True)}
    assert sorted(rows) == ["ours_smallnet", "siamese_smallnet", "single_smallnet"]
    assert 0 < rows["single_smallnet"]["params"] < rows["ours_smallnet"]["params"]
    assert rows["ours_smallnet"]["params"] < rows["siamese_smallnet"]["params"]


def test_a_siamese_checkpoint_starts_the_ours_encoder(example: Path, tmp_path: Path) -> None:
    """The guide's pretrained=PATH: stem and trunk at SmallNet's own widths, then widened."""
    import torch

    from vsbench.api import WeightsNotFoundError, create_encoder, create_model, save_checkpoint

    siamese = create_model("siamese_smallnet")
    weights = save_checkpoint(siamese, tmp_path / "best")
    encoder = create_encoder("ours_smallnet", weights)
    assert encoder.provenance["weights"] == f"file:{weights}"
    assert encoder.stem_frozen
    source = siamese.encoder
    assert torch.equal(encoder.stem[0][0].weight, source.stem[0][0].weight)
    widened = source.trunk[0][0].weight.repeat(1, 2, 1, 1) / 2
    assert torch.allclose(encoder.trunk[0][0].weight, widened)
    with pytest.raises(WeightsNotFoundError, match=r"backbone SmallNet \(none published\)"):
        create_encoder("ours_smallnet", True)


# --------------------------------------------------------------------------- the method


@pytest.fixture(scope="module")
def data(example: Path) -> dict[str, Path]:
    from vsbench.data.generate import generate_dataset, make_spec

    return {
        role: generate_dataset(make_spec(preset=role, n=16, size=SIZE, seed=seed), progress=False)
        for role, seed in (("lsd", 0), ("ssd", 1))
    }


@pytest.fixture(scope="module")
def artifact(
    example: Path, data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Path:
    from vsbench import plugins
    from vsbench.api import get_profile

    method = plugins.get("method", "soft_switch").obj()
    out = tmp_path_factory.mktemp("artifact") / "soft"
    fitted = method.fit(
        data, out, profile=get_profile("smoke"), encoder="ours_smallnet", seed=0, **FAST
    )
    assert fitted == out
    return out


def code_lines(source: str) -> int:
    """Lines of a module that are neither blank, a comment nor part of a docstring."""
    docstrings: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            value = body[0].value
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                docstrings |= set(range(body[0].lineno, body[0].end_lineno + 1))
    return sum(
        1
        for number, line in enumerate(source.splitlines(), 1)
        if line.strip() and not line.strip().startswith("#") and number not in docstrings
    )


def test_code_lines_leave_out_docstrings_comments_and_blanks() -> None:
    source = 'def f():\n    """Doc,\n    two lines."""\n\n    # why\n    return 1  # one\n'
    assert code_lines(source) == 2


def test_the_method_is_sixty_lines_of_code(guide: str) -> None:
    source = package_files(guide)[f"{PACKAGE}/soft.py"]
    assert code_lines(source) <= 60
    stated = re.search(r"the whole method: (\d+) lines of code \((\d+) with docstrings", guide)
    assert stated, "the guide says how long the method is"
    assert (int(stated[1]), int(stated[2])) == (code_lines(source), len(source.splitlines()))


def test_fit_writes_the_three_networks_and_method_json(artifact: Path) -> None:
    from vsbench.api import TrainResult, weights_bytes

    contents = json.loads((artifact / "method.json").read_text())
    assert contents == {
        "method": "soft_switch",
        "encoder": "ours_smallnet",
        "networks": ["lsd", "ssd", "classifier"],
    }
    for network in ("lsd", "ssd"):
        result = TrainResult.read(artifact / network)
        assert result.encoder == "ours_smallnet" and result.epochs == 1
    assert TrainResult.read(artifact / "ssd").provenance["init_from"] is not None
    assert (artifact / "classifier" / "best.safetensors").is_file()
    assert weights_bytes(artifact) > 0


def test_cnn_switch_reuses_the_networks_it_trained(
    artifact: Path, data: dict[str, Path], tmp_path: Path
) -> None:
    """The guide's claim: the same settings give cnn_switch the very same three networks,
    copied from the shared cache rather than trained again."""
    from vsbench import plugins
    from vsbench.api import get_profile
    from vsbench.training.shared import networks_dir

    trained = sorted(p.name for p in networks_dir().iterdir())
    cnn = plugins.get("method", "cnn_switch").obj()
    out = cnn.fit(
        data, tmp_path / "cnn", profile=get_profile("smoke"), encoder="ours_smallnet", **FAST
    )
    assert sorted(p.name for p in networks_dir().iterdir()) == trained
    for network in ("lsd", "ssd", "classifier"):
        ours = (artifact / network / "best.safetensors").read_bytes()
        assert (out / network / "best.safetensors").read_bytes() == ours


def test_the_training_plan_lists_the_networks_fit_trains(
    artifact: Path, data: dict[str, Path], tmp_path: Path
) -> None:
    """The guide's plan: cnn_switch's three networks, which the estimate counts once for both
    methods, as the fits share them."""
    from vsbench import plugins
    from vsbench.api import get_profile, recording
    from vsbench.plans import training_signatures

    with recording() as used:
        plugins.get("method", "soft_switch").obj().fit(
            data, tmp_path / "soft", profile=get_profile("smoke"), encoder="ours_smallnet", **FAST
        )

    def planned(method: str) -> dict[str, str]:
        plan = plugins.training_plan(method)(dict(FAST), profile=get_profile("smoke"), seed=0)
        return training_signatures(plan, {"lsd": "L", "ssd": "S"}, "ours_smallnet")

    assert len(planned("soft_switch")) == len(set(used)) == 3
    assert planned("soft_switch") == planned("cnn_switch")


def _observation(current: np.ndarray, references: np.ndarray, episodes: list[int]) -> Any:
    from vsbench.api import Observation

    n = len(episodes)
    rows = np.asarray(episodes)
    return Observation(current[rows], references[rows], rows, np.zeros(n), 0, np.zeros((n, 6)))


def test_the_policy_blends_by_the_classifier(artifact: Path, data: dict[str, Path]) -> None:
    from vsbench import plugins
    from vsbench.api import MODE_LSD, MODE_SSD, Policy, load_dataset

    method = plugins.get("method", "soft_switch").obj()
    ds = load_dataset(data["lsd"])
    pairs = np.stack([ds.pair(i) for i in range(4)])  # (4, 2, H, W, 3)
    current, references = pairs[:, 0], pairs[:, 1]

    policy = method.policy(artifact, low=0.0, high=1.0)  # w is the classifier's p
    assert isinstance(policy, Policy) and policy.image_size == SIZE
    policy.start(references)
    observation = _observation(current, references, [3, 0, 2])
    p = policy.probabilities("classifier", observation)
    assert p.shape == (3, 2) and np.allclose(p.sum(axis=1), 1.0)
    w = p[:, MODE_SSD]
    lsd, ssd = policy.pose("lsd", observation), policy.pose("ssd", observation)
    answer = policy.estimate(observation)
    assert answer.pose.shape == (3, 6) and answer.pose.dtype == np.float64
    assert np.allclose(answer.pose, (1 - w[:, None]) * lsd + w[:, None] * ssd, atol=1e-6)
    assert answer.mode.tolist() == np.where(w >= 0.5, MODE_SSD, MODE_LSD).tolist()
    assert policy.describe()["low"] == 0.0 and json.dumps(policy.describe())

    # Each episode's bias is its network's answer on (I*, I*): the goal gives zero.
    at_goal = _observation(references, references, [2, 0])
    assert np.allclose(policy.estimate(at_goal).pose, 0.0, atol=1e-5)


def test_a_regressor_of_weight_zero_does_not_run(artifact: Path, data: dict[str, Path]) -> None:
    from vsbench import plugins
    from vsbench.api import MODE_LSD, load_dataset

    ds = load_dataset(data["lsd"])
    pairs = np.stack([ds.pair(i) for i in range(3)])
    current, references = pairs[:, 0], pairs[:, 1]
    # A ramp above every probability the classifier gives: the SSD weight is 0 throughout.
    policy = plugins.get("method", "soft_switch").obj().policy(artifact, low=0.999, high=1.0)
    policy.start(references)
    observation = _observation(current, references, [0, 1, 2])
    assert policy.probabilities("classifier", observation)[:, 1].max() < 0.999
    ran: list[int] = []
    ssd = policy.networks["ssd"]
    original = ssd.outputs
    ssd.outputs = lambda *args, **kwargs: ran.append(1) or original(*args, **kwargs)
    answer = policy.estimate(observation)
    assert ran == []
    assert np.allclose(answer.pose, policy.pose("lsd", observation))
    assert answer.mode.tolist() == [MODE_LSD] * 3


def test_the_policy_refuses_what_is_not_its_artifact(artifact: Path) -> None:
    from vsbench import plugins
    from vsbench.api import UsageError

    method = plugins.get("method", "soft_switch").obj()
    with pytest.raises(UsageError, match="needs --checkpoint"):
        method.policy(None)
    with pytest.raises(UsageError, match="was trained for method 'soft_switch', not 'lsd_only'"):
        plugins.get("method", "lsd_only").obj().policy(artifact)
    with pytest.raises(UsageError, match=r"needs 0 <= low < high <= 1, got 0.5 and 0.1"):
        method.policy(artifact, low=0.5, high=0.1)


def test_vsbench_fit_then_servo_runs_it(
    example: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The guide's commands, at smoke scale: fit the method into an artifact, servo it."""
    from vsbench.api import MODE_LSD, MODE_SSD
    from vsbench.cli import main

    out = tmp_path / "soft"
    settings = ["epochs=1", "finetune_epochs=0", "batch_size=16"]
    fit = ["fit", "--method", "soft_switch", "--profile", "smoke", "--out", str(out)]
    fit += ["--encoder", "ours_smallnet", *[a for s in settings for a in ("--param", s)]]
    assert main(fit) == 0
    assert f"soft_switch fitted into {out}" in capsys.readouterr().out
    trace = tmp_path / "run.json"
    servo = ["servo", "--method", "soft_switch", "--checkpoint", str(out), "--episodes", "2"]
    servo += ["--steps", "3", "--scenario", "proximal", "--out", str(trace)]
    assert main(servo) == 0
    run = json.loads(trace.read_text())
    assert run["method"] == "soft_switch" and run["scene"]["size"] == SIZE
    assert run["policy"]["calibrate_bias"] is True and run["policy"]["low"] == 0.25
    assert len(run["episodes"]) == 2
    for episode in run["episodes"]:
        # Three steps under the speed limits cannot take a camera 2 m off (diverge_pe): an
        # episode that diverged had a non-finite estimate.
        assert not episode["diverged"], episode["diverged_reason"]
        traces = episode["traces"]
        assert episode["steps_run"] == 3 and len(traces["mode"]) == 3
        assert set(traces["mode"]) <= {MODE_LSD, MODE_SSD}
        assert np.isfinite(traces["pe"]).all() and np.isfinite(traces["velocity"]).all()


# --------------------------------------------------------------------------- suite and tests


def test_the_example_suite_resolves(example: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from vsbench import plugins
    from vsbench.api import get_profile
    from vsbench.suites.runner import check, find_suite
    from vsbench.suites.spec import load_spec

    spec = load_spec(find_suite("example"))
    cells = {cell.id: cell for cell in spec.all_cells()}
    assert cells["ours_smallnet"].task == "regression"
    assert cells["ours_smallnet"].encoder == "ours_smallnet"
    servo = cells["soft_switch"]
    assert servo.task == "servo" and servo.params["method"] == "soft_switch"
    assert {"method", "scenarios", "data", "fit", "options", "servo"} == set(servo.params)
    # As on a machine with the ImageNet weights the paper profile requires (checked too).
    for entry in plugins.registries()["backbone"]:
        monkeypatch.setattr(entry.obj, "find_local_weights", classmethod(lambda cls: Path("w")))
    for profile in ("smoke", "quick", "paper"):
        assert check(spec, get_profile(profile)) == []


def test_the_packages_own_tests_pass(example: Path, tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location(
        "vsbench_example_tests", example / "tests" / "test_example.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    tests = [name for name in vars(module) if name.startswith("test_")]
    assert len(tests) == 3
    module.test_everything_is_registered()
    module.test_every_fusion_design_gives_a_feature_vector()
    module.test_soft_switch_needs_both_training_sets(tmp_path)


# --------------------------------------------------------------------------- the errors


def _plugin(build: object) -> ModuleType:
    module = ModuleType(PACKAGE)
    build(module)  # type: ignore[operator]
    return module


def _shown(message: str, guide: str) -> None:
    assert one_line(f"vsbench: error: {message}") in one_line(guide), message


def test_the_errors_the_guide_shows(
    example: Path, guide: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    from vsbench import notices, plugins
    from vsbench.api import Method, PluginError, create_encoder, hookimpl
    from vsbench.models import factory

    monkeypatch.setenv("VSBENCH_PLUGINS", "builtin")  # the variants below stand in for it
    monkeypatch.setattr(factory, "_checked", set())  # forget encoders already checked
    from vsbench_example.backbone import SmallNet

    def typo(module: ModuleType) -> None:
        @hookimpl
        def register_backbone(register):  # noqa: ANN001, ANN202
            register("smallnet", SmallNet)

        module.register_backbone = register_backbone

    def unmarked(module: ModuleType) -> None:
        def register_backbones(register):  # noqa: ANN001, ANN202
            register("smallnet", SmallNet)

        register_backbones.__module__ = PACKAGE
        module.register_backbones = register_backbones

    def nameless(module: ModuleType) -> None:
        soft = type("SoftSwitch", (Method,), {"datasets": ("lsd", "ssd")})

        @hookimpl
        def register_methods(register):  # noqa: ANN001, ANN202
            register("soft_switch", soft)

        module.register_methods = register_methods

    class Unflattened(SmallNet):
        def build(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            stem, trunk = super().build(*args, **kwargs)
            return stem, trunk[:-1]  # without nn.Flatten(1)

    def unflattened(module: ModuleType) -> None:
        @hookimpl
        def register_backbones(register):  # noqa: ANN001, ANN202
            register("smallnet", Unflattened)

        module.register_backbones = register_backbones

    def silent(module: ModuleType) -> None:
        @hookimpl
        def register_backbones(register):  # noqa: ANN001, ANN202
            pass

        module.register_backbones = register_backbones

    try:
        for build in (typo, unmarked, nameless, unflattened):
            plugins.reset()
            with pytest.raises(PluginError) as caught:
                plugins.host().register_plugin(_plugin(build), PLUGIN)
                plugins.registries()
                create_encoder("ours_smallnet")
            _shown(str(caught.value), guide)

        plugins.reset()
        notices.forget()
        plugins.host().register_plugin(_plugin(silent), PLUGIN)
        plugins.registries()
        notice = capsys.readouterr().err.strip()
        assert "registered nothing" in notice
        assert one_line(notice) in one_line(guide)
    finally:
        plugins.reset()


# --------------------------------------------------------------------------- docs/architecture.md

ROOT = DOCS.parent
PLUGIN_PACKAGES = (
    "vsbench_builtin",
    "vsbench_backbones",
    "vsbench_methods",
    "vsbench_maml",
    "vsbench_classical",
    "vsbench_mujoco",
)


def imported_modules(code: str, package: str) -> set[str]:
    """Every module that ``code`` (a module of ``package``) imports, at the top or inside
    functions, with relative imports resolved; ``from a import b`` counts as ``a`` and ``a.b``."""
    found = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.rsplit(".", node.level - 1)[0] if node.level else ""
            module = ".".join(part for part in (base, node.module or "") if part)
            found.add(module)
            found |= {f"{module}.{alias.name}" for alias in node.names}
    return found


def file_imports(path: Path) -> set[str]:
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    return imported_modules(path.read_text(), package)


def breaches(files: list[Path], forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{path.relative_to(ROOT)} imports {module}"
        for path in files
        for module in sorted(file_imports(path))
        if any(module == f or module.startswith(f + ".") for f in forbidden)
    ]


def core(*folders: str) -> list[Path]:
    return sorted(p for folder in folders for p in (ROOT / "vsbench" / folder).rglob("*.py"))


def test_the_import_rules_of_the_architecture_page_hold() -> None:
    page = (DOCS / "architecture.md").read_text()
    assert "## What may import what" in page
    everything = core("")
    assert len(everything) > 40  # the scan sees the core
    # The core imports no plugin.
    assert not breaches(everything, PLUGIN_PACKAGES)
    # Nothing but the command line imports the command modules.
    outside = [p for p in everything if "commands" not in p.parts and p.name != "cli.py"]
    assert not breaches(outside, ("vsbench.commands",))
    # Suites never import the leaderboard; training, servo, data and models never suites.
    assert not breaches(core("suites"), ("vsbench.leaderboard", "vsbench.commands"))
    lower = core("training", "servo", "data", "models")
    assert not breaches(lower, ("vsbench.suites", "vsbench.leaderboard", "vsbench.commands"))
    # A plugin imports no other plugin.
    for package in PLUGIN_PACKAGES:
        others = tuple(p for p in PLUGIN_PACKAGES if p != package)
        assert not breaches(sorted((ROOT / "plugins" / package).rglob("*.py")), others)


def test_the_import_scan_sees_nested_and_relative_imports() -> None:
    code = "def f():\n    from vsbench.leaderboard import table\n\nfrom . import runner\n"
    found = imported_modules(code, "vsbench.suites")
    assert {"vsbench.leaderboard", "vsbench.leaderboard.table", "vsbench.suites.runner"} <= found
    assert imported_modules("from ..errors import UsageError\n", "vsbench.suites") >= {
        "vsbench.errors"
    }


# --------------------------------------------------------------------------- docs/models.md


def test_the_backbone_of_the_models_page_works_and_its_error_is_shown(
    add_plugin: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch

    from vsbench.api import PluginError, UsageError, create_encoder, hookimpl
    from vsbench.models import factory

    page = (DOCS / "models.md").read_text()
    [block] = [b for b in fenced_blocks(page) if "(Backbone)" in b.code]
    assert not not_public(block.code)
    namespace: dict[str, object] = {}
    exec(compile(block.code, "models.md", "exec"), namespace)
    tiny = namespace["TinyNet"]

    class Unflattened(tiny):  # type: ignore[misc, valid-type]
        def build(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            stem, trunk = super().build(*args, **kwargs)
            return stem, trunk[:-1]

    def plugin(cls: type) -> ModuleType:
        module = ModuleType("vsbench_demo")

        @hookimpl
        def register_backbones(register):  # noqa: ANN001, ANN202
            register("tinynet", cls)

        module.register_backbones = register_backbones
        return module

    monkeypatch.setattr(factory, "_checked", set())
    add_plugin(plugin(tiny), "demo")
    pair = torch.rand(2, 3, SIZE, SIZE)
    for design, width in (("single", 64), ("siamese", 128), ("ours", 64)):
        assert tuple(create_encoder(f"{design}_tinynet")(pair, pair).shape) == (2, width)
    with pytest.raises(UsageError, match="loads no weights file"):
        create_encoder("ours_tinynet", __file__)

    from vsbench import plugins

    plugins.host().unregister_plugin("demo")  # the fixture unregisters the variant
    plugins.host().register_plugin(plugin(Unflattened), "demo")
    with pytest.raises(PluginError) as caught:
        create_encoder("ours_tinynet")
    assert one_line(f"vsbench: error: {caught.value}") in one_line(page)
