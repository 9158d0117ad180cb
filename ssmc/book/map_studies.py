"""The studies of the maps chapter (chapter 9): safety and convergence maps of Example 2.

Every function returns the named results the chapter glues (a dict ``glue name -> value``, to
be passed to :func:`ssmc.book.glue_all`), computed exactly as the chapter states them; the maps
themselves come from :mod:`ssmc.maps` and the figures from :mod:`ssmc.book.plots.map_figures`.

* :func:`grid_numbers` -- the grid, horizon and step of the overview maps.
* :func:`failed_either`, :func:`entered_both`, :func:`first_in_F` -- cell masks and a run's
  first time in ``F``.
* :func:`overview_maps`, :func:`count_rows`, :func:`overview_counts` -- the three maps
  (nominal, safe SMC, SMC without ``phi``) on one grid and the counts of their cells
  (``tab_maps_counts``), with the safe-SMC failures.
* :func:`filippov_sample` -- continuous-time (Filippov) nominal solutions behind a sample of the
  nominal cells that enter ``D`` at both steps (``tab_maps_filippov``).
* :func:`zoom_numbers` -- the finer safe-SMC map of ``X``: where its failures start (``F``,
  ``D0``), how fast they enter ``D``, which cells have no safe design.
* :func:`isolated_arc`, :func:`arc_numbers` -- the isolated arc of ``S_sf`` outside ``F``
  (where ``a > 0``); :func:`dW0_on_arc` -- the largest ``a`` on it, as the check table has it.
* :func:`single_runs`, :func:`single_run_numbers` -- single runs from the arc, from the cell
  beside it and from the step-dependent cell of the overview map.
* :func:`perturbation_study` -- a step-dependent start of the zoom map moved by ``+-eps``.
* :func:`design_study` -- the paper's ``(alpha, beta)``, :func:`ssmc.design.auto_transient` and
  the batch design for the paper's three initial conditions (``tab_maps_designs``).
* :func:`disturbance_sweep`, :func:`sweep_numbers` -- safe SMC and SMC without ``phi`` over a
  grid of disturbance scales (:func:`ssmc.maps.sweep`).

Nothing here plots.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import batch, continuous, design, maps, tables
from ..control import RobustController, UnitSMC
from ..simulate import simulate
from . import example_runs, markdown

#: Row labels of the three controllers in the count table.
SHORT = {"nominal": "nominal", "robust": "safe SMC", "smc": "SMC without $\\phi$"}


def failed_either(smap):
    """Cells of ``smap`` (simulated ones only) whose verdict is not *safe and converged* at
    ``dt`` or at ``dt/2``."""
    return ~smap.excluded & ((smap.verdict != 0) | (smap.verdict_half != 0))


def entered_both(smap):
    """Cells of ``smap`` that enter ``D`` at both steps, ``dt`` and ``dt/2``."""
    return (smap.verdict == 1) & (smap.verdict_half == 1)


def first_in_F(manifold, tr):
    """The first recorded time at which the trajectory ``tr`` lies in ``F`` (``None`` if never)."""
    inF = manifold.F_contains(tr.x)
    return float(tr.t[np.argmax(inF)]) if inF.any() else None


def grid_numbers(ex, bounds, k, horizon):
    """The settings of the overview maps: ``k x k`` points over ``bounds``, horizon and step."""
    return {"maps_k": k, "maps_x1lo": bounds[0][0], "maps_x1hi": bounds[0][1], "maps_x2lo": bounds[1][0],
            "maps_x2hi": bounds[1][1], "maps_T": float(horizon), "maps_dt": float(ex.dt)}


def overview_maps(ex, bounds, k, horizon):
    """:func:`ssmc.maps.safety_map` of each controller kind (nominal, safe SMC, SMC without
    ``phi``) on the same grid: a dict ``kind -> SafetyMap``."""
    return {kind: maps.safety_map(ex, kind, bounds, k, horizon=horizon) for kind in ("nominal", "robust", "smc")}


def count_rows(smaps):
    """One row per map of ``smaps`` (``kind -> SafetyMap``): the simulated cells, the cells of
    each verdict of :data:`ssmc.batch.VERDICTS` at ``dt``, the cells whose verdict changes at
    ``dt/2`` and the cells entering ``D`` at both steps."""
    rows = []
    for kind, m in smaps.items():
        c = m.counts()
        rows.append({"kind": SHORT[kind], "cells": c["cells"], **{v: c[v] for v in batch.VERDICTS},
                     "changes": c["changes at dt/2"], "both": int(np.sum(entered_both(m)))})
    return rows


def overview_counts(ex, smaps):
    """The counts of the overview maps and the safe-SMC failures.

    ``tab_maps_counts``: per controller, the cells of each verdict at ``dt``, the cells whose
    verdict changes at ``dt/2`` and those entering ``D`` at both steps.  For safe SMC, the cells
    that fail at either step, split by whether they start in ``X`` (where Lemma 1's hypotheses
    fail); every failing start outside ``X`` is checked to reach ``F`` before ``t_f`` (so Lemma
    1 does not cover it either: ``maps_rob_out_tF`` is the latest such time), and the chapter's
    claim that there is exactly one, safe at ``dt`` and entering ``D`` at ``dt/2``, is asserted.
    """
    rows = count_rows(smaps)
    out = {"tab_maps_counts": markdown(tables.markdown_table(rows, [
        ("kind", "", None), ("cells", "cells", "d"), (batch.VERDICTS[0], "safe, conv.", "d"),
        (batch.VERDICTS[1], "in $\\mathcal{D}$", "d"), (batch.VERDICTS[2], "safe, not conv.", "d"),
        (batch.VERDICTS[3], "failure", "d"), (batch.VERDICTS[4], "diverged", "d"), ("changes", "changes at $dt/2$", "d"),
        ("both", "in $\\mathcal{D}$ at both", "d")], missing="-"))}
    out["maps_tol"] = float(smaps["robust"].notes["conv_tol"])
    out["maps_ratios"] = markdown(", ".join(f"${r:g}$" for r in smaps["robust"].notes["ratios"]))
    for kind, r in zip(smaps, rows):
        out[f"maps_{kind}_in"] = r[batch.VERDICTS[1]]
        out[f"maps_{kind}_changes"] = r["changes"]
        out[f"maps_{kind}_both"] = r["both"]
    out["maps_cells"] = rows[0]["cells"]
    conv = smaps["robust"].result.converged
    out["maps_slowest"] = float(smaps["robust"].result.steps[conv].max() * ex.dt)

    rob = smaps["robust"]
    inX = ex.energy.region.contains(rob.points)
    bad = failed_either(rob)
    out["maps_rob_bad"] = int(bad.sum())
    out["maps_rob_bad_inX"] = int((bad & inX).sum())
    out["maps_rob_bad_outX"] = int((bad & ~inX).sum())
    out_runs = [maps.cell_run(ex, rob, i, horizon=np.pi, early_stop=False, record_every=100).summary
                for i in np.flatnonzero(bad & ~inX)]
    assert all(s.entered_F_time is not None and s.entered_F_time < s.tf for s in out_runs)
    out["maps_rob_out_tF"] = max(s.entered_F_time for s in out_runs)
    out_bad = bad & ~inX
    assert out_bad.sum() == 1 and np.all(rob.verdict[out_bad] == 0) and np.all(rob.verdict_half[out_bad] == 1)
    return out


def filippov_sample(ex, nom, horizon=3.0, count=6):
    """Continuous-time nominal solutions (:func:`ssmc.continuous.nominal_filippov`) from ``count``
    evenly spaced cells of the nominal map ``nom`` that enter ``D`` at both steps.

    ``tab_maps_filippov``: per start, whether the solution is safe, its smallest barrier margin,
    the time spent sliding on ``{b = 0}`` and the largest rise of ``W0`` over one sliding
    interval (item 4 of Assumption 1 fails where ``W0`` rises); a start where the solver stops
    gets a note instead.  The ``maps_fil_*`` numbers summarise the completed solutions.
    """
    both = np.flatnonzero(entered_both(nom))
    sample = both[:: max(1, len(both) // count)][:count]
    rows = []
    for i in sample:
        x0 = tuple(float(v) for v in nom.points[i])
        try:
            fr = continuous.nominal_filippov(ex, x0, horizon)
            rows.append({"x0": f"({x0[0]:.3f}, {x0[1]:.3f})", "safe": fr.safe, "margin": fr.min_margin,
                         "rise": fr.max_W0_rise, "sliding": sum(b - a for a, b in fr.sliding_intervals)})
        except RuntimeError as e:
            rows.append({"x0": f"({x0[0]:.3f}, {x0[1]:.3f})", "note": str(e).split(": ")[1]})
    ok = [r for r in rows if "safe" in r]
    return {"tab_maps_filippov": markdown(tables.markdown_table(rows, [
                ("x0", "$x_0$", None), ("safe", "safe", None), ("margin", "min margin", ".3f"),
                ("sliding", "time sliding on $b = 0$ [s]", ".3f"), ("rise", "rise of $W_0$ while sliding", ".2f"),
                ("note", "note", None)], missing="-")),
            "maps_fil_n": len(rows), "maps_fil_ok": len(ok), "maps_fil_safe": sum(r["safe"] for r in ok),
            "maps_fil_fail": len(rows) - len(ok), "maps_fil_rise_min": min(r["rise"] for r in ok),
            "maps_fil_slide_min": min(r["sliding"] for r in ok), "maps_fil_slide_max": max(r["sliding"] for r in ok)}


def zoom_numbers(ex, zmap, bounds, k, fast_time=0.05, ring=0.8):
    """The numbers of the safe-SMC map ``zmap`` of ``X`` (``k x k`` points over ``bounds``).

    Where the failing cells (at either step) start: in ``F``, in ``D0``; the one in
    ``X \\ F`` (exactly one is expected), with the time its reaching path enters ``F`` and its
    ``t_f``.  Cells with no safe ratio in the batch design and how many of them are still safe
    with ``phi = 0``.  The cells failing at both steps, split into those inside ``D`` before
    ``fast_time`` and the others, and the step-dependent cells with ``|x2| >= ring``.
    """
    W0 = ex.energy.numeric("W0")
    out = {"maps_kz": k, "maps_z_h": (bounds[0][1] - bounds[0][0]) / (k - 1)}
    zc = zmap.counts()
    out["maps_z_cells"] = zc["cells"]
    out["maps_z_in"] = zc[batch.VERDICTS[1]]
    out["maps_z_changes"] = zc["changes at dt/2"]
    out["maps_z_both"] = int(np.sum(entered_both(zmap)))
    zbad = failed_either(zmap)
    zinX = ex.energy.region.contains(zmap.points)
    zinF = ex.manifold.F_contains(zmap.points)
    zW0 = W0(zmap.points)
    out["maps_z_bad"] = int(zbad.sum())
    out["maps_z_bad_inF"] = int((zbad & zinF).sum())
    out["maps_z_bad_inD0"] = int((zbad & zinX & (zW0 > 0)).sum())
    (i_exc,) = np.flatnonzero(zbad & ~zinF)
    s_exc = maps.cell_run(ex, zmap, i_exc, horizon=np.pi, early_stop=False, record_every=100).summary
    out["maps_z_exc_x1"] = float(zmap.points[i_exc, 0])
    out["maps_z_exc_x2"] = float(zmap.points[i_exc, 1])
    out["maps_z_exc_tF"] = float(s_exc.entered_F_time)
    out["maps_z_exc_tf"] = float(s_exc.tf)
    out["maps_z_inX"] = int((~zmap.excluded & zinX).sum())
    out["maps_z_inX_notF"] = int((~zmap.excluded & zinX & ~zinF).sum())
    out["maps_z_nodesign"] = int(np.sum(~np.isfinite(zmap.ratio)))
    nod = ~np.isfinite(zmap.full(zmap.ratio, fill=0.0))
    out["maps_z_nodesign_safe"] = int(np.sum(nod & (zmap.verdict == 0) & (zmap.verdict_half == 0)))
    out["maps_eta"] = float(ex.manifold.eta)
    zboth = ~zmap.excluded & entered_both(zmap)
    tin = zmap.full(zmap.result.first_unsafe_time)
    fast = zboth & (tin < fast_time)
    slow = zboth & ~fast
    out["maps_z_fast"] = int(fast.sum())
    out["maps_z_fast_tmax"] = float(tin[fast].max())
    out["maps_z_slow"] = int(slow.sum())
    out["maps_z_slow_x1hi"] = float(zmap.points[slow, 0].max())
    out["maps_z_slow_tlo"] = float(tin[slow].min())
    out["maps_z_slow_thi"] = float(tin[slow].max())
    zflip = ~zmap.excluded & ~zmap.consistent
    out["maps_z_changes_ring"] = int(np.sum(zflip & (np.abs(zmap.points[:, 1]) >= ring - 1e-9)))
    return out


def isolated_arc(ex, bounds=((1.0, 1.3), (0.3, 1.0)), k=801):
    """The isolated arc of ``S_sf``: the points of ``{b = 0}`` (:func:`zero_set_curves`) in
    ``X`` but outside ``F``, sorted by ``x2``."""
    curves = example_runs.zero_set_curves(ex, [tuple(b) for b in bounds], k=k)
    arc = np.concatenate([c["points"] for c in curves])
    arc = arc[ex.energy.region.contains(arc) & ~ex.manifold.F_contains(arc)]
    return arc[np.argsort(arc[:, 1])]


def arc_numbers(ex, arc):
    """The extent of the isolated arc, the range of ``a = grad W0 . f`` (the rate of ``W0`` of a
    sliding motion on it) and of ``W0`` along it, from the traced arc of
    :meth:`ssmc.manifold.SafeManifold.spurious_arcs` (the same call as the check row
    ``ex2.dW0_on_Ssf``: extremes by a maximiser along the arc, not samples), and ``x2`` where
    ``g0`` changes sign along the sampled ``arc`` (the vertical tangent, where the relative
    degree is lost)."""
    g0_arc = ex.manifold.numeric("g0")(arc).reshape(-1)
    out = {"maps_arc_g0x2": float(arc[np.flatnonzero(np.diff(np.sign(g0_arc)))[0], 1])}
    (traced,) = [a for a in ex.manifold.spurious_arcs() if a["in_X"]]
    (x1lo, x1hi), (x2lo, x2hi) = traced["extent"]
    for name, v in (("x1lo", x1lo), ("x1hi", x1hi), ("x2lo", x2lo), ("x2hi", x2hi),
                    ("amin", traced["a_min"]["value"]), ("amax", traced["a_max"]["value"]),
                    ("W0lo", traced["W0"].min()), ("W0hi", traced["W0"].max())):
        out[f"maps_arc_{name}"] = float(v)
    return out


@dataclass
class SingleRuns:
    """The single runs of the chapter's last study (all safe SMC, ``u = u_nom + u_rob``).

    ``on_arc``: from ``x_arc`` on the lower part of the arc (``sigma(x0) = 0``, so ``phi = 0``),
    per step ``dt``, ``dt/2``.  ``trap_auto`` / ``trap_map``: from the zoom-map cell ``x_trap``
    beside the arc with the ``phi`` of ``d_trap`` (:func:`ssmc.design.reaching_design`: :func:`ssmc.design.auto_transient` refuses this start in ``F``, ``trap_refusal``) and with
    the map's own ``phi = 0``.  ``steps``: the step-dependent overview cell ``i_step`` (``x_step``)
    at ``dt``, ``dt/2``, ``dt/4``.
    """

    x_arc: np.ndarray
    on_arc: dict
    x_trap: np.ndarray
    d_trap: object
    trap_refusal: object
    trap_auto: object
    trap_map: object
    i_step: int
    x_step: np.ndarray
    steps: dict


def single_runs(ex, arc, rob, zmap, trap=(1.1, 0.6), horizon=3.0, step_horizon=4.0):
    """The runs of :class:`SingleRuns`: ``arc`` from :func:`isolated_arc`, ``rob`` the overview
    safe-SMC map (its first failing start outside ``X``), ``zmap`` the zoom map (its cell
    nearest ``trap``)."""
    # (i) a start on the lower part of the arc: sigma(x0) = 0, so no reaching phase (phi = 0)
    x_arc = arc[len(arc) // 4]
    on_arc = {dt: batch.quiet(simulate, ex.manifold, UnitSMC(ex.q, gamma=ex.gamma), x_arc, horizon, dt=dt,
                              record_every=10) for dt in (ex.dt, ex.dt / 2)}
    # (ii) the map's cell next to the arc, with the phi of design.reaching_design and with the map's phi = 0
    i_trap = zmap.nearest(trap)
    x_trap = zmap.points[i_trap]
    # auto_transient refuses a start in F; the best reaching phase of the family
    # (design.reaching_design) shows why
    try:
        design.auto_transient(ex, x_trap)
        refusal = None
    except design.DesignError as err:
        refusal = str(err)
    d_trap = design.reaching_design(ex, x_trap)
    trap_auto = batch.quiet(simulate, ex.manifold, RobustController(d_trap.phi, ex.q, gamma=ex.gamma), x_trap,
                            horizon, record_every=10)
    trap_map = maps.cell_run(ex, zmap, i_trap, horizon=horizon, early_stop=False, record_every=10)
    # (iii) a step-dependent cell of the overview map, outside X, at three steps
    inX = ex.energy.region.contains(rob.points)
    i_step = int(np.flatnonzero(failed_either(rob) & ~inX)[0])
    steps = {dt: maps.cell_run(ex, rob, i_step, dt=dt, horizon=step_horizon, early_stop=False,
                               record_every=max(1, round(ex.dt / dt)))
             for dt in (ex.dt, ex.dt / 2, ex.dt / 4)}
    return SingleRuns(x_arc=x_arc, on_arc=on_arc, x_trap=x_trap, d_trap=d_trap, trap_refusal=refusal,
                      trap_auto=trap_auto,
                      trap_map=trap_map, i_step=i_step, x_step=rob.points[i_step], steps=steps)


def single_run_numbers(ex, runs, rob):
    """What the chapter states about :class:`SingleRuns` ``runs`` (``rob``: the overview map).

    From the arc: ``|sigma(x0)|``, when the run enters ``F`` and ``D`` (at both steps).  From
    the trap cell: its ``W0`` (``> -eta``: it starts in ``F``), the ``auto_transient`` design,
    ``sigma(t_f)`` of that run (not 0: inside ``F`` ``sigma`` does not follow ``phi``, so Lemma
    1's hypothesis fails) and when both runs enter ``D``.  From the step-dependent cell: its
    ``W0``, ratio, ``t_f``, when it enters ``F``, ``sigma(t_f)`` and the verdict at each step,
    and the largest ``|u|``.
    """
    W0 = ex.energy.numeric("W0")
    x_arc, x_trap, x_step, d_trap = runs.x_arc, runs.x_trap, runs.x_step, runs.d_trap
    out = {"maps_xarc1": float(x_arc[0]), "maps_xarc2": float(x_arc[1]),
           "maps_arc_sigma0": float(abs(ex.manifold.sigma_at(x_arc)[0])),
           "maps_arc_tF": first_in_F(ex.manifold, runs.on_arc[ex.dt]),
           "maps_arc_tD": float(runs.on_arc[ex.dt].summary.first_unsafe_time),
           "maps_arc_tD2": float(runs.on_arc[ex.dt / 2].summary.first_unsafe_time),
           "maps_trap_x1": float(x_trap[0]), "maps_trap_x2": float(x_trap[1]), "maps_trap_W0": float(W0(x_trap)),
           "maps_trap_beta": float(d_trap.beta[0]), "maps_trap_margin": float(d_trap.margin),
           "maps_trap_tf": float(d_trap.tf)}
    if runs.trap_refusal is None or "lies in F" not in runs.trap_refusal:
        raise AssertionError(f"auto_transient should refuse the start {x_trap.tolist()} in F: {runs.trap_refusal}")
    k_tf = int(np.searchsorted(runs.trap_auto.t, d_trap.tf))
    out["maps_trap_sigma_tf"] = float(runs.trap_auto.sigma[k_tf, 0])
    out["maps_trap_tD"] = float(runs.trap_auto.summary.first_unsafe_time)
    out["maps_trap_map_tD"] = float(runs.trap_map.summary.first_unsafe_time)

    out |= {"maps_step_x1": float(x_step[0]), "maps_step_x2": float(x_step[1]), "maps_step_W0": float(W0(x_step)),
            "maps_step_r": float(rob.ratio[rob.row[runs.i_step]])}
    s0 = runs.steps[ex.dt].summary
    out["maps_step_tf"] = float(s0.tf)
    out["maps_step_tF"] = float(s0.entered_F_time)
    for j, (dt, tr) in enumerate(runs.steps.items()):
        k = int(np.searchsorted(tr.t, tr.summary.tf))
        out[f"maps_step_sigma{j}"] = float(tr.sigma[k, 0])
        out[f"maps_step_verdict{j}"] = markdown("enters" if tr.summary.entered_unsafe else "stays out of")
    out["maps_step_tD1"] = float(runs.steps[ex.dt / 2].summary.first_unsafe_time)
    out["maps_step_umax"] = float(max(tr.summary.max_abs_u for tr in runs.steps.values()))
    return out


def perturbation_study(ex, zmap, x, horizon, eps=1e-12):
    """Safe SMC from the zoom-map cell nearest ``x`` moved by ``s (1, 1)``, ``s in {0, eps, -eps}``,
    with the cell's batch-designed ``phi``, at ``dt`` and ``dt/2`` (``tab_maps_perturb``): how
    fragile a step-dependent verdict is."""
    i_flip = zmap.nearest(x)
    rows = []
    for shift in (0.0, eps, -eps):
        row = {"shift": f"{shift:+.0e}" if shift else "0"}
        for dt in (ex.dt, ex.dt / 2):
            ctrl = maps.cell_controller(ex, zmap, i_flip)
            s = batch.quiet(simulate, ex.manifold, ctrl, zmap.points[i_flip] + shift, horizon, dt=dt, check_phi=False,
                            stop_on_unsafe=True, conv_tol=zmap.notes["conv_tol"]).summary
            row[dt] = f"enters $\\mathcal{{D}}$ at {s.first_unsafe_time:.4f} s" if s.entered_unsafe else "safe and converged"
        rows.append(row)
    return {"maps_eps": eps, "maps_flip_x1": float(zmap.points[i_flip][0]),
            "maps_flip_x2": float(zmap.points[i_flip][1]), "maps_flip_r": float(zmap.ratio[zmap.row[i_flip]]),
            "tab_maps_perturb": markdown(tables.markdown_table(rows, [
                ("shift", "shift $s$", None), (ex.dt, "$dt = 10^{-4}$", None),
                (ex.dt / 2, "$dt = 5\\cdot 10^{-5}$", None)], missing="-"))}


def design_study(ex, horizon):
    """The transients for the paper's initial conditions (``tab_maps_designs``).

    Per ``x0``: the paper's ``(alpha, beta)`` and its reaching-phase margin, the ``beta`` and
    margin of :func:`ssmc.design.auto_transient`, the ratio and ``beta`` of the maps' batch design
    (:func:`ssmc.maps.batch_design`), and the run of the automatic design over ``horizon``
    (safe, smallest margin, final ``||x||``).  It asserts that each run's smallest margin comes
    after ``t_f`` and that every automatic ``t_f`` is ``pi``; ``maps_des_t1`` is when the
    reaching phase from ``(2, 1)`` is closest to ``dD``.
    """
    out = {}
    X0 = np.array(ex.initial_conditions, dtype=float)
    bphis, bratios = maps.batch_design(ex, X0)
    rows = []
    for x0, bphi, r in zip(ex.initial_conditions, bphis, bratios):
        d = design.auto_transient(ex, x0)
        paper = ex.transients[x0]
        full = batch.quiet(simulate, ex.manifold, RobustController(d.phi, ex.q, gamma=ex.gamma), x0, horizon,
                           record_every=100).summary
        if x0 == (2.0, 1.0):
            reach = batch.quiet(simulate, ex.manifold, RobustController(d.phi, ex.q, gamma=ex.gamma), x0, d.tf,
                                check_phi=False).summary
            out["maps_des_t1"] = reach.min_barrier_margin_time
        rows.append({"x0": tables.fmt_x0(x0), "sigma0": float(ex.manifold.sigma_at(x0)[0]),
                     "paper": f"({paper.a[0]:g}, {paper.c[0]:g})", "paper_margin": d.paper_margin,
                     "beta": float(d.beta[0]), "margin": d.margin, "tf": d.tf,
                     "batch": f"{r + 0.0:g} / {bphi.c[0] + 0.0:.3g}" if np.isfinite(r) else "none",
                     "safe": full.safe, "min_margin": full.min_barrier_margin, "final": full.final_norm})
        assert full.min_barrier_margin_time > d.tf
    out["tab_maps_designs"] = markdown(tables.markdown_table(rows, [
        ("x0", "$x_0$", None), ("paper", "paper $(\\alpha, \\beta)$", None), ("paper_margin", "paper margin", ".4f"),
        ("beta", "auto $\\beta$", ".4g"), ("margin", "auto margin", ".4f"), ("batch", "batch $r$ / $\\beta$", None),
        ("min_margin", "min margin over $T$", ".4f"), ("final", "final $\\lVert x\\rVert$", ".1e")], missing="-"))
    assert all(abs(r["tf"] - np.pi) < 1e-12 for r in rows)
    out["maps_des_sigma0"] = rows[0]["sigma0"]
    for j, r in enumerate(rows):
        out[f"maps_des_pm{j}"] = r["paper_margin"]
        out[f"maps_des_am{j}"] = r["margin"]
        out[f"maps_des_beta{j}"] = r["beta"]
    out["maps_des_allsafe"] = markdown("safe" if all(r["safe"] for r in rows) else "not all safe")
    out["maps_des_minmargin"] = min(r["min_margin"] for r in rows)
    out["maps_des_maxfinal"] = max(r["final"] for r in rows)
    return out


#: The disturbance scales of the sweep section (1 is the paper's delta = -5 sin 10t).
SWEEP_SCALES = (0.0, 1.0, 2.0, 4.0, 8.0)


def disturbance_sweep(ex, bounds, k, horizon, scales=SWEEP_SCALES):
    """Safe SMC and SMC without ``phi`` over a ``k x k`` grid at every disturbance scale
    (:func:`ssmc.maps.sweep`; one compiled module for all); returns ``{kind: Sweep}``."""
    return {kind: maps.sweep(ex, kind, "disturbance_scale", scales, bounds, k, horizon) for kind in ("robust", "smc")}


def sweep_numbers(ex, sweeps):
    """What the sweep section glues: the grid, the scale at which ``||delta|| = rho``, and per
    controller the safe-and-converged fraction at scale 0, 1 and the largest scale, the number of
    cells entering ``D`` there, and the fraction of cells whose verdict holds at ``dt/2``."""
    rob = sweeps["robust"]
    scales = np.asarray(rob.values)
    import sympy as sp

    from ..systems import t as time_symbol

    fd = sp.lambdify([time_symbol, ex.system.states], ex.system.delta, "numpy")
    zero = np.zeros(ex.system.n)
    amp = max(float(np.linalg.norm(np.asarray(fd(tt, zero), dtype=float))) for tt in np.linspace(0, 2 * np.pi, 4001))
    out = {"maps_sw_k": rob.maps[0].shape[0], "maps_sw_cells": int(np.sum(~rob.maps[0].excluded)),
           "maps_sw_rho_scale": float(ex.system.rho) / amp, "maps_sw_max": float(scales.max()),
           "maps_sw_values": markdown(", ".join(f"{v:g}" for v in scales))}
    for kind, sw in sweeps.items():
        f, c = sw.safe_fraction, sw.consistent_fraction
        tag = "rob" if kind == "robust" else "smc"
        for label, i in (("0", int(np.argmin(scales))), ("1", int(np.flatnonzero(scales == 1.0)[0])),
                         ("max", int(np.argmax(scales)))):
            out[f"maps_sw_{tag}_safe{label}"] = 100 * float(f[i])
            out[f"maps_sw_{tag}_inD{label}"] = sw.maps[i].counts()["entered D"]
        out[f"maps_sw_{tag}_consistent_min"] = 100 * float(c.min())
    return out
