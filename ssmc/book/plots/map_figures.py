"""Safety and convergence maps (:mod:`ssmc.maps`) and the single runs that explain them.

A map is drawn cell by cell, one colour per verdict code (:data:`VERDICT_COLORS`), cyan for a
cell whose verdict changed under 1e-12 perturbations of the starts (masks from
:mod:`ssmc.book.map_studies`), so the image is the same in every run.  Nothing here simulates.
"""
from __future__ import annotations

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ...plotting import COLORS, LABELS
from . import drawing

#: One colour per verdict code (index = code of :data:`ssmc.batch.VERDICTS`).
VERDICT_COLORS = ("#e5e7e9", "#e67e22", "#a569bd", "#17202a", "#922b21", "#808000")
#: The colour of a cell whose verdict is sensitive to 1e-12 perturbations, and its legend label.
SENSITIVE_COLOR = "#17becf"
SENSITIVE_LABEL = "sensitive under 1e-12 perturbations"
#: The code a sensitive cell is drawn with (one past the verdict codes).
SENSITIVE_CODE = len(VERDICT_COLORS)
VERDICT_CMAP = ListedColormap(VERDICT_COLORS + (SENSITIVE_COLOR,), name="ssmc_verdicts")
VERDICT_NORM = BoundaryNorm(np.arange(-0.5, SENSITIVE_CODE + 1), SENSITIVE_CODE + 1)

#: Panel titles per controller kind.
TITLES = {
    "nominal": r"nominal, $u = u_{nom}$",
    "robust": r"safe SMC, automatic $\phi$",
    "smc": r"SMC without $\phi$",
}

_MARK = {"inconsistent": dict(marker="x", color="black", ms=3.2, mew=0.8, ls="none"),
         "no_design": dict(marker="o", mfc="none", mec="black", ms=2.6, mew=0.6, ls="none"),
         "start": dict(marker="*", mfc="white", mec="black", ms=9, mew=0.8, ls="none")}


def _edges(axis):
    a = np.asarray(axis, dtype=float)
    mid = (a[1:] + a[:-1]) / 2
    return np.r_[a[0] - (a[1] - a[0]) / 2, mid, a[-1] + (a[-1] - a[-2]) / 2]


def _sensitive(smap, sensitive):
    """``sensitive`` as a boolean per point of ``smap`` (all ``False`` for ``None``)."""
    if sensitive is None:
        return np.zeros(len(smap.verdict), dtype=bool)
    mask = np.asarray(sensitive, dtype=bool).reshape(-1)
    if mask.size != len(smap.verdict):
        raise ValueError(f"sensitive: {mask.size} values for a map of {len(smap.verdict)} cells")
    return mask & ~np.asarray(smap.excluded, dtype=bool)


def draw_verdicts(ax, smap, sensitive=None):
    """The cells of ``smap`` coloured by verdict (excluded cells blank); the cells of the boolean
    mask ``sensitive`` (one per point) in :data:`SENSITIVE_COLOR`."""
    codes = np.where(_sensitive(smap, sensitive), SENSITIVE_CODE, smap.verdict)
    V = np.ma.masked_less(smap.grid(codes).astype(float), 0)
    e1, e2 = (_edges(a) for a in smap.axes)
    mesh = ax.pcolormesh(e1, e2, V.T, cmap=VERDICT_CMAP, norm=VERDICT_NORM, shading="flat", zorder=0.2,
                         edgecolors="white", linewidth=0.15)
    return drawing.tagged(mesh, "verdicts")


def mark_cells(ax, smap, sensitive=None):
    """``x`` on the cells whose verdict changes at ``dt/2`` (but the ``sensitive`` ones); ``o`` on
    safe-SMC cells without a safe design."""
    bad = ~smap.consistent & ~smap.excluded & ~_sensitive(smap, sensitive)
    (ln,) = ax.plot(smap.points[bad, 0], smap.points[bad, 1], zorder=6, **_MARK["inconsistent"])
    out = [drawing.tagged(ln, "inconsistent")]
    if smap.ratio is not None:
        nod = ~np.isfinite(smap.full(smap.ratio, fill=0.0))
        (lo,) = ax.plot(smap.points[nod, 0], smap.points[nod, 1], zorder=6, **_MARK["no_design"])
        out.append(drawing.tagged(lo, "no_design"))
    return out


def draw_F_boundary(ax, manifold, bounds, k=600):
    """``dF`` inside ``X`` (``F = {x in X : W0 > -eta}``) as a thin green line."""
    if manifold.F_kind != "eta":
        return None
    X1, X2, P = drawing.mesh(bounds, k)
    W = manifold.energy.numeric("W0")(P)
    Z = np.where(manifold.region.contains(P), W + manifold.eta, -1.0)
    cs = ax.contour(X1, X2, Z, levels=[0.0], colors=[COLORS["smc"]], linewidths=0.9, zorder=2.4)
    return drawing.tagged(cs, "dF")


def draw_starts(ax, starts):
    """The given initial conditions as white stars."""
    P = np.asarray(starts, dtype=float).reshape(-1, 2)
    return drawing.tagged(ax.plot(P[:, 0], P[:, 1], zorder=7, **_MARK["start"])[0], "starts")


def draw_map(ax, example, smap, *, starts=None, title=None, k=500, dF=False, sensitive=None):
    """One map with ``D``, ``dX``, ``dD0``, ``S_sf``, the cell marks and ``starts`` (and ``dF``),
    over its cells and half a cell more; ``sensitive``: the mask of its sensitive cells (cyan)."""
    pad = np.array([(a[1] - a[0]) / 2 for a in smap.axes])
    b = np.array([[a[0], a[-1]] for a in smap.axes]) + np.column_stack([-pad, pad])
    draw_verdicts(ax, smap, sensitive)
    drawing.draw_D(ax, example.energy.cbf.unsafe, b, k)
    drawing.draw_X_boundary(ax, example.energy.region)
    drawing.draw_D0_boundary(ax, example.energy, b, k)
    if dF:
        draw_F_boundary(ax, example.manifold, b, k)
    drawing.draw_manifold(ax, example.manifold, b, k, part="outside_F", linewidths=1.2)
    mark_cells(ax, smap, sensitive)
    if starts is not None:
        draw_starts(ax, starts)
    drawing.draw_origin(ax)
    drawing.set_limits(ax, b)
    ax.grid(False)
    if title:
        ax.set_title(title)
    return ax


#: Legend labels of the verdict codes (the text of :data:`ssmc.batch.VERDICTS`, with symbols).
VERDICT_LABELS = ("safe and converged", r"entered $\mathcal{D}$", "safe, not converged", "numerical failure",
                  "diverged", "filter infeasible")


def legend_handles(maps, starts=True, dF=False, sensitive=None):
    """Verdict patches (the codes drawn in ``maps``; ``sensitive``: a mask per map, or ``None``),
    the sensitive colour if a cell has it, the marks and the sets."""
    sensitive = [None] * len(maps) if sensitive is None else list(sensitive)
    present, any_sensitive = set(), False
    for m, sm in zip(maps, sensitive):
        sm = _sensitive(m, sm)
        present |= set(np.unique(m.verdict[~m.excluded & ~sm]).tolist())
        any_sensitive |= bool(sm.any())
    h = [Patch(facecolor=VERDICT_COLORS[c], edgecolor="0.6", label=VERDICT_LABELS[c]) for c in sorted(present)]
    if any_sensitive:
        h.append(Patch(facecolor=SENSITIVE_COLOR, edgecolor="0.6", label=SENSITIVE_LABEL))
    h.append(Line2D([], [], label=r"verdict changes at $dt/2$", **_MARK["inconsistent"]))
    if any(m.ratio is not None and not np.all(np.isfinite(m.ratio)) for m in maps):
        h.append(Line2D([], [], label=r"no safe $\phi$ in the batch design", **_MARK["no_design"]))
    if starts:
        h.append(Line2D([], [], label="the paper's $x_0$", **_MARK["start"]))
    h += [drawing.handle("D"), drawing.handle("dX"), drawing.handle("dD0")]
    if dF:
        h.append(Line2D([], [], color=COLORS["smc"], lw=0.9, label=r"$\partial\mathcal{F}$ ($W_0 = -\eta$)"))
    h.append(drawing.handle("ssm", label=r"$\mathcal{S}_{\mathrm{sf}}$"))
    return h


def maps_figure(example, maps, starts=None, k=500, sensitive=None):
    """The maps in the order given, two per row, the legend in the last free panel (or below);
    ``sensitive``: per map, the mask of its sensitive cells (or ``None``)."""
    sensitive = [None] * len(maps) if sensitive is None else list(sensitive)
    n = len(maps)
    ncol = 2 if n > 1 else 1
    nrow = (n + 1) // ncol if n % ncol else n // ncol
    spare = nrow * ncol > n
    fig, axes = drawing.new_figure(nrow, ncol, figsize=(4.3 * ncol, 4.2 * nrow), sharey=True)
    axes = np.atleast_1d(axes).ravel()
    for ax, m, sm in zip(axes, maps, sensitive):
        draw_map(ax, example, m, starts=starts, title=TITLES.get(m.kind, m.kind), k=k, sensitive=sm)
    handles = legend_handles(maps, starts is not None, sensitive=sensitive)
    if spare:
        leg_ax = axes[-1]
        leg_ax.set_axis_off()
        leg_ax.legend(handles=handles, loc="center", fontsize=9, frameon=False)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8)
    for j, ax in enumerate(axes[:n]):
        if j % ncol:
            ax.set_ylabel("")
    return fig


def zoom_figure(example, smap, starts=None, k=600, dF=True, sensitive=None):
    """A map near ``X`` with ``dF``; ``sensitive``: the mask of the sensitive cells (or ``None``)."""
    fig, ax = drawing.new_figure(1, 1, figsize=(6.2, 6.4))
    draw_map(ax, example, smap, starts=starts, title=TITLES.get(smap.kind, smap.kind), k=k, dF=dF,
             sensitive=sensitive)
    h = legend_handles([smap], starts is not None, dF=dF, sensitive=[sensitive])
    drawing.legend_below(ax, h, ncol=3, bbox_to_anchor=(0.5, -0.1))
    return fig


def runs_figure(example, trap, steps, *, eta=None, trap_bounds=((1.0, 1.45), (-0.1, 1.0)),
                steps_bounds=((0.9, 3.1), (-1.1, 1.7)), k=600):
    """Two single-run studies, one per row: phase plane (left) and ``W0(x(t))`` (right), each
    panel's legend under it.  ``trap``: ``(trajectory, label)`` pairs of runs that reach
    ``{sigma = 0}`` off the branch through the origin; ``steps``: one start at several steps;
    ``eta``: draw ``W0 = -eta`` (the level bounding ``F``)."""
    fig, axes = drawing.new_figure(2, 2, figsize=(8.6, 10.2), constrained=True)
    for row, (runs, bnd) in enumerate(((trap, trap_bounds), (steps, steps_bounds))):
        a, b = axes[row]
        h = drawing.scene(a, example.manifold, bnd, k, manifold_part="split", X_minus_F=(row == 0), dD0=True)
        a.set_aspect("auto")
        for j, (tr, label) in enumerate(runs):
            x = np.asarray(tr.x)
            ls = drawing.RUN_STYLES[j % len(drawing.RUN_STYLES)]
            (ln,) = a.plot(x[:, 0], x[:, 1], color=COLORS["robust"], ls=ls, lw=1.1, zorder=5)
            ln.set_gid("run")
            a.plot([x[0, 0]], [x[0, 1]], "o", color=COLORS["robust"], ms=3.5, zorder=6)
            (lw,) = b.plot(tr.t, tr.W0, color=COLORS["robust"], ls=ls, lw=1.1, label=label)
            s = tr.summary
            if s.entered_unsafe:
                i = min(int(np.searchsorted(tr.t, s.first_unsafe_time - 0.5 * s.dt)), len(tr.t) - 1)
                a.plot([x[i, 0]], [x[i, 1]], marker="v", color="black", ms=5, zorder=7)
                b.plot([tr.t[i]], [tr.W0[i]], marker="v", color="black", ms=5, zorder=7)
            if s.tf:
                drawing.mark_tf(b, s.tf, color=COLORS["phi"], lw=0.9, zorder=2)
        if eta is not None:
            b.axhline(-eta, color=COLORS["XminusF"], lw=1.2, ls="-")
        b.set_xlabel(LABELS["t"])
        b.set_ylabel(LABELS["W0"])
        extra = [Line2D([], [], marker="v", color="black", ls="none", ms=5, label=r"first step in $\mathcal{D}$"),
                 Line2D([], [], color=COLORS["phi"], ls=":", lw=0.9, label=r"$t_f$")]
        if eta is not None:
            extra.append(Line2D([], [], color=COLORS["XminusF"], lw=1.2, label=r"$W_0 = -\eta$"))
        # legends under their panels, never over the runs
        drawing.legend_below(b, b.get_legend_handles_labels()[0] + extra, ncol=2, fontsize=7,
                            bbox_to_anchor=(0.5, -0.13))
        drawing.legend_below(a, h, ncol=2, fontsize=7, bbox_to_anchor=(0.5, -0.13))
    return fig


#: The Euler steps of the single-run figure, as multiples of the paper's step, in LaTeX.
_STEP_TEX = {1.0: "10^{-4}", 0.5: "5\\cdot 10^{-5}", 0.25: "2.5\\cdot 10^{-5}"}


def step_label(dt, base_dt):
    """``$dt = ...$`` for the step ``dt``, one of ``base_dt`` (the paper's ``10^-4``), ``/2``, ``/4``."""
    return r"$dt = " + _STEP_TEX[round(dt / base_dt, 2)] + "$"


def single_runs_figure(example, runs, eta=None):
    """:func:`runs_figure` of the chapter's :class:`~ssmc.book.map_studies.SingleRuns`: top, from
    the arc and from the cell beside it (``phi`` of ``reaching_design``, and ``phi = 0``);
    bottom, the step-dependent cell at each step."""
    return runs_figure(
        example,
        [(runs.on_arc[example.dt], r"from the arc, $\phi = 0$"),
         (runs.trap_auto, r"from the cell, $\phi$ of reaching_design"),
         (runs.trap_map, r"from the cell, $\phi = 0$ (the map's run)")],
        [(tr, step_label(dt, example.dt)) for dt, tr in runs.steps.items()], eta=eta)


def sweep_figure(sweeps, rho_scale=None):
    """The safe-and-converged share of the cells (top) and those entering ``D`` (bottom) against
    the swept parameter, per controller (``{kind: Sweep}``); dotted where ``||delta|| = rho``."""
    from ...plotting import figure

    fig = figure(figsize=(7.0, 4.6), layout="constrained")
    ax, bx = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    style = {"robust": dict(color=COLORS["robust"], marker="o"), "smc": dict(color=COLORS["smc"], marker="s")}
    for kind, sw in sweeps.items():
        x = np.asarray(sw.values)
        cells = np.array([np.sum(~m.excluded) for m in sw.maps])
        ax.plot(x, 100 * sw.safe_fraction, label=TITLES[kind], lw=1.4, ms=5, **style[kind])
        bx.plot(x, [100 * m.counts()["entered D"] / c for m, c in zip(sw.maps, cells)], lw=1.4, ms=5,
                **style[kind])
    for a in (ax, bx):
        if rho_scale is not None:
            a.axvline(rho_scale, color="0.35", ls=":", lw=1.0)
        a.grid(alpha=0.3)
    if rho_scale is not None:
        ax.annotate(r"$\|\delta\| = \rho$", (rho_scale, 0.03), xycoords=("data", "axes fraction"),
                    xytext=(4, 0), textcoords="offset points", fontsize=8, color="0.35")
    ax.set_ylabel("safe and converged [%]")
    bx.set_ylabel(r"entered $\mathcal{D}$ [%]")
    bx.set_xlabel(r"disturbance scale $s$ ($\delta \to s\,\delta$)")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2, frameon=False)
    return fig
