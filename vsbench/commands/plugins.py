"""`vsbench plugins list|show`: what the loaded plugins registered."""

from __future__ import annotations

import argparse
import dataclasses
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


def _annotation(param: inspect.Parameter) -> str:
    """A parameter's type as written; under ``from __future__ import annotations`` it is
    already a string, which ``formatannotation`` would quote. Unannotated: the default's type."""
    if param.annotation is param.empty:
        default = param.default
        return "" if default is param.empty or default is None else type(default).__name__
    if isinstance(param.annotation, str):
        return param.annotation
    return inspect.formatannotation(param.annotation)


def _keywords(
    function: Any, skip: tuple[str, ...], keyword_only: bool = False
) -> list[dict[str, str]]:
    """The named parameters of ``function`` (past ``self``) not in ``skip``, each with its type
    and default; ``keyword_only``: those after ``*`` alone."""
    wanted = (inspect.Parameter.KEYWORD_ONLY,)
    if not keyword_only:
        wanted += (inspect.Parameter.POSITIONAL_OR_KEYWORD,)
    params = []
    for name, param in list(inspect.signature(function).parameters.items())[1:]:
        if param.kind not in wanted or name in skip:
            continue
        params.append({"name": name, "type": _annotation(param), "default": _default(param)})
    return params


def _default(param: inspect.Parameter) -> str:
    return "" if param.default is param.empty else repr(param.default)


def _catch_all(function: Any) -> str | None:
    """The name of ``function``'s ``**kwargs`` parameter, if it has one."""
    for name, param in inspect.signature(function).parameters.items():
        if param.kind is param.VAR_KEYWORD:
            return name
    return None


def _parameters(cls: type) -> list[dict[str, str]]:
    return _keywords(cls.__init__, skip=())


def _own_doc(function: Any) -> str:
    """``function``'s own docstring (not one inherited from the base class), cleaned."""
    return inspect.cleandoc(function.__doc__) if function.__doc__ else ""


# What the suite runner passes to ``Method.fit`` itself: a cell's params.fit cannot set them.
FIT_SUPPLIED = ("data", "out", "profile", "encoder", "seed")


def _method_settings(cls: type) -> dict[str, Any]:
    """What a suite cell can set for a method: ``datasets`` (the training sets its ``fit``
    needs), the ``fit`` keyword settings (``params.fit``) and the keyword-only ``policy``
    options (``params.options``), read from the signatures; nothing is imported or run."""
    from vsbench.profiles import TrainingSchedule
    from vsbench.recipes import TRAINING_OPTIONS

    datasets = list(cls.datasets)
    fit_more = _catch_all(cls.fit)
    fit_settings = _keywords(cls.fit, skip=FIT_SUPPLIED)
    if fit_more and cls.fit_passes_settings_to is not None:
        # fit hands these to the function it names (train_switch_networks, say).
        passed_on = [
            {"name": name, "type": _annotation(param), "default": _default(param)}
            for name, param in inspect.signature(cls.fit_passes_settings_to).parameters.items()
            if param.kind is param.KEYWORD_ONLY
        ]
        own = {p["name"] for p in fit_settings}
        fit_settings += [p for p in passed_on if p["name"] not in own]
    return {
        "datasets": datasets,
        "fit_settings": fit_settings,
        # Method.fit passes further params.fit keys on to training (fields of the schedule).
        "fit_settings_more": fit_more,
        "training_settings": (
            [*TRAINING_OPTIONS, *(f.name for f in dataclasses.fields(TrainingSchedule))]
            if fit_more and datasets
            else []
        ),
        "fit_doc": _own_doc(cls.fit),
        "policy_options": _keywords(cls.policy, skip=("artifact",), keyword_only=True),
        "policy_options_more": _catch_all(cls.policy),
        "policy_doc": _own_doc(cls.policy),
        "recipes": {name: recipe.to_dict() for name, recipe in cls.recipes.items()},
    }


def _describe(entry: Any) -> dict[str, Any]:
    if entry.kind == "encoder":
        return {
            "kind": "encoder",
            "name": entry.name,
            "plugin": entry.plugin,
            "description": entry.description,
            "parts": [_describe(entry.fusion), _describe(entry.backbone)],
        }
    info = {
        "kind": entry.kind,
        "name": entry.name,
        "plugin": entry.plugin,
        "class": f"{entry.obj.__module__}.{entry.obj.__qualname__}",
        "doc": inspect.getdoc(entry.obj) or "",
        "parameters": _parameters(entry.obj),
    }
    if entry.kind == "method":
        info.update(_method_settings(entry.obj))
    return info


def _print_parameters(params: list[dict[str, str]], indent: str) -> None:
    for p in params:
        kind = f": {p['type']}" if p["type"] else ""
        default = f" = {p['default']}" if p["default"] else ""
        print(f"{indent}{p['name']}{kind}{default}")


def _print_doc(doc: str, indent: str) -> None:
    for line in doc.splitlines():
        print(f"{indent}{line}" if line else "")


def _print_method_settings(info: dict[str, Any], indent: str) -> None:
    inner = indent + "  "
    if info["datasets"]:
        print(
            f"{indent}datasets: {', '.join(info['datasets'])} (the training sets fit needs: "
            "lsd is a servo cell's train set, params.data gives the others)"
        )
    else:
        print(f"{indent}datasets: none (it trains nothing)")
    print(f"{indent}fit settings (a servo cell's params.fit):")
    _print_doc(info["fit_doc"], inner)
    _print_parameters(info["fit_settings"], inner)
    if info["training_settings"]:
        print(f"{inner}any training setting: {', '.join(info['training_settings'])}")
    elif info["fit_settings_more"] and info["fit_settings"]:
        print(f"{inner}any other keyword (**{info['fit_settings_more']})")
    elif not info["fit_settings"]:
        print(f"{inner}none")
    print(f"{indent}policy options (a servo cell's params.options):")
    _print_doc(info["policy_doc"], inner)
    _print_parameters(info["policy_options"], inner)
    if info["policy_options_more"]:
        more = "any other keyword" if info["policy_options"] else "any keyword"
        print(f"{inner}{more} (**{info['policy_options_more']}, passed on by the method)")
    elif not info["policy_options"]:
        print(f"{inner}none")
    print(f"{indent}recipes (a servo cell's recipe:, vsbench servo --recipe):")
    for name, recipe in info["recipes"].items():
        print(f"{inner}{name}: {recipe['description']}")
        for part in ("fit", "policy"):
            if recipe[part]:
                values = ", ".join(f"{k}={v}" for k, v in recipe[part].items())
                print(f"{inner}  {part}: {values}")


def _print_description(info: dict[str, Any], indent: str = "") -> None:
    print(f"{indent}{info['kind']} {info['name']}  (plugin {info['plugin']})")
    if "parts" in info:
        print(f"{indent}{info['description']}")
        for part in info["parts"]:
            print()
            _print_description(part, indent + "  ")
        return
    print(f"{indent}class: {info['class']}")
    _print_doc(info["doc"], indent + "  ")
    if info["parameters"]:
        print(f"{indent}parameters:")
        _print_parameters(info["parameters"], indent + "  ")
    if info["kind"] == "method":
        _print_method_settings(info, indent)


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
