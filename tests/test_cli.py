import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from vsbench import __version__, hookimpl
from vsbench.allocator import OPT_OUT, TUNABLES, runs_on_glibc
from vsbench.cli import main
from vsbench.models.backbone import Backbone


def run_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "vsbench.cli", *args], capture_output=True, text=True, env=env
    )


def test_help_says_what_vsbench_is_without_docstring_markup(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # as argparse wraps it at any width
    assert "visual servoing" in text and "Start with: vsbench suite list" in text
    assert "``" not in text


def test_version(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"vsbench {__version__}"


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["plugins", "show", "gadget", "x"], "unknown kind 'gadget'"),
        (["plugins", "show", "backbone", "no_such_net"], "unknown backbone 'no_such_net'"),
        (["plugins", "list", "--kind", "scenes"], "did you mean scene?"),
        (["plugins", "frobnicate"], "invalid choice: 'frobnicate'"),
        (["no-such-command"], "invalid choice: 'no-such-command'"),
        (["plugins", "show", "scene"], "the following arguments are required: name"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, expected):
    done = run_cli(*args)
    assert done.returncode == 2
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("vsbench: error: ")
    assert expected in lines[0]


def test_a_bad_flag_value_names_the_flag_once(capsys):
    assert main(["suite", "run", "smoke", "--seeds", "0"]) == 2
    error = capsys.readouterr().err.strip()
    assert error == (
        "vsbench: error: vsbench suite run: --seeds must be a positive integer, got '0' "
        "(see vsbench suite run --help)"
    )
    # argparse's own messages keep their "argument" prefix: the flag is named once there.
    assert main(["suite", "run", "smoke", "--jobs"]) == 2
    assert "argument --jobs: expected one argument" in capsys.readouterr().err


def test_missing_command_exits_2(capsys):
    assert main([]) == 2
    assert "required: COMMAND" in capsys.readouterr().err


def test_plugins_list_json_has_every_kind_field(capsys):
    assert main(["plugins", "list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert set(listing) == {"entries", "plugins", "blocked"}
    assert "builtin" in listing["plugins"]
    for row in listing["entries"]:
        assert set(row) == {"kind", "name", "plugin", "description"}


def test_plugins_list_table_names_loaded_plugins(capsys):
    assert main(["plugins", "list"]) == 0
    out = capsys.readouterr().out
    assert "kind" in out and "plugin" in out
    assert "builtin (vsbench_builtin)" in out


def test_plugins_show_prints_doc_and_parameters(add_plugin, capsys):
    class Configurable(Backbone):
        """A backbone with knobs.

        It has a longer explanation too.
        """

        stem_channels, feature_channels = 4, 8

        def __init__(self, width: int = 8, depth: int = 2) -> None:
            self.width, self.depth = width, depth

    @hookimpl
    def register_backbones(register):
        register("configurable", Configurable)

    add_plugin(types.SimpleNamespace(register_backbones=register_backbones), "knobs")
    assert main(["plugins", "show", "backbone", "configurable"]) == 0
    out = capsys.readouterr().out
    assert "backbone configurable  (plugin knobs)" in out
    assert "It has a longer explanation too." in out
    assert "width: int = 8" in out and "depth: int = 2" in out
    assert main(["plugins", "show", "backbone", "configurable", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [p["name"] for p in info["parameters"]] == ["width", "depth"]


def test_doctor_reports_a_working_offscreen_renderer_and_the_commands_malloc_settings():
    # Without malloc settings of its own, the command restarts itself with vsbench's.
    env = {k: v for k, v in os.environ.items() if k not in ("GLIBC_TUNABLES", OPT_OUT)}
    done = run_cli("doctor", "--json", env=env)
    checks = {check["name"]: check for check in json.loads(done.stdout)}
    assert checks["rendering"]["status"] == "ok", checks["rendering"]["detail"]
    assert checks["torch"]["status"] == "ok"
    assert checks["robosuite"]["status"] in {"ok", "warn"}
    if runs_on_glibc():
        assert TUNABLES in checks["malloc"]["detail"]
    else:
        assert checks["malloc"]["detail"].startswith("not glibc")
    assert done.returncode == 0


def test_a_plugins_exception_is_one_line_naming_the_plugin_and_its_code(add_plugin, capsys):
    import inspect

    from vsbench.api import Method

    class Raiser(Method):
        name = "raiser"

        def fit(self, data, out, **settings):
            raise AssertionError("not fitted here")

        def policy(self, artifact, **options):
            raise ValueError("a policy with the wrong input size\nsecond line")

    @hookimpl
    def register_methods(register):
        register("raiser", Raiser)

    add_plugin(types.SimpleNamespace(register_methods=register_methods), "careless")
    code = main(["servo", "--method", "raiser", "--episodes", "1", "--steps", "1"])
    err = capsys.readouterr().err
    source, first = inspect.getsourcelines(Raiser.policy)
    raising = first + len(source) - 1  # the raise is the policy's last line
    assert code == 1
    assert err == (
        "vsbench: error: plugin 'careless' raised ValueError: a policy with the wrong input "
        f"size ({Path(__file__).resolve()}:{raising}; VSBENCH_TRACEBACK=1 shows the traceback)\n"
    )


def test_an_exception_of_vsbench_itself_keeps_its_traceback(monkeypatch) -> None:
    from vsbench.commands import plugins as plugin_commands

    def broken(args):
        raise RuntimeError("a bug in vsbench")

    monkeypatch.setattr(plugin_commands, "cmd_plugins_list", broken)
    with pytest.raises(RuntimeError, match="a bug in vsbench"):
        main(["plugins", "list"])
