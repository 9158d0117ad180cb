"""Plotting for any safe-SMC problem: one style, fixed colours, and byte-reproducible figures.

Call :func:`use_style` once.  Colours are fixed (:data:`COLORS`): robust (``u_nom + u_rob``)
blue, nominal red, SMC without ``phi`` green, the unsafe set ``D`` yellow.  :func:`figure`
makes a pyplot-free figure whose data coordinates are snapped before drawing
(:func:`snap_coordinates`), and :func:`save` writes byte-reproducible files.  Matplotlib's
config directory is decided here, when plotting is first imported.  The general plots of any
problem (phase portraits, time series, safety maps) are :mod:`ssmc.general_plots`; the book's
own figures, made for the paper's two examples, are :mod:`ssmc.book.plots`.
"""
from __future__ import annotations

import os
import sys


def _matplotlib_config_dir():
    """Matplotlib keeps its font cache under ``~/.config/matplotlib``; where that cannot be
    written, point ``MPLCONFIGDIR`` at a private temporary directory with a one-line notice
    (instead of matplotlib's multi-line warning).  Decided here, when plotting is first
    needed, never at ``import ssmc``: the package imports without any writable directory."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    probe = os.path.abspath(os.path.join(base, "matplotlib"))
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if os.path.isdir(probe) and os.access(probe, os.W_OK | os.X_OK):
        return
    from .files import private_tempdir

    alt = private_tempdir("ssmc-matplotlib-", f"matplotlib's config directory under {base}")
    os.environ["MPLCONFIGDIR"] = alt
    print(f"ssmc: matplotlib's config directory under {base} is not writable; using {alt} for this process",
          file=sys.stderr)


if "matplotlib" not in sys.modules:
    _matplotlib_config_dir()

import matplotlib  # noqa: E402  (after its config directory is decided)
import numpy as np  # noqa: E402

COLORS = {
    "robust": "#1f4e9c",     # blue
    "nominal": "#c0392b",    # red
    "smc": "#1e8449",        # green
    "D": "#f4d03f",          # yellow (unsafe set)
    "D_edge": "#b7950b",
    "X": "black",            # dX, dashed
    "D0": "#c0392b",         # dD0, red line (Figure 3)
    "XminusF": "#7dcea0",    # X \ F, green fill (Figure 3)
    "manifold": "black",
    "phi": "#7f8c8d",        # planned transient, grey dashed
    "classical": "#8e44ad",  # a classical linear sliding manifold (Figure 1a)
}

LINESTYLES = {"X": "--", "phi": "--", "manifold": "-"}

#: Axis labels with symbols and units (states are dimensionless in the paper; time in seconds).
LABELS = {
    "t": r"$t$ [s]",
    "x1": r"$x_1$",
    "x2": r"$x_2$",
    "x3": r"$x_3$",
    "norm": r"$\|x(t)\|$",
    "W0": r"$W_0(x(t))$",
    "sigma": r"$\sigma(t)$",
    "u": r"$u(t)$",
}

_RC = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.4,
    "figure.constrained_layout.use": True,
    "svg.hashsalt": "ssmc",          # deterministic SVG ids
    "svg.fonttype": "path",
    "pdf.compression": 6,
    "image.cmap": "viridis",
}


#: Plotted data coordinates are rounded to this fraction of their axis's span before a figure
#: is drawn (:func:`snap_coordinates`): 2**-20, a thousandth of a pixel even at 1,300 pixels.
SNAP = 2.0 ** -20


def snap_quantum(lo, hi):
    """A power of two, ``SNAP`` of the span ``[lo, hi]`` rounded down (exact in binary).

    Parameters
    ----------
    lo, hi : float
        The axis's limits.

    Returns
    -------
    float or None
        ``None`` for a span that is 0 or not finite.
    """
    span = abs(float(hi) - float(lo))
    if not np.isfinite(span) or span == 0.0:
        return None
    _, e = np.frexp(span)             # span = m 2**e with 1/2 <= m < 1, exactly
    return float(np.ldexp(1.0, int(e) - 1)) * SNAP


def _snap_axis(v, q, linear):
    """``v`` on the grid of ``q`` (a linear axis), or with its mantissa kept to 20 bits (another
    scale, where the axis is not uniform in ``v``).  Exact arithmetic: ``np.rint`` and scaling by
    powers of two; non-finite values are left as they are."""
    if np.ma.isMaskedArray(v):        # keep the mask (a gap in a line stays a gap)
        return np.ma.array(_snap_axis(np.ma.getdata(v), q, linear), mask=np.ma.getmaskarray(v))
    v = np.array(v, dtype=float, copy=True)
    ok = np.isfinite(v)
    if linear:
        v[ok] = np.rint(v[ok] / q) * q
    else:
        m, e = np.frexp(v[ok])
        v[ok] = np.ldexp(np.rint(np.ldexp(m, 20)), e - 20)
    return v + 0.0


def snap_coordinates(fig):
    """Round the data coordinates of ``fig``'s lines, contour and polygon collections, markers,
    polygons and texts to :data:`SNAP` of their axis's span, in place.

    Two floating-point environments (another CPU, another libm) compute a plotted curve with
    different last bits, and the renderer's discrete decisions (path simplification, ties between
    equal coordinates, pixel coverage) can turn a one-ulp difference into a different pixel.
    Rounded to a grid far coarser than the last bits and far finer than a pixel, the coordinates
    reach the renderer identical unless one lies within an ulp of a grid boundary (a chance of
    about 1e-10 per coordinate), so the PNG bytes are identical.  Artists not drawn in data
    coordinates (legends, axis lines, blended transforms, meshes and images) are left alone.
    The figures of :func:`figure` call it before every draw.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, changed in place.
    """
    from matplotlib.collections import Collection, PatchCollection, QuadMesh
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon
    from matplotlib.text import Text

    for ax in fig.axes:
        qx, qy = snap_quantum(*ax.get_xlim()), snap_quantum(*ax.get_ylim())
        if qx is None or qy is None:
            continue
        lx, ly = ax.get_xscale() == "linear", ax.get_yscale() == "linear"

        def snap2(xy):
            if np.ma.isMaskedArray(xy):
                mask = np.ma.getmaskarray(xy).reshape(-1, 2)
                return np.ma.array(snap2(np.ma.getdata(xy)), mask=mask)
            xy = np.array(xy, dtype=float, copy=True).reshape(-1, 2)
            return np.column_stack([_snap_axis(xy[:, 0], qx, lx), _snap_axis(xy[:, 1], qy, ly)])

        data = ax.transData
        for art in ax.get_children():
            try:
                if isinstance(art, Line2D) and art.get_transform() == data:
                    x, y = art.get_xdata(orig=True), art.get_ydata(orig=True)
                    if np.shape(x) == np.shape(y):
                        art.set_data(_snap_axis(x, qx, lx), _snap_axis(y, qy, ly))
                elif isinstance(art, Collection) and not isinstance(art, (QuadMesh, PatchCollection)):
                    if art.get_transform() == data:
                        for path in art.get_paths():     # in place: set_paths means other things
                            path.vertices = snap2(path.vertices)   # in PolyCollection, LineCollection
                        art.stale = True
                    if art.get_offset_transform() == data and len(art.get_offsets()):
                        art.set_offsets(snap2(art.get_offsets()))
                elif isinstance(art, Polygon) and art.get_transform() == data:
                    art.set_xy(snap2(art.get_xy()))
                elif isinstance(art, Text) and art.get_transform() == data:
                    (x, y), = snap2([art.get_position()])
                    art.set_position((x, y))
            except (TypeError, ValueError, NotImplementedError, AttributeError):
                continue   # not plain numbers (dates, units) or read-only paths: drawn as they are


_FIGURE_CLASS = []


def figure(**kwargs):
    """A pyplot-free :class:`matplotlib.figure.Figure` (``kwargs`` as its constructor's) whose
    data coordinates are snapped (:func:`snap_coordinates`) each time it is drawn, so its PNG is
    the same in any floating-point environment where its data agree to far below a pixel.

    Parameters
    ----------
    **kwargs
        The arguments of ``matplotlib.figure.Figure``.

    Returns
    -------
    matplotlib.figure.Figure
        Of a subclass whose ``draw`` snaps first.
    """
    if not _FIGURE_CLASS:
        from matplotlib.figure import Figure as _Figure

        class Figure(_Figure):
            """A :class:`matplotlib.figure.Figure` that snaps its data coordinates before drawing."""

            def draw(self, renderer):
                snap_coordinates(self)
                return super().draw(renderer)

        _FIGURE_CLASS.append(Figure)
    return _FIGURE_CLASS[0](**kwargs)


def use_style():
    """Apply the book's matplotlib style (call once per chapter or script)."""
    matplotlib.rcParams.update(_RC)


#: Metadata that makes saved files byte-for-byte reproducible.
DETERMINISTIC_METADATA = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None, "ModDate": None},
    "svg": {"Date": None, "Creator": None},
}


def save(fig, path, fmt=None):
    """Save ``fig`` to ``path`` with fixed metadata, so two runs of the same command give
    identical bytes; returns ``path``.

    The figure is rendered in memory first and then written atomically
    (:func:`ssmc.files.write_atomic`): a full disk or an interruption leaves the old file or
    none, never a cut one, and a disk error is a plain ``OSError`` naming ``path``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        The file.
    fmt : str, optional
        The format (default: ``path``'s extension).

    Returns
    -------
    str or os.PathLike
        ``path``.

    Raises
    ------
    OSError
        When the file cannot be written.
    """
    import io

    from .files import write_atomic

    fmt = fmt or os.path.splitext(str(path))[1].lstrip(".").lower()
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, metadata=DETERMINISTIC_METADATA.get(fmt))
    return write_atomic(path, buf.getvalue())
