"""The status page: what the book was built with, and how its stored outputs are verified.

The exact pins of ``requirements.txt`` (:func:`pinned_packages`, :func:`pins_table`,
:func:`key_versions`), the oldest Python they install on (:func:`python_floor`), the flags of
``make nbval`` (:func:`nbval_flags`) and the counts of the digits study (:func:`digits_study`):
everything is read from the repository's own files, so the page cannot drift from them.
"""
from __future__ import annotations

import json
import re
from importlib import metadata
from pathlib import Path

from ..errors import SSMCError
from ..tables import markdown_table

ROOT = Path(__file__).resolve().parents[2]
_PIN = re.compile(r"^([A-Za-z0-9_.\-]+)(?:\[[^\]]*\])?==([^\s;#]+)")


def _canonical(name):
    return re.sub(r"[-_.]+", "-", name).lower()


def pinned_packages(requirements=None):
    """``[(name, pinned version, installed version or None)]`` for every ``name==version`` line
    of ``requirements`` (default: the repository's ``requirements.txt``), in file order.  A line
    that is neither a pin, a comment, blank nor ``-e .`` is refused: the book promises exact pins."""
    path = Path(requirements) if requirements is not None else ROOT / "requirements.txt"
    out = []
    for no, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line or line == "-e .":
            continue
        m = _PIN.match(line)
        if not m:
            raise SSMCError(f"{path.name}:{no}: {raw.strip()!r} is not an exact pin (name==version); "
                            "pin it with == so the book can be rebuilt as it was")
        try:
            installed = metadata.version(m[1])
        except metadata.PackageNotFoundError:
            installed = None
        out.append((m[1], m[2], installed))
    return out


def pins_table(pins=None, columns=2):
    """The pins as a Markdown table of ``columns`` (package, version) pairs per row, and the
    packages whose installed version differs from its pin (empty in the pinned environment)."""
    pins = pinned_packages() if pins is None else pins
    differ = [f"{n} (pinned {p}, installed {i or 'none'})" for n, p, i in pins
              if i is None or _canonical(i) != _canonical(p)]
    rows = []
    for k in range(0, len(pins), columns):
        row = {}
        for j, (name, pin, _) in enumerate(pins[k:k + columns]):
            row[f"p{j}"], row[f"v{j}"] = f"`{name}`", pin
        rows.append(row)
    cols = [c for j in range(columns) for c in ((f"p{j}", "package"), (f"v{j}", "version"))]
    return markdown_table(rows, cols), differ


def nbval_flags(makefile=None):
    """The value of ``NBVAL_FLAGS`` in the ``Makefile`` (continuation lines joined)."""
    path = Path(makefile) if makefile is not None else ROOT / "Makefile"
    text = path.read_text(encoding="utf-8").replace("\\\n", " ")
    m = re.search(r"^NBVAL_FLAGS\s*\?=\s*(.+)$", text, re.M)
    if not m:
        raise SSMCError(f"{path.name}: no NBVAL_FLAGS line; the status page quotes it")
    return " ".join(m[1].split())


#: The packages whose versions a reader most needs to reproduce the numbers and the pages.
KEY_PACKAGES = ("numpy", "scipy", "sympy", "numba", "llvmlite", "matplotlib", "contourpy", "dask", "distributed",
                "jupyter-book", "sphinx", "myst-nb", "nbval")


def key_versions(pins=None):
    """``"numpy 2.x.y, scipy ..."``: the pinned versions of :data:`KEY_PACKAGES`, in that order
    (a key package missing from the pins is refused)."""
    pins = pinned_packages() if pins is None else pins
    by = {_canonical(n): v for n, v, _ in pins}
    missing = [k for k in KEY_PACKAGES if _canonical(k) not in by]
    if missing:
        raise SSMCError(f"requirements.txt pins none of {missing}; the status page lists them")
    return ", ".join(f"{k} {by[_canonical(k)]}" for k in KEY_PACKAGES)


def _lower_bound(spec):
    """The ``>=`` lower bound of a ``Requires-Python`` specifier as a tuple (None if it has none)."""
    m = re.search(r">=\s*(\d+(?:\.\d+)*)", spec or "")
    return tuple(int(p) for p in m[1].split(".")) if m else None


def python_floor(pins=None, pyproject=None):
    """``(version, packages, requires_python)``: the highest ``Requires-Python`` lower bound of the
    installed pins, the packages that set it, and ``pyproject.toml``'s, refused if it is lower."""
    pins = pinned_packages() if pins is None else pins
    best, who = (0,), []
    for name, _, installed in pins:
        b = None if installed is None else _lower_bound(metadata.metadata(name).get("Requires-Python"))
        if b is not None and b > best:
            best, who = b, [name]
        elif b is not None and b == best:
            who.append(name)
    text = Path(pyproject or ROOT / "pyproject.toml").read_text(encoding="utf-8")
    m = re.search(r'^requires-python\s*=\s*"([^"]+)"', text, re.M)
    own = m[1] if m else None
    if _lower_bound(own) is None or _lower_bound(own) < best:
        raise SSMCError(f"pyproject.toml: requires-python = {own!r} promises less than the pins need "
                        f"(>={'.'.join(map(str, best))}, for {', '.join(who)}); raise it")
    return ".".join(map(str, best)), who, own


def digits_study(path=None):
    """The status page's counts of the digits study (``ssmc/book/digits.json``): keys, numbers,
    ranges, "about"s, sensitive verdicts and cells, seeds (``dg_seeds``, a range if notebooks
    differ) and environments (``dg_envs``), as :class:`~ssmc.book.Exact` texts of the file."""
    from . import DIGITS_FILE, Exact, markdown

    doc = json.loads(Path(path or DIGITS_FILE).read_text(encoding="utf-8"))
    meta, keys = doc["study"], doc["keys"]
    texts = [str(e.get("text", "")) for e in keys.values()]
    envs = meta["environments"]
    counts = {"dg_keys": len(keys),
              "dg_numbers": sum(e["kind"] in ("float", "int") for e in keys.values()),
              "dg_ranges": sum(t.startswith("between ") for t in texts),
              "dg_about": sum(t.startswith("about ") for t in texts),
              "dg_sensitive": sum(t.startswith("sensitive: ") for t in texts),
              "dg_cells": sum(len(e["sensitive"]) for e in keys.values() if e["kind"] == "cells")}
    out = {k: Exact(str(int(v))) for k, v in counts.items()}
    per_nb = meta.get("per_notebook")
    n = [len(seeds) for runs in per_nb.values() for seeds in runs.values()] if per_nb else \
        [int(meta["seeds_per_environment"])]
    out["dg_seeds"] = Exact(str(min(n)) if min(n) == max(n) else f"{min(n)} to {max(n)}")
    # the environments every notebook ran in, then those only some did, naming them
    ran = {nb: set(runs) for nb, runs in (per_nb or {}).items()} or {"all": set(envs)}
    common = [e for e in envs if all(e in r for r in ran.values())]
    phrase = markdown_env({e: envs[e] for e in common})
    for e in envs:
        if e not in common:
            nbs = sorted(nb for nb, r in ran.items() if e in r)
            phrase += ", and for " + " and ".join(f"`{nb}`" for nb in nbs) + " also " + markdown_env({e: envs[e]})
    return out | {"dg_envs": Exact(markdown(phrase))}


def markdown_env(envs):
    """The study's environments as one phrase: ``default`` and the variables of the others."""
    return " and ".join(name if not variables else
                        f"{name} (" + ", ".join(f"`{k}={v}`" for k, v in sorted(variables.items())) + ")"
                        for name, variables in envs.items())
