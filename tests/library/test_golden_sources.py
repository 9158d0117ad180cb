"""The generated loop, byte for byte: the source :func:`ssmc.codegen.generate_source` writes for the
paper's two examples and the three-input system equals the golden file kept in ``tests/golden/``.

The golden files are the safety net of any rework of the generator (as pydy keeps its expected
generated code): a refactoring must leave them unchanged, and a change that means to alter the
loop shows its diff here and rewrites them with ``python dev/golden_sources.py --write``.
"""
from __future__ import annotations

import difflib
import importlib.util
from pathlib import Path

import pytest

from ssmc import codegen

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("golden_sources", ROOT / "dev" / "golden_sources.py")
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)


@pytest.mark.parametrize("name", ["example2", "example3", "three_inputs"])
def test_the_generated_source_is_the_golden_one(name):
    text = codegen.generate_source(golden.cases()[name]())
    path = golden.golden_path(name)
    expected = path.read_text()
    if text != expected:
        diff = difflib.unified_diff(expected.splitlines(), text.splitlines(), f"tests/golden/{path.name}",
                                    "generated now", lineterm="", n=2)
        shown = "\n".join(list(diff)[:60])
        pytest.fail(f"the generated loop of {name} differs from {path.relative_to(ROOT)}; if that is intended, "
                    f"review the diff and run `python dev/golden_sources.py --write`\n{shown}")
    # the golden text is a whole module: it parses, and it is what the cache's file holds after its seal
    compile(expected, path.name, "exec")
