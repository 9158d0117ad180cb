"""The book's own code: what exists only to write a chapter of the companion book.

The library (:mod:`ssmc`) is what a user of safe sliding mode control calls on their own
system.  This package holds the chapters' studies, tables and figures; it may import the
library, the library never imports it (a test walks the imports).

=====================================  ==========================================================
module                                 what it holds
=====================================  ==========================================================
:mod:`ssmc.book.overview`              the paper's seven figures and where the book rebuilds them
:mod:`ssmc.book.construction`          chapters 2-5: the classical manifold of Figure 1, the
                                       branches of ``{sigma = 0}``, ``F`` visits, ``phi`` studies
:mod:`ssmc.book.example_runs`          chapters 6-8: the runs of Examples 2 and 3, the nominal
                                       law's zero set, Example 3's channels and surfaces
:mod:`ssmc.book.errata`                chapter 8: the entries of every check row, the errata's
                                       own computations, the complete check table
:mod:`ssmc.book.map_studies`           chapter 9: safety maps of three controllers, their counts,
                                       the zoom on ``X``, single runs, transient designs
:mod:`ssmc.book.robustness_studies`    chapter 10: uncertainty, step, boundary-layer and
                                       variable-step studies; chapter 11's own system
:mod:`ssmc.book.status`                the status page: pinned versions, how outputs are verified
:mod:`ssmc.book.plots`                 the figures of those chapters (chapter 8's in
                                       ``errata_figures``)
=====================================  ==========================================================
"""
from __future__ import annotations

import warnings

from ..systems import SSMCWarning


def captured(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` with the package's :class:`~ssmc.systems.SSMCWarning` recorded,
    not shown: returns ``(result, messages)``.  The chapters print the messages deliberately
    (a warning on stderr fails the strict build); any other warning is passed on."""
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


def glue_all(results, prefix=""):
    """Glue every named result of a chapter's study, in one call.

    ``results`` is a mapping (or a dataclass) ``name -> value``; each value is glued under
    ``prefix + name`` with ``display=False``, as ``myst_nb.glue`` stores it (the prose cites it
    with ``{glue:text}`` / ``{glue:md}`` / ``{glue:}``).  A value to be rendered as Markdown
    (a table, a phrase with math) must be an ``IPython.display.Markdown``; :func:`markdown`
    wraps a string.  Returns ``None`` (so a cell ending in the call shows nothing, under nbval
    too, which runs cells without history and ignores a trailing ``;``).
    """
    import dataclasses

    from myst_nb import glue

    items = dataclasses.asdict(results).items() if dataclasses.is_dataclass(results) else dict(results).items()
    for name, value in items:
        glue(prefix + name, value, display=False)


def markdown(text):
    """``IPython.display.Markdown(text)``: a glued value rendered as Markdown (tables, math)."""
    from IPython.display import Markdown

    return Markdown(text)
