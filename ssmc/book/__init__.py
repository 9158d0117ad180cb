"""The book's own code: what exists only to write a chapter of the companion book.

The library (:mod:`ssmc`) is what a user of safe sliding mode control calls on their own
system.  This package holds the chapters' studies, tables and figures; it may import the
library, the library never imports it (a test walks the imports).

Modules: :mod:`~ssmc.book.overview` (chapter 1: the paper's figures and where the book
rebuilds them), :mod:`~ssmc.book.construction` (chapters 2-5), :mod:`~ssmc.book.example_runs`
(chapters 6-8: Examples 2 and 3), :mod:`~ssmc.book.errata` (chapter 8: the check table),
:mod:`~ssmc.book.map_studies` (chapter 9: safety maps), :mod:`~ssmc.book.robustness_studies`
(chapters 10 and 11: robustness, your own system), :mod:`~ssmc.book.filter_studies` (chapter 12:
safe SMC against the safety filters), :mod:`~ssmc.book.status` (the status page)
and :mod:`~ssmc.book.plots` (their figures).  This module glues: every glued number is printed
with the digits the digits study (``dev/digits_study.py``) found stable (:func:`glue_all`).
"""
from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

from .. import digits
from ..errors import SSMCError, SSMCWarning


def captured(fn, *args, **kwargs):
    """``(fn(*args, **kwargs), messages)``: the package's :class:`~ssmc.errors.SSMCWarning` recorded,
    not shown (a warning on stderr fails the strict build); any other warning is passed on."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SSMCWarning)
        result = fn(*args, **kwargs)
    msgs = []
    for w in caught:
        if issubclass(w.category, SSMCWarning):
            msgs.append(str(w.message))
        else:  # not ours to hide
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return result, msgs


#: The committed result of the digits study (``dev/digits_study.py``): for every glued key, its
#: range over the perturbed runs in both floating-point environments and the text it prints as.
DIGITS_FILE = Path(__file__).with_name("digits.json")
#: Set by the digits study: every glued value is also appended to this file, one JSON line each.
RECORD_ENV = "SSMC_DIGITS_RECORD"
_digits_cache = {}


def digits_table():
    """The entries of :data:`DIGITS_FILE` (``{key: entry}``; empty if the file is missing)."""
    key = str(DIGITS_FILE)
    if key not in _digits_cache:
        try:
            _digits_cache[key] = json.loads(DIGITS_FILE.read_text(encoding="utf-8"))["keys"]
        except FileNotFoundError:
            _digits_cache[key] = {}
    return _digits_cache[key]


def _table_markdown(text):
    """A rendered :class:`Table` (the study judges its cells, not the whole text)."""
    from IPython.display import Markdown

    class TableMarkdown(Markdown):
        pass

    return TableMarkdown(text)


class CellCount(str):
    """A count of a map's cells with its sensitive ones (``"87, 84 of them sensitive"``), derived
    from what the digits study judges cell by cell (:func:`sensitive_cells`): the same in every
    perturbed run, so glued as computed, recorded (kind ``"derived"``) but not judged as a text."""


def value_kind(value):
    """How the digits study treats a glued value: ``"float"``, ``"int"``, ``"text"`` (a verdict,
    a word), ``"derived"`` (a :class:`CellCount`), ``"markdown"`` (a table or a phrase), or
    ``"other"`` (a figure, ``None``)."""
    from IPython.display import Markdown

    if isinstance(value, CellCount):
        return "derived"
    if isinstance(value, (bool, np.bool_)):
        return "text"
    if isinstance(value, (int, np.integer)):
        return "int"
    if isinstance(value, (float, np.floating)):
        return "float"
    if isinstance(value, str):
        return "text"
    if isinstance(value, Markdown):
        return "table" if type(value).__name__ == "TableMarkdown" else "markdown"
    return "other"


def _record(key, kind, value):
    path = os.environ.get(RECORD_ENV)
    if not path:
        return False
    from IPython.display import Markdown

    raw = (float(value) if kind == "float" else int(value) if kind == "int" else
           value.data if isinstance(value, Markdown) else str(value) if kind in ("text", "derived") else None)
    if kind == "table":   # its cells are recorded one by one; the text only to skip it in displays
        raw = None
    if kind == "float" and not math.isfinite(raw):
        raw = repr(raw)
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps({"key": key, "kind": kind, "value": raw}) + "\n")
    return True


def portable_value(key, value):
    """What is glued under ``key`` for ``value``: for a number, the digits the study chose (by
    :func:`ssmc.digits.shown`; refused if the study has no entry for it or printed it otherwise);
    a verdict, a word or a table as it is, or as :func:`ssmc.digits.sensitive_text` if the study
    saw it change."""
    kind = value_kind(value)
    recording = _record(key, kind, value)
    entry = digits_table().get(key)
    if kind in ("float", "int"):
        if recording:      # the study chooses the digits afterwards: no check against an old entry
            return digits.shown(value, integer=(kind == "int"))
        if entry is None:
            raise SSMCError(f"glue {key!r}: no entry in {DIGITS_FILE.name}; run dev/digits_study.py to choose "
                            "its digits")
        if entry.get("lo") is None and len(entry.get("values", ())) > 1:
            return entry["text"]      # finite in some runs, not in others: sensitive
        spread = digits.Spread(entry["lo"], entry["hi"], entry["runs"]) if entry.get("lo") is not None else None
        text = digits.shown(value, spread, integer=(entry["kind"] == "int"))
        if text != entry["text"]:
            raise SSMCError(f"glue {key!r}: prints {text!r} here but {entry['text']!r} in the digits study; "
                            "rerun dev/digits_study.py")
        return text
    if kind == "derived":
        return str(value)        # a count of judged cells (CellCount): the same in every run
    if kind == "text" and entry is not None and len(entry.get("values", ())) > 1:
        return digits.sensitive_text(entry["values"])
    if kind == "markdown" and entry is not None and len(entry.get("values", ())) > 1:
        # a phrase (a verdict in words) that the study saw in more than one form
        return markdown(digits.sensitive_text(entry["values"]))
    return value


class Template(str):
    """A format applied to the *shown* text of a value (after :func:`portable_value`), e.g.
    ``Template("`{}`")`` prints it as code: a table column's format, or :class:`Shown`'s."""


class Shown:
    """A glued value printed inside a Markdown template: ``Shown(487.52631, "`{}`")`` glues the
    Markdown `` `487.5263` `` with the number's digits chosen by the study."""

    def __init__(self, value, template="{}"):
        self.value, self.template = value, Template(template)

    @property
    def data(self):
        """The Markdown with a number at :data:`ssmc.digits.MAX_DIGITS` digits, like :attr:`Table.data`."""
        v = self.value
        if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
            v = digits.format_sig(v, digits.MAX_DIGITS)
        return self.template.format(v)


class Table:
    """A Markdown table whose every cell is shown by the digits rule: built like
    :func:`ssmc.tables.markdown_table`, rendered where it is glued (:func:`glue_all`) or displayed
    (with ``key=``), a number in a cell by :func:`portable_value` under ``<key>[<row>].<column>``
    (a numeric format spec is not used: the study decides), a callable format's text as a verdict.
    """

    def __init__(self, rows, columns, formats=None, *, missing="", css_class=None, key=None):
        formats = dict(formats or {})
        self.columns = []
        for col in columns:
            if len(col) not in (2, 3):
                raise SSMCError(f"columns: expected (key, header) or (key, header, fmt), got {col!r}")
            k, h = col[0], col[1]
            f = col[2] if len(col) == 3 and col[2] is not None else formats.get(k)
            self.columns.append((k, h, f))
        self.rows = list(rows)
        self.missing, self.css_class, self.key = missing, css_class, key

    def _texts(self, key=None):
        """The rows as ``{column: text or None}``: each cell through :func:`portable_value` under
        ``<key>[<row>].<column>``, or, without ``key``, a number at :data:`ssmc.digits.MAX_DIGITS`
        significant digits (:attr:`data`)."""
        out = []
        for i, r in enumerate(self.rows):
            row = {}
            for k, _, f in self.columns:
                v = r.get(k) if isinstance(r, dict) else getattr(r, k)
                tmpl, f = (f, None) if isinstance(f, Template) else (None, f)
                if v is None:
                    row[k] = None
                    continue
                if callable(f):
                    v = f(v)
                elif isinstance(v, (bool, np.bool_)):
                    v = "yes" if v else "no"
                elif isinstance(v, (int, float, np.integer, np.floating)):
                    v = v if key is not None else digits.format_sig(v, digits.MAX_DIGITS)   # else: the digits rule
                elif key is not None and isinstance(v, (list, tuple, np.ndarray)):
                    v = str(np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)   # a text the study judges
                elif f:
                    v = format(v, f)
                if key is not None:
                    v = portable_value(f"{key}[{i}].{k}", v)
                row[k] = tmpl.format(v.data if hasattr(v, "data") else v) if tmpl else v
            out.append(row)
        return out

    def cells(self, key):
        """The rows as ``{column: shown text or None}``, each cell through :func:`portable_value`."""
        return self._texts(key)

    def render(self, key):
        """The table as ``IPython.display.Markdown``, its cells shown under ``key``."""
        return _table_markdown(self._markdown(self._texts(key)))

    @property
    def data(self):
        """The table's Markdown with every number at :data:`ssmc.digits.MAX_DIGITS` significant
        digits (no study consulted): what one run supports, for tests and interactive use; the
        book glues :meth:`render`."""
        return self._markdown(self._texts())

    def _markdown(self, rows):
        from ..tables import markdown_table

        return markdown_table(rows, [(k, h) for k, h, _ in self.columns], missing=self.missing,
                              css_class=self.css_class)

    def __repr__(self):
        return f"Table({self.key!r}, {len(self.rows)} rows)"

    def _repr_markdown_(self):
        if self.key is None:
            # not keyed: the digits study cannot see its cells, so no digit of it is vouched for
            raise SSMCError(f"{self!r}: displayed without a key, so the digits study cannot judge its numbers; "
                            "build it with key=... (and run dev/digits_study.py), or glue it with glue_all")
        text = self.render(self.key).data
        path = os.environ.get(RECORD_ENV)
        if path:   # tell the study that this display is a table (judged by its cells)
            import hashlib

            with open(path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps({"key": f"{self.key}#display", "kind": "table-display",
                                     "value": hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]}) + "\n")
        return text


def sensitive_cells(key, verdicts):
    """A boolean mask of ``verdicts`` (this run's per-cell verdicts, integers, any shape): ``True``
    where the digits study saw more than one verdict under 1e-12 perturbations of the initial
    states.  Refused when the study has not seen ``key`` or saw another number of cells."""
    v = np.asarray(verdicts)
    path = os.environ.get(RECORD_ENV)
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"key": key, "kind": "cells", "value": v.ravel().astype(int).tolist()}) + "\n")
    entry = digits_table().get(key)
    if path and (entry is None or entry["cells"] != v.size):   # the study measures this map anew
        return np.zeros(v.shape, dtype=bool)
    if entry is None:
        raise SSMCError(f"sensitive_cells {key!r}: no entry in {DIGITS_FILE.name}; run dev/digits_study.py")
    if entry["cells"] != v.size:
        raise SSMCError(f"sensitive_cells {key!r}: the study saw {entry['cells']} cells, this map has {v.size}; "
                        "rerun dev/digits_study.py")
    mask = np.zeros(v.size, dtype=bool)
    mask[np.asarray(entry["sensitive"], dtype=int)] = True
    return mask.reshape(v.shape)


class Exact:
    """A glued text (a string or :func:`markdown`) about the study itself or the environment (its
    counts, package pins): glued as it is, neither recorded nor judged by the digits study."""

    def __init__(self, value):
        from IPython.display import Markdown

        if not isinstance(value, (str, Markdown)):
            raise SSMCError(f"Exact: expected a string or Markdown, got {type(value).__name__}; "
                            "numbers go through the digits study (glue them without Exact)")
        self.value = value


def glue_all(results, prefix=""):
    """Glue every value of ``results`` (a mapping or a dataclass) under ``prefix + name``, with
    ``display=False``.  A number is glued as the text it prints as (:func:`portable_value`: the
    digits that survive a relative 1e-12 perturbation of the inputs in both floating-point
    environments), never as a float; Markdown (a table, a phrase with math) must be an
    ``IPython.display.Markdown`` (:func:`markdown`).  Returns ``None``, so the cell shows nothing.
    """
    import dataclasses

    from myst_nb import glue

    items = dataclasses.asdict(results).items() if dataclasses.is_dataclass(results) else dict(results).items()
    for name, value in items:
        key = prefix + name
        if isinstance(value, Exact):
            glue(key, value.value, display=False)
            continue
        if isinstance(value, Table):
            value = value.render(key)
        if isinstance(value, Shown):
            text = portable_value(key, value.value)
            value = markdown(value.template.format(text.data if hasattr(text, "data") else text))
        else:
            value = portable_value(key, value)
        glue(key, value, display=False)


def markdown(text):
    """``IPython.display.Markdown(text)``: a glued value rendered as Markdown (tables, math)."""
    from IPython.display import Markdown

    return Markdown(text)
