"""Figures 4-7 of the paper (Examples 2 and 3) and the book's extra figures for those chapters.

Every function draws runs of :mod:`ssmc.book.example_runs`; the chapters and ``python -m ssmc
figures`` call the same functions with the same data.  Long signals are binned
(:func:`.drawing.draw_signal`).
"""
from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ... import metrics
from ...general_plots import unsafe_projection
from ...plotting import COLORS, LABELS, LINESTYLES, figure
from ...tables import fmt_x0
from .drawing import RUN_STYLES, draw_manifold, draw_signal, mark_tf, set_limits

#: Line styles for the three initial conditions of Example 2 (colour encodes the controller).
IC_STYLES = ("-", "--", ":")


# --------------------------------------------------------------------------- helpers
def _stride(n, target):
    return max(1, int(np.ceil(n / target)))


def _path(x, target=20000):
    """Decimate a path to about ``target`` points, keeping the last one."""
    s = _stride(len(x), target)
    idx = np.r_[np.arange(0, len(x), s), len(x) - 1]
    return x[idx]


def _draw_shadow(ax, G1, G2, lev, b, pair=(0, 1), lw=0.9):
    """``{lev < 0}`` (``D`` or its shadow) yellow, the box ``b`` on ``pair`` dashed.  Not
    :func:`.drawing.draw_D`: other grid and levels, and no gids (the SVGs of Figures 5 and 7)."""
    i, j = pair
    ax.contourf(G1, G2, lev, levels=[-1e9, 0.0], colors=[COLORS["D"]], zorder=1)
    ax.contour(G1, G2, lev, levels=[0.0], colors=[COLORS["D_edge"]], linewidths=0.8, zorder=1)
    ax.plot([b[i, 0], b[i, 1], b[i, 1], b[i, 0], b[i, 0]], [b[j, 0], b[j, 0], b[j, 1], b[j, 1], b[j, 0]],
            ls=LINESTYLES["X"], color=COLORS["X"], lw=lw, zorder=2)


def draw_unsafe_2d(ax, ex, k=801, label=r"$\mathcal{D}$"):
    """Fill ``D`` (yellow) and draw ``dX`` (dashed) for a 2-D example; returns their handles."""
    b = ex.energy.region.bounds_float()
    _draw_shadow(ax, *unsafe_projection(ex.energy.cbf.unsafe, (0, 1), b, k=k), b)
    return [Patch(facecolor=COLORS["D"], edgecolor=COLORS["D_edge"], label=label),
            Line2D([], [], ls=LINESTYLES["X"], color=COLORS["X"], lw=0.9, label=r"$\partial\mathcal{X}$")]


def draw_safe_manifold_2d(ax, ex, xlim, ylim, k=1201):
    """``{sigma = 0}`` thin grey under ``S_sf`` (black, thinner than :func:`.drawing.scene`'s; no
    gids); returns the handles of both."""
    bounds = (xlim, ylim)
    draw_manifold(ax, ex.manifold, bounds, k, tag=False, colors=[SIGMA_IN_F["color"]],
                  linewidths=SIGMA_IN_F["lw"], linestyles=[SIGMA_IN_F["ls"]], zorder=2)
    draw_manifold(ax, ex.manifold, bounds, k, part="outside_F", tag=False, linewidths=1.0, zorder=2.1)
    return [Line2D([], [], color=COLORS["manifold"], lw=1.0, label=r"$\mathcal{S}_{\mathrm{sf}}$"),
            Line2D([], [], label=r"$\{\sigma = 0\} \cap \mathcal{F}$", **SIGMA_IN_F)]


#: How the part of ``{sigma = 0}`` inside ``F`` (not in ``S_sf``) is drawn.
SIGMA_IN_F = dict(color="0.45", lw=0.9, ls=(0, (1.5, 1.5)))


def data_limits(paths, boxes=(), margin=0.05):
    """Axis limits ``(xlim, ylim)`` that hold every point of ``paths`` (N x 2 arrays) and of
    ``boxes`` (``[(lo, hi), (lo, hi)]``), widened by ``margin`` times the span on each side."""
    pts = [np.asarray(p, dtype=float)[:, :2] for p in paths]
    pts += [np.array([[b[0][0], b[1][0]], [b[0][1], b[1][1]]], dtype=float) for b in boxes]
    P = np.concatenate(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    pad = margin * np.maximum(hi - lo, 1e-9)
    return (float(lo[0] - pad[0]), float(hi[0] + pad[0])), (float(lo[1] - pad[1]), float(hi[1] + pad[1]))


def _tf_mark(axs, tf):
    """``t_f`` as a dotted vertical line on ``axs`` and a tick label on the top edge of the
    first-row panels (``axs[0]``), above the data and below the title."""
    for row_i, row in enumerate(axs):
        for ax in row:
            mark_tf(ax, tf)
            if row_i == 0:
                top = ax.secondary_xaxis("top")
                top.set_xticks([tf], [r"$t_f$"])
                top.tick_params(length=3, pad=1, labelsize=8, colors="0.3")


# --------------------------------------------------------------------------- Figure 4 / 6
def _time_panels(fig, robust, nominal, *, sigma_names, u_names, tf):
    axs = fig.subplots(2, 2, sharex=True)
    tr_r, tr_n = robust.trajectory, nominal.trajectory
    (a, b), (c, d) = axs
    m = tr_r.sigma.shape[1]
    draw_signal(a, tr_r.t, tr_r.norm, COLORS["robust"], r"$u_{nom}+u_{rob}$")
    draw_signal(a, tr_n.t, tr_n.norm, COLORS["nominal"], r"$u_{nom}$")
    a.set_ylabel(LABELS["norm"])
    a.set_title(r"(a) $\|x(t, x_0)\|$")
    a.legend(loc="upper right")
    draw_signal(b, tr_r.t, tr_r.W0, COLORS["robust"], r"$u_{nom}+u_{rob}$")
    draw_signal(b, tr_n.t, tr_n.W0, COLORS["nominal"], r"$u_{nom}$")
    b.set_ylabel(LABELS["W0"])
    b.set_title(r"(b) $t \mapsto W_0(x(t))$")
    _tf_mark([[a, b], [c] + ([d] if m == 1 else [])], tf)
    shades = [COLORS["robust"], "#5dade2"]
    for j in range(m):
        draw_signal(c, tr_r.t, tr_r.sigma[:, j], shades[j % 2], sigma_names[j])
        c.plot(tr_r.t[:: _stride(len(tr_r.t), 4000)], tr_r.phi[:: _stride(len(tr_r.t), 4000), j],
               color=COLORS["phi"], ls=LINESTYLES["phi"], lw=1.2, label=sigma_names[j].replace(r"\sigma", r"\phi"))
    c.set_ylabel(r"$\sigma(t)$, $\phi(t)$")
    c.set_title(r"(c) sliding variable and planned transient")
    c.legend(loc="upper right", ncol=2 if m > 1 else 1)
    if m == 1:
        draw_signal(d, tr_r.t, tr_r.u[:, 0], COLORS["robust"], u_names[0])
        d.set_ylabel(LABELS["u"])
        d.set_title(r"(d) $u = u_{nom} + u_{rob}$")
        dax = [d]
    else:  # one strip per input, stacked in the place of panel (d)
        spec = d.get_subplotspec()
        d.remove()
        sub = spec.subgridspec(m, 1, hspace=0.08)
        dax = []
        for j in range(m):
            dj = fig.add_subplot(sub[j, 0], sharex=a)
            draw_signal(dj, tr_r.t, tr_r.u[:, j], shades[j % 2], u_names[j])
            dj.set_ylabel(u_names[j])
            mark_tf(dj, tf)
            if j < m - 1:
                dj.tick_params(labelbottom=False)
            dax.append(dj)
        dax[0].set_title(r"(d) $u = u_{nom} + u_{rob}$")
    s0 = tr_r.sigma[0]
    for j in range(m):
        c.plot([tr_r.t[0]], [s0[j]], marker="o", ms=3.5, color=shades[j % 2], zorder=5)
    for ax in [c] + dax[-1:]:
        ax.set_xlabel(LABELS["t"])
    return axs


def fig4(ex, robust, nominal):
    """Figure 4: Example 2 from ``x0`` = (3.5, 1.5): (a) ||x||, (b) W0, (c) sigma and phi, (d) u."""
    fig = figure(figsize=(7.6, 5.6))
    _time_panels(fig, robust, nominal, sigma_names=[r"$\sigma$"], u_names=[r"$u$"], tf=robust.summary.tf)
    return fig


def fig6(ex, robust, nominal):
    """Figure 6: Example 3 from ``x0`` = (2, 2.5, pi): as Figure 4, with two components of sigma and u."""
    fig = figure(figsize=(7.6, 5.6))
    _time_panels(fig, robust, nominal, sigma_names=[r"$\sigma_1$", r"$\sigma_2$"], u_names=[r"$u_1$", r"$u_2$"],
                 tf=robust.summary.tf)
    return fig


# --------------------------------------------------------------------------- Figure 5
#: Start markers of the three initial conditions of Example 2 (with :data:`IC_STYLES`).
IC_MARKERS = ("o", "s", "^")


def phase_plane(ax, ex, runs, color, xlim, ylim, title=None):
    """One panel of Figure 5: ``D``, ``dX``, ``{sigma = 0}`` and the paths of ``runs``; returns the
    legend handles."""
    handles = draw_unsafe_2d(ax, ex)
    handles += draw_safe_manifold_2d(ax, ex, xlim, ylim)
    for r, ls, mk in zip(runs, IC_STYLES, IC_MARKERS):
        p = _path(r.trajectory.x)
        ax.plot(p[:, 0], p[:, 1], color=color, ls=ls, lw=1.2, zorder=3)
        ax.plot(*r.x0, marker=mk, ms=7, color=color, mec="white", mew=0.7, ls="none", zorder=4)
    set_limits(ax, (xlim, ylim), equal=False)
    if title:
        ax.set_title(title)
    return handles


def fig5(ex, robust_runs, nominal_runs, xlim=None, ylim=None, margin=0.04):
    """Figure 5: phase planes, robust (left) and nominal (right); the shared limits default to the
    box holding every path and ``X``, widened by ``margin``."""
    if xlim is None or ylim is None:
        box = [tuple(v) for v in ex.energy.region.bounds_float()]
        lx, ly = data_limits([r.trajectory.x for r in list(robust_runs) + list(nominal_runs)], [box], margin)
        xlim, ylim = xlim or lx, ylim or ly
    fig = figure(figsize=(8.4, 4.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, sharey=True)
    handles = phase_plane(ax1, ex, robust_runs, COLORS["robust"], xlim, ylim, r"$u = u_{nom} + u_{rob}$")
    phase_plane(ax2, ex, nominal_runs, COLORS["nominal"], xlim, ylim, r"$u = u_{nom}$ (Euler, $dt = 10^{-4}$)")
    for r, ls, mk in zip(robust_runs, IC_STYLES, IC_MARKERS):
        handles.append(Line2D([], [], color="0.3", ls=ls, marker=mk, ms=6, label=r"$x_0=$" + fmt_x0(r.x0)))
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    return fig


# --------------------------------------------------------------------------- Example 2: the nominal law
ZERO_SET_STYLE = {
    "attracting": dict(color=COLORS["nominal"], lw=2.0, ls="-"),
    "repelling": dict(color=COLORS["nominal"], lw=1.2, ls=(0, (3, 2))),
    "regular": dict(color="black", lw=0.9, ls="-"),
}
ZERO_SET_LABEL = {
    "attracting": r"$b = 0$, $a > 0$, $\nabla b\cdot g > 0$ (attracting)",
    "repelling": r"$b = 0$, $a > 0$, $\nabla b\cdot g < 0$ (repelling)",
    "regular": r"$b = 0$, $a \leq 0$",
}


def draw_zero_set(ax, curves, alpha=1.0, labels=True):
    """Draw :func:`ssmc.book.example_runs.zero_set_curves` split by :func:`ssmc.book.example_runs.classify_zero_set`."""
    from ..example_runs import classify_zero_set, split_runs

    seen = set()
    for c in curves:
        for lab, segs in split_runs(c["points"], classify_zero_set(c)).items():
            seen.add(lab)
            for seg in segs:
                ax.plot(seg[:, 0], seg[:, 1], zorder=3, alpha=alpha, **ZERO_SET_STYLE[lab])
    return [Line2D([], [], label=ZERO_SET_LABEL[k], **ZERO_SET_STYLE[k])
            for k in ("attracting", "repelling", "regular") if k in seen] if labels else []


def fig_nominal_map(ex, nmap, curves, euler_runs, filippov, xlim=(0.9, 3.1), ylim=(-1.1, 1.1)):
    """Where ``u_nom`` is unbounded (left: ``log10 |u_nom|`` and ``{b = 0}`` by the signs of ``a`` and
    ``grad b . g``), and the nominal Euler runs against the Filippov reference (right)."""
    fig = figure(figsize=(8.8, 5.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, sharey=True)
    X1, X2 = np.meshgrid(nmap["x1"], nmap["x2"], indexing="xy")
    L = np.log10(np.maximum(nmap["abs_u"], 1e-3))
    im = ax1.pcolormesh(X1, X2, L, shading="auto", cmap="Greys", vmin=-1, vmax=4, zorder=0, rasterized=True)
    fig.colorbar(im, ax=ax1, location="bottom", shrink=0.8, aspect=30, pad=0.02,
                 label=r"$\log_{10}|u_{nom}(x)|$")
    hd = draw_unsafe_2d(ax1, ex)
    hd += draw_zero_set(ax1, curves)
    ax1.set_title(r"$|u_{nom}|$ and the set $b = \nabla W_0\cdot g = 0$")
    draw_unsafe_2d(ax2, ex)
    draw_zero_set(ax2, curves, alpha=0.45, labels=False)
    for r, ls in zip(euler_runs, RUN_STYLES):
        p = _path(r.trajectory.x, 40000)
        ax2.plot(p[:, 0], p[:, 1], color=COLORS["nominal"], lw=0.6, ls=ls, zorder=3)
        hd.append(Line2D([], [], color=COLORS["nominal"], lw=0.8, ls=ls, label=f"Euler, dt = {r.dt:g} (right)"))
    ax2.plot(filippov.x[:, 0], filippov.x[:, 1], color="black", lw=1.6, zorder=4)
    hd.append(Line2D([], [], color="black", lw=1.6, label="Filippov reference (right)"))
    ax2.plot(*filippov.x0, marker="o", ms=4, color="black", zorder=5)
    ax2.set_title(r"nominal run from $x_0 = $" + fmt_x0(filippov.x0))
    for a_ in (ax1, ax2):
        set_limits(a_, (xlim, ylim), equal=False)
    fig.legend(handles=hd, loc="outside lower center", ncol=3, fontsize=7.5, frameon=False)
    return fig


def fig_nominal_time(ex, euler_runs, filippov, tmax=1.5, W0_lim=(-20.0, 10.0), u_lim=(1e-3, 1e6)):
    """``W0(x(t))`` and ``|u_nom(t)|`` of the nominal Euler runs and the Filippov reference, clipped to
    ``W0_lim`` and ``u_lim`` (the Euler spikes go beyond; the chapter states their extent)."""
    fig = figure(figsize=(8.4, 3.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, sharex=True)
    handles = []
    for r, ls in zip(euler_runs, RUN_STYLES):
        tr = r.trajectory
        k = tr.t <= tmax
        draw_signal(ax1, tr.t[k], tr.W0[k], COLORS["nominal"], ls=ls, lw=0.8)
        draw_signal(ax2, tr.t[k], np.abs(tr.u_nom[k, 0]), COLORS["nominal"], ls=ls, lw=0.8)
        handles.append(Line2D([], [], color=COLORS["nominal"], ls=ls, lw=0.8, label=f"Euler, dt = {r.dt:g}"))
    k = filippov.t <= tmax
    ax1.plot(filippov.t[k], filippov.W0[k], color="black", lw=1.6)
    handles.append(Line2D([], [], color="black", lw=1.6, label="Filippov reference"))
    for lo, hi in filippov.sliding_intervals:
        if lo < tmax:
            for a_ in (ax1, ax2):
                a_.axvspan(lo, min(hi, tmax), color=COLORS["nominal"], alpha=0.08, lw=0)
    handles.append(Patch(facecolor=COLORS["nominal"], alpha=0.15, label=r"Filippov solution sliding on $b = 0$"))
    ax1.set_ylim(W0_lim)
    ax2.set_ylim(u_lim)
    ax1.set_ylabel(LABELS["W0"])
    ax1.set_title(r"$W_0(x(t))$")
    ax2.set_yscale("log")
    ax2.set_ylabel(r"$|u_{nom}(t)|$")
    ax2.set_title(r"$|u_{nom}|$ of the Euler runs")
    for a_ in (ax1, ax2):
        a_.set_xlabel(LABELS["t"])
        a_.set_xlim(0, tmax)
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    return fig


# --------------------------------------------------------------------------- Figure 7
def _draw_D_surface(ax, surf, alpha=0.35):
    X, Y, Z = surf
    ax.plot_surface(X, Y, Z, color=COLORS["D"], alpha=alpha, linewidth=0.2, edgecolor=COLORS["D_edge"],
                    shade=False, rstride=1, cstride=1)


def _box_edges(ax, b, **kw):
    import itertools

    for i in range(3):
        others = [j for j in range(3) if j != i]
        for v in itertools.product(*[b[j] for j in others]):
            p = np.zeros((2, 3))
            p[:, i] = b[i]
            for j, vv in zip(others, v):
                p[:, j] = vv
            ax.plot(p[:, 0], p[:, 1], p[:, 2], **kw)


#: Scale of the 3-D boxes of Figure 7 inside their axes, and the height of their titles (axes
#: fraction): the box fills the panel, and the title sits just above it.
ZOOM_3D = 1.1
TITLE_Y_3D = 0.93


def fig7(ex, runs, surf, projections, zoom=None):
    """Figure 7: the 3-D runs (``{kind: Run}``) with ``D`` (``surf``), whole and zoomed on ``X``; below,
    their projections on the coordinate planes with the shadow of ``D`` (``projections``)."""
    fig = figure(figsize=(10.0, 7.8), layout="constrained")
    gs = fig.add_gridspec(2, 6, height_ratios=[1.5, 1.0])
    ax3 = fig.add_subplot(gs[0, 0:3], projection="3d")
    axz = fig.add_subplot(gs[0, 3:6], projection="3d")
    axp = [fig.add_subplot(gs[1, 2 * i:2 * i + 2]) for i in range(3)]
    order = (("nominal", r"$u_{nom}$"), ("robust", r"$u_{nom}+u_{rob}$"),
             ("smc", r"$u_{nom} - k\,\bar\sigma^T/\|\bar\sigma\|$ (no $\phi$)"))
    from ..example_runs import split_runs

    b = ex.energy.region.bounds_float()
    unsafe = ex.energy.cbf.unsafe
    if zoom is None:
        zoom = b + np.array([[-0.3, 0.3], [-0.3, 0.5], [-0.2, 0.9]])
    for ax in (ax3, axz):
        _draw_D_surface(ax, surf)
        _box_edges(ax, b, color=COLORS["X"], ls=LINESTYLES["X"], lw=0.6)
    handles = [Patch(facecolor=COLORS["D"], edgecolor=COLORS["D_edge"], label=r"$\partial\mathcal{D}$ ($z = 4$)"),
               Line2D([], [], ls=LINESTYLES["X"], color=COLORS["X"], lw=0.6, label=r"$\partial\mathcal{X}$")]
    for kind, lab in order:
        r = runs[kind]
        p = _path(r.trajectory.x, 6000)
        col = COLORS[kind]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=col, lw=1.2)
        inz = np.all((p >= zoom[:, 0]) & (p <= zoom[:, 1]), axis=1)
        pz = np.where(inz[:, None], p, np.nan)
        axz.plot(pz[:, 0], pz[:, 1], pz[:, 2], color=col, lw=1.4)
        inside = unsafe.contains(r.trajectory.x)
        pieces = split_runs(r.trajectory.x, inside).get(True, []) if np.any(inside) else []
        pieces = [q[1:] if len(q) > 1 else q for q in pieces]  # drop the shared vertex outside D
        for q in pieces:
            for ax in (ax3, axz):
                ax.plot(q[:, 0], q[:, 1], q[:, 2], color="black", lw=2.4)
        for k_, axp_ in enumerate(axp):
            i, j = ((0, 1), (0, 2), (1, 2))[k_]
            axp_.plot(p[:, i], p[:, j], color=col, lw=1.1, zorder=3)
            for q in pieces:
                axp_.plot(q[:, i], q[:, j], color="black", lw=2.4, zorder=4)
        handles.append(Line2D([], [], color=col, lw=1.4, label=lab))
    if any(np.any(unsafe.contains(runs[k].trajectory.x)) for k, _ in order):
        handles.append(Line2D([], [], color="black", lw=2.4, label=r"inside $\mathcal{D}$"))
    x0 = np.asarray(runs["robust"].x0)
    for ax in (ax3, axz):
        ax.scatter(*x0, color="black", s=12, depthshade=False)
        ax.set_xlabel(LABELS["x1"])
        ax.set_ylabel(LABELS["x2"])
        ax.set_zlabel(LABELS["x3"])
        ax.view_init(elev=22, azim=-58)
        ax.set_box_aspect(None, zoom=ZOOM_3D)
    # a 3-D axes leaves a wide margin around its box: the title goes just above the box
    ax3.set_title("trajectories in $(x_1, x_2, x_3)$", y=TITLE_Y_3D)
    axz.set_xlim(zoom[0])
    axz.set_ylim(zoom[1])
    axz.set_zlim(zoom[2])
    axz.set_title(r"zoom on $\mathcal{X}$ (dashed box)", y=TITLE_Y_3D)
    names = (LABELS["x1"], LABELS["x2"], LABELS["x3"])
    for k_, axp_ in enumerate(axp):
        i, j = ((0, 1), (0, 2), (1, 2))[k_]
        _draw_shadow(axp_, *projections[(i, j)], b, (i, j), lw=0.8)
        axp_.plot(x0[i], x0[j], marker="o", ms=3.5, color="black", zorder=5)
        axp_.set_xlabel(names[i])
        axp_.set_ylabel(names[j])
        axp_.set_title(f"projection on $({names[i].strip('$')}, {names[j].strip('$')})$")
    fig.legend(handles=handles, loc="outside upper center", ncol=len(handles), fontsize=8, frameon=False)
    # the layout does not see the 3-D axis labels: keep room for the right panel's x3 label
    fig.get_layout_engine().set(rect=(0.0, 0.0, 0.965, 1.0))
    return fig


# --------------------------------------------------------------------------- Example 3: channels
def fig_channels(study, kinds=("robust", "smc", "nominal")):
    """Barrier margin along the runs of Example 3 (:func:`ssmc.book.example_runs.channel_study`)
    for each disturbance channel."""
    from ... import examples

    fig = figure(figsize=(8.4, 3.4), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(study), sharey=True))
    for ax, ch in zip(axs, study):
        unsafe = examples.get("example3", channel=ch).energy.cbf.unsafe
        for kind in kinds:
            tr = study[ch][kind].trajectory
            s = _stride(len(tr.t), 8000)
            ax.plot(tr.t[::s], metrics.signed_distances(unsafe, tr.x[::s]), color=COLORS[kind], ls="-", lw=1.2)
        ax.axhline(0.0, color=COLORS["D_edge"], lw=1.0)
        ax.axhspan(-1.0, 0.0, color=COLORS["D"], alpha=0.4, lw=0)
        ax.set_xlim(0, 2.0)
        ax.set_ylim(-0.3, 1.2)
        ax.set_title(f"channel: {ch}")
        ax.set_xlabel(LABELS["t"])
    axs[0].set_ylabel(r"signed distance to $\partial\mathcal{D}$")
    names = {"robust": r"robust ($u_{nom}+u_{rob}$)", "smc": r"SMC without $\phi$", "nominal": r"nominal ($u_{nom}$)"}
    fig.legend(handles=[Line2D([], [], color=COLORS[k], lw=1.2, label=names.get(k, k)) for k in kinds],
               loc="outside lower center", ncol=len(kinds), fontsize=8, frameon=False)
    return fig
