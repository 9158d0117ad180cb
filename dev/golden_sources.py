#!/usr/bin/env python3
"""Write the golden generated sources of ``tests/golden/`` (what ``tests/library/test_golden_sources.py`` diffs).

    .venv/bin/python dev/golden_sources.py           # say which differ from the generator's output
    .venv/bin/python dev/golden_sources.py --write   # rewrite them (review the diff first)

The generated loop of each case (:func:`ssmc.codegen.generate_source`): the paper's two
examples and the three-input system of ``tests/three_inputs.py``.  The text is sympy's printing
of the symbolic problem pasted into the template, the same on every machine; a refactoring of
the generator must leave it byte for byte unchanged, and a change that means to alter it shows
its diff here.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

GOLDEN = ROOT / "tests" / "golden"


def cases():
    """``{name: manifold builder}`` of the golden sources."""
    from ssmc import examples
    from three_inputs import three_input_problem

    return {"example2": lambda: examples.get("example2").manifold,
            "example3": lambda: examples.get("example3").manifold,
            "three_inputs": lambda: three_input_problem()["manifold"]}


def golden_path(name):
    return GOLDEN / f"{name}.py.golden"


def main(argv=None):
    from ssmc import codegen

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--write", action="store_true", help="rewrite the golden files")
    args = ap.parse_args(argv)
    GOLDEN.mkdir(parents=True, exist_ok=True)
    status = 0
    for name, build in cases().items():
        text = codegen.generate_source(build())
        path = golden_path(name)
        same = path.is_file() and path.read_text() == text
        if args.write and not same:
            path.write_text(text)
        print(f"{'same' if same else ('written' if args.write else 'DIFFERS')}  {path.relative_to(ROOT)}  "
              f"({len(text.splitlines())} lines)")
        status |= not (same or args.write)
    return status


if __name__ == "__main__":
    sys.exit(main())
