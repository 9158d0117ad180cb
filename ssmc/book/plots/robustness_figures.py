"""Figures of the robustness chapter and of the own-system chapter.

Every function draws the runs and rows the chapters' cells compute; nothing here simulates.
Several runs of one controller get a qualitative palette."""
from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from ...plotting import COLORS, LABELS, LINESTYLES
from ...tables import fmt_tex, fmt_x0
from .drawing import RUN_STYLES, draw_signal, draw_trajectory, legend_below, mark_tf, new_figure, scene


#: Line colours of the variable-step solvers (not controller colours: all runs are robust).
SOLVER_COLORS = {"RK45": "#8e44ad", "LSODA": "#d35400"}
#: The boundary-layer figure's lines: one qualitative palette (tab10) and one marker per layer.
LAYER_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
LAYER_MARKERS = ("o", "s", "^", "D", "v", "P")


# --------------------------------------------------------------------------- chapter 10
def disturbance_figure(manifold, runs, labels, bounds=((0.8, 3.6), (-1.4, 1.6)), k=500):
    """Robust runs (rows with a ``trajectory``) from one ``x0`` under several disturbances:
    (a) ``||sigma - phi||`` (per-bin maximum), (b) ``||x(t)||``, (c) the phase plane."""
    fig, axd = new_figure(mosaic=[["a", "c"], ["b", "c"]], figsize=(9.0, 6.6), width_ratios=[1.15, 1.0],
                          constrained=True)
    a, b, c = axd["a"], axd["b"], axd["c"]
    handles_runs = []
    for j, (r, lab) in enumerate(zip(runs, labels)):
        col, mk = LAYER_COLORS[j % len(LAYER_COLORS)], LAYER_MARKERS[j % len(LAYER_MARKERS)]
        style = dict(marker=mk, ms=4, mfc="white", mew=0.9)
        tr = r["trajectory"]
        err = np.linalg.norm(tr.sigma - tr.phi, axis=1)
        for ax, y in ((a, np.maximum(err, 1e-12)), (b, tr.norm)):
            draw_signal(ax, tr.t, y, col, lab, bins=1200, band=False, lw=1.0, markevery=(15 * j, 120), **style)
        c.plot(tr.x[:, 0], tr.x[:, 1], color=col, lw=0.9, label=lab, zorder=5 + j,
               markevery=(j * len(tr.t) // (12 * len(runs)), max(1, len(tr.t) // 12)), **style)
        handles_runs.append(Line2D([], [], color=col, lw=1.0, label=lab, **style))
    tf = runs[0]["trajectory"].summary.tf
    for ax in (a, b):
        ax.set_yscale("log")
        ax.set_xlabel(LABELS["t"])
        mark_tf(ax, tf)
    a.set_ylim(1e-4, None)
    a.set_ylabel(r"$\|\sigma(t) - \phi(t)\|$ (max per bin)")
    a.set_title(r"(a) distance to the planned $\phi$")
    b.set_ylabel(LABELS["norm"])
    b.set_title(r"(b) $\|x(t)\|$")
    legend_below(b, handles_runs, ncol=len(handles_runs), fontsize=7, bbox_to_anchor=(0.5, -0.2))
    handles = scene(c, manifold, bounds, k, manifold_part="outside_F")
    c.plot([runs[0]["trajectory"].x[0, 0]], [runs[0]["trajectory"].x[0, 1]], "o", color="black", ms=3.5, zorder=9)
    c.set_title(r"(c) the runs in the $(x_1, x_2)$ plane")
    legend_below(c, handles, ncol=3)
    return fig


def steps_figure(rows, paper_dt=1e-4):
    """The Euler-step study (one row per run, with ``x0`` and ``dt``) on log-log axes: per ``x0``,
    (a) the largest and (b) the RMS ``||sigma - phi||`` after reaching, (c) the state error
    against the ideal sliding motion, with a slope-1 guide through the paper's step; (d) the
    three errors divided by ``dt`` for the last ``x0`` (flat: first order)."""
    fig, axd = new_figure(mosaic=[["a", "b"], ["c", "d"]], figsize=(9.0, 6.4), sharex=True)
    axs = [axd["a"], axd["b"], axd["c"]]
    x0s = list(dict.fromkeys(r["x0"] for r in rows))
    markers = ("o", "s", "^", "D")
    panels = [("err_max", r"$\max_{t \geq t_r} \|\sigma - \phi\|$", "(a) chattering amplitude"),
              ("err_rms", r"RMS$_{t \geq t_r} \|\sigma - \phi\|$", "(b) RMS tracking error"),
              ("state_err", r"$\max_t \|x_{dt}(t) - x_{\mathrm{ref}}(t)\|$", "(c) state error vs ideal sliding")]
    for ax, (key, ylab, title) in zip(axs, panels):
        for j, x0 in enumerate(x0s):
            rs = [r for r in rows if r["x0"] == x0 and r.get(key) is not None]
            if not rs:
                continue
            dts = np.array([r["dt"] for r in rs])
            ys = np.array([r[key] for r in rs])
            ax.plot(dts, ys, marker=markers[j % 4], ls=RUN_STYLES[j % 4], ms=4, color=COLORS["robust"],
                    label=r"$x_0 = $" + fmt_x0(x0))
            if j == 0:
                ref = [r[key] for r in rs if r["dt"] == paper_dt]
                if ref:
                    guide = ref[0] * dts / paper_dt
                    ax.plot(dts, guide, color="0.55", lw=0.9, ls=(0, (4, 3)), label=r"slope 1 ($\propto dt$)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"Euler step $dt$ [s]")
        ax.set_ylabel(ylab)
        ax.set_title(title)
        ax.axvline(paper_dt, color="0.7", lw=0.8, ls=":", zorder=0)
    axs[0].legend(loc="upper left", fontsize=7)
    d = axd["d"]
    for key, ylab, mk in (("err_max", "max", "o"), ("err_rms", "RMS", "s"), ("state_err", "state", "^")):
        rs = [r for r in rows if r["x0"] == x0s[-1] and r.get(key) is not None]
        if rs:
            dts = np.array([r["dt"] for r in rs])
            d.plot(dts, np.array([r[key] for r in rs]) / dts, marker=mk, ms=4, color=COLORS["robust"],
                   ls="-", lw=0.9, label=ylab)
    d.set_xscale("log")
    d.set_yscale("log")
    d.set_xlabel(r"Euler step $dt$ [s]")
    d.set_ylabel(r"error $/\, dt$ [1/s]")
    d.set_title(r"(d) the same errors divided by $dt$, $x_0 = $" + fmt_x0(x0s[-1]))
    d.axvline(paper_dt, color="0.7", lw=0.8, ls=":", zorder=0)
    d.legend(loc="upper left", fontsize=7)
    return fig


def boundary_layer_figure(rows_by_bl, window=(6.0, 6.02), bin_width=0.5):
    """The saturated unit control, ``{bl: row}`` from one ``x0`` (every step recorded): (a) ``u``
    and (b) ``sigma`` over a short ``window`` of the sliding phase; (c) the total variation of
    ``u`` per second in bins of ``bin_width`` s; one legend under the panels."""
    from ..robustness_studies import tv_profile

    fig, axd = new_figure(mosaic=[["a", "b"], ["c", "c"]], figsize=(9.0, 6.8), constrained=True)
    a, b, c = axd["a"], axd["b"], axd["c"]
    bls = sorted(rows_by_bl)
    handles = []
    for j, bl in enumerate(bls):
        col, mk = LAYER_COLORS[j % len(LAYER_COLORS)], LAYER_MARKERS[j % len(LAYER_MARKERS)]
        tr = rows_by_bl[bl]["trajectory"]
        sel = (tr.t >= window[0]) & (tr.t <= window[1])
        lab = "paper, $b_l = 0$" if bl == 0 else f"$b_l = {bl:g}$"
        every = max(1, int(sel.sum()) // 8)
        style = dict(color=col, lw=0.9, marker=mk, ms=4.5, mfc="white", mew=1.0)
        a.plot(tr.t[sel], tr.u[sel, 0], drawstyle="steps-post", markevery=(j * every // len(bls), every), **style)
        b.plot(tr.t[sel], tr.sigma[sel, 0], drawstyle="steps-post", markevery=(j * every // len(bls), every), **style)
        mids, tv = tv_profile(tr, bin_width)
        c.plot(mids, tv, drawstyle="steps-mid", markevery=(j % 3, 3), **style)
        handles.append(Line2D([], [], label=lab, **style))
    for ax in (a, b):
        ax.set_xlabel(LABELS["t"])
        ax.set_xlim(*window)
        ax.xaxis.set_major_locator(MaxNLocator(4))
    a.set_ylabel(LABELS["u"])
    a.set_title(f"(a) control, $t \\in [{window[0]:g}, {window[1]:g}]$ s")
    b.set_ylabel(LABELS["sigma"])
    b.set_title("(b) sliding variable, same window")
    c.set_yscale("log")
    c.set_xlabel(LABELS["t"])
    c.set_ylabel(r"total variation of $u$ per second [1/s]")
    c.set_title(f"(c) switching activity per {bin_width:g}-s bin")
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False)
    return fig


def variable_step_figure(manifold, study, bounds=((1.5, 3.1), (-0.45, 1.35)), k=500):
    """Variable-step solvers on the robust loop (``study``: ``reference``, ``runs`` of
    :func:`ssmc.variable_step_run`, ``euler`` rows): (a) the accepted steps of the loosest
    tolerance of each method, (b) the evaluations spent up to ``t``, with Euler's (one per
    step), (c) the accepted points with the ideal sliding motion."""
    fig, axd = new_figure(mosaic=[["a", "c"], ["b", "c"]], figsize=(9.5, 7.6), width_ratios=[1.2, 1.0],
                          constrained=True)
    a, b, c = axd["a"], axd["b"], axd["c"]
    runs = study["runs"]
    loosest = {}
    for r in runs:
        if r["method"] not in loosest or r["rtol"] > loosest[r["method"]]["rtol"]:
            loosest[r["method"]] = r
    for r in runs:
        col = SOLVER_COLORS.get(r["method"], "0.3")
        ls = "-" if r is loosest[r["method"]] else ":"
        lab = f"{r['method']}, rtol = {r['rtol']:g}"
        if r is loosest[r["method"]] and len(r["h"]):
            a.plot(r["t"][1:], r["h"], ".", color=col, ms=1.2, alpha=0.5, rasterized=True)
        b.plot(r["t"], r["nfev_cum"], color=col, ls=ls, lw=1.2, label=lab)
        if r["status"] == "budget":
            b.plot([r["t_end"]], [r["nfev_cum"][-1]], "x", color=col, ms=6)
    for e in study["euler"]:
        a.axhline(e["dt"], color=COLORS["robust"], lw=1.0, ls="--")
        tt = np.array([e["dt"], e["t_end"]])
        b.plot(tt, tt / e["dt"], color=COLORS["robust"], lw=1.0, ls="--")
        b.annotate(f"Euler, $dt = {fmt_tex(e['dt'])}$", (e["t_end"], e["t_end"] / e["dt"]), ha="right", va="bottom",
                   fontsize=7, color=COLORS["robust"])
    a.set_yscale("log")
    a.set_xlabel(LABELS["t"])
    a.set_ylabel(r"accepted step $h_k$ [s]")
    a.set_title("(a) accepted steps of the loosest-tolerance runs", fontsize=9)
    # legends under their panels, never over the data
    legend_below(a, [Line2D([], [], ls="", marker="o", ms=4, color=SOLVER_COLORS.get(m, "0.3"), label=m)
                     for m in loosest] + [Line2D([], [], color=COLORS["robust"], ls="--", label="Euler steps")],
                 ncol=3, fontsize=7, bbox_to_anchor=(0.5, -0.2))
    b.set_yscale("log")
    b.set_xlabel(LABELS["t"])
    b.set_ylabel("right-hand-side evaluations up to $t$")
    b.set_title(r"(b) work (x: evaluation budget exhausted)", fontsize=9)
    legend_below(b, b.get_legend_handles_labels()[0], ncol=2, fontsize=7, bbox_to_anchor=(0.5, -0.2))
    handles = scene(c, manifold, bounds, k, manifold_part="outside_F")
    ref = study["reference"]
    tt = np.linspace(0.0, ref.t_end, 400)
    xr = ref(tt)
    c.plot(xr[:, 0], xr[:, 1], color="black", lw=2.4, alpha=0.3, zorder=4)
    handles.append(Line2D([], [], color="black", lw=2.4, alpha=0.3, label=r"ideal sliding, $\sigma = \phi$"))
    for r in runs:
        col = SOLVER_COLORS.get(r["method"], "0.3")
        ls = "-" if r is loosest[r["method"]] else ":"
        c.plot(r["x"][:, 0], r["x"][:, 1], color=col, lw=0.9, ls=ls, zorder=5)
        handles.append(Line2D([], [], color=col, lw=0.9, ls=ls, label=f"{r['method']}, rtol = {r['rtol']:g}"))
    c.plot([xr[0, 0]], [xr[0, 1]], "o", color="black", ms=3.5, zorder=6)
    c.set_title(r"(c) the accepted points, $t \leq$ " + f"{ref.t_end:g} s", fontsize=9)
    legend_below(c, handles, ncol=2)
    return fig


# --------------------------------------------------------------------------- chapter 11
def own_system_phase_figure(manifold, runs, bounds, zoom=None, k=600):
    """Runs ``(trajectory, role, label)`` of a 2-D system in the plane, and a zoom (bounds) on ``D``."""
    if zoom is not None:
        boxes = [np.asarray(bb, dtype=float) for bb in (bounds, zoom)]
        aspect = [np.ptp(bb[0]) / np.ptp(bb[1]) for bb in boxes]
        fig, axs = new_figure(1, 2, figsize=(9.5, 4.6), gridspec_kw={"width_ratios": aspect})
    else:
        fig, axs = new_figure(1, 1, figsize=(6.0, 4.8))
    axs = np.atleast_1d(axs)
    for ax, bb in zip(axs, [bounds] + ([zoom] if zoom is not None else [])):
        handles = scene(ax, manifold, bb, k, manifold_part="outside_F")
        for tr, role, lab in runs:
            draw_trajectory(ax, tr, role, label=lab)
            handles.append(Line2D([], [], color=COLORS[role], lw=1.4, label=lab))
        legend_below(ax, handles, ncol=3)
    axs[0].set_title(r"(a) the $(x_1, x_2)$ plane")
    if zoom is not None:
        axs[1].set_title(r"(b) zoom on $\mathcal{X}$")
    return fig


def own_system_time_figure(robust, others=(), tf=None):
    """(a) ``||x(t)||`` of the runs, (b) ``sigma`` and ``phi``, (c) ``u`` of the robust run."""
    fig, axd = new_figure(mosaic=[["a", "a"], ["b", "c"]], figsize=(9.0, 6.0))
    a, b, c = axd["a"], axd["b"], axd["c"]
    for tr, role, lab in [(robust, "robust", r"$u_{nom} + u_{rob}$")] + list(others):
        a.plot(tr.t, tr.norm, color=COLORS[role], lw=1.1, label=lab)
    a.set_yscale("log")
    a.set_ylabel(LABELS["norm"])
    a.set_title(r"(a) $\|x(t)\|$")
    a.legend(loc="lower left", fontsize=7)
    b.plot(robust.t, robust.sigma[:, 0], color=COLORS["robust"], lw=1.1, label=r"$\sigma(t)$")
    b.plot(robust.t, robust.phi[:, 0], color=COLORS["phi"], ls=LINESTYLES["phi"], lw=1.1, label=r"$\phi(t)$")
    b.set_ylabel(r"$\sigma(t)$, $\phi(t)$")
    b.set_title(r"(b) sliding variable and planned transient")
    b.legend(loc="upper right", fontsize=7)
    c.plot(robust.t, robust.u[:, 0], color=COLORS["robust"], lw=0.5)
    c.set_ylabel(LABELS["u"])
    c.set_title(r"(c) $u = u_{nom} + u_{rob}$")
    for ax in (a, b, c):
        ax.set_xlabel(LABELS["t"])
        if tf is not None:
            mark_tf(ax, tf)
    return fig


def beta_scan_figure(design):
    """The reaching-phase barrier margin against ``beta`` (:func:`ssmc.design.auto_transient`)."""
    fig, ax = new_figure(1, 1, figsize=(5.2, 3.4))
    sc = design.scanned
    ax.plot(sc[:, 0], sc[:, 1], "o-", color=COLORS["robust"], ms=3)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.plot([float(design.beta[0])], [design.margin], "*", color="black", ms=10, label=r"chosen $\beta$")
    ax.set_xlabel(r"$\beta$ in $\phi(t) = \alpha(1 + \cos t) + \beta \sin t$")
    ax.set_ylabel(r"min barrier margin on $[0, t_f]$")
    ax.legend(loc="lower right", fontsize=7)
    return fig
