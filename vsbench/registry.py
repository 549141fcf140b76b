"""Named registries: register with a type check, get with did-you-mean, list with wildcards."""

from __future__ import annotations

import difflib
import fnmatch
import inspect
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from vsbench.errors import PluginError, UnknownNameError, UsageError, did_you_mean

T = TypeVar("T")
NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")


def first_doc_line(obj: Any) -> str:
    """The first line of an object's docstring, or an empty string."""
    doc = inspect.getdoc(obj) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One registered thing: its kind, name, the class itself and the plugin that gave it."""

    kind: str
    name: str
    obj: T
    plugin: str

    @property
    def description(self) -> str:
        return first_doc_line(self.obj)


def missing_parts(cls: type, base: type) -> list[str]:
    """What ``cls`` leaves out of ``base.required``: an attribute it lacks or a method it
    inherits from ``base`` unchanged."""
    missing = []
    for name in getattr(base, "required", ()):
        value = getattr(cls, name, None)
        if value is None or (name in vars(base) and value is vars(base)[name]):
            missing.append(name)
    return missing


def in_words(names: tuple[str, ...]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return " and ".join([", ".join(names[:-1]), names[-1]]) if len(names) > 1 else names[0]


def where_defined(cls: type) -> str:
    """`` (file:line)`` of a class's source, or nothing where it has none."""
    try:
        file = inspect.getsourcefile(cls)
        line = inspect.getsourcelines(cls)[1]
    except (OSError, TypeError):
        return ""
    return f" ({file}:{line})" if file else ""


def unknown_name_error(kind: str, name: str, known: list[str]) -> UnknownNameError:
    """The one-line error for a name that is not registered, with the closest names."""
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    listing = f"vsbench plugins list --kind {kind}"
    return UnknownNameError(f"unknown {kind} '{name}'{hint} (list them with: {listing})")


class Registry(Generic[T]):
    """Classes of one kind, by name. ``base`` is the class every entry must subclass."""

    def __init__(self, kind: str, base: type) -> None:
        self.kind = kind
        self.base = base
        self._entries: dict[str, Entry[T]] = {}

    def register(self, name: str, obj: Any, *, plugin: str) -> None:
        """Add ``obj`` under ``name``; reject bad names, wrong types and duplicates."""
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise PluginError(
                f"plugin '{plugin}' registered {self.kind} name {name!r}: "
                "names are lowercase snake case ([a-z][a-z0-9_]*)"
            )
        if not (inspect.isclass(obj) and issubclass(obj, self.base)):
            raise PluginError(
                f"plugin '{plugin}' registered {self.kind} '{name}' as {obj!r}: "
                f"expected a subclass of {self.base.__module__}.{self.base.__qualname__}"
            )
        if hasattr(self.base, "name") and getattr(obj, "name", None) != name:
            # A method writes its name into every artifact, so it must be the registered one.
            owner = next(
                (f"{c.__module__}.{c.__qualname__}" for c in obj.__mro__ if "name" in vars(c)),
                "its base",
            )
            raise PluginError(
                f"plugin '{plugin}' registered {self.kind} '{name}' as {obj.__qualname__}, whose "
                f"name is {getattr(obj, 'name', None)!r} (set in {owner}); add "
                f"name = {name!r} to class {obj.__qualname__}"
            )
        missing = missing_parts(obj, self.base)
        if missing:
            raise PluginError(
                f"plugin '{plugin}' registered {self.kind} '{name}' as {obj.__qualname__}"
                f"{where_defined(obj)}, which does not define {' or '.join(missing)}: a "
                f"{self.base.__qualname__} must define {in_words(self.base.required)} (skip "
                f"the plugin with VSBENCH_DISABLE_PLUGINS={plugin})"
            )
        if name in self._entries:
            other = self._entries[name].plugin
            raise PluginError(
                f"{self.kind} '{name}' is registered twice: by plugin '{other}' and by "
                f"plugin '{plugin}' (block one with VSBENCH_DISABLE_PLUGINS={plugin})"
            )
        self._entries[name] = Entry(self.kind, name, obj, plugin)

    def get(self, name: str) -> Entry[T]:
        """The entry called ``name``; an unknown name raises with the closest names."""
        try:
            return self._entries[name]
        except KeyError:
            raise unknown_name_error(self.kind, name, self.names()) from None

    def names(self, pattern: str = "*") -> list[str]:
        """Sorted names matching a shell-style wildcard pattern such as ``"ours_*"``."""
        return sorted(n for n in self._entries if fnmatch.fnmatchcase(n, pattern))

    def entries(self, pattern: str = "*") -> list[Entry[T]]:
        return [self._entries[n] for n in self.names(pattern)]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[Entry[T]]:
        return iter(self.entries())

    def __len__(self) -> int:
        return len(self._entries)


@dataclass(frozen=True)
class EncoderEntry:
    """An encoder ``<fusion>_<backbone>``: the pair of classes that builds it."""

    name: str
    fusion: Entry[Any]
    backbone: Entry[Any]

    kind = "encoder"

    @property
    def plugin(self) -> str:
        plugins = dict.fromkeys([self.fusion.plugin, self.backbone.plugin])
        return "+".join(plugins)

    @property
    def description(self) -> str:
        return f"{self.backbone.name} backbone with {self.fusion.name} fusion"


class EncoderView:
    """Encoders are not registered: every fusion design applies to every backbone."""

    kind = "encoder"

    def __init__(self, fusions: Registry[Any], backbones: Registry[Any]) -> None:
        self.fusions = fusions
        self.backbones = backbones

    def names(self, pattern: str = "*") -> list[str]:
        names = (f"{f}_{b}" for f in self.fusions.names() for b in self.backbones.names())
        return sorted(n for n in names if fnmatch.fnmatchcase(n, pattern))

    def entries(self, pattern: str = "*") -> list[EncoderEntry]:
        return [self.get(n) for n in self.names(pattern)]

    def get(self, name: str) -> EncoderEntry:
        for fusion in self.fusions.names():
            backbone = name.removeprefix(f"{fusion}_")
            if backbone != name and backbone in self.backbones:
                return EncoderEntry(name, self.fusions.get(fusion), self.backbones.get(backbone))
        raise unknown_name_error("encoder", name, self.names())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.names()


def check_kind(kind: str, kinds: list[str]) -> str:
    """``kind`` if it is one of ``kinds``, else a one-line error listing them."""
    if kind not in kinds:
        hint = did_you_mean(kind.rstrip("s"), kinds)
        raise UsageError(f"unknown kind '{kind}'{hint} (allowed: {', '.join(kinds)})")
    return kind
