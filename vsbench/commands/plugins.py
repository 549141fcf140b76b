"""`vsbench plugins list|show`: what the loaded plugins registered."""

from __future__ import annotations

import argparse
import inspect
import json
from typing import Any


def _print_json(data: Any) -> None:
    print(json.dumps(data, indent=2, default=str))


def _entry_row(entry: Any) -> dict[str, str]:
    return {
        "kind": entry.kind,
        "name": entry.name,
        "plugin": entry.plugin,
        "description": entry.description,
    }


def cmd_plugins_list(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from vsbench import plugins
    from vsbench.registry import check_kind

    found = plugins.registries()
    kinds = [check_kind(args.kind, found.kinds)] if args.kind else found.kinds
    rows = [_entry_row(e) for kind in kinds for e in found[kind].entries(args.pattern)]
    if args.json:
        _print_json({"entries": rows, "plugins": found.plugins, "blocked": found.blocked})
        return 0
    table = Table("kind", "name", "plugin", "description", box=None, pad_edge=False)
    for row in rows:
        table.add_row(row["kind"], row["name"], row["plugin"], row["description"])
    console = Console(width=max(Console().width, 120))
    console.print(table)
    loaded = ", ".join(f"{name} ({origin})" for name, origin in found.plugins.items())
    console.print(f"\nplugins: {loaded or 'none'}", highlight=False)
    if found.blocked:
        blocked = ", ".join(found.blocked)
        console.print(f"blocked by VSBENCH_DISABLE_PLUGINS: {blocked}", highlight=False)
    return 0


def _parameters(cls: type) -> list[dict[str, str]]:
    signature = inspect.signature(cls.__init__)
    params = []
    for name, param in list(signature.parameters.items())[1:]:
        if param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
            continue
        default = "" if param.default is param.empty else repr(param.default)
        annotation = (
            "" if param.annotation is param.empty else inspect.formatannotation(param.annotation)
        )
        params.append({"name": name, "type": annotation, "default": default})
    return params


def _describe(entry: Any) -> dict[str, Any]:
    if entry.kind == "encoder":
        return {
            "kind": "encoder",
            "name": entry.name,
            "plugin": entry.plugin,
            "description": entry.description,
            "parts": [_describe(entry.fusion), _describe(entry.backbone)],
        }
    return {
        "kind": entry.kind,
        "name": entry.name,
        "plugin": entry.plugin,
        "class": f"{entry.obj.__module__}.{entry.obj.__qualname__}",
        "doc": inspect.getdoc(entry.obj) or "",
        "parameters": _parameters(entry.obj),
    }


def _print_description(info: dict[str, Any], indent: str = "") -> None:
    print(f"{indent}{info['kind']} {info['name']}  (plugin {info['plugin']})")
    if "parts" in info:
        print(f"{indent}{info['description']}")
        for part in info["parts"]:
            print()
            _print_description(part, indent + "  ")
        return
    print(f"{indent}class: {info['class']}")
    for line in info["doc"].splitlines():
        print(f"{indent}  {line}" if line else "")
    if info["parameters"]:
        print(f"{indent}parameters:")
        for p in info["parameters"]:
            kind = f": {p['type']}" if p["type"] else ""
            default = f" = {p['default']}" if p["default"] else ""
            print(f"{indent}  {p['name']}{kind}{default}")


def cmd_plugins_show(args: argparse.Namespace) -> int:
    from vsbench import plugins
    from vsbench.registry import check_kind

    found = plugins.registries()
    entry = found[check_kind(args.kind, found.kinds)].get(args.name)
    info = _describe(entry)
    if args.json:
        _print_json(info)
    else:
        _print_description(info)
    return 0


def add_commands(commands: argparse._SubParsersAction) -> None:
    plugins_parser = commands.add_parser("plugins", help="list and inspect registered plugins")
    plugin_commands = plugins_parser.add_subparsers(dest="plugins_command", required=True)
    listing = plugin_commands.add_parser("list", help="every registered thing, by kind")
    listing.add_argument("pattern", nargs="?", default="*", help="wildcard, e.g. 'ours_*'")
    listing.add_argument("--kind", help="only this kind (backbone, encoder, scene, ...)")
    listing.add_argument("--json", action="store_true", help="machine-readable output")
    listing.set_defaults(handler=cmd_plugins_list)
    show = plugin_commands.add_parser("show", help="one registered thing in full")
    show.add_argument("kind")
    show.add_argument("name")
    show.add_argument("--json", action="store_true", help="machine-readable output")
    show.set_defaults(handler=cmd_plugins_show)
