"""The public API: ``import ssmc`` gives every public name, costs nothing and changes nothing.

A user program needs one ``ssmc`` import line (chapter 11's program is run by
``tests/book/test_own_system.py``; the README's example below).  The names of ``ssmc.__all__`` are
resolved on first use, so ``import ssmc`` alone imports no sympy, numpy or numba and writes no
file.
"""
from __future__ import annotations

import contextlib
import inspect
import io
import json
import os
import re
import subprocess
import sys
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
