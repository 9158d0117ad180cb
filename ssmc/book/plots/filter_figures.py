"""The figures of chapter 12, safe SMC against the safety filters: maps of every law on one
grid, the sweeps of the filters' parameters and of the disturbance, and the inputs of one start.

Colours: safe SMC is chapter 1's robust blue; each filter has its own fixed colour
(:data:`LAW_COLORS`); starts differ by line style.  Legends sit beside or below the data.
Nothing here simulates.
"""
from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ...plotting import COLORS, LABELS
from ..filter_studies import LABELS as LAW_LABELS
from . import drawing, map_figures

#: One fixed colour per law (safe SMC: the robust blue of chapter 1).
LAW_COLORS = {"robust": COLORS["robust"], "cbf-qp": "#d35400", "robust-cbf": "#7d3c98", "issf": "#117a65",
              "tissf": "#7f8c8d", "cbf-qp+smc": "#b7950b"}
#: One marker per law, so that overlapping curves stay apart.
LAW_MARKERS = {"robust": "o", "cbf-qp": "s", "robust-cbf": "D", "issf": "^", "tissf": "v", "cbf-qp+smc": "P"}


def _slice_panel(ax, example, smap, title, k=400):
    """A slice map: its cells, and ``D`` on the slice (the fixed states at their values)."""
    map_figures.draw_verdicts(ax, smap)
    map_figures.mark_cells(ax, smap)
    pad = np.array([(a[1] - a[0]) / 2 for a in smap.axes])
    b = np.array([[a[0], a[-1]] for a in smap.axes]) + np.column_stack([-pad, pad])
    X1, X2 = np.meshgrid(np.linspace(*b[0], k), np.linspace(*b[1], k))
    P = np.zeros(X1.shape + (example.system.n,))
    free = [i for i in range(example.system.n) if i not in smap.notes["slice"]]
    P[..., free[0]], P[..., free[1]] = X1, X2
    for i, v in smap.notes["slice"].items():
        P[..., i] = v
    d = example.energy.cbf.unsafe.level_value(P.reshape(-1, example.system.n)).reshape(X1.shape)
    d = np.where(np.isfinite(d), d, 1e3)
    if np.any(d < 0):
        ax.contourf(X1, X2, d, levels=[float(d.min()) - 1.0, 0.0], colors=[COLORS["D"]], zorder=1)
        ax.contour(X1, X2, d, levels=[0.0], colors=[COLORS["D_edge"]], linewidths=0.8, zorder=1.1)
    drawing.draw_origin(ax)
    drawing.set_limits(ax, b)
    ax.grid(False)
    ax.set_title(title)


def maps_figure(example, maps, starts=None):
    """``maps`` (``{law: SafetyMap}``), two per row, the legend in the spare panel; a slice map
    (``notes["slice"]``) is drawn with ``D`` on its slice."""
    n = len(maps)
    nrow = (n + 2) // 2
    fig, axes = drawing.new_figure(nrow, 2, figsize=(8.6, 4.1 * nrow), sharey=True)
    axes = np.atleast_1d(axes).ravel()
    for ax, (law, m) in zip(axes, maps.items()):
        if "slice" in m.notes:
            _slice_panel(ax, example, m, LAW_LABELS[law])
        else:
            map_figures.draw_map(ax, example, m, starts=starts, title=LAW_LABELS[law], k=400)
    for j, ax in enumerate(axes[:n]):
        if j % 2:
            ax.set_ylabel("")
    slice_ = any("slice" in m.notes for m in maps.values())
    present = sorted(set(np.concatenate([m.verdict[~m.excluded] for m in maps.values()]).tolist()))
    h = [Patch(facecolor=map_figures.VERDICT_COLORS[c], edgecolor="0.6", label=map_figures.VERDICT_LABELS[c])
         for c in present]
    h.append(Line2D([], [], marker="x", color="black", ms=3.2, mew=0.8, ls="none", label=r"verdict changes at $dt/2$"))
    if any(m.ratio is not None and not np.all(np.isfinite(m.ratio)) for m in maps.values()):
        h.append(Line2D([], [], marker="o", mfc="none", mec="black", ms=2.6, mew=0.6, ls="none",
                        label=r"no safe $\phi$ in the batch design"))
    h.append(drawing.handle("D"))
    if not slice_:
        if starts is not None:
            h.append(Line2D([], [], marker="*", mfc="white", mec="black", ms=9, mew=0.8, ls="none",
                            label="the paper's $x_0$"))
        h += [drawing.handle("dX"), drawing.handle("dD0"), drawing.handle("ssm", label=r"$\mathcal{S}_{\mathrm{sf}}$")]
    for ax in axes[n:]:
        ax.set_axis_off()
    axes[-1].legend(handles=h, loc="center", fontsize=9, frameon=False)
    return fig


def parameter_figure(sweeps, chosen):
    """``sweeps``: ``{(law, param label): (values, counts, cells)}``; one panel per law, the count
    of starts kept out of ``D`` against the parameter (log scale), the chosen value
    ringed."""
    n = len(sweeps)
    fig, axes = drawing.new_figure(1, n, figsize=(3.0 * n, 3.0), sharey=True, constrained=True)
    axes = np.atleast_1d(axes)
    for ax, ((law, label), (values, counts, cells)) in zip(axes, sweeps.items()):
        ax.semilogx(values, counts, color=LAW_COLORS[law], marker=LAW_MARKERS[law], lw=1.2)
        v = chosen[law]
        ax.plot([v], [counts[list(values).index(v)]], marker="o", ms=11, mfc="none", mec="black", mew=1.0)
        ax.axhline(cells, color="0.5", lw=0.8, ls=":")
        ax.set_xlabel(label)
        ax.set_title(LAW_LABELS[law])
    axes[0].set_ylabel(r"starts out of $\mathcal{D}$")
    axes[0].set_ylim(bottom=-0.5)
    return fig


def disturbance_figure(scales, out, converged, cells, rho_scale=None):
    """Per law (``out`` and ``converged``: ``{law: counts per scale}``), the starts kept out of
    ``D`` (left) and those safe and converged (right) against the scale of
    ``delta``; the legend below."""
    fig, axes = drawing.new_figure(1, 2, figsize=(8.6, 3.6), sharey=True, constrained=True)
    for ax, data, title in ((axes[0], out, r"out of $\mathcal{D}$"),
                            (axes[1], converged, "safe and converged")):
        for law, counts in data.items():
            ax.plot(scales, counts, color=LAW_COLORS[law], marker=LAW_MARKERS[law], lw=1.2, ms=5,
                    label=LAW_LABELS[law])
        ax.axhline(cells, color="0.5", lw=0.8, ls=":")
        if rho_scale is not None:
            ax.axvline(rho_scale, color="0.3", lw=0.8, ls="--")
        ax.set_xlabel(r"scale $s$ of $\delta$")
        ax.set_title(title)
    axes[0].set_ylabel("starts")
    axes[0].set_ylim(-0.5, cells + 0.5)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8)
    return fig


def inputs_figure(runs, t_max=3.0):
    """``runs``: ``{law: Trajectory}`` from one start; ``u(t)`` over ``[0, t_max]`` per law, one
    panel each (their scales differ by orders of magnitude)."""
    n = len(runs)
    fig, axes = drawing.new_figure(n, 1, figsize=(7.0, 1.55 * n + 0.6), sharex=True, constrained=True)
    for ax, (law, tr) in zip(np.atleast_1d(axes), runs.items()):
        k = tr.t <= t_max
        ax.plot(tr.t[k], tr.u[k, 0], color=LAW_COLORS[law], lw=0.7)
        ax.set_ylabel(r"$u$")
        ax.set_title(LAW_LABELS[law], fontsize=9, loc="left")
    np.atleast_1d(axes)[-1].set_xlabel(LABELS["t"])
    return fig
