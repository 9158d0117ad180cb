"""The house's measures, reproducibly: ``python dev/house_measures.py [--json] [--root DIR]``.

* module sizes: lines of every module of ``ssmc`` outside ``ssmc.book``, and those over 450,
  with and without their docstrings (numpydoc on every public function grows the former);
* function sizes: code lines (no docstring, comments or blank lines) of every function, and
  those over 60;
* import cycles among the package's modules, function-level imports included, and uses of
  another module's private names (the walks of ``tests/library/test_layout.py``);
* README lines and words;
* visible code cells (no tag of ``tests/book/test_notebooks.py``'s ``HIDDEN``) among all
  code cells of ``book/*.ipynb``;
* glued values (myst-nb ``glue``) and those a page quotes (a ``{glue...}`` role or directive);
* lines of ``ssmc/book/``.
"""
from __future__ import annotations

import ast
import importlib.util
import io
import json
import re
import sys
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if "--root" in sys.argv:                  # measure another checkout (e.g. an older commit's worktree)
    ROOT = Path(sys.argv[sys.argv.index("--root") + 1]).resolve()


def _test_module(name):
    """``tests/<layer>/<name>.py`` of this checkout, whose walks and rules the measures reuse."""
    path, = (Path(__file__).resolve().parents[1] / "tests").glob(f"*/{name}.py")
    spec = importlib.util.spec_from_file_location(f"{name}_for_measures", path)
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT))
    spec.loader.exec_module(mod)
    return mod


def code_lines(source, node):
    """Lines of ``node`` that hold code: no blank line, comment or docstring."""
    doc = ast.get_docstring(node, clean=False)
    skip = set()
    if doc is not None and node.body and isinstance(node.body[0], ast.Expr):
        skip = set(range(node.body[0].lineno, node.body[0].end_lineno + 1))
    lines = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                        tokenize.ENDMARKER):
            continue
        for ln in range(tok.start[0], tok.end[0] + 1):
            if node.lineno <= ln <= node.end_lineno and ln not in skip:
                lines.add(ln)
    return len(lines)


def docstring_lines(source):
    """Lines of the module's, its classes' and its functions' docstrings."""
    n = 0
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and \
                ast.get_docstring(node, clean=False) is not None:
            n += node.body[0].end_lineno - node.body[0].lineno + 1
    return n


def measures():
    lib = {p: p.read_text(encoding="utf-8") for p in sorted((ROOT / "ssmc").rglob("*.py")) if "book" not in p.parts}
    sizes = {str(p.relative_to(ROOT)): len(t.splitlines()) for p, t in lib.items()}
    undocumented = {str(p.relative_to(ROOT)): len(t.splitlines()) - docstring_lines(t) for p, t in lib.items()}
    funcs = {}
    for p, text in lib.items():
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                funcs[f"{p.relative_to(ROOT)}:{node.lineno}:{node.name}"] = code_lines(text, node)
    layout = _test_module("test_layout")
    hidden = _test_module("test_notebooks").HIDDEN
    reaches = [r for path in layout.py_files(ROOT) for r in layout.private_reaches(path, ROOT)]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    cells = visible = 0
    for nb in sorted((ROOT / "book").glob("*.ipynb")):
        for c in json.loads(nb.read_text(encoding="utf-8"))["cells"]:
            if c["cell_type"] == "code":
                cells += 1
                visible += not (hidden & set(c.get("metadata", {}).get("tags", [])))
    glued = quoted = 0
    unquoted = {}
    for nb in sorted((ROOT / "book").glob("*.ipynb")):
        names, refs = set(), set()
        for c in json.loads(nb.read_text(encoding="utf-8"))["cells"]:
            if c["cell_type"] == "markdown":
                refs |= set(re.findall(r"\{glue(?::\w+)?\}[`\s]*([^\s`:]+)", "".join(c["source"])))
            for o in c.get("outputs", []):
                names.add(o.get("metadata", {}).get("scrapbook", {}).get("name"))
        names.discard(None)
        glued, quoted = glued + len(names), quoted + len(names & refs)
        unquoted[nb.name] = sorted(names - refs)
    book_lines = sum(len(p.read_text(encoding="utf-8").splitlines()) for p in (ROOT / "ssmc" / "book").rglob("*.py"))
    return {
        "largest_module": max(sizes.items(), key=lambda kv: kv[1]),
        "modules_over_450_lines": sorted(k for k, v in sizes.items() if v > 450),
        "largest_module_without_docstrings": max(undocumented.items(), key=lambda kv: kv[1]),
        "modules_over_450_lines_without_docstrings": sorted(k for k, v in undocumented.items() if v > 450),
        "largest_function": max(funcs.items(), key=lambda kv: kv[1]),
        "functions_over_60_code_lines": len([v for v in funcs.values() if v > 60]),
        "import_cycles": layout.import_cycles(layout.import_graph(layout.package_modules(ROOT))),
        "private_reaches": reaches,
        "readme_lines": len(readme.splitlines()),
        "readme_words": len(readme.split()),
        "visible_code_cells": visible,
        "code_cells": cells,
        "glued_values": glued,
        "glued_values_quoted_by_a_page": quoted,
        "ssmc_book_lines": book_lines,
        "glued_values_unquoted": unquoted,
    }


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    m = measures()
    if "--json" in argv:
        print(json.dumps(m, indent=1))
        return 0
    unquoted = m.pop("glued_values_unquoted")
    if "--unquoted" in argv:        # the glued values no page quotes, per notebook
        for nb, keys in unquoted.items():
            print(f"{nb}: {len(keys)}: {' '.join(keys)}")
        return 0
    for k, v in m.items():
        print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
