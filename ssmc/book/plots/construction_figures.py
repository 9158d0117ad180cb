"""Figures 1-3 of the paper and the book's figures of chapters 1-5 (drawn with :mod:`.drawing`)."""
from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from ...plotting import COLORS, LABELS, LINESTYLES
from .drawing import (EXTRA_COLORS, RUN_STYLES, draw_D, draw_D0, draw_F, draw_g0_zero, draw_line, draw_origin,
                      draw_trajectory, draw_U, draw_X_boundary, draw_X_minus_F, handle, legend_below, mark_tf,
                      new_figure, scene, set_limits, tagged)


# --------------------------------------------------------------------------- Figure 1
def figure1(example, design, classical, smc, robust, bounds=((-0.5, 4.0), (-2.0, 2.0)), k=500):
    """Figure 1: (a) a classical linear manifold (``design``) piercing ``D`` and the unit control
    sliding through ``D``; (b) the safe sliding manifold with SMC without ``phi`` (green) and the
    robust controller with ``phi`` (blue) from one initial state."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.6, 4.4))
    h = scene(a, example.manifold, bounds, k)
    draw_line(a, design.c, bounds)
    h.append(Line2D([], [], color=COLORS["classical"], lw=1.6,
                    label=rf"$\sigma_{{\mathrm{{lin}}}} = {design.c[0]:.3g}\,x_1 + x_2 = 0$"))
    draw_trajectory(a, classical, "smc")
    h.append(Line2D([], [], color=COLORS["smc"], label="unit SMC on the linear manifold"))
    a.set_title("(a) classical linear sliding manifold")
    legend_below(a, h)

    h = scene(b, example.manifold, bounds, k, manifold_part="split")
    draw_trajectory(b, smc, "smc")
    draw_trajectory(b, robust, "robust")
    h += [Line2D([], [], color=COLORS["smc"], label=r"SMC without $\phi$"),
          Line2D([], [], color=COLORS["robust"], label=r"robust, with $\phi$")]
    b.set_title("(b) safe sliding manifold")
    legend_below(b, h)
    return fig


# --------------------------------------------------------------------------- Figure 2
def figure2(example, bounds=None, k=700):
    """Figure 2: the inclusions ``X ⊃ F ⊇ D0 ⊇ D``, drawn from the sets of Example 2."""
    reg = example.energy.region.bounds_float()
    bounds = reg + np.array([[-0.15, 0.15], [-0.15, 0.15]]) if bounds is None else np.asarray(bounds, dtype=float)
    fig, ax = new_figure(1, 1, figsize=(5.0, 4.8))
    set_limits(ax, bounds)
    draw_X_minus_F(ax, example.manifold, bounds, k)
    draw_F(ax, example.manifold, bounds, k)
    draw_D0(ax, example.energy, bounds, k)
    draw_D(ax, example.energy.cbf.unsafe, bounds, k)
    draw_X_boundary(ax, example.energy.region)
    handles = [handle("dX"), handle("F", label=r"$\mathcal{F} = \{x \in \mathcal{X}: W_0 > -\eta\}$"),
               handle("D0", label=r"$\mathcal{D}_0 = \{x \in \mathcal{X}: W_0 > 0\}$"), handle("D"),
               handle("XminusF")]
    legend_below(ax, handles, ncol=3, bbox_to_anchor=(0.5, -0.13))
    return fig


# --------------------------------------------------------------------------- Figure 3
def figure3(example, bounds=((-3.0, 4.0), (-2.5, 2.5)), k=700):
    """Figure 3: left, ``dX``, ``D`` and ``{grad W0 . e2 = 0}``; right, the zoom on ``X`` with
    ``X \\ F`` green and ``dD0`` red."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.8, 4.4))
    h = scene(a, example.manifold, bounds, k, manifold_part="all")
    h[-1] = handle("manifold", label=r"$\{\nabla W_0 \cdot e_2 = 0\}$")
    legend_below(a, h, ncol=3)
    a.set_title(r"(a) $\{\nabla W_0\cdot e_2 = 0\}$ in the plane")
    reg = example.energy.region.bounds_float()
    zoom = reg + np.array([[-0.05, 0.05], [-0.05, 0.05]])
    h = scene(b, example.manifold, zoom, max(k, 900), manifold_part="all", X_minus_F=True, dD0=True)
    legend_below(b, h, ncol=3)
    b.set_title(r"(b) zoom on $\mathcal{X}$")
    return fig


# --------------------------------------------------------------------------- chapter 3: U, D0, D
def sets_figure(example, bounds=((-7.0, 7.0), (-7.0, 7.0)), k=700):
    """The sets of Assumption 1 for a 2-D example: (a) ``U`` in the plane, (b) zoom on ``X``."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.6, 4.4))
    reg = example.energy.region.bounds_float()
    zoom = reg + np.array([[-0.1, 0.1], [-0.1, 0.1]])
    for ax, bb in ((a, bounds), (b, zoom)):
        set_limits(ax, bb)
        draw_U(ax, example.energy, bb, k)
        draw_D0(ax, example.energy, bb, k)
        draw_D(ax, example.energy.cbf.unsafe, bb, k)
        draw_X_boundary(ax, example.energy.region)
        draw_origin(ax)
    handles = [handle("U"), handle("D0", label=r"$\mathcal{D}_0 = \{x\in\mathcal{X}: W_0 > 0\}$"),
               handle("D"), handle("dX")]
    legend_below(a, handles, ncol=2)
    a.set_title(r"(a) $\mathcal{U}$ is bounded by $V = \lambda\epsilon - \kappa$ outside $\mathcal{X}$")
    b.set_title(r"(b) zoom on $\mathcal{X}$")
    return fig


# --------------------------------------------------------------------------- chapter 4: where Assumption 2 breaks
def _grid_cells(ax, points, bounds, grid, color, gid):
    """Squares of a ``grid`` x ``grid`` cell size over ``bounds`` centred on ``points`` (if any)."""
    b = np.asarray(bounds, dtype=float)
    w, hgt = (b[:, 1] - b[:, 0]) / (grid - 1)
    if len(points):
        pc = PatchCollection([Rectangle((p[0] - w / 2, p[1] - hgt / 2), w, hgt) for p in points], facecolor="none",
                             edgecolor=color, linewidth=0.7, zorder=4)
        ax.add_collection(pc)
        tagged(pc, gid)


def corner_figure(example, connectivity, arcs, trajectory, zoom_b=((1.975, 2.012), (-1.006, -0.985)), k=700):
    """Two zooms where ``F`` is tight: (a) the unsafe branch's ``arcs`` outside ``F`` and the grid cells
    of the extra components of ``S_sf``; (b) the corner ``(2, -1)`` and a robust ``trajectory``
    recorded at every step, its samples inside ``F`` marked."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.8, 4.6))
    za = np.array([[1.0, 1.3], [0.45, 1.0]])
    scene(a, example.manifold, za, k, manifold_part="split", X_minus_F=True)
    a.set_aspect("auto")
    for arc in arcs:
        (ln,) = a.plot(arc["points"][:, 0], arc["points"][:, 1], color=EXTRA_COLORS["highlight"], lw=4.0,
                       alpha=0.7, zorder=2.9)
        tagged(ln, "arc_outside_F")
    extra = [c for i, cells in enumerate(connectivity["points"]) if i != connectivity["origin_component"] - 1
             for c in cells]
    _grid_cells(a, extra, connectivity["bounds"], connectivity["grid"], "black", "extra_component")
    legend_below(a, [handle("XminusF"), handle("D"), handle("ssm"), handle("manifold_in_F"),
                     Line2D([], [], color=EXTRA_COLORS["highlight"], lw=4, alpha=0.7,
                            label=r"unsafe branch outside $\mathcal{F}$"),
                     Patch(facecolor="none", edgecolor="black", label="grid cells of the extra components")])
    a.set_title("(a) a piece of the closed branch lies outside $\\mathcal{F}$")

    zb = np.asarray(zoom_b, dtype=float)
    scene(b, example.manifold, zb, k, manifold_part="split", X_minus_F=True)
    b.set_aspect("auto")
    draw_trajectory(b, trajectory, "robust", start=False, lw=0.6, zorder=2.8)
    inF = example.manifold.F_contains(trajectory.x)
    (m,) = b.plot(trajectory.x[inF, 0], trajectory.x[inF, 1], "x", color=EXTRA_COLORS["inF"], ms=6, zorder=7)
    tagged(m, "samples_in_F")
    legend_below(b, [handle("XminusF"), handle("dX"), handle("ssm"), handle("manifold_in_F"),
                     Line2D([], [], color=COLORS["robust"], lw=0.6, label="robust trajectory (every Euler step)"),
                     Line2D([], [], color="black", marker="x", ls="none", label=r"steps inside $\mathcal{F}$")])
    b.set_title(r"(b) the corner $(2, -1)$, where $\mathcal{S}_{\mathrm{sf}}$ touches $\partial\mathcal{F}$")
    return fig


def g0_figure(example, singular, bounds=((0.95, 1.5), (-1.05, 1.05)), k=700):
    """Where ``g0 = d sigma/dx . g`` vanishes near ``X \\ F``, with the singular grid cells outside ``F``."""
    fig, ax = new_figure(1, 1, figsize=(5.2, 5.0))
    h = scene(ax, example.manifold, bounds, k, manifold_part="split", X_minus_F=True)
    ax.set_aspect("auto")
    draw_g0_zero(ax, example.manifold, bounds, k)
    _grid_cells(ax, singular["singular_points"], singular["bounds"], singular["grid"], EXTRA_COLORS["g0_zero"],
                "singular_cells")
    h += [handle("g0_zero"), Patch(facecolor="none", edgecolor=EXTRA_COLORS["g0_zero"],
                                   label=r"grid cells with $g_0 = 0$ outside $\mathcal{F}$")]
    legend_below(ax, h, ncol=2)
    return fig


# --------------------------------------------------------------------------- chapter 5: time plots
def _sigma_phi(a, b, t, sigma, phi, err_lw):
    """``sigma`` and ``phi`` on ``a``, ``|sigma - phi|`` on ``b`` (log scale)."""
    tagged(a.plot(t, sigma, color=COLORS["robust"], label=r"$\sigma(t)$")[0], "sigma")
    tagged(a.plot(t, phi, color=COLORS["phi"], ls=LINESTYLES["phi"], label=r"$\phi(t)$")[0], "phi")
    err = np.maximum(np.abs(sigma - phi), 1e-9)
    tagged(b.semilogy(t, err, color=COLORS["robust"], lw=err_lw, label=r"$|\sigma - \phi|$")[0], "tracking_error")


def lemma1_figure(runs, nominal=None, bands=None, gain=True):
    """Lemma 1 and Theorem 1 along ``runs`` (``[(x0, trajectory)]``, one column each): ``sigma``
    and ``phi``; ``|sigma - phi|`` (log scale, with the Euler ``bands``); ``W0`` (robust, and the
    ``nominal`` trajectories); and, if ``gain``, Lemma 1's gain ``k(t)``; ``t_f`` dashed."""
    ncol = len(runs)
    nrow = 4 if gain else 3
    fig, axes = new_figure(nrow, ncol, figsize=(2.9 * ncol, 2.2 * nrow), sharex="col")
    axes = np.asarray(axes).reshape(nrow, ncol)
    for j, (x0, tr) in enumerate(runs):
        tf = tr.summary.tf
        a, b, c = axes[:3, j]
        _sigma_phi(a, b, tr.t, tr.sigma[:, 0], tr.phi[:, 0], 0.8)
        a.set_title(rf"$x_0 = ({x0[0]:g}, {x0[1]:g})$")
        if bands is not None:
            (lb,) = b.semilogy(tr.t, bands[j], color="0.25", lw=1.0, label="Euler band")
            tagged(lb, "euler_band")
        (lw,) = c.plot(tr.t, tr.W0, color=COLORS["robust"], label="robust")
        tagged(lw, "W0:robust")
        if nominal is not None:
            (ln,) = c.plot(nominal[j].t, nominal[j].W0, color=COLORS["nominal"], label="nominal")
            tagged(ln, "W0:nominal")
        col = [a, b, c]
        if gain:
            d = axes[3, j]
            (lk,) = d.plot(tr.t, tr.gain, color=COLORS["robust"], lw=0.9)
            tagged(lk, "gain")
            col.append(d)
        for ax in col:
            mark_tf(ax, tf, "tf", color="0.35", ls="--", lw=0.9, zorder=0.5)
        col[-1].set_xlabel(LABELS["t"])
        if j == 0:
            a.set_ylabel(LABELS["sigma"])
            b.set_ylabel(r"$|\sigma(t) - \phi(t)|$")
            c.set_ylabel(LABELS["W0"])
            if gain:
                col[-1].set_ylabel(r"$k(t, x(t))$")
            a.legend(loc="upper right")
            c.legend(loc="upper right")
            if bands is not None:
                b.legend(loc="lower right")
    return fig


def beta_figure(example, scans, runs, bounds=((0.5, 4.0), (-2.0, 2.0)), k=500):
    """(a) the reaching-phase margin against ``beta`` (``scans``: ``[(x0, TransientDesign)]``, the
    paper's ``beta`` marked); (b) the reaching phases of ``runs`` (``[(beta, trajectory)]``)."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.8, 4.2))
    # one qualitative palette (tab10), skipping the colours the book reserves (nominal red, SMC
    # green, D yellow), split in two disjoint halves: colour and marker mean x0 in (a), beta in (b)
    tab10 = matplotlib.colormaps["tab10"]
    pal_a, pal_b = [tab10(j) for j in (0, 1, 4)], [tab10(j) for j in (5, 6, 9)]
    mk_a, mk_b = ["o", "s", "^"], ["x", "+", "v"]
    styles_b = ["--", "-.", "-"]      # (b): none dotted, as {sigma = 0} in F
    for i, (x0, d) in enumerate(scans):
        (ln,) = a.plot(d.scanned[:, 0], d.scanned[:, 1], color=pal_a[i % 3], ls=RUN_STYLES[i % 4],
                       marker=mk_a[i % 3], ms=4, lw=1.2, label=rf"$x_0 = ({x0[0]:g}, {x0[1]:g})$")
        tagged(ln, "margin_scan")
        if d.paper_beta is not None:
            (pm,) = a.plot([d.paper_beta], [d.paper_margin], "*", color="black", ms=10, zorder=5)
            tagged(pm, "paper_beta")
    a.axhline(0.0, color=COLORS["D_edge"], lw=1.0)
    a.plot([], [], "*", color="black", ms=9, ls="none", label=r"paper's $\beta$")
    a.set_xlabel(r"$\beta$")
    a.set_ylabel(r"min. distance to $\partial\mathcal{D}$ on $[0, t_f]$")
    legend_below(a, a.get_legend_handles_labels()[0], ncol=2)
    a.set_title(r"(a) reaching-phase margin against $\beta$")
    scene(b, example.manifold, bounds, k, manifold_part="split")
    for i, (beta, tr) in enumerate(runs):
        sel = tr.t <= tr.summary.tf
        n_sel = int(sel.sum())
        ln = b.plot(tr.x[sel, 0], tr.x[sel, 1], color=pal_b[i % 3], ls=styles_b[i % 3], lw=1.4, zorder=5,
                    marker=mk_b[i % 3], ms=6, mew=1.4, markevery=max(1, n_sel // 8), label=rf"$\beta = {beta:g}$")[0]
        tagged(ln, "trajectory:robust")
    legend_below(b, b.get_legend_handles_labels()[0], ncol=3)
    b.set_title(r"(b) reaching phases $[0, t_f]$ for a few $\beta$")
    return fig


def unknown_ic_figure(trajectory, info, t_max=1.0):
    """The remark on ``phi(0) != sigma(0)``: ``sigma`` and ``phi`` over ``[0, t_max]`` and
    ``|sigma - phi|`` (log scale), with the bound ``T`` (as printed and from the comparison
    lemma) and the observed reaching time."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.6, 3.4))
    sel = trajectory.t <= t_max
    t = trajectory.t[sel]
    _sigma_phi(a, b, t, trajectory.sigma[sel, 0], trajectory.phi[sel, 0], 0.9)
    marks = [("T_paper", info["T_paper"], ":", r"$T$ as printed"),
             ("T_comparison", info["T_comparison"], "--", r"$T$ from the comparison lemma")]
    if info.get("reach_time") is not None:
        marks.append(("reach_time", info["reach_time"], "-", "observed reaching time"))
    for ax in (a, b):
        for gid, val, style, lab in marks:
            ln = ax.axvline(val, color="0.3", ls=style, lw=0.9, label=lab if ax is b else None)
            tagged(ln, gid)
        ax.set_xlabel(LABELS["t"])
    a.set_ylabel(LABELS["sigma"])
    b.set_ylabel(r"$|\sigma(t) - \phi(t)|$")
    a.legend(loc="upper right")
    b.legend(loc="upper right", fontsize=7)
    return fig
