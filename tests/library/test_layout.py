"""The package's layout: two houses (the library and the book's own code) and the door on top.

* the library (every module of ``ssmc`` outside ``ssmc.book``, except the application modules
  ``cli``, ``cli_map``, ``figures`` and ``__main__``) never imports ``ssmc.book`` or the application;
* nothing but the application imports the application;
* the Sontag-like nominal law is written once in the package source;
* no import cycle among the package's modules, function-level imports included;
* no file (package, tests, benchmarks, tools) reaches into another module's private names;
* every module has a docstring, and docs/architecture.md is generated from them.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "ssmc"


def _architecture():
    """``dev/architecture.py``, the generator of docs/architecture.md: the home of the module list
    and of the application's modules."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("architecture_for_tests", ROOT / "dev" / "architecture.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ARCHITECTURE = _architecture()
APP = set(ARCHITECTURE.APPLICATION)


def package_modules(root=ROOT):
    """``{dotted name: path}`` of every module of the package under ``root``."""
    return ARCHITECTURE.module_names(root)


def _imports(name, path):
    """Every module ``name`` imports (absolute names; relative imports resolved), at any depth."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found |= {f"{mod}.{a.name}" for a in node.names}
    return found


MODULES = package_modules()


def _is_book(mod):
    return mod == "ssmc.book" or mod.startswith("ssmc.book.")


@pytest.mark.parametrize("name", [m for m in MODULES if not _is_book(m) and m not in APP])
def test_library_never_imports_the_book_or_the_application(name):
    bad = {m for m in _imports(name, MODULES[name]) if _is_book(m) or m in APP}
    assert not bad, f"{name} imports {sorted(bad)}"


@pytest.mark.parametrize("name", [m for m in MODULES if m not in APP])
def test_only_the_application_imports_the_application(name):
    bad = {m for m in _imports(name, MODULES[name]) if m in APP}
    assert not bad, f"{name} imports {sorted(bad)}"


def test_the_import_walk_sees_relative_imports():
    # guard for the two tests above: they must be able to fail
    figs = _imports("ssmc.figures", MODULES["ssmc.figures"])
    assert "ssmc.book.example_runs" in figs and "ssmc.examples" in figs
    cons = _imports("ssmc.book.construction", MODULES["ssmc.book.construction"])
    assert "ssmc.energy" in cons and "ssmc.metrics" in cons


def test_the_sontag_formula_is_written_once():
    pattern = re.compile(r"sqrt\(\s*_?a\s*\*\s*_?a\s*\+\s*gamma")
    hits = [(p.relative_to(ROOT), i) for p in PKG.rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert len(hits) == 1, hits
    assert hits[0][0] == Path("ssmc/loop_template.py")


@pytest.mark.parametrize("name", [m for m in MODULES if m != "ssmc.__main__"])
def test_every_module_says_what_it_holds(name):
    doc = ast.get_docstring(ast.parse(MODULES[name].read_text()))
    assert doc and len(doc.split()) >= 5, f"{name}: no module docstring (docs/architecture.md is built from it)"


def test_the_architecture_page_is_generated_from_the_docstrings():
    assert (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8") == ARCHITECTURE.render(), \
        "docs/architecture.md is stale: run python dev/architecture.py"


def import_graph(modules=MODULES):
    """``{module: {ssmc modules it imports}}``, every import statement at any depth."""
    return {name: {m for m in _imports(name, path) if m in modules and m != name} for name, path in modules.items()}


def import_cycles(graph):
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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


def test_no_import_cycle():
    cycles = import_cycles(import_graph())
    assert not cycles, f"import cycles (function-level imports included): {cycles}"


def test_the_cycle_search_finds_a_cycle_hidden_in_a_function():
    # guard: the walk sees imports inside functions, and the search reports a two-module cycle
    assert "ssmc.cli_map" in _imports("ssmc.cli", MODULES["ssmc.cli"])     # imported inside a function
    graph = import_graph()
    graph["ssmc.errors"] = graph["ssmc.errors"] | {"ssmc.cli"}
    assert any("ssmc.cli" in c and "ssmc.errors" in c for c in import_cycles(graph))


def private_reaches(path, root=ROOT):
    """``(line, text)`` of every use of another module's private name in ``path``: ``from
    ssmc.x import _y``, ``x._y`` for an imported ssmc module ``x``, and ``obj._y`` where ``obj`` is
    not ``self`` or ``cls``, is not a module from outside the package, and ``_y`` is not a name
    this module defines (a function, class, attribute, variable or argument)."""
    tree = ast.parse(path.read_text())
    own = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            own.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
        elif isinstance(node, ast.arg):
            own.add(node.arg)
    outside, found = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            outside |= {(a.asname or a.name).split(".")[0] for a in node.names if not a.name.startswith("ssmc")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level or base.startswith("ssmc"):
                found += [(node.lineno, f"from {'.' * node.level}{base} import {a.name}") for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
            else:
                outside |= {a.asname or a.name for a in node.names}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.endswith("_"):
            v = node.value
            if isinstance(v, ast.Name) and (v.id in ("self", "cls") or v.id in outside):
                continue
            if node.attr not in own:
                found.append((node.lineno, ast.unparse(node)))
    return [(f"{path.relative_to(root) if path.is_relative_to(root) else path.name}:{line}", text)
            for line, text in found]


def py_files(root=ROOT):
    """Every Python file of the project under ``root``: the package, its tests, benchmarks and tools."""
    return sorted(p for d in ("ssmc", "tests", "benchmarks", "dev", ".ci") for p in (root / d).rglob("*.py"))


PY_FILES = py_files()


@pytest.mark.parametrize("path", PY_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_file_reaches_into_another_modules_private_names(path):
    found = private_reaches(path)
    assert not found, f"{path.relative_to(ROOT)} uses private names of other modules: {found}"


def test_the_private_name_walk_finds_a_reach(tmp_path):
    # guard: a module that reads another's private attribute, or imports a private name, is found
    fake = tmp_path / "fake.py"
    fake.write_text("from ssmc.codegen import _thing\nfrom . import metrics\n\n"
                    "def f(unsafe):\n    return unsafe._cache, metrics._tree(unsafe), self._own\n")
    found = [text for _, text in private_reaches(fake)]
    assert found == ["from ssmc.codegen import _thing", "unsafe._cache", "metrics._tree"]


def second_paths(path):
    """The names a module's ``__all__`` lists that it imports from another module of the package:
    a second path to a name whose home is elsewhere.  A package's ``__init__`` may list the names
    of its own submodules (``ssmc.codegen``: one home, the package)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    listed = []
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            listed = [e.value for e in node.value.elts]
    own_package = path.name == "__init__.py"
    imported = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level and not (own_package and node.level == 1):
            for a in node.names:
                imported[a.asname or a.name] = f"{'.' * node.level}{node.module}"
    return {name: imported[name] for name in listed if name in imported}


@pytest.mark.parametrize("path", sorted(p for p in (ROOT / "ssmc").rglob("*.py") if "book" not in p.parts),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_every_public_name_has_one_home(path):
    if path == ROOT / "ssmc" / "__init__.py":
        return                          # the lazy top-level API: every name resolves to its home module
    assert second_paths(path) == {}


def test_the_second_path_walk_finds_a_reexport(tmp_path):
    p = tmp_path / "facade.py"
    p.write_text('from .trajectory import Trajectory\n__all__ = ["simulate", "Trajectory"]\n')
    assert second_paths(p) == {"Trajectory": ".trajectory"}
