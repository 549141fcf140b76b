"""Code identities: what a cached result's code was, as a hash that only what runs can change.

A module's identity hashes its syntax tree with docstrings dropped and no line numbers, so a
comment, a docstring, a blank line or a reformat gives the same identity and any change to
what runs gives a new one. The identity of some root modules covers their import closure:
every module they import, in functions too, inside vsbench and inside the roots' own top-level
packages (a plugin's package), with ``from vsbench.api import X`` followed to the module that
defines X. Core modules that only present or orchestrate (``vsbench.core_modules``) are left
out and not followed. Imports under ``if TYPE_CHECKING:`` never run and are not followed.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import sys
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path
from typing import Any

from vsbench.errors import UsageError

CORE = "vsbench"
# Modules that only re-export names: an import from them is followed to the defining module.
RE_EXPORTING = ("vsbench.api",)


class CodeIdentityError(UsageError):
    """A module whose code cannot be found or parsed for hashing."""


def module_of(obj: Any) -> str:
    """The module that defines ``obj`` (a class, a function, a bound method, a partial, an
    instance of a class)."""
    target = getattr(obj, "func", obj)  # functools.partial
    target = getattr(target, "__func__", target)  # bound methods
    name = getattr(target, "__module__", None)
    if not isinstance(name, str):
        name = type(target).__module__
    return name


def source_file(name: str) -> Path:
    """The file module ``name`` is loaded from; a CodeIdentityError where there is none."""
    module = sys.modules.get(name)
    file = getattr(module, "__file__", None) if module is not None else None
    if not file:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError) as exc:
            raise CodeIdentityError(f"cannot find the code of module {name}: {exc}") from None
        file = spec.origin if spec is not None and spec.has_location else None
    if not file or not Path(file).is_file():
        raise CodeIdentityError(f"cannot find the code of module {name}: it has no source file")
    return Path(file)


def _is_package(name: str) -> bool:
    return source_file(name).name == "__init__.py"


def _without_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                node.body = body[1:] or [ast.Pass()]
    return tree


@lru_cache(maxsize=4096)
def _parsed(path: Path, mtime_ns: int, size: int) -> tuple[str, ast.Module]:
    """(identity, tree) of one source file; cached per file version."""
    data = path.read_bytes()
    if path.suffix != ".py":  # a compiled extension: its bytes are what runs
        return hashlib.sha256(data).hexdigest()[:16], ast.Module(body=[], type_ignores=[])
    try:
        tree = ast.parse(data, filename=str(path))
    except (SyntaxError, ValueError) as exc:
        line = f" line {exc.lineno}" if getattr(exc, "lineno", None) else ""
        raise CodeIdentityError(f"cannot parse {path}{line} for its code identity: {exc}") from None
    # One tree for both uses: a docstring holds no import.
    dumped = ast.dump(_without_docstrings(tree), include_attributes=False)
    return hashlib.sha256(dumped.encode()).hexdigest()[:16], tree


def _load(name: str) -> tuple[str, ast.Module]:
    path = source_file(name)
    stat = path.stat()
    return _parsed(path, stat.st_mtime_ns, stat.st_size)


def module_identity(name: str) -> str:
    """A hash of module ``name``'s normalized code."""
    return _load(name)[0]


def _type_checking_only(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_nodes(tree: ast.AST) -> Iterable[ast.Import | ast.ImportFrom]:
    """Every import statement that may run, at any depth."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _type_checking_only(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


@lru_cache(maxsize=16)
def _re_exports(name: str) -> dict[str, str]:
    """Name -> defining module of a re-exporting module: its ``from M import X`` lines and its
    ``_LAZY`` table of names loaded on first use."""
    found: dict[str, str] = {}
    for node in _load(name)[1].body:
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                found[alias.asname or alias.name] = node.module
        targets = []
        if isinstance(node, ast.AnnAssign):
            targets, value = [node.target], node.value
        elif isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        if any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in targets):
            found.update(ast.literal_eval(value))
    return found


def _submodule(package: str, name: str) -> str | None:
    """``package.name`` where that is a module of package ``package``, else None."""
    try:
        init = source_file(package)
    except CodeIdentityError:
        return None
    if init.name != "__init__.py":
        return None
    folder = init.parent
    if (folder / f"{name}.py").is_file() or (folder / name / "__init__.py").is_file():
        return f"{package}.{name}"
    return None


def imported_modules(name: str, followed: Iterable[str]) -> set[str]:
    """The modules module ``name`` imports from the top-level packages ``followed``."""
    followed = set(followed)
    package = name if _is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()
    for node in _import_nodes(_load(name)[1]):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if _top(a.name) in followed)
            continue
        if node.level:
            parts = package.split(".")
            base_parts = parts[: len(parts) - node.level + 1]
            base = ".".join([*base_parts, node.module] if node.module else base_parts)
        else:
            base = node.module or ""
        if _top(base) not in followed:
            continue
        for alias in node.names:
            if base in RE_EXPORTING:
                found.add(_re_exports(base).get(alias.name, base))
            else:
                found.add(_submodule(base, alias.name) or base)
    return found


def _top(name: str) -> str:
    return name.partition(".")[0]


def _core_kind(name: str) -> str:
    from vsbench.core_modules import COMPUTING, ORCHESTRATING

    if name in COMPUTING:
        return "computing"
    if name in ORCHESTRATING:
        return "orchestrating"
    raise CodeIdentityError(
        f"core module {name} is in neither list of vsbench.core_modules (COMPUTING or "
        "ORCHESTRATING): add it to the one that fits"
    )


def code_identity(roots: Iterable[str]) -> dict[str, str]:
    """What keys a cached result by the code that computed it: module -> identity over the
    import closure of ``roots`` (see the module docstring)."""
    roots = sorted(set(roots))
    followed = {CORE} | {_top(root) for root in roots}
    identities: dict[str, str] = {}
    seen: set[str] = set()
    stack = list(roots)
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        if _top(name) == CORE and _core_kind(name) == "orchestrating":
            continue
        identities[name] = module_identity(name)
        stack.extend(m for m in imported_modules(name, followed) if m not in seen)
    return dict(sorted(identities.items()))


def is_current(recorded: dict[str, str]) -> bool:
    """Whether every module of a recorded closure still has the identity it had. The modules a
    closure holds follow from their code, so the same identities mean the same closure."""
    try:
        return all(module_identity(name) == identity for name, identity in recorded.items())
    except CodeIdentityError:
        return False


def clear_cache() -> None:
    """Forget parsed files (tests that edit a module within one process)."""
    _parsed.cache_clear()
    _re_exports.cache_clear()
