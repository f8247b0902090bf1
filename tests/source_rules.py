"""The source tree's rules, as functions of a root folder (so a planted tree in ``tmp_path`` can prove them).

The installed package is one, ``optcal``; its folders: the core (``optcal/`` but ``optcal/app/``), the
planner (``planners/`` -> ``optcal.planners``), the reports (``reports/`` -> ``optcal.reports``) and the
application layer (``optcal/app/`` -> ``optcal.app``). A layer imports only the layers below it::

    app        optcal.app (and the facade's lazy calls: optcal/__init__.py, __main__.py)
    reports    optcal.reports       -> planners, core
    planners   optcal.planners      -> core
    core       optcal.* (the rest)  -> core

Read with ``ast``: every import, lazy (function-level) and relative ones included, and
``import_module("...")`` calls with a literal name.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

FOLDERS = {"optcal": "optcal", "planners": "optcal.planners", "reports": "optcal.reports"}
"""Top-level folder -> the installed package it becomes."""

BELOW = {
    "core": {"core"},
    "planners": {"core", "planners"},
    "reports": {"core", "planners", "reports"},
    "app": {"core", "planners", "reports", "app"},
}
"""The layers each layer may import."""

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80


@dataclass(frozen=True)
class Module:
    path: Path
    name: str
    """Installed module name, e.g. ``optcal.planners.pool.shared_workspace``."""
    tree: ast.Module
    lines: int


@dataclass(frozen=True)
class Import:
    module: str
    """The absolute module named (``from a.b import c`` gives ``a.b``)."""
    names: tuple[str, ...]
    """The names taken from it (``c``), empty for ``import a.b``."""
    lazy: bool
    """Inside a function (run on call, not on import)."""
    line: int
    type_only: bool = False
    """Under ``if TYPE_CHECKING:`` (read by a type checker, never run)."""


def modules(root: Path) -> list[Module]:
    """Every source file under ``root``'s folders, parsed; the parse of the same texts is reused (each
    rule scans the whole tree: one parse per process instead of one per rule)."""
    files = []
    for folder, package in FOLDERS.items():
        for path in sorted((root / folder).rglob("*.py")):
            parts = list(path.relative_to(root / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            files.append((path, ".".join([package, *parts]), path.read_text(encoding="utf-8")))
    return list(_parsed(tuple(files)))


@functools.lru_cache(maxsize=8)
def _parsed(files: tuple[tuple[Path, str, str], ...]) -> tuple[Module, ...]:
    """The modules of ``(path, name, text)`` triples: keyed by the texts themselves, so an edited file
    is parsed again."""
    return tuple(Module(path, name, ast.parse(text), len(text.splitlines())) for path, name, text in files)


def layer(name: str) -> str | None:
    """The layer of an installed module name; None outside the project."""
    if name in ("optcal", "optcal.__main__") or name == "optcal.app" or name.startswith("optcal.app."):
        return "app"
    for top, lay in (("optcal.planners", "planners"), ("optcal.reports", "reports")):
        if name == top or name.startswith(top + "."):
            return lay
    if name.startswith("optcal."):
        return "core"
    return None


def _function_nodes(tree: ast.Module) -> set[int]:
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            for sub in ast.walk(node):
                if sub is not node:
                    inside.add(id(sub))
    return inside


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    """The nodes under ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``)."""
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING":
            for stmt in node.body:
                inside |= {id(sub) for sub in ast.walk(stmt)}
    return inside


def imports(module: Module) -> Iterator[Import]:
    """Every import of a module, with absolute names (found once per parsed module)."""
    return iter(_imports_of(module))


@functools.lru_cache(maxsize=4096)
def _imports_of(module: Module) -> tuple[Import, ...]:
    return tuple(_scan_imports(module))


def _scan_imports(module: Module) -> Iterator[Import]:
    package = module.name.split(".")
    if module.path.name != "__init__.py":
        package = package[:-1]
    lazy_nodes = _function_nodes(module.tree)
    typing_nodes = _type_checking_nodes(module.tree)
    for node in ast.walk(module.tree):
        lazy = id(node) in lazy_nodes
        typed = id(node) in typing_nodes
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(alias.name, (), lazy, node.lineno, typed)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            yield Import(name, tuple(alias.name for alias in node.names), lazy, node.lineno, typed)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
            "import_module",
            "__import__",
        ):
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                yield Import(node.args[0].value, (), lazy, node.lineno)


def _targets(imp: Import, known: set[str]) -> set[str]:
    """The project modules an import loads: the module, and ``from package import submodule``."""
    out = {imp.module} & known
    out |= {f"{imp.module}.{n}" for n in imp.names} & known
    return out


def layer_violations(root: Path) -> list[str]:
    mods = modules(root)
    known = {m.name for m in mods}
    bad = []
    for m in mods:
        own = layer(m.name)
        # the package facades run whenever anything below them is imported: their eager imports
        # obey the layer of the package; only their lazy (PEP 562) calls may reach above it
        facade_layer = "core" if m.name == "optcal" else own
        for imp in imports(m):
            mine = own if (imp.lazy or m.name != "optcal") else facade_layer
            for target in _targets(imp, known) or ({imp.module} if layer(imp.module) else set()):
                theirs = layer(target)
                if theirs is not None and theirs not in BELOW[mine]:
                    bad.append(f"{m.path.relative_to(root)}:{imp.line} ({mine}) imports {target} ({theirs})")
    return bad


def long_modules(root: Path, limit: int = MAX_MODULE_LINES) -> list[str]:
    return [f"{m.path.relative_to(root)}: {m.lines} lines" for m in modules(root) if m.lines > limit]


def long_functions(root: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    bad = []
    for m in modules(root):
        for node in ast.walk(m.tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    bad.append(f"{m.path.relative_to(root)}:{node.lineno} {node.name}: {n} lines")
    return bad


def private_imports(root: Path) -> list[str]:
    """``from other_module import _name``: a private name used outside its module."""
    mods = modules(root)
    known = {m.name for m in mods}
    bad = []
    for m in mods:
        for imp in imports(m):
            if imp.module == m.name or imp.module not in known:
                continue
            for n in imp.names:
                if n.startswith("_") and not n.startswith("__") and f"{imp.module}.{n}" not in known:
                    bad.append(f"{m.path.relative_to(root)}:{imp.line} takes {imp.module}.{n}")
    return bad


def import_cycles(root: Path) -> list[list[str]]:
    """Circles in the graph of project imports that run: lazy ones included; a package's own lazy
    map and the imports under ``if TYPE_CHECKING:`` (for annotations, never run) aside."""
    mods = modules(root)
    known = {m.name for m in mods}
    graph: dict[str, set[str]] = {m.name: set() for m in mods}
    for m in mods:
        for imp in imports(m):
            for t in _targets(imp, known):
                if t != m.name and not imp.type_only and not (imp.lazy and m.path.name == "__init__.py"):
                    graph[m.name].add(t)
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out
