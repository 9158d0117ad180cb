"""Write the paper's seven figures from the code the book runs (``python -m ssmc figures``).

One file per figure and format: ``fig1.<fmt>`` ... ``fig7.<fmt>``.  Where the paper's figure
has panels ((a)-(d) of Figures 4 and 6, left/right of Figures 1, 3, 5 and 7) they are subplots
of that one file, labelled as in the paper, so each file matches one numbered figure of the
paper and of the book.

* Figures 1-3 come from :mod:`ssmc.book.plots.construction_figures`,
* Figures 4-7 from :mod:`ssmc.book.plots.example_figures`, with the runs of :mod:`ssmc.book.example_runs`
  (Example 2 from its three initial conditions, Example 3 with the disturbance in the first
  input channel, the package default).

The files are deterministic: the simulations are fixed-step and random-free, and
:func:`ssmc.plotting.save` fixes the metadata (no dates, no software versions), so two runs of
the same command write identical bytes for PNG, PDF and SVG.  (Not two different commands:
with ``--format png,svg`` the SVG is laid out after the PNG was drawn, and its bytes differ from
those of ``--format svg``.)  Each file is written whole or not at all
(:func:`ssmc.files.write_atomic`): an interrupted or failed run leaves the files it finished
and no cut one.
"""
from __future__ import annotations

import math
import os
import sys

from .errors import SSMCError

FORMATS = ("png", "pdf", "svg")
NAMES = tuple(f"fig{i}" for i in range(1, 8))


def _check_args(formats, horizon_scale):
    formats = [str(f).strip().lower() for f in formats]
    if not formats:
        raise SSMCError("--format: give at least one of " + ", ".join(FORMATS))
    for f in formats:
        if f not in FORMATS:
            raise SSMCError(f"--format: unknown format {f!r}; expected one of {', '.join(FORMATS)}")
    try:
        s = float(horizon_scale)
    except (TypeError, ValueError):
        raise SSMCError(f"--horizon-scale: expected a number, got {horizon_scale!r}") from None
    if not (math.isfinite(s) and 0 < s <= 1):
        raise SSMCError(f"--horizon-scale: must be in (0, 1], got {horizon_scale!r}")
    return list(dict.fromkeys(formats)), s


def _fig1(scale):
    """Figure 1 from its three runs (:func:`ssmc.book.construction.figure1_runs`, its horizon times
    ``scale``)."""
    import inspect

    from . import examples
    from .book import construction
    from .book.plots import construction_figures

    ex = examples.get("example2")
    horizon = inspect.signature(construction.figure1_runs).parameters["horizon"].default * scale
    runs = construction.figure1_runs(ex, horizon=horizon)
    return construction_figures.figure1(ex, runs["design"], runs["classical"], runs["smc"], runs["robust"])


def figure_builders(horizon_scale=1.0):
    """``[(name, build)]`` in order; ``build()`` returns a Figure.  Shared data is computed once."""
    from . import examples
    from .book import example_runs as studies
    from .book.plots import construction_figures as theory
    from .book.plots import example_figures as pe

    import warnings

    from .errors import SSMCWarning

    cache = {}

    def _reissue(runs):  # studies.run records the package's warnings; pass them on
        for r in runs:
            for m in r.warnings:
                warnings.warn(m, SSMCWarning, stacklevel=2)

    def data(key):
        if key not in cache:
            if key == "ex2":
                cache[key] = studies.example2_runs(horizon_scale=horizon_scale)
                _reissue(r for rs in cache[key].values() for r in rs)
            elif key == "ex3":
                cache[key] = studies.example3_runs(horizon_scale=horizon_scale)
                _reissue(cache[key].values())
            elif key == "surf":
                unsafe = examples.get("example3").energy.cbf.unsafe
                cache[key] = (studies.surface_grid(unsafe), studies.projection_shadows(unsafe))
        return cache[key]

    ex2 = lambda: examples.get("example2")  # noqa: E731
    ex3 = lambda: examples.get("example3")  # noqa: E731
    return [
        ("fig1", lambda: _fig1(horizon_scale)),
        ("fig2", lambda: theory.figure2(ex2())),
        ("fig3", lambda: theory.figure3(ex2())),
        ("fig4", lambda: pe.fig4(ex2(), data("ex2")["robust"][0], data("ex2")["nominal"][0])),
        ("fig5", lambda: pe.fig5(ex2(), data("ex2")["robust"], data("ex2")["nominal"])),
        ("fig6", lambda: pe.fig6(ex3(), data("ex3")["robust"], data("ex3")["nominal"])),
        ("fig7", lambda: pe.fig7(ex3(), data("ex3"), *data("surf"))),
    ]


def write_figures(out_dir, formats=("png",), horizon_scale=1.0, progress=True):
    """Write ``fig1`` .. ``fig7`` in each of ``formats`` into ``out_dir``; return the paths.

    ``horizon_scale`` in (0, 1] shortens every simulation horizon (the test suite uses 0.1);
    ``progress`` shows a tqdm bar on stderr.  The matplotlib style is applied inside a
    ``rc_context``, so the caller's settings are left as they were.

    The package's :class:`~ssmc.errors.SSMCWarning` messages raised while the figures are
    computed (e.g. property P.2 failing for the paper's ``phi`` at ``x0 = (3.5, 1.5)``) are
    collected and re-issued once each, after the progress bar, so they are neither lost nor
    printed in the middle of it.
    """
    import warnings

    from tqdm import tqdm

    from .plotting import save, use_style   # before matplotlib: it decides its config directory

    import matplotlib
    from .errors import SSMCWarning

    formats, scale = _check_args(formats, horizon_scale)
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    messages = []
    with matplotlib.rc_context(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SSMCWarning)
        use_style()
        builders = figure_builders(scale)
        bar = tqdm(builders, desc="figures", unit="fig", file=sys.stderr, disable=not progress, leave=True)
        for name, build in bar:
            bar.set_postfix_str(name)
            fig = build()
            for fmt in formats:
                path = os.path.join(out_dir, f"{name}.{fmt}")
                save(fig, path, fmt)
                paths.append(path)
            fig.clear()
        bar.close()
        for w in caught:
            if issubclass(w.category, SSMCWarning):
                if str(w.message) not in messages:
                    messages.append(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for m in messages:
        warnings.warn(m, SSMCWarning, stacklevel=2)
    return paths
