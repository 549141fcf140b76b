import json
import re
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

from vsbench import hookimpl, notices, plugins
from vsbench.errors import PluginError, UnknownNameError
from vsbench.models.backbone import Backbone


class Little(Backbone):
    """A backbone for plugin tests."""

    stem_channels = 4
    feature_channels = 8


def backbone_plugin(name: str, cls: type = Little) -> types.SimpleNamespace:
    @hookimpl
    def register_backbones(register):
        register(name, cls)

    return types.SimpleNamespace(register_backbones=register_backbones)


def test_builtins_load_through_entry_points(fresh_plugins):
    found = plugins.registries()
    assert found.plugins["builtin"] == "vsbench_builtin"
    assert {"builtin", "backbones", "methods", "mujoco"} <= set(found.plugins)


def test_fixture_plugin_is_discovered_through_entry_points(fixture_plugin_on_path, monkeypatch):
    monkeypatch.setenv("VSBENCH_PLUGINS", "builtin,fixture")
    entry = plugins.get("backbone", "tinynet")
    assert entry.plugin == "fixture"
    assert entry.obj.__module__ == "vsbench_fixture_plugin"
    assert plugins.get("head", "constant").plugin == "fixture"


def test_fixture_plugin_shows_in_cli_list(fixture_plugin_on_path, monkeypatch):
    monkeypatch.setenv("VSBENCH_PLUGINS", "builtin,fixture")
    done = subprocess.run(
        [sys.executable, "-m", "vsbench.cli", "plugins", "list", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    listing = json.loads(done.stdout)
    rows = {(row["kind"], row["name"]): row for row in listing["entries"]}
    assert rows[("backbone", "tinynet")]["plugin"] == "fixture"
    assert rows[("backbone", "tinynet")]["description"] == "A two-layer backbone for tests."
    assert listing["plugins"]["fixture"] == "vsbench_fixture_plugin"


def test_third_party_plugins_stay_out_when_only_builtins_are_wanted(fixture_plugin_on_path):
    assert "fixture" not in plugins.registries().plugins
    with pytest.raises(UnknownNameError):
        plugins.get("backbone", "tinynet")


def test_blocked_plugin_is_not_loaded(fixture_plugin_on_path, monkeypatch):
    monkeypatch.setenv("VSBENCH_PLUGINS", "builtin,fixture")
    monkeypatch.setenv("VSBENCH_DISABLE_PLUGINS", "fixture")
    found = plugins.registries()
    assert "fixture" not in found.plugins
    assert found.blocked == ["fixture"]
    assert "tinynet" not in found["backbone"]


def test_builtin_plugin_can_be_blocked(fresh_plugins, monkeypatch):
    monkeypatch.setenv("VSBENCH_DISABLE_PLUGINS", "mujoco, backbones")
    found = plugins.registries()
    assert "mujoco" not in found.plugins and "backbones" not in found.plugins
    assert sorted(found.blocked) == ["backbones", "mujoco"]


def test_plugin_that_fails_to_import_is_named(fixture_plugin_on_path, monkeypatch):
    monkeypatch.setenv("VSBENCH_PLUGINS", "builtin,broken")
    with pytest.raises(PluginError, match=r"plugin 'broken' .*failed to import: ImportError"):
        plugins.registries()


def test_duplicate_name_names_both_plugins(add_plugin):
    add_plugin(backbone_plugin("twin"), "first_plugin")
    add_plugin(backbone_plugin("twin"), "second_plugin")
    with pytest.raises(PluginError) as error:
        plugins.registries()
    message = str(error.value)
    assert "backbone 'twin' is registered twice" in message
    assert "'first_plugin'" in message and "'second_plugin'" in message


def test_plugin_that_raises_while_registering_is_named(add_plugin):
    @hookimpl
    def register_scenes(register):
        raise RuntimeError("scene assets missing")

    add_plugin(types.SimpleNamespace(register_scenes=register_scenes), "faulty")
    with pytest.raises(PluginError, match=r"plugin 'faulty' raised in register_scenes: Runtime"):
        plugins.registries()


def test_wrong_type_is_rejected(add_plugin):
    add_plugin(backbone_plugin("not_a_backbone", cls=dict), "sloppy")
    with pytest.raises(PluginError, match=r"expected a subclass of vsbench.models.backbone"):
        plugins.registries()


def test_bad_name_is_rejected(add_plugin):
    add_plugin(backbone_plugin("MyNet"), "shouty")
    with pytest.raises(PluginError, match=r"lowercase snake case"):
        plugins.registries()


def test_throwaway_plugin_registers_and_leaves(add_plugin):
    add_plugin(backbone_plugin("little"), "throwaway")
    entry = plugins.get("backbone", "little")
    assert entry.obj is Little and entry.plugin == "throwaway"
    plugins.host().unregister_plugin("throwaway")
    assert "little" not in plugins.registries()["backbone"]
    plugins.host().register_plugin(backbone_plugin("little"), "throwaway")


def plan_plugin(method: str, plan: object) -> types.SimpleNamespace:
    @hookimpl
    def register_training_plans(register):
        register(method, plan)

    return types.SimpleNamespace(register_training_plans=register_training_plans)


def test_a_training_plan_is_found_by_its_method(add_plugin):
    def plan(settings, *, profile, seed):
        return []

    assert plugins.training_plan("planned_method") is None
    add_plugin(plan_plugin("planned_method", plan), "planner")
    assert plugins.training_plan("planned_method") is plan
    # The builtins plan their learned methods and their classical ones.
    assert plugins.training_plan("cnn_switch") is not None
    assert plugins.training_plan("dvs")({}, profile=None, seed=0) == []


def test_a_plan_that_is_not_a_function_or_planned_twice_is_refused(add_plugin):
    add_plugin(plan_plugin("lsd_only", [1, 2]), "listy")
    with pytest.raises(PluginError, match=r"plugin 'listy' registered training plan \[1, 2\] for"):
        plugins.registries()
    plugins.host().unregister_plugin("listy")
    add_plugin(plan_plugin("lsd_only", lambda settings, *, profile, seed: []), "again")
    with pytest.raises(PluginError) as error:
        plugins.registries()
    # Both plugins named, whichever loaded first.
    message = re.fullmatch(
        r"plugin '(\w+)' registered a training plan for method 'lsd_only', which plugin "
        r"'(\w+)' already planned",
        str(error.value),
    )
    assert message is not None and set(message.groups()) == {"again", "methods"}


def test_suite_path_must_exist(add_plugin, tmp_path):
    @hookimpl
    def register_suite_paths(register):
        register(tmp_path)
        register(tmp_path / "missing")

    add_plugin(types.SimpleNamespace(register_suite_paths=register_suite_paths), "suites")
    with pytest.raises(PluginError, match=r"plugin 'suites' registered suite path .*missing"):
        plugins.registries()


# ------------------------------------------------------------- hook functions pluggy ignores


def entry_point_plugin(root: Path, monkeypatch: pytest.MonkeyPatch, name: str, source: str):
    """Install ``source`` as module ``vsbench_<name>_plugin`` of a distribution whose entry point
    in group ``vsbench`` is ``name``, found on sys.path here and by child processes."""
    module = f"vsbench_{name}_plugin"
    (root / module).mkdir(parents=True)
    (root / module / "__init__.py").write_text(textwrap.dedent(source))
    info = root / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[vsbench]\n{name} = {module}\n")
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", str(root))
    monkeypatch.setenv("VSBENCH_PLUGINS", f"builtin,{name}")


HOOKS = "(hooks: register_backbones, register_fusions, register_heads, register_methods, "


def test_a_misspelt_hook_is_one_line_with_did_you_mean(add_plugin):
    @hookimpl
    def register_backbone(register):
        register("little", Little)

    with pytest.raises(PluginError) as error:
        add_plugin(types.SimpleNamespace(register_backbone=register_backbone), "typo")
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(
        "plugin 'typo' defines register_backbone, which is not a vsbench hook; "
        "did you mean register_backbones? " + HOOKS
    )
    assert message.endswith("; skip the plugin with VSBENCH_DISABLE_PLUGINS=typo)")


def test_doctor_reports_a_plugins_mistake_and_still_runs_its_other_checks(add_plugin):
    from vsbench import doctor

    class Widthless(Little):
        feature_channels = None  # as if the author forgot it

    @hookimpl
    def register_backbones(register):
        register("widthless", Widthless)

    add_plugin(types.SimpleNamespace(register_backbones=register_backbones), "careless")
    checks = {check.name: check for check in doctor.run_checks()}
    assert checks["plugins"].status == "fail"
    assert "does not define feature_channels" in checks["plugins"].detail
    assert checks["plugins"].detail.endswith("VSBENCH_DISABLE_PLUGINS=careless)")
    assert {"torch", "rendering", "opencv"} <= set(checks)


def test_a_misspelt_hook_without_hookimpl_is_caught_too(add_plugin):
    def register_scene(register):
        pass

    with pytest.raises(PluginError, match=r"register_scene, .*did you mean register_scenes\?"):
        add_plugin(types.SimpleNamespace(register_scene=register_scene), "typo")


def test_a_hook_without_hookimpl_says_how_to_fix_it(add_plugin):
    def register_backbones(register):
        register("little", Little)

    with pytest.raises(PluginError) as error:
        add_plugin(types.SimpleNamespace(register_backbones=register_backbones), "unmarked")
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith("plugin 'unmarked': register_backbones lacks the @hookimpl")
    assert "from vsbench.api import hookimpl" in message


class ObjectPlugin:
    """A plugin object whose hooks are methods."""

    @hookimpl
    def register_backbone(self, register):
        register("little", Little)


class UnmarkedObjectPlugin:
    def register_heads(self, register):
        pass


@pytest.mark.parametrize(
    ("plugin", "expected"),
    [
        (ObjectPlugin(), r"defines register_backbone, .*did you mean register_backbones\?"),
        (UnmarkedObjectPlugin(), r"register_heads lacks the @hookimpl decorator"),
        (ObjectPlugin, r"defines register_backbone, .*did you mean register_backbones\?"),
    ],
)
def test_methods_of_a_plugin_object_are_checked(add_plugin, plugin, expected):
    with pytest.raises(PluginError, match=expected):
        add_plugin(plugin, "objects")


def test_a_helper_with_no_hook_like_name_is_left_alone(add_plugin):
    def register_all(register):
        register("little", Little)

    @hookimpl
    def register_backbones(register):
        register_all(register)

    add_plugin(
        types.SimpleNamespace(register_backbones=register_backbones, register_all=register_all),
        "helpers",
    )
    assert plugins.get("backbone", "little").plugin == "helpers"


def test_a_marked_function_that_is_no_hook_is_refused(add_plugin):
    @hookimpl
    def register_everything(register):
        pass

    with pytest.raises(PluginError, match=r"defines register_everything, which is not a vsbench"):
        add_plugin(types.SimpleNamespace(register_everything=register_everything), "marked")


def test_a_misspelt_hook_in_an_entry_point_module_stops_the_cli_in_one_line(
    fresh_plugins, tmp_path, monkeypatch
):
    source = """
        from vsbench.api import Backbone, hookimpl


        class Nothing(Backbone):
            stem_channels = 1
            feature_channels = 1


        @hookimpl
        def register_backbone(register):
            register("nothing", Nothing)
    """
    entry_point_plugin(tmp_path, monkeypatch, "misspelt", source)
    with pytest.raises(PluginError, match=r"plugin 'misspelt' defines register_backbone, "):
        plugins.registries()
    done = subprocess.run(
        [sys.executable, "-m", "vsbench.cli", "plugins", "list"], capture_output=True, text=True
    )
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.startswith(
        "vsbench: error: plugin 'misspelt' defines register_backbone, which is not a vsbench "
        "hook; did you mean register_backbones?"
    )
    assert done.stderr.count("\n") == 1


# ------------------------------------------------------------------ plugins that give nothing


def test_a_plugin_that_registers_nothing_gets_one_notice(add_plugin, capsys):
    @hookimpl
    def register_scenes(register):
        pass  # forgot to call register

    add_plugin(types.SimpleNamespace(register_scenes=register_scenes), "idle")
    add_plugin(backbone_plugin("little"), "busy")
    notices.forget()
    capsys.readouterr()
    plugins.registries()
    assert capsys.readouterr().err == (
        "vsbench: plugin 'idle' (types.SimpleNamespace) registered nothing: it has no "
        "@hookimpl function that calls register (see docs/plugins.md)\n"
    )
    add_plugin(backbone_plugin("little_too"), "later")  # the registries are collected again
    assert "little_too" in plugins.registries()["backbone"]
    assert capsys.readouterr().err == ""  # shown once a process


def test_an_entry_point_plugin_that_registers_nothing_is_named_with_its_module(
    fresh_plugins, tmp_path, monkeypatch
):
    entry_point_plugin(tmp_path, monkeypatch, "empty", '"""A plugin with no hooks yet."""\n')
    done = subprocess.run(
        [sys.executable, "-m", "vsbench.cli", "plugins", "list", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stderr == (
        "vsbench: plugin 'empty' (vsbench_empty_plugin) registered nothing: it has no "
        "@hookimpl function that calls register (see docs/plugins.md)\n"
    )
    assert json.loads(done.stdout)["plugins"]["empty"] == "vsbench_empty_plugin"


# ------------------------------------------------------------- a method's name is its own


def test_a_method_that_inherits_another_methods_name_is_refused(add_plugin):
    from vsbench_methods.single_network import LsdOnly

    class MyLsd(LsdOnly):
        """An LSD-only variant that forgot its name."""

    @hookimpl
    def register_methods(register):
        register("my_lsd", MyLsd)

    add_plugin(types.SimpleNamespace(register_methods=register_methods), "variants")
    with pytest.raises(PluginError) as error:
        plugins.registries()
    message = str(error.value)
    assert "\n" not in message
    assert message == (
        "plugin 'variants' registered method 'my_lsd' as "
        f"{MyLsd.__qualname__}, whose name is 'lsd_only' (set in "
        "vsbench_methods.single_network.LsdOnly); add name = 'my_lsd' to class "
        f"{MyLsd.__qualname__}"
    )
