"""The plugin manager: builtins and third-party plugins both load through entry points.

Entry points in group ``vsbench`` name plugin modules. ``VSBENCH_DISABLE_PLUGINS`` (a comma
list of entry-point names) blocks plugins; ``VSBENCH_PLUGINS=builtin`` loads only the plugins
shipped in the vsbench distribution, and ``VSBENCH_PLUGINS=builtin,NAME,...`` adds the named
third-party ones (tests use this so that whatever happens to be installed stays out).
"""

from __future__ import annotations

import difflib
import inspect
import os
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import pluggy

from vsbench import hookspecs
from vsbench.errors import PluginError
from vsbench.methods import Method
from vsbench.models.backbone import Backbone
from vsbench.models.fusion import Fusion
from vsbench.models.head import Head
from vsbench.notices import notice
from vsbench.plans import TrainingPlan
from vsbench.registry import EncoderView, Registry
from vsbench.scenes import Scene
from vsbench.suites.executors import Executor

GROUP = "vsbench"
BUILTIN_DISTRIBUTION = "vsbench"

# kind -> (hook, base class); the order is the order of `vsbench plugins list`.
KINDS: dict[str, tuple[str, type]] = {
    "backbone": ("register_backbones", Backbone),
    "fusion": ("register_fusions", Fusion),
    "head": ("register_heads", Head),
    "method": ("register_methods", Method),
    "scene": ("register_scenes", Scene),
    "executor": ("register_executors", Executor),
}


@dataclass(frozen=True)
class SuitePath:
    path: Path
    plugin: str


@dataclass
class Registries:
    """Everything the loaded plugins registered."""

    by_kind: dict[str, Registry[Any]]
    suite_paths: list[SuitePath] = field(default_factory=list)
    training_plans: dict[str, TrainingPlan] = field(default_factory=dict)  # by method name
    plugins: dict[str, str] = field(default_factory=dict)  # name -> where it came from
    blocked: list[str] = field(default_factory=list)

    @property
    def encoders(self) -> EncoderView:
        return EncoderView(self.by_kind["fusion"], self.by_kind["backbone"])

    def __getitem__(self, kind: str) -> Any:
        if kind == "encoder":
            return self.encoders
        return self.by_kind[kind]

    @property
    def kinds(self) -> list[str]:
        return [*KINDS, "encoder"]


def _env_list(variable: str) -> list[str]:
    return [part.strip() for part in os.environ.get(variable, "").split(",") if part.strip()]


def _is_builtin(entry_point: metadata.EntryPoint) -> bool:
    dist = getattr(entry_point, "dist", None)
    return dist is not None and dist.metadata["Name"] == BUILTIN_DISTRIBUTION


def _wanted(entry_point: metadata.EntryPoint, selection: list[str]) -> bool:
    if not selection:
        return True
    return entry_point.name in selection or ("builtin" in selection and _is_builtin(entry_point))


class PluginHost:
    """Owns the pluggy manager and the registries it fills, built on first use."""

    def __init__(self) -> None:
        self.manager = pluggy.PluginManager(GROUP)
        self.manager.add_hookspecs(hookspecs)
        self._origins: dict[str, str] = {}
        self._blocked: list[str] = []
        self._registries: Registries | None = None
        self._entry_points_loaded = False

    def load_entry_points(self) -> None:
        blocked = set(_env_list("VSBENCH_DISABLE_PLUGINS"))
        selection = _env_list("VSBENCH_PLUGINS")
        for entry_point in metadata.entry_points(group=GROUP):
            if entry_point.name in blocked:
                self._blocked.append(entry_point.name)
                continue
            if not _wanted(entry_point, selection) or self.manager.has_plugin(entry_point.name):
                continue
            try:
                module = entry_point.load()
            except Exception as exc:
                raise PluginError(
                    f"plugin '{entry_point.name}' ({entry_point.value}) failed to import: "
                    f"{type(exc).__name__}: {exc} (skip it with "
                    f"VSBENCH_DISABLE_PLUGINS={entry_point.name})"
                ) from exc
            self.register_plugin(module, entry_point.name, origin=entry_point.value)
        self._entry_points_loaded = True

    def register_plugin(self, plugin: object, name: str, origin: str = "") -> None:
        """Add a plugin object by hand (tests use this for throwaway plugins)."""
        check_hook_functions(plugin, name)
        self.manager.register(plugin, name=name)
        self._origins[name] = origin or _origin(plugin)
        self._registries = None

    def unregister_plugin(self, name: str) -> None:
        self.manager.unregister(name=name)
        self._origins.pop(name, None)
        self._registries = None

    def registries(self) -> Registries:
        if not self._entry_points_loaded:
            self.load_entry_points()
        if self._registries is None:
            self._registries = self._collect()
        return self._registries

    def _collect(self) -> Registries:
        by_kind = {kind: Registry[Any](kind, base) for kind, (_, base) in KINDS.items()}
        result = Registries(by_kind, plugins=dict(self._origins), blocked=list(self._blocked))
        for kind, (hook_name, _) in KINDS.items():
            registry = by_kind[kind]
            for impl in self._impls(hook_name):

                def register(
                    name: str, obj: Any, _plugin: str = impl.plugin_name, _registry=registry
                ) -> None:
                    _registry.register(name, obj, plugin=_plugin)

                self._call(impl, hook_name, register)
        for impl in self._impls("register_suite_paths"):

            def register_path(path: Path, _plugin: str = impl.plugin_name) -> None:
                path = Path(path)
                if not path.is_dir():
                    raise PluginError(
                        f"plugin '{_plugin}' registered suite path {path}: no such folder"
                    )
                result.suite_paths.append(SuitePath(path, _plugin))

            self._call(impl, "register_suite_paths", register_path)
        planned_by: dict[str, str] = {}
        for impl in self._impls("register_training_plans"):

            def register_plan(method: str, plan: Any, _plugin: str = impl.plugin_name) -> None:
                if not callable(plan):
                    raise PluginError(
                        f"plugin '{_plugin}' registered training plan {plan!r} for method "
                        f"'{method}': a plan is a function plan(settings, *, profile, seed)"
                    )
                if method in result.training_plans:
                    raise PluginError(
                        f"plugin '{_plugin}' registered a training plan for method '{method}', "
                        f"which plugin '{planned_by[method]}' already planned"
                    )
                result.training_plans[method] = plan
                planned_by[method] = _plugin

            self._call(impl, "register_training_plans", register_plan)
        given = {entry.plugin for registry in by_kind.values() for entry in registry}
        given |= {suite_path.plugin for suite_path in result.suite_paths}
        given |= set(planned_by.values())
        for name in self._origins:
            if name not in given:
                notice(
                    f"plugin '{name}' ({self._origins[name]}) registered nothing: it has no "
                    "@hookimpl function that calls register (see docs/plugins.md)"
                )
        return result

    def _impls(self, hook_name: str) -> list[Any]:
        # pluggy calls the newest registration first; list plugins in registration order.
        return list(reversed(getattr(self.manager.hook, hook_name).get_hookimpls()))

    @staticmethod
    def _call(impl: Any, hook_name: str, register: Any) -> None:
        try:
            impl.function(register=register)
        except PluginError:
            raise
        except Exception as exc:
            raise PluginError(
                f"plugin '{impl.plugin_name}' raised in {hook_name}: {type(exc).__name__}: {exc} "
                f"(skip it with VSBENCH_DISABLE_PLUGINS={impl.plugin_name})"
            ) from exc


def check_hook_functions(plugin: object, name: str) -> None:
    """Refuse a plugin whose ``register_*`` functions pluggy would silently ignore: a name that
    is no hook (a typo, or a function marked ``@hookimpl``) or a hook function without
    ``@hookimpl``. Functions and methods are looked up as pluggy does (``dir``, ``getattr``),
    so a plugin object's methods are checked as well as a module's functions."""
    hooks = hookspecs.hook_names()
    for attribute in sorted(dir(plugin)):
        if not attribute.startswith("register_"):
            continue
        value = getattr(plugin, attribute, None)
        if not (inspect.isfunction(value) or inspect.ismethod(value)):
            continue
        marked = hasattr(value, f"{GROUP}_impl")
        if attribute not in hooks:
            close = _closest_hook(attribute, hooks)
            # An unmarked helper of the plugin's own with no hook-like name is left alone.
            if marked or (close and _defined_in(value, plugin)):
                hint = f"; did you mean {close}?" if close else ""
                raise PluginError(
                    f"plugin '{name}' defines {attribute}, which is not a vsbench hook{hint} "
                    f"(hooks: {', '.join(hooks)}; skip the plugin with "
                    f"VSBENCH_DISABLE_PLUGINS={name})"
                )
        elif not marked:
            raise PluginError(
                f"plugin '{name}': {attribute} lacks the @hookimpl decorator, so it would never "
                "be called (add `from vsbench.api import hookimpl` and put @hookimpl above it, "
                f"or skip the plugin with VSBENCH_DISABLE_PLUGINS={name})"
            )


def _closest_hook(attribute: str, hooks: list[str]) -> str | None:
    """The hook that ``attribute`` most likely misspells, if any; compared without the common
    ``register_`` prefix, which would make every name look close."""
    by_suffix = {hook.removeprefix("register_"): hook for hook in hooks}
    close = difflib.get_close_matches(attribute.removeprefix("register_"), list(by_suffix), n=1)
    return by_suffix[close[0]] if close else None


def _defined_in(function: Any, plugin: object) -> bool:
    """Whether ``function`` belongs to ``plugin`` (not a name it imported from elsewhere)."""
    module = getattr(plugin, "__name__", None) if inspect.ismodule(plugin) else None
    return module is None or getattr(function, "__module__", None) == module


def _origin(plugin: object) -> str:
    """Where a plugin added by hand comes from: its module's name, or its class."""
    if inspect.ismodule(plugin):
        return plugin.__name__
    cls = plugin if inspect.isclass(plugin) else type(plugin)
    return f"{cls.__module__}.{cls.__qualname__}"


_host: PluginHost | None = None


def host() -> PluginHost:
    """The process-wide plugin host."""
    global _host
    if _host is None:
        _host = PluginHost()
    return _host


def reset() -> None:
    """Forget loaded plugins so the next call reloads them (after changing the environment)."""
    global _host
    _host = None


def registries() -> Registries:
    """The registries of every loaded plugin."""
    return host().registries()


def get(kind: str, name: str) -> Any:
    """The entry of ``kind`` called ``name`` (``kind`` is singular: backbone, encoder, ...)."""
    return registries()[kind].get(name)


def training_plan(method: str) -> TrainingPlan | None:
    """The training plan registered for method ``method``, or None where it has none."""
    return registries().training_plans.get(method)


def plugin_files() -> dict[Path, str]:
    """Source file -> plugin, for the modules every registered class is defined in, and every
    file of a plugin that is a package; empty where the plugins cannot be loaded."""
    import sys

    from vsbench.errors import VsbenchError

    try:
        found = registries()
    except VsbenchError:
        return {}
    files: dict[Path, str] = {}
    for kind in KINDS:
        for entry in found[kind]:
            module = sys.modules.get(getattr(entry.obj, "__module__", ""))
            # The module's file, and those of the class's own functions (a class made where
            # its module is not importable by name still has them).
            candidates = [getattr(module, "__file__", None)] + [
                value.__code__.co_filename
                for value in vars(entry.obj).values()
                if inspect.isfunction(value)
            ]
            for file in filter(None, candidates):
                files[Path(file).resolve()] = entry.plugin
    for name, plugin in host().manager.list_name_plugin():
        file = getattr(plugin, "__file__", None)
        if file and Path(file).name == "__init__.py":
            for path in Path(file).resolve().parent.rglob("*.py"):
                files.setdefault(path, name)
    return files


def raising_plugin_frame(exc: BaseException) -> tuple[str, str, int] | None:
    """(plugin, file, line) of the innermost frame of a plugin's code in ``exc``'s traceback,
    or None where no plugin code raised it."""
    files = plugin_files()
    found = None
    tb = exc.__traceback__
    while tb is not None:
        path = Path(tb.tb_frame.f_code.co_filename).resolve()
        if path in files:
            found = (files[path], str(path), tb.tb_lineno)
        tb = tb.tb_next
    return found
