"""The import graph of dsest as it installs has no cycle (#23).

Every module of the installed layout (``pyproject.toml``'s ``packages`` and
``package-dir``: ``cli/report.py`` is ``dsest.cli.report``) is parsed with :mod:`ast`,
not imported. An edge ``a -> b`` is an import of dsest module ``b`` that runs when ``a``
is imported: a statement at module level (also inside a module-level ``if``, ``try``,
``with`` or class body), not one inside a function, and not under ``if TYPE_CHECKING:``.
Importing ``b`` also runs its parent packages' ``__init__``, so those are edges too.
A cycle is a strongly connected component of more than one node.

Three graphs are checked: the modules; the packages (``dsest.estimators``,
``dsest.stats``, …; a module of the root package is a node of its own); and the modules
with the imports inside functions too (a function-local import can hide a cycle that a
module-level one would show). What remains today is listed, each with the issue that
breaks it; a listed cycle that is gone must leave the list.
"""

from __future__ import annotations

import ast
import functools
import tomllib
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Cycles between modules through module-level imports: none.
KNOWN_MODULE_CYCLES: tuple[tuple[frozenset[str], str], ...] = ()

#: Cycles between packages through module-level imports: none.
KNOWN_PACKAGE_CYCLES: tuple[tuple[frozenset[str], str], ...] = ()

#: Cycles between modules once function-local imports count: none (list one with its issue).
KNOWN_FUNCTION_CYCLES: tuple[tuple[frozenset[str], str], ...] = ()

Graph = dict[str, set[str]]


def module_files() -> dict[str, Path]:
    """Every module of the installed layout: dotted name -> source file."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    tool = config["tool"]["setuptools"]
    package_dir: dict[str, str] = tool["package-dir"]
    out: dict[str, Path] = {}
    for package in tool["packages"]:
        # As setuptools: the longest mapped prefix, the rest of the name as folders below it.
        prefix = max(
            (p for p in package_dir if package == p or package.startswith(p + ".")), key=len
        )
        folder = ROOT / package_dir[prefix]
        rest = package[len(prefix) :].lstrip(".")
        if rest:
            folder = folder.joinpath(*rest.split("."))
        for src in sorted(folder.glob("*.py")):
            out[package if src.stem == "__init__" else f"{package}.{src.stem}"] = src
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(body: list[ast.stmt], functions: bool) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements of ``body`` that run when the module is imported (with
    ``functions``: also those inside functions, when they are called)."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                yield from _imports(node.body, functions)
            yield from _imports(node.orelse, functions)
        elif isinstance(node, ast.Try):
            for block in (node.body, *(h.body for h in node.handlers), node.orelse, node.finalbody):
                yield from _imports(block, functions)
        elif isinstance(node, ast.With | ast.ClassDef | ast.For | ast.While):
            yield from _imports(node.body, functions)
        elif functions and isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield from _imports(node.body, functions)


@functools.cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), str(path))


def _with_parents(name: str, modules: dict[str, Path]) -> set[str]:
    """``name`` and the packages above it, those that are dsest modules."""
    parts = name.split(".")
    return {m for m in (".".join(parts[:i]) for i in range(1, len(parts) + 1)) if m in modules}


def import_graph(modules: dict[str, Path], functions: bool = False) -> Graph:
    """module -> the dsest modules its import runs (see the module docstring); with
    ``functions``, also those its functions import."""
    graph: Graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in _imports(_tree(path).body, functions):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    targets |= _with_parents(alias.name, modules)
                continue
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join([*parts[: len(parts) - node.level + 1], *([base] if base else [])])
            targets |= _with_parents(base, modules)
            for alias in node.names:  # ``from package import module``
                targets |= _with_parents(f"{base}.{alias.name}", modules)
        # A package's __init__ importing from itself (``from dsest import errors`` in
        # dsest/__init__.py) is no cycle.
        graph[name] = targets - {name}
    return graph


def package_of(module: str) -> str:
    """The package a module belongs to in the package graph: ``dsest.X`` (``dsest.jobs``,
    ``dsest.ingest`` for ``dsest.ingest.readers.csv``), a root module itself."""
    return ".".join(module.split(".")[:2])


def package_graph(graph: Graph) -> Graph:
    """``graph`` with each module replaced by its :func:`package_of`."""
    out: Graph = {}
    for name, targets in graph.items():
        mine = package_of(name)
        out.setdefault(mine, set()).update(package_of(t) for t in targets)
    return {name: targets - {name} for name, targets in out.items()}


def cycles(graph: Graph) -> list[frozenset[str]]:
    """The strongly connected components of ``graph`` with more than one node (Tarjan's
    algorithm, iterative), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)

    for root in sorted(graph):
        if root in index:
            continue
        visit(root)
        work = [(root, iter(sorted(graph[root])))]
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    visit(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return sorted(found, key=sorted)


def _check(
    found: list[frozenset[str]], known: tuple[tuple[frozenset[str], str], ...], what: str
) -> None:
    listed = {cycle for cycle, _ in known}
    unexpected = [sorted(c) for c in found if c not in listed]
    assert unexpected == [], f"import cycles between dsest {what}: {unexpected}"
    gone = [(sorted(c), issue) for c, issue in known if c not in found]
    assert gone == [], f"these listed cycles are gone; take them off the list: {gone}"


def test_the_installed_layout_is_found():
    modules = module_files()
    for name in (
        "dsest",
        "dsest.api",
        "dsest.jobs",
        "dsest.jobs.report",
        "dsest.cli.main",
        "dsest.ingest.readers",
        "dsest.ingest.synth.config",
        "dsest.reports.html",
    ):
        assert name in modules, name
    assert modules["dsest.cli.main"] == ROOT / "cli" / "main.py"
    sources = {
        p
        for folder in ("dsest", "cli", "ingest", "estimators", "stats", "reports")
        for p in (ROOT / folder).rglob("*.py")
    }
    assert set(modules.values()) == sources


def test_the_graph_has_the_imports_that_run_at_import():
    modules = module_files()
    graph = import_graph(modules)
    assert "dsest.tableio" in graph["dsest.jobs.estimate"]
    assert "dsest" in graph["dsest.jobs.estimate"]  # the parent package's __init__ runs
    # dsest/__init__ imports dsest.api under TYPE_CHECKING only (and lazily otherwise)
    assert "dsest.api" not in graph["dsest"]
    # the CLI imports its jobs inside the commands (start-up time): no module-level edge ...
    assert not any(t.startswith("dsest.jobs") for t in graph["dsest.cli.info"])
    # ... but a function-local one
    assert "dsest.jobs.info" in import_graph(modules, functions=True)["dsest.cli.info"]


def test_cycles_and_packages():
    graph = {
        "a": {"b"},
        "b": {"c"},
        "c": {"a", "d"},
        "d": set(),
        "e": {"d"},
        "f": {"g"},
        "g": {"f"},
    }
    assert cycles(graph) == [frozenset("abc"), frozenset("fg")]
    assert package_of("dsest.ingest.readers.csv") == "dsest.ingest"
    assert package_of("dsest.tableio") == "dsest.tableio"
    assert package_graph({"dsest.stats.a": {"dsest.stats.b", "dsest.errors"}}) == {
        "dsest.stats": {"dsest.errors"}
    }


def test_no_import_cycle_between_modules():
    _check(cycles(import_graph(module_files())), KNOWN_MODULE_CYCLES, "modules")


def test_no_import_cycle_between_packages():
    _check(cycles(package_graph(import_graph(module_files()))), KNOWN_PACKAGE_CYCLES, "packages")


def test_no_import_cycle_through_function_local_imports():
    _check(
        cycles(import_graph(module_files(), functions=True)),
        KNOWN_FUNCTION_CYCLES,
        "modules (function-local imports included)",
    )
