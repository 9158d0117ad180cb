"""Plotting: one style for every chapter, and one function per figure.

Call :func:`use_style` once at the top of a chapter.  Colours are fixed across the book:
robust (``u_nom + u_rob``) blue, nominal red, SMC without ``phi`` green, the unsafe set ``D``
yellow.  Figure functions live in :mod:`ssmc.plotting.theory` (Figures 1-3) and
:mod:`ssmc.plotting.examples` (Figures 4-7); the book and ``python -m ssmc figures`` share them.
"""
from __future__ import annotations

import matplotlib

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
    """Save ``fig`` with fixed metadata, so two runs give identical bytes."""
    import os

    fmt = fmt or os.path.splitext(str(path))[1].lstrip(".").lower()
    fig.savefig(path, format=fmt, metadata=DETERMINISTIC_METADATA.get(fmt))
