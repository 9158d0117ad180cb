"""The studies of the maps chapter (chapter 9): safety and convergence maps of Example 2.

The maps come from :mod:`ssmc.maps`, the figures from :mod:`ssmc.book.plots.map_figures`; the
chapter's short computations are its visible cells.  Here: which cells of a map are sensitive
(:class:`Sensitivity`), the counts and phrases that carry them, and the studies whose results
the chapter glues (a dict ``glue name -> value`` for :func:`ssmc.book.glue_all`): the overview
counts, the Filippov sample, the zoom on ``X``, the single runs, the perturbed start, the
transient designs and the disturbance sweep.

Sensitive cells: a verdict is printed only if it is the same in every perturbed run of the
digits study (:mod:`ssmc.digits`), in both floating-point environments.  Every map the chapter
shows records its per-cell verdicts at ``dt`` and ``dt/2`` under a stable key
(:func:`ssmc.book.sensitive_cells`: ``cells_maps_<kind>``, ``cells_maps_z``,
``cells_maps_sw_<kind>_s<scale>``, each with a ``_half`` twin) and gets back the cells whose
verdict differed.  A count is taken on the *reference* verdicts: a sensitive cell counts where
the study's unperturbed run put it, and the count says how many of its cells are sensitive
(``"12, 3 of them sensitive"``, :func:`count_phrase`; ``"1812 (4 sensitive)"`` in a table,
:func:`count_cell`).  The chapter's claims about single cells are asserted on the reference
verdicts too (:func:`check_claim`).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .. import batch, design, digits, filippov, maps, tables
from .. import book as _book        # digits_table / sensitive_cells, looked up at call time
from ..control import RobustController, UnitSMC
from ..simulation import simulate
from ..errors import SSMCError
from ..verdict import ENTERED_D, SAFE_CONVERGED
from . import example_runs, markdown

#: Row labels of the three controllers in the count table.
SHORT = {"nominal": "nominal", "robust": "safe SMC", "smc": "SMC without $\\phi$"}


# --------------------------------------------------------------------------- sensitive cells
@dataclass
class Sensitivity:
    """The cells of one map whose verdict is sensitive, and the verdicts the chapter counts.

    ``at_dt``, ``at_half``: ``True`` per grid point where the digits study saw more than one
    verdict at ``dt`` (at ``dt/2``).  ``verdict``, ``verdict_half``: the reference verdicts, the
    map's own except at a sensitive cell, which takes its verdict in the study's unperturbed run
    (the entry's ``"base"``).  ``excluded``: the cells in the closure of ``D`` (so
    :func:`failed_either` and :func:`entered_both` apply as to a map).  ``reference``: ``False``
    only in a study pass that does not know the unperturbed verdicts yet.
    """

    key: object
    at_dt: np.ndarray
    at_half: np.ndarray
    verdict: np.ndarray
    verdict_half: np.ndarray
    excluded: np.ndarray
    reference: bool = True

    @property
    def either(self):
        """Cells sensitive at ``dt`` or at ``dt/2``."""
        return self.at_dt | self.at_half

    @property
    def consistent(self):
        """Cells whose reference verdict at ``dt/2`` equals the one at ``dt`` (or excluded)."""
        return self.verdict == self.verdict_half


def _reference_verdicts(key, verdicts, mask):
    """``verdicts`` with the study's unperturbed verdict at the sensitive cells it recorded, and
    whether it recorded every one."""
    ref = np.array(verdicts, copy=True)
    if key is None:
        return ref, True
    entry = _book.digits_table().get(key)
    if entry is None or entry["cells"] != ref.size:   # a study pass that has not seen this map yet
        return ref, False
    idx = np.flatnonzero(np.ravel(mask))
    base = entry.get("base") or {}
    flat = ref.reshape(-1)
    known = True
    for i in idx:
        v = base.get(str(int(i)))
        if v is None:
            known = False
        else:
            flat[i] = int(v)
    return ref, known


def map_sensitivity(smap, key=None):
    """The :class:`Sensitivity` of ``smap`` recorded under ``key`` (verdicts at ``dt``) and
    ``key + "_half"`` (:func:`ssmc.book.sensitive_cells`); ``key=None``: a map the digits study
    does not see, with no sensitive cell."""
    v, vh = np.asarray(smap.verdict), np.asarray(smap.verdict_half)
    if key is None:
        at, ah = np.zeros(v.shape, dtype=bool), np.zeros(vh.shape, dtype=bool)
    else:
        at = np.asarray(_book.sensitive_cells(key, v), dtype=bool)
        ah = np.asarray(_book.sensitive_cells(key + "_half", vh), dtype=bool)
    excluded = np.asarray(smap.excluded, dtype=bool)
    at, ah = at & ~excluded, ah & ~excluded
    rv, known = _reference_verdicts(key, v, at)
    rvh, known_half = _reference_verdicts(None if key is None else key + "_half", vh, ah)
    unperturbed = digits.active_seed() is None and not os.environ.get(_book.RECORD_ENV)
    return Sensitivity(key=key, at_dt=at, at_half=ah, verdict=rv, verdict_half=rvh, excluded=excluded,
                       reference=(known and known_half) or unperturbed)


def overview_key(kind):
    """The key of the overview map of ``kind`` for :func:`ssmc.book.sensitive_cells`."""
    return f"cells_maps_{kind}"


def overview_sensitivity(smaps):
    """``{kind: Sensitivity}`` of the overview maps (``kind -> SafetyMap``)."""
    return {kind: map_sensitivity(m, overview_key(kind)) for kind, m in smaps.items()}


def zoom_sensitivity(zmap):
    """The :class:`Sensitivity` of the zoom map of ``X`` (key ``cells_maps_z``)."""
    return map_sensitivity(zmap, "cells_maps_z")


def sweep_sensitivity(sweeps):
    """``{kind: [Sensitivity per swept value]}`` of the sweep maps (``kind -> Sweep``);
    keys ``cells_maps_sw_<kind>_s<value>``."""
    return {kind: [map_sensitivity(m, f"cells_maps_sw_{kind}_s{v:g}") for v, m in zip(sw.values, sw.maps)]
            for kind, sw in sweeps.items()}


def check_claim(ok, sens, message):
    """Assert a claim of the chapter about a map's cells (``sens``: its :class:`Sensitivity`) in
    an unperturbed run that knows every reference verdict; in a perturbed run of the digits
    study, or a pass that does not know them yet, a failing claim raises nothing (the flipping
    cell becomes a sensitive one).  Returns ``ok``."""
    if not ok and sens.reference and digits.active_seed() is None:
        raise AssertionError(message)
    return bool(ok)


def time_to_ball(ex, smap, cells):
    """The latest time the runs of the safe-SMC map ``smap`` from ``cells`` first come within the
    convergence radius (the same runs, stopped at ``||x|| < r`` by ``conv_tol``)."""
    from ..verdict import convergence_radius

    phis = [maps.cell_controller(ex, smap, int(i)) for i in cells]
    phis = [c.phi if isinstance(c, RobustController) else None for c in phis]
    ctrl = RobustController(next(p for p in phis if p is not None), ex.q, gamma=ex.gamma)
    res = batch.quiet(batch.simulate_batch, ex.manifold, ctrl, smap.points[cells], smap.horizon, smap.dt,
                      phis=phis, conv_tol=convergence_radius(ex.manifold.region))
    return float(res.steps.max() * smap.dt)


def count_phrase(n, k):
    """A count ``n`` of cells, ``k`` of them sensitive, as the prose cites it: ``"12"``, or
    ``"12, 3 of them sensitive"``."""
    n, k = int(n), int(k)
    if k == 0:
        return _book.CellCount(n)
    if k == n:
        return _book.CellCount("1, a sensitive one" if n == 1 else f"{n}, all of them sensitive")
    return _book.CellCount(f"{n}, {k} of them sensitive")


def count_cell(n, k):
    """A count ``n`` of cells, ``k`` of them sensitive, as a table cell: ``"1812 (4 sensitive)"``."""
    n, k = int(n), int(k)
    return _book.CellCount(n if k == 0 else f"{n} ({k} sensitive)")


def percent_phrase(n, total, k):
    """``n`` of ``total`` cells as a percentage (exact given the verdicts: :func:`ssmc.digits.shown`
    of this run), ``k`` of them sensitive: ``"87.8906%"``, ``"87.8906% (including 3 sensitive cells)"``."""
    text = digits.shown(100 * float(n) / float(total)) + "%"
    k = int(k)
    if k:
        text += f" (including {k} sensitive cell{'s' if k > 1 else ''})"
    return _book.CellCount(text)


def _sens_count(mask, sens_mask):
    return count_phrase(int(np.sum(mask)), int(np.sum(mask & sens_mask)))


def failed_either(smap):
    """Simulated cells not *safe and converged* at ``dt`` or ``dt/2`` (of a map or, by its
    reference verdicts, a :class:`Sensitivity`)."""
    return ~smap.excluded & ((smap.verdict != 0) | (smap.verdict_half != 0))


def entered_both(smap):
    """Cells entering ``D`` at both steps (of a map or a :class:`Sensitivity`)."""
    return (smap.verdict == 1) & (smap.verdict_half == 1)


def count_rows(smaps, sensitivity=None):
    """One row per map of ``smaps``: the simulated cells, the cells of each verdict at ``dt``, the
    cells whose verdict changes at ``dt/2`` and those entering ``D`` at both steps, on the
    reference verdicts of ``sensitivity`` (``{kind: Sensitivity}``; none sensitive without it);
    ``row["sensitive"]`` counts the sensitive cells per column (at ``dt`` for a verdict, at
    either step for the others)."""
    rows = []
    for kind, m in smaps.items():
        s = sensitivity[kind] if sensitivity is not None else map_sensitivity(m)
        inc = ~np.asarray(m.excluded, dtype=bool)
        row = {"kind": SHORT[kind], "cells": int(inc.sum())}
        sens = {"cells": int(np.sum(inc & s.either))}
        for code, name in enumerate(batch.VERDICTS):
            sel = inc & (s.verdict == code)
            row[name], sens[name] = int(sel.sum()), int(np.sum(sel & s.at_dt))
        changes, both = inc & ~s.consistent, entered_both(s)
        row["changes"], sens["changes"] = int(changes.sum()), int(np.sum(changes & s.either))
        row["both"], sens["both"] = int(both.sum()), int(np.sum(both & s.either))
        row["sensitive"] = sens
        rows.append(row)
    return rows


#: The columns of the count table: ``(row key, header)``.
COUNT_COLUMNS = (("cells", "cells"), (batch.VERDICTS[0], "safe, conv."), (batch.VERDICTS[1], "in $\\mathcal{D}$"),
                 (batch.VERDICTS[2], "safe, not conv."), (batch.VERDICTS[3], "failure"),
                 (batch.VERDICTS[4], "diverged"), ("changes", "changes at $dt/2$"),
                 ("both", "in $\\mathcal{D}$ at both"))


def counts_table(rows):
    """The Markdown count table of :func:`count_rows` ``rows``: every count with its sensitive
    cells beside it (:func:`count_cell`)."""
    shown_rows = [{"kind": r["kind"], **{key: count_cell(r[key], r.get("sensitive", {}).get(key, 0))
                                         for key, _ in COUNT_COLUMNS}} for r in rows]
    return tables.markdown_table(shown_rows, [("kind", "", None)] + [(key, head, None) for key, head in COUNT_COLUMNS],
                                 missing="-")


def overview_counts(ex, smaps, sensitivity=None):
    """The counts of the overview maps (``tab_maps_counts``, and the phrases the prose cites),
    on the reference verdicts of ``sensitivity`` (:func:`overview_sensitivity` if not given).

    For safe SMC: the cells failing at either step, in ``X`` or not; the claims that every
    failing start outside ``X`` reaches ``F`` before ``t_f`` (``maps_rob_out_tF``, the latest)
    and that there is exactly one, safe at ``dt`` and entering ``D`` at ``dt/2``
    (:func:`check_claim`; ``maps_rob_out_verdict``).  ``maps_slowest``: the latest time a
    converged cell (not sensitive at ``dt``) comes within the convergence radius.
    """
    sens = overview_sensitivity(smaps) if sensitivity is None else sensitivity
    rows = count_rows(smaps, sens)
    out = {"tab_maps_counts": markdown(counts_table(rows))}
    out["maps_ratios"] = markdown(", ".join(f"${r:g}$" for r in smaps["robust"].notes["ratios"]))
    by_kind = dict(zip(smaps, rows))
    for kind, name, col in (("nominal", "in", batch.VERDICTS[ENTERED_D]), ("nominal", "changes", "changes"),
                            ("smc", "in", batch.VERDICTS[ENTERED_D]), ("smc", "both", "both")):
        out[f"maps_{kind}_{name}"] = count_phrase(by_kind[kind][col], by_kind[kind]["sensitive"][col])
    out["maps_cells"] = rows[0]["cells"]

    rob, s = smaps["robust"], sens["robust"]
    conv = rob.full(rob.result.converged, fill=False).astype(bool) & ~s.at_dt
    out["maps_slowest"] = time_to_ball(ex, rob, np.flatnonzero(conv))
    inX = ex.energy.region.contains(rob.points)
    bad = failed_either(s)
    out_bad = bad & ~inX
    out["maps_rob_bad"] = _sens_count(bad, s.either)
    out["maps_rob_bad_inX"] = _sens_count(bad & inX, s.either)
    out_runs = [maps.cell_run(ex, rob, i, horizon=np.pi, early_stop=False, record_every=100).summary
                for i in np.flatnonzero(out_bad)]
    check_claim(all(r.entered_F_time is not None and r.entered_F_time < r.tf for r in out_runs), s,
                "every failing safe-SMC start outside X reaches F before t_f")
    out["maps_rob_out_tF"] = max((r.entered_F_time for r in out_runs if r.entered_F_time is not None),
                                 default=math.nan)
    check_claim(out_bad.sum() == 1 and np.all(s.verdict[out_bad] == SAFE_CONVERGED)
                and np.all(s.verdict_half[out_bad] == ENTERED_D), s,
                "exactly one failing safe-SMC start outside X, safe at dt and entering D at dt/2")
    phrase = "enters $\\mathcal{D}$ only at half the step"
    if np.any(out_bad & s.either):
        phrase += " (a verdict that changes under 10⁻¹² perturbations of its start)"
    out["maps_rob_out_verdict"] = markdown(phrase)
    return out


def filippov_starts(candidates, size, count):
    """``count`` cells of ``candidates`` (sorted indices into a map of ``size`` cells) spread over
    the map: for each target ``j size / count``, the first candidate at or after it not taken yet
    (the last ones when the targets run out), so a cell that joins the candidates moves at most
    the picks next to it."""
    cand = [int(c) for c in candidates]
    picks = []
    for j in range(count):
        target = j * size / count
        nxt = next((c for c in cand if c >= target and c not in picks), None)
        if nxt is not None:
            picks.append(nxt)
    for c in reversed(cand):          # fewer distinct candidates after the last targets
        if len(picks) >= min(count, len(cand)):
            break
        if c not in picks:
            picks.append(c)
    return sorted(picks)


def filippov_sample(ex, nom, horizon=3.0, count=6, sensitivity=None):
    """Nominal Filippov solutions (:func:`ssmc.filippov.nominal_filippov`) from ``count`` cells
    of the nominal map ``nom`` that enter ``D`` at both steps by the reference verdicts of
    ``sensitivity`` (sensitive ones included, so every run of the digits study samples the same
    cells; ``maps_fil_sens`` counts those).  ``tab_maps_filippov``: per start, safe, smallest
    margin, time sliding on ``{b = 0}`` and largest rise of ``W0`` while sliding, or a note for a
    solution that stopped early; the ``maps_fil_*`` numbers summarise the completed ones.
    """
    s = map_sensitivity(nom) if sensitivity is None else sensitivity
    sample = filippov_starts(np.flatnonzero(entered_both(s)), s.verdict.size, count)
    if not sample:
        raise SSMCError("filippov_sample: no cell of the nominal map enters D at both steps; "
                        "choose a grid or horizon where some do")
    rows = []
    for i in sample:
        x0 = tuple(float(v) for v in nom.points[i])
        fr = filippov.nominal_filippov(ex, x0, horizon)
        if fr.finished:
            rows.append({"x0": f"({x0[0]:.3f}, {x0[1]:.3f})", "safe": fr.safe, "margin": fr.min_margin,
                         "rise": fr.max_W0_rise, "sliding": sum(b - a for a, b in fr.sliding_intervals)})
        else:                # stopped early: the recorded time and reason, no verdict
            rows.append({"x0": f"({x0[0]:.3f}, {x0[1]:.3f})",
                         "note": f"stopped at t = {fr.t_end:.3g} s ({fr.stop_phase}): {fr.stop_reason}"})
    ok = [r for r in rows if "safe" in r]
    return {"tab_maps_filippov": markdown(tables.markdown_table(rows, [
                ("x0", "$x_0$", None), ("safe", "safe", None), ("margin", "min margin", ".3f"),
                ("sliding", "time sliding on $b = 0$ [s]", ".3f"), ("rise", "rise of $W_0$ while sliding", ".2f"),
                ("note", "note", None)], missing="-")),
            "maps_fil_n": len(rows), "maps_fil_ok": len(ok), "maps_fil_safe": sum(r["safe"] for r in ok),
            "maps_fil_sens": int(np.sum(s.either.ravel()[sample])),
            # over the completed solutions (nan when none completed: the prose then has no range)
            "maps_fil_rise_min": min((r["rise"] for r in ok), default=math.nan),
            "maps_fil_slide_min": min((r["sliding"] for r in ok), default=math.nan),
            "maps_fil_slide_max": max((r["sliding"] for r in ok), default=math.nan)}


def _extreme(fn, values):
    return float(fn(values)) if np.size(values) else math.nan


def zoom_numbers(ex, zmap, bounds, k, fast_time=0.05, ring=0.8, sensitivity=None):
    """The numbers of the safe-SMC map ``zmap`` of ``X`` (``k x k`` points over ``bounds``), on
    the reference verdicts of ``sensitivity`` (:func:`zoom_sensitivity` if not given): where the
    failing cells start (``F``, ``D0``; those outside ``F`` must enter it before ``t_f``,
    ``tab_maps_z_outside_F``), the cells with no safe ratio, the cells failing at both steps
    split into those in ``D`` before ``fast_time`` and the others (sensitive ones aside), and
    the step-dependent cells with ``|x2| >= ring``.
    """
    s = zoom_sensitivity(zmap) if sensitivity is None else sensitivity
    W0 = ex.energy.numeric("W0")
    inc = ~np.asarray(zmap.excluded, dtype=bool)
    out = {"maps_kz": k, "maps_z_h": (bounds[0][1] - bounds[0][0]) / (k - 1)}
    out["maps_z_cells"] = int(inc.sum())
    out["maps_z_in"] = _sens_count(inc & (s.verdict == ENTERED_D), s.at_dt)
    zflip = inc & ~s.consistent
    out["maps_z_changes"] = _sens_count(zflip, s.either)
    zboth = inc & entered_both(s)
    out["maps_z_both"] = _sens_count(zboth, s.either)
    zbad = failed_either(s)
    zinX = ex.energy.region.contains(zmap.points)
    zinF = ex.manifold.F_contains(zmap.points)
    zW0 = W0(zmap.points)
    out["maps_z_bad"] = _sens_count(zbad, s.either)
    out["maps_z_bad_inF"] = _sens_count(zbad & zinF, s.either)
    out["maps_z_bad_inD0"] = _sens_count(zbad & zinX & (zW0 > 0), s.either)
    exc = np.flatnonzero(zbad & ~zinF)
    rows = []
    for i_exc in exc:
        s_exc = maps.cell_run(ex, zmap, int(i_exc), horizon=np.pi, early_stop=False, record_every=100).summary
        tF = math.nan if s_exc.entered_F_time is None else float(s_exc.entered_F_time)
        # the chapter's claim: a failing start outside F enters F while reaching (before t_f)
        check_claim(tF < float(s_exc.tf), s, f"the failing cell {zmap.points[i_exc].tolist()} outside F does not "
                                             "enter F before t_f")
        phrase = "depends on the step" if not s.consistent[i_exc] else "fails at both steps"
        if s.either[i_exc]:
            phrase += "; sensitive to 10⁻¹² perturbations of its start"
        rows.append({"x0": f"({zmap.points[i_exc, 0]:.6g}, {zmap.points[i_exc, 1]:.6g})", "tF": tF,
                     "tf": float(s_exc.tf), "verdict": phrase})
    out["maps_z_exc_n"] = _sens_count(zbad & ~zinF, s.either)
    out["tab_maps_z_outside_F"] = _book.Table(rows, [("x0", "$x_0$"), ("tF", "enters $\\mathcal{F}$ at [s]", ".4f"),
                                         ("tf", "$t_f$ [s]", ".4f"), ("verdict", "its verdict")],
                                  key="tab_maps_z_outside_F")
    out["maps_z_inX"] = int((inc & zinX).sum())
    out["maps_z_inX_notF"] = int((inc & zinX & ~zinF).sum())
    out["maps_z_nodesign"] = int(np.sum(~np.isfinite(zmap.ratio)))
    nod = ~np.isfinite(zmap.full(zmap.ratio, fill=0.0))
    out["maps_z_nodesign_safe"] = _sens_count(nod & (s.verdict == SAFE_CONVERGED) & (s.verdict_half == SAFE_CONVERGED),
                                              s.either)
    out["maps_eta"] = float(ex.manifold.eta)
    tin = zmap.full(zmap.result.first_unsafe_time)
    stable = zboth & ~s.either
    fast = stable & (tin < fast_time)
    slow = stable & ~fast
    aside = int(np.sum(zboth & s.either))
    out["maps_z_fast"] = int(fast.sum())
    out["maps_z_fast_tmax"] = _extreme(np.max, tin[fast])
    out["maps_z_slow"] = str(int(slow.sum())) + ("" if not aside else " (the sensitive one aside)" if aside == 1
                                                 else f" (the {aside} sensitive ones aside)")
    out["maps_z_slow_x1hi"] = _extreme(np.max, zmap.points[slow, 0])
    out["maps_z_slow_tlo"] = _extreme(np.min, tin[slow])
    out["maps_z_slow_thi"] = _extreme(np.max, tin[slow])
    out["maps_z_changes_ring"] = _sens_count(zflip & (np.abs(zmap.points[:, 1]) >= ring - 1e-9), s.either)
    return out


def isolated_arc(ex, bounds=((1.0, 1.3), (0.3, 1.0)), k=801):
    """The isolated arc of ``S_sf``: the points of ``{b = 0}`` in ``X`` outside ``F``, by ``x2``."""
    curves = example_runs.zero_set_curves(ex, [tuple(b) for b in bounds], k=k)
    arc = np.concatenate([c["points"] for c in curves])
    arc = arc[ex.energy.region.contains(arc) & ~ex.manifold.F_contains(arc)]
    return arc[np.argsort(arc[:, 1])]


@dataclass
class SingleRuns:
    """The single runs of the chapter's last study (all safe SMC): ``on_arc`` from ``x_arc`` on
    the arc (``phi = 0``) per step ``dt``, ``dt/2``; ``trap_auto`` / ``trap_map`` from the zoom
    cell ``x_trap`` beside it with the ``phi`` of :func:`ssmc.design.reaching_design` (``d_trap``;
    ``auto_transient`` refuses the start, ``trap_refusal``) and with the map's ``phi = 0``;
    ``steps``: the step-dependent overview cell ``i_step`` at ``dt``, ``dt/2``, ``dt/4``.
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


def single_runs(ex, arc, rob, zmap, trap=(1.1, 0.6), horizon=3.0, step_horizon=4.0, sensitivity=None):
    """The runs of :class:`SingleRuns`: ``rob`` the overview safe-SMC map (its first failing
    start outside ``X`` by the reference verdicts of ``sensitivity``), ``zmap`` the zoom map
    (its cell nearest ``trap``)."""
    # (i) a start on the lower part of the arc: sigma(x0) = 0, so no reaching phase (phi = 0)
    x_arc = arc[len(arc) // 4]
    on_arc = {dt: batch.quiet(simulate, ex.manifold, UnitSMC(ex.q, gamma=ex.gamma), x_arc, horizon, dt=dt,
                              record_every=10, step_check=False) for dt in (ex.dt, ex.dt / 2)}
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
                            horizon, record_every=10, step_check=False)
    trap_map = maps.cell_run(ex, zmap, i_trap, horizon=horizon, early_stop=False, record_every=10)
    # (iii) a step-dependent cell of the overview map, outside X, at three steps
    s = map_sensitivity(rob, overview_key("robust")) if sensitivity is None else sensitivity
    inX = ex.energy.region.contains(rob.points)
    cand = np.flatnonzero(failed_either(s) & ~inX)
    check_claim(len(cand) > 0, s, "no failing safe-SMC start outside X")
    if len(cand):
        i_step = int(cand[0])
    else:   # only in a digits-study pass that does not know the reference verdicts yet
        out = np.flatnonzero(~inX & ~rob.excluded)
        i_step = int(out[np.argmin(np.linalg.norm(rob.points[out] - 1.0, axis=1))])
    steps = {dt: maps.cell_run(ex, rob, i_step, dt=dt, horizon=step_horizon, early_stop=False,
                               record_every=max(1, round(ex.dt / dt)))
             for dt in (ex.dt, ex.dt / 2, ex.dt / 4)}
    return SingleRuns(x_arc=x_arc, on_arc=on_arc, x_trap=x_trap, d_trap=d_trap, trap_refusal=refusal,
                      trap_auto=trap_auto,
                      trap_map=trap_map, i_step=i_step, x_step=rob.points[i_step], steps=steps)


def designs_table(rows):
    """``tab_maps_designs``, the chapter's transients for the paper's initial conditions (one
    row per ``x0``, built in the chapter), as Markdown."""
    return markdown(tables.markdown_table(rows, [
        ("x0", "$x_0$", None), ("paper", "paper $(\\alpha, \\beta)$", None), ("paper_margin", "paper margin", ".4f"),
        ("beta", "auto $\\beta$", ".4g"), ("margin", "auto margin", ".4f"), ("batch", "batch $r$ / $\\beta$", None),
        ("min_margin", "min margin over $T$", ".4f"), ("final", "final $\\lVert x\\rVert$", ".1e")], missing="-"))


def sweep_numbers(sweeps, sensitivity=None):
    """What the sweep section glues: the grid and its scales; per controller the safe-and-converged
    share at scale 0, 1 and the largest, and the cells entering ``D`` at the largest; for safe SMC
    the smallest share over the scales of cells whose verdict holds at ``dt/2``.  All on the
    reference verdicts of ``sensitivity`` (:func:`sweep_sensitivity` if not given), each saying
    how many of its cells are sensitive (:func:`percent_phrase`, :func:`count_phrase`)."""
    rob = sweeps["robust"]
    scales = np.asarray(rob.values)
    out = {"maps_sw_k": rob.maps[0].shape[0], "maps_sw_cells": int(np.sum(~rob.maps[0].excluded)),
           "maps_sw_max": float(scales.max()),
           "maps_sw_values": markdown(", ".join(f"{v:g}" for v in scales))}
    sens = sweep_sensitivity(sweeps) if sensitivity is None else sensitivity
    i_max = int(np.argmax(scales))
    for kind, sw in sweeps.items():
        tag = "rob" if kind == "robust" else "smc"
        for label, i in (("0", int(np.argmin(scales))), ("1", int(np.flatnonzero(scales == 1.0)[0])), ("max", i_max)):
            s, inc = sens[kind][i], ~np.asarray(sw.maps[i].excluded, dtype=bool)
            safe = inc & (s.verdict == SAFE_CONVERGED)
            out[f"maps_sw_{tag}_safe{label}"] = percent_phrase(safe.sum(), inc.sum(), np.sum(safe & s.at_dt))
        s, inc = sens[kind][i_max], ~np.asarray(sw.maps[i_max].excluded, dtype=bool)
        out[f"maps_sw_{tag}_inDmax"] = _sens_count(inc & (s.verdict == ENTERED_D), s.at_dt)
    kept = [(~np.asarray(m.excluded, dtype=bool)) & s.consistent for m, s in zip(rob.maps, sens["robust"])]
    shares = [np.sum(c) / np.sum(~np.asarray(m.excluded, dtype=bool)) for c, m in zip(kept, rob.maps)]
    j = int(np.argmin(shares))
    out["maps_sw_rob_consistent_min"] = percent_phrase(kept[j].sum(), np.sum(~rob.maps[j].excluded),
                                                       np.sum(kept[j] & sens["robust"][j].either))
    return out
