"""The figures of the errata chapter (chapter 8).

:func:`signed_smc_figure`: ``||x(t)||`` under eq. (14) with ``+k`` and ``-k``; nothing here simulates.
"""
from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D

from ...plotting import LABELS
from ...tables import fmt_point
from .drawing import new_figure

#: One colour per initial condition (tab10, a qualitative palette), without its red: the book
#: reserves red for the nominal law (:data:`ssmc.plotting.COLORS`).
_TAB10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#8c564b")
_SIGN_STYLE = {1: "-", -1: "--"}


def signed_smc_figure(curves, titles=None):
    """``curves`` of :func:`ssmc.book.errata.signed_smc_study`: one panel per example (log ``||x||``
    against ``t``), a colour per initial condition, solid ``+k``, dashed ``-k``, a triangle at
    the first step in ``D``; the legend under the panels."""
    names = list(dict.fromkeys(k[0] for k in curves))
    titles = titles or {}
    fig, axes = new_figure(1, len(names), figsize=(4.6 * len(names), 4.2), sharey=True, constrained=True)
    axes = list(axes) if len(names) > 1 else [axes]
    handles, n = [], 0
    for ax, name in zip(axes, names):
        x0s = list(dict.fromkeys(k[1] for k in curves if k[0] == name))
        for x0 in x0s:
            j, n = n, n + 1
            for sign in (1, -1):
                t, nx, t_in = curves[(name, x0, sign)]
                ax.semilogy(t, nx, color=_TAB10[j % len(_TAB10)], ls=_SIGN_STYLE[sign], lw=1.3)
                if t_in is not None:
                    ax.plot([t_in], [np.interp(t_in, t, nx)], marker="v", color="black", ms=6, ls="none", zorder=5)
            handles.append(Line2D([], [], color=_TAB10[j % len(_TAB10)], lw=1.3,
                                  label=f"{titles.get(name, name)}, $x_0 = {fmt_point(x0)}$"))
        ax.set_title(titles.get(name, name))
        ax.set_xlabel(LABELS["t"])
    axes[0].set_ylabel(LABELS["norm"])
    handles += [Line2D([], [], color="black", ls="-", label=r"$+k$ (as printed)"),
                Line2D([], [], color="black", ls="--", label=r"$-k$ (this book)"),
                Line2D([], [], color="black", marker="v", ls="none", ms=6, label=r"first step in $\mathcal{D}$")]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    return fig
