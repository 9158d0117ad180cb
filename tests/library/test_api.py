"""The public API: ``import ssmc`` gives every public name, costs nothing and changes nothing.

A user program needs one ``ssmc`` import line (chapter 11's program is run by
``tests/book/test_own_system.py``; the README's example below).  The names of ``ssmc.__all__`` are
resolved on first use, so ``import ssmc`` alone imports no sympy, numpy or numba and writes no
file.
"""
from __future__ import annotations

import ast
import contextlib
import importlib
import inspect
import io
import json
import os
import pkgutil
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import ssmc

ROOT = Path(__file__).resolve().parents[2]


def test_import_ssmc_imports_nothing_else_and_writes_nothing(tmp_path):
    home, cache = tmp_path / "home", tmp_path / "cache"
    home.mkdir()
    code = ("import sys, json; import ssmc; "
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('ssmc', 'numpy', 'sympy', 'numba', 'scipy', 'matplotlib'))))")
    env = dict(os.environ, HOME=str(home), SSMC_CACHE_DIR=str(cache), MPLCONFIGDIR=str(tmp_path / "mpl"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    assert json.loads(out.stdout) == ["ssmc"]
    assert out.stderr == ""
    assert list(home.iterdir()) == [] and not cache.exists() and not (tmp_path / "mpl").exists()


@pytest.mark.parametrize("name", ssmc.__all__)
def test_every_public_name_resolves_to_a_documented_object(name):
    obj = getattr(ssmc, name)
    assert name in dir(ssmc)
    if name == "t":                                   # the time symbol, a sympy Symbol
        assert str(obj) == "t" and obj.is_real
        return
    assert obj.__name__ == name and obj.__module__.startswith("ssmc.")
    assert inspect.getdoc(obj) and len(inspect.getdoc(obj).split()) >= 5, f"ssmc.{name} has no docstring"


@pytest.mark.parametrize("name", [n for n in ssmc.__all__ if n != "t"])
def test_every_public_name_has_numpydoc_sections(name):
    obj = getattr(ssmc, name)
    doc = inspect.getdoc(obj)
    sections = {s for s in ("Parameters", "Attributes", "Returns", "Raises") if f"\n{s}\n{'-' * len(s)}\n" in doc}
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return                                        # SSMCError, SSMCWarning: a message, no arguments
    if inspect.isclass(obj):
        assert sections & {"Parameters", "Attributes"}, f"ssmc.{name}: no Parameters or Attributes section"
    else:
        assert {"Parameters", "Returns"} <= sections, f"ssmc.{name}: sections {sorted(sections)}"


#: The library's modules a user calls: every public function and class they define has numpydoc sections.
USER_MODULES = [
    "barrier", "batch", "certify", "checklist", "checks", "cluster", "continuous", "control", "design", "digits", "distance",
    "energy", "errors", "examples", "filippov", "filters", "general_plots", "hypotheses", "manifold", "manifold_checks", "maps",
    "memo", "metrics", "nominal_law", "paper", "paper_example2", "paper_example3", "paper_row", "paper_statements",
    "plotting", "problem", "projection", "sampling", "simulation", "sliding", "smoothness", "steps", "symbolic",
    "systems", "tables", "trajectory", "transient", "verdict", "zero_set",
]

#: The internal machinery a user never calls, left out of the numpydoc test, and why.
INTERNAL_MODULES = {
    "__main__": "the entry point of python -m ssmc: one call of ssmc.cli",
    "batch_cluster": "the Dask chunks of a batch, run by ssmc.batch.run_jobs",
    "batch_job": "the parallel driver's arrays and call, prepared by ssmc.batch and ssmc.maps",
    "cli": "the command line, used from a shell",
    "cli_common": "what the command line's commands share",
    "cli_map": "the command line's map command",
    "codegen_runtime": "the decorators the generated modules import",
    "figures": "the writer of the paper's figures, run by python -m ssmc figures",
    "files": "the package's own file writes (whole or not at all), made by plotting, memo, codegen and the CLI",
    "filippov_solver": "the stepping of ssmc.filippov.nominal_filippov",
    "loop_codes": "the codes the generated loop and the Python that reads it share",
    "loop_template": "the template of the generated code",
    "polygon": "the search of the Euler polygon between steps, run by simulate and the batches",
    "records": "what a run records within its memory budget, planned by simulate",
}


def test_every_module_is_user_facing_or_internal():
    modules = {m.name for m in pkgutil.iter_modules(ssmc.__path__) if not m.ispkg}
    assert modules == set(USER_MODULES) | set(INTERNAL_MODULES) and not set(USER_MODULES) & set(INTERNAL_MODULES)


def numpydoc_sections(doc):
    return {s for s in ("Parameters", "Attributes", "Returns", "Raises") if f"\n{s}\n{'-' * len(s)}\n" in (doc or "")}


def body_facts(fn):
    """Whether ``fn``'s own body (not a nested function's) returns or yields a value, and raises SSMCError."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    returns = raises = False
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        if isinstance(node, ast.Return) and node.value is not None and not (
                isinstance(node.value, ast.Constant) and node.value.value is None):
            returns = True
        if isinstance(node, (ast.Yield, ast.YieldFrom)):
            returns = True
        if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
            raises |= getattr(node.exc.func, "id", "") == "SSMCError"
        todo.extend(ast.iter_child_nodes(node))
    return returns, raises


def missing_sections(fn):
    """The sections ``fn``'s docstring lacks: Parameters if it takes any (besides self, cls), Returns if its
    body returns a value, Raises if its body raises SSMCError itself."""
    sections = numpydoc_sections(inspect.getdoc(fn))
    returns, raises = body_facts(fn)
    needed = {"Parameters"} if [p for p in inspect.signature(fn).parameters if p not in ("self", "cls")] else set()
    needed |= {"Returns"} if returns else set()
    needed |= {"Raises"} if raises else set()
    return needed - sections


@pytest.mark.parametrize("module", USER_MODULES)
def test_every_public_function_and_class_of_a_user_module_has_numpydoc_sections(module):
    mod = importlib.import_module(f"ssmc.{module}")
    lacking = {}
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
            continue                                  # private, or imported from elsewhere
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            if not numpydoc_sections(inspect.getdoc(obj)) & {"Parameters", "Attributes"}:
                lacking[name] = ["Parameters or Attributes"]
        elif inspect.isfunction(obj) and missing_sections(obj):
            lacking[name] = sorted(missing_sections(obj))
    assert lacking == {}, f"ssmc.{module}: sections missing {lacking}"


@pytest.mark.parametrize("name", [n for n in ssmc.__all__ if n[0].isupper() and not n.startswith("SSMC")])
def test_every_public_method_of_a_public_class_has_numpydoc_sections(name):
    cls = getattr(ssmc, name)
    assert inspect.isclass(cls)
    lacking = {}
    for attr in dir(cls):
        value = inspect.getattr_static(cls, attr)
        fn = value.__func__ if isinstance(value, (staticmethod, classmethod)) else value
        if attr.startswith("_") or not inspect.isfunction(fn):
            continue                                  # private, dunder, property or data
        if missing_sections(fn):
            lacking[attr] = sorted(missing_sections(fn))
    assert lacking == {}, f"ssmc.{name}: sections missing {lacking}"


def test_the_public_names_are_the_library_objects():
    from ssmc.simulation import simulate
    from ssmc.systems import t

    assert ssmc.simulate is simulate and ssmc.t is t
    assert ssmc.SSMCError is ssmc.errors.SSMCError and issubclass(ssmc.SSMCError, ValueError)


def test_submodules_are_reached_as_attributes():
    assert ssmc.plotting.__name__ == "ssmc.plotting"
    assert ssmc.examples.get("example2").system.n == 2
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        ssmc.simulat


def readme_example():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", text, re.S).group(1)


def test_the_readme_example_needs_one_ssmc_import_line():
    lines = [line for line in readme_example().splitlines() if re.match(r"\s*(import|from)\s+ssmc\b", line)]
    assert lines == ["import ssmc"]


@pytest.mark.slow
def test_the_readme_example_runs_and_prints_what_the_readme_says():
    out, ns = io.StringIO(), {}
    with contextlib.redirect_stdout(out):
        exec(compile(readme_example(), "README.md", "exec"), ns)
    failing = [line.split("  ")[0] for line in out.getvalue().splitlines() if " FAILS " in line]
    # the three rows the README names, and nothing else; yet the run is safe and converged
    assert failing == ["Assumption 1, item 4 (sampled): a < 0 where b = 0, off D0",
                       "Assumption 2: S_sf connected, with the origin", "g0 non-singular outside F"]
    assert ns["run"].summary.verdict == "safe and converged"
    assert "safe and converged - stayed out of [D]" in out.getvalue()
