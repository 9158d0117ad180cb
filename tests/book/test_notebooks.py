"""Short cells: a chapter narrates, derives, calls ``ssmc`` and shows.

A code cell has at most 15 lines (a cell may define the small function it teaches), except a
cell tagged ``user-program``: chapter 11's complete program for a user's own system, which is
the point of that chapter.  A cell the reader sees has lines of at most 80 characters, what
fits the page at 1300 px without a scroll bar.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[2] / "book"
NOTEBOOKS = sorted(BOOK.glob("*.ipynb"))
MAX_LINES = 15
#: Characters per line of a code cell the book shows: what fits the page at 1300 px.
MAX_WIDTH = 80
#: Tags that hide a cell's code from the reader.
HIDDEN = {"hide-input", "remove-input", "remove-cell", "hide-cell"}


def _code_cells(path):
    nb = json.loads(path.read_text())
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            yield i, cell, "".join(cell["source"])


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 11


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
def test_visible_code_fits_the_page(path):
    wide = [(i, len(line)) for i, cell, src in _code_cells(path)
            if not HIDDEN & set(cell.get("metadata", {}).get("tags", []))
            for line in src.splitlines() if len(line) > MAX_WIDTH]
    assert not wide, f"{path.name}: visible code lines (cell, characters) wider than {MAX_WIDTH}: {wide}"
