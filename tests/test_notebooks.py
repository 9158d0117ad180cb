"""Thin notebooks: a chapter narrates, derives, calls ``ssmc`` and shows.

* no function or class is defined in a notebook (logic lives in ``ssmc/`` or ``ssmc/book/``);
* a code cell has at most 15 lines, except a cell tagged ``user-program`` (chapter 11's
  complete program for a user's own system, which is the point of that chapter);
* a notebook imports nothing from the package's old module names.
"""
from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
NOTEBOOKS = sorted(BOOK.glob("*.ipynb"))
MAX_LINES = 15


def _code_cells(path):
    nb = json.loads(path.read_text())
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            yield i, cell, "".join(cell["source"])


def _parse(src):
    # IPython magics are not Python: comment them out for the parser
    return ast.parse("\n".join("#" + line[1:] if line.startswith(("%", "!")) else line for line in src.split("\n")))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 11


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_function_defined_in_a_notebook(path):
    bad = []
    for i, _, src in _code_cells(path):
        for node in ast.walk(_parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                bad.append(f"cell {i}: {node.name}")
    assert not bad, f"{path.name} defines {bad}; move them to ssmc/book/"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_code_cells_are_short(path):
    long = [(i, len(src.rstrip().splitlines())) for i, cell, src in _code_cells(path)
            if "user-program" not in cell.get("metadata", {}).get("tags", [])
            and len(src.rstrip().splitlines()) > MAX_LINES]
    assert not long, f"{path.name}: cells (index, lines) longer than {MAX_LINES} lines: {long}"


def test_only_chapter_11_has_a_user_program():
    tagged = [(p.name, i) for p in NOTEBOOKS for i, cell, _ in _code_cells(p)
              if "user-program" in cell.get("metadata", {}).get("tags", [])]
    assert [name for name, _ in tagged] == ["11_own_system.ipynb"], tagged


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_old_module_names(path):
    text = "\n".join(src for _, _, src in _code_cells(path))
    for old in ("ssmc.analysis", "ssmc.studies", "ssmc.robustness", "import analysis", "import studies",
                "robustness as rfig", "plotting import theory", "PaperExample"):
        assert old not in text, f"{path.name} uses {old!r}"
