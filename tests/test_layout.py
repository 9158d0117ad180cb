"""The package's layout: two houses (the library and the book's own code) and the door on top.

* the library (every module of ``ssmc`` outside ``ssmc.book``, except the application modules
  ``cli``, ``cli_map``, ``figures`` and ``__main__``) never imports ``ssmc.book`` or the application;
* nothing but the application imports the application;
* the Sontag-like nominal law is written once in the package source;
* there is one closed loop: no hand-written copy of it;
* the README's module table lists every module, in a library group and a book group.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ssmc"
APP = {"ssmc.cli", "ssmc.cli_map", "ssmc.figures", "ssmc.__main__"}


def _modules():
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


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


MODULES = _modules()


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


def test_no_hand_written_closed_loop():
    for p in PKG.rglob("*.py"):
        assert "ClosedLoopRHS" not in p.read_text(), p


def test_readme_module_table_lists_every_module():
    text = (ROOT / "README.md").read_text()
    lib = text.split("### The library")[1].split("###")[0]
    book = text.split("### The book's own code")[1].split("##")[0]
    listed_lib = set(re.findall(r"^\| `([\w./]+)` \|", lib, re.M))
    listed_book = set(re.findall(r"^\| `([\w./]+)` \|", book, re.M))
    for mod in MODULES:
        if mod in ("ssmc", "ssmc.__main__", "ssmc.book.plots"):
            continue
        short = mod[len("ssmc."):]
        if mod in APP:
            assert f"`{short}`" in lib, f"{mod}: the README's library section does not name the application module"
        elif _is_book(mod):
            assert short in listed_book, f"{mod} missing from the README's book table"
        else:
            assert short in listed_lib, f"{mod} missing from the README's library table"
    assert not (listed_lib & listed_book)
