import json
import subprocess
import sys
import types

import pytest

from vsbench import hookimpl, plugins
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


def test_suite_path_must_exist(add_plugin, tmp_path):
    @hookimpl
    def register_suite_paths(register):
        register(tmp_path)
        register(tmp_path / "missing")

    add_plugin(types.SimpleNamespace(register_suite_paths=register_suite_paths), "suites")
    with pytest.raises(PluginError, match=r"plugin 'suites' registered suite path .*missing"):
        plugins.registries()
