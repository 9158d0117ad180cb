"""The studies of the maps chapter (chapter 9): safety and convergence maps of Example 2.

Every function returns the named results the chapter glues (a dict ``glue name -> value``, to
be passed to :func:`ssmc.book.glue_all`), computed exactly as the chapter states them; the maps
themselves come from :mod:`ssmc.maps` and the figures from :mod:`ssmc.book.plots.map_figures`.

* :class:`Sensitivity`, :func:`map_sensitivity`, :func:`overview_sensitivity`,
  :func:`zoom_sensitivity`, :func:`sweep_sensitivity` -- the cells of each map whose verdict is
  sensitive to 1e-12 perturbations of the starts (:func:`ssmc.book.sensitive_cells`), and the
  reference verdicts every count is taken on; :func:`count_phrase`, :func:`count_cell`,
  :func:`percent_phrase` -- how a count carries its sensitive cells.
* :func:`grid_numbers` -- the grid, horizon and step of the overview maps.
* :func:`failed_either`, :func:`entered_both`, :func:`first_in_F` -- cell masks and a run's
  first time in ``F``.
* :func:`count_rows`, :func:`overview_counts` -- the counts of the cells of the three maps
  (nominal, safe SMC, SMC without ``phi``) on one grid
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
* :data:`SWEEP_SCALES`, :func:`sweep_numbers` -- safe SMC and SMC without ``phi`` over a
  grid of disturbance scales (:func:`ssmc.maps.sweep`).

Sensitive cells
---------------
A verdict is printed only if it is the same in every perturbed run of the digits study
(:mod:`ssmc.digits`) and in both of its floating-point environments.  Every map whose counts or
image the chapter shows records its per-cell verdicts at ``dt`` and at ``dt/2`` under a stable
key (:func:`ssmc.book.sensitive_cells`: ``cells_maps_<kind>``, ``cells_maps_z``,
``cells_maps_sw_<kind>_s<scale>``, each with a ``_half`` twin), and gets back the cells whose
verdict differed between the study's runs.  A count is taken on the *reference* verdicts
(:class:`Sensitivity`): a sensitive cell counts where the study's unperturbed run put it, and
the count says how many of its cells are sensitive (``"12, 3 of them sensitive"``,
:func:`count_phrase`; ``"1812 (4 sensitive)"`` in a table, :func:`count_cell`).  The
chapter's claims about single cells (exactly one failing safe-SMC start outside ``X``, ...) are
asserted on the reference verdicts too, and a phrase says when the cell is sensitive.

Nothing here plots.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .. import batch, continuous, design, digits, maps, tables, zero_set
from .. import book as _book        # digits_table / sensitive_cells, looked up at call time
from ..control import RobustController, UnitSMC
from ..simulation import simulate
from ..symbolic import lambdify
from ..errors import SSMCError
from ..verdict import ENTERED_D, SAFE_CONVERGED
from . import example_runs, markdown

#: Row labels of the three controllers in the count table.
SHORT = {"nominal": "nominal", "robust": "safe SMC", "smc": "SMC without $\\phi$"}


# --------------------------------------------------------------------------- sensitive cells
@dataclass
class Sensitivity:
    """The cells of one map whose verdict is sensitive, and the verdicts the chapter counts.

    ``at_dt``, ``at_half``: one boolean per grid point, ``True`` where the digits study saw more
    than one verdict at ``dt`` (at ``dt/2``) under 1e-12 perturbations of the starts
    (:func:`ssmc.book.sensitive_cells`).  ``verdict``, ``verdict_half``: the reference verdicts,
    the map's own except at a sensitive cell whose verdict in the study's unperturbed run is
    recorded with the study's entry (``"base"``: ``{cell index: verdict}``), which takes that
    one; so a sensitive cell counts where the unperturbed run puts it, in every run.
    ``excluded``: the map's cells in the closure of ``D`` (so :func:`failed_either` and
    :func:`entered_both` apply to a :class:`Sensitivity` as to a map).  ``reference``: whether
    these verdicts are the reference ones for sure -- the study recorded the unperturbed verdict
    of every sensitive cell, or this is an unperturbed run outside a study; only a study pass
    that does not know them yet (its first) has ``False``.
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
    if entry is None:               # a study pass that has not seen the map yet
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
    """The :class:`Sensitivity` of the map ``smap`` recorded under ``key`` (the verdicts at
    ``dt``) and ``key + "_half"`` (at ``dt/2``) with :func:`ssmc.book.sensitive_cells`.

    ``key=None``: a map the digits study does not see (a test, a map of one's own): no cell is
    sensitive and the reference verdicts are the map's.
    """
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
    """Assert a claim of the chapter about cells of a map, on its reference verdicts (``sens``,
    a :class:`Sensitivity`).  Returns ``ok``.

    The claim is asserted in an unperturbed run that knows the reference verdict of every
    sensitive cell.  In a perturbed run of the digits study, or in a pass that does not know the
    reference verdicts yet, a claim that fails raises nothing: a cell that flips there is what
    the study records, and it becomes a sensitive cell counted by its unperturbed verdict."""
    if not ok and sens.reference and digits.active_seed() is None:
        raise AssertionError(message)
    return bool(ok)


def time_to_ball(ex, smap, cells):
    """The latest time at which the runs of the safe-SMC map ``smap`` from ``cells`` (indices
    into ``smap.points``) first come within the convergence radius: the same runs, in a batch
    that stops each at ``||x|| < r`` (:func:`ssmc.batch.simulate_batch`'s ``conv_tol``, used
    here for a time, not for a verdict)."""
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
    """A count ``n`` of cells, ``k`` of them sensitive, as a table cell: ``"1812"`` or
    ``"1812 (4 sensitive)"``."""
    n, k = int(n), int(k)
    return _book.CellCount(n if k == 0 else f"{n} ({k} sensitive)")


def percent_phrase(n, total, k):
    """``n`` of ``total`` cells as a percentage, ``k`` of the ``n`` sensitive: ``"87.8906%"`` or
    ``"87.8906% (including 3 sensitive cells)"``.  The share is exact given the verdicts, so it
    prints with :func:`ssmc.digits.shown` of this run alone."""
    text = digits.shown(100 * float(n) / float(total)) + "%"
    k = int(k)
    if k:
        text += f" (including {k} sensitive cell{'s' if k > 1 else ''})"
    return _book.CellCount(text)


def _sens_count(mask, sens_mask):
    return count_phrase(int(np.sum(mask)), int(np.sum(mask & sens_mask)))


def failed_either(smap):
    """Cells of ``smap`` (simulated ones only) whose verdict is not *safe and converged* at
    ``dt`` or at ``dt/2`` (``smap``: a map or a :class:`Sensitivity`, whose reference verdicts
    are then used)."""
    return ~smap.excluded & ((smap.verdict != 0) | (smap.verdict_half != 0))


def entered_both(smap):
    """Cells of ``smap`` that enter ``D`` at both steps, ``dt`` and ``dt/2`` (a map or a
    :class:`Sensitivity`)."""
    return (smap.verdict == 1) & (smap.verdict_half == 1)


def first_in_F(manifold, tr):
    """The first recorded time at which the trajectory ``tr`` lies in ``F`` (``None`` if never)."""
    inF = manifold.F_contains(tr.x)
    return float(tr.t[np.argmax(inF)]) if inF.any() else None


def grid_numbers(ex, bounds, k, horizon):
    """The settings of the overview maps: ``k x k`` points over ``bounds``, horizon and step."""
    return {"maps_k": k, "maps_x1lo": bounds[0][0], "maps_x1hi": bounds[0][1], "maps_x2lo": bounds[1][0],
            "maps_x2hi": bounds[1][1], "maps_T": float(horizon), "maps_dt": float(ex.dt)}


def count_rows(smaps, sensitivity=None):
    """One row per map of ``smaps`` (``kind -> SafetyMap``): the simulated cells, the cells of
    each verdict of :data:`ssmc.batch.VERDICTS` at ``dt``, the cells whose verdict changes at
    ``dt/2`` and the cells entering ``D`` at both steps.

    ``sensitivity``: ``{kind: Sensitivity}`` (:func:`overview_sensitivity`); the counts are then
    taken on the reference verdicts, and ``row["sensitive"]`` holds, per column, how many of its
    cells are sensitive (at ``dt`` for a verdict column, at either step for ``cells``,
    ``changes`` and ``both``).  Without it no cell is sensitive."""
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
    """The counts of the overview maps and the safe-SMC failures.

    ``tab_maps_counts``: per controller, the cells of each verdict at ``dt``, the cells whose
    verdict changes at ``dt/2`` and those entering ``D`` at both steps, each with its sensitive
    cells (``sensitivity``: :func:`overview_sensitivity`, computed here if not given).  Every
    count is taken on the reference verdicts, and a count the prose cites is a phrase
    (:func:`count_phrase`).  For safe SMC, the cells that fail at either step, split by whether
    they start in ``X`` (where Lemma 1's hypotheses fail); every failing start outside ``X`` is
    checked to reach ``F`` before ``t_f`` (so Lemma 1 does not cover it either:
    ``maps_rob_out_tF`` is the latest such time), and the chapter's claim that there is exactly
    one, safe at ``dt`` and entering ``D`` at ``dt/2``, is asserted (:func:`check_claim`);
    ``maps_rob_out_verdict`` says so, and whether that verdict is sensitive.
    ``maps_slowest``: the latest time a converged safe-SMC cell (its verdict at ``dt`` not
    sensitive) first comes within the convergence radius (:func:`time_to_ball`).
    """
    sens = overview_sensitivity(smaps) if sensitivity is None else sensitivity
    rows = count_rows(smaps, sens)
    out = {"tab_maps_counts": markdown(counts_table(rows))}
    out["maps_ratios"] = markdown(", ".join(f"${r:g}$" for r in smaps["robust"].notes["ratios"]))
    for kind, r in zip(smaps, rows):
        for name, col in (("in", batch.VERDICTS[ENTERED_D]), ("changes", "changes"), ("both", "both")):
            out[f"maps_{kind}_{name}"] = count_phrase(r[col], r["sensitive"][col])
    out["maps_cells"] = rows[0]["cells"]

    rob, s = smaps["robust"], sens["robust"]
    conv = rob.full(rob.result.converged, fill=False).astype(bool) & ~s.at_dt
    out["maps_slowest"] = time_to_ball(ex, rob, np.flatnonzero(conv))
    inX = ex.energy.region.contains(rob.points)
    bad = failed_either(s)
    out_bad = bad & ~inX
    out["maps_rob_bad"] = _sens_count(bad, s.either)
    out["maps_rob_bad_inX"] = _sens_count(bad & inX, s.either)
    out["maps_rob_bad_outX"] = _sens_count(out_bad, s.either)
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
    """``count`` cells of ``candidates`` (sorted cell indices of a map of ``size`` cells), spread
    over the map: for ``count`` evenly spaced targets ``j size / count``, the first candidate at
    or after the target not taken yet (the last ones when the targets run out).  A cell that
    joins or leaves the candidates moves at most the picks next to it, not every pick as a stride
    over the candidates would."""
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
    """Continuous-time nominal solutions (:func:`ssmc.continuous.nominal_filippov`) from ``count``
    cells of the nominal map ``nom`` that enter ``D`` at both steps (:func:`filippov_starts`).
    With ``sensitivity``, the :class:`Sensitivity` of ``nom``, the cells are chosen by their
    reference verdicts, sensitive ones included: a nominal Euler verdict that enters ``D`` is
    sensitive almost everywhere on this map, and the reference verdicts are the same in every run
    of the digits study, so every run samples the same cells.  ``maps_fil_sens`` says how many of
    the sampled cells have a sensitive Euler verdict.

    ``tab_maps_filippov``: per start, whether the solution is safe, its smallest barrier margin,
    the time spent sliding on ``{b = 0}`` and the largest rise of ``W0`` over one sliding
    interval (item 4 of Assumption 1 fails where ``W0`` rises); a solution that stops before
    ``horizon`` (:attr:`ssmc.continuous.FilippovRun.status`) gets a note instead: when, in
    which phase, and why.  The ``maps_fil_*`` numbers summarise the completed solutions.
    """
    s = map_sensitivity(nom) if sensitivity is None else sensitivity
    sample = filippov_starts(np.flatnonzero(entered_both(s)), s.verdict.size, count)
    if not sample:
        raise SSMCError("filippov_sample: no cell of the nominal map enters D at both steps; "
                        "choose a grid or horizon where some do")
    rows = []
    for i in sample:
        x0 = tuple(float(v) for v in nom.points[i])
        fr = continuous.nominal_filippov(ex, x0, horizon)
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
            "maps_fil_fail": len(rows) - len(ok), "maps_fil_sens": int(np.sum(s.either.ravel()[sample])),
            # over the completed solutions (nan when none completed: the prose then has no range)
            "maps_fil_rise_min": min((r["rise"] for r in ok), default=math.nan),
            "maps_fil_slide_min": min((r["sliding"] for r in ok), default=math.nan),
            "maps_fil_slide_max": max((r["sliding"] for r in ok), default=math.nan)}


def _extreme(fn, values):
    return float(fn(values)) if np.size(values) else math.nan


def zoom_numbers(ex, zmap, bounds, k, fast_time=0.05, ring=0.8, sensitivity=None):
    """The numbers of the safe-SMC map ``zmap`` of ``X`` (``k x k`` points over ``bounds``).

    Where the failing cells (at either step) start: in ``F``, in ``D0``; those in ``X \\ F``
    (``maps_z_exc_n``, and the table ``tab_maps_z_outside_F``: each must enter ``F`` while reaching,
    before its ``t_f``, :func:`check_claim`), with the time its reaching path enters ``F``, its
    ``t_f`` and whether its verdict depends on the step, and whether it is sensitive.  Cells with no safe ratio in the batch design and how
    many of them are still safe with ``phi = 0``.  The cells failing at both steps, split into
    those inside ``D`` before ``fast_time`` and the others (both among the cells whose verdict
    is not sensitive: a sensitive one has no entry time in every run; ``maps_z_slow`` says how
    many are left aside), and the step-dependent cells with ``|x2| >= ring``.

    Counts are taken on the reference verdicts of ``sensitivity`` (:func:`zoom_sensitivity`,
    computed here if not given) and cited as phrases with their sensitive cells
    (:func:`count_phrase`).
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
    """The isolated arc of ``S_sf``: the points of ``{b = 0}`` (:func:`zero_set_curves`) in
    ``X`` but outside ``F``, sorted by ``x2``."""
    curves = example_runs.zero_set_curves(ex, [tuple(b) for b in bounds], k=k)
    arc = np.concatenate([c["points"] for c in curves])
    arc = arc[ex.energy.region.contains(arc) & ~ex.manifold.F_contains(arc)]
    return arc[np.argsort(arc[:, 1])]


def arc_numbers(ex, arc):
    """The extent of the isolated arc, the range of ``a = grad W0 . f`` (the rate of ``W0`` of a
    sliding motion on it) and of ``W0`` along it, from the traced arc of
    :func:`ssmc.zero_set.spurious_arcs` (the same call as the check row
    ``ex2.dW0_on_Ssf``: extremes by a maximiser along the arc, not samples), and ``x2`` where
    ``g0`` changes sign along the sampled ``arc`` (the vertical tangent, where the relative
    degree is lost)."""
    g0_arc = ex.manifold.numeric("g0")(arc).reshape(-1)
    out = {"maps_arc_g0x2": float(arc[np.flatnonzero(np.diff(np.sign(g0_arc)))[0], 1])}
    (traced,) = [a for a in zero_set.spurious_arcs(ex.manifold) if a["in_X"]]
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


def single_runs(ex, arc, rob, zmap, trap=(1.1, 0.6), horizon=3.0, step_horizon=4.0, sensitivity=None):
    """The runs of :class:`SingleRuns`: ``arc`` from :func:`isolated_arc`, ``rob`` the overview
    safe-SMC map (its first failing start outside ``X``, by the reference verdicts of
    ``sensitivity``, its :class:`Sensitivity`, recorded here under the overview key if not
    given), ``zmap`` the zoom map (its cell nearest ``trap``)."""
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
    out["maps_step_tF"] = math.nan if s0.entered_F_time is None else float(s0.entered_F_time)
    for j, (dt, tr) in enumerate(runs.steps.items()):
        k = int(np.searchsorted(tr.t, tr.summary.tf))
        out[f"maps_step_sigma{j}"] = float(tr.sigma[k, 0])
        out[f"maps_step_verdict{j}"] = markdown("enters" if tr.summary.entered_unsafe else "stays out of")
    # the run at dt/2 enters D unperturbed; whether it does is sensitive (maps_step_verdict1)
    t_in = runs.steps[ex.dt / 2].summary.first_unsafe_time
    out["maps_step_tD1"] = math.nan if t_in is None else float(t_in)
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
                            stop_on_unsafe=True, conv_tol=zmap.notes["conv_tol"], step_check=False).summary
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
                           record_every=100, step_check=False).summary
        if x0 == (2.0, 1.0):
            reach = batch.quiet(simulate, ex.manifold, RobustController(d.phi, ex.q, gamma=ex.gamma), x0, d.tf,
                                check_phi=False, step_check=False).summary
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


def sweep_numbers(ex, sweeps, sensitivity=None):
    """What the sweep section glues: the grid, the scale at which ``||delta|| = rho``, and per
    controller the safe-and-converged share at scale 0, 1 and the largest scale, the number of
    cells entering ``D`` there, and the smallest share over the scales of cells whose verdict
    holds at ``dt/2``.

    Shares and counts are taken on the reference verdicts of ``sensitivity``
    (:func:`sweep_sensitivity`, computed here if not given), so they are exact, and each says
    how many of its cells are sensitive (:func:`percent_phrase`, :func:`count_phrase`)."""
    rob = sweeps["robust"]
    scales = np.asarray(rob.values)
    import sympy as sp

    from ..systems import t as time_symbol

    fd = lambdify([time_symbol, ex.system.states], ex.system.delta, "numpy")
    zero = np.zeros(ex.system.n)
    amp = max(float(np.linalg.norm(np.asarray(fd(tt, zero), dtype=float))) for tt in np.linspace(0, 2 * np.pi, 4001))
    out = {"maps_sw_k": rob.maps[0].shape[0], "maps_sw_cells": int(np.sum(~rob.maps[0].excluded)),
           "maps_sw_rho_scale": float(ex.system.rho) / amp, "maps_sw_max": float(scales.max()),
           "maps_sw_values": markdown(", ".join(f"{v:g}" for v in scales))}
    sens = sweep_sensitivity(sweeps) if sensitivity is None else sensitivity
    for kind, sw in sweeps.items():
        tag = "rob" if kind == "robust" else "smc"
        for label, i in (("0", int(np.argmin(scales))), ("1", int(np.flatnonzero(scales == 1.0)[0])),
                         ("max", int(np.argmax(scales)))):
            s = sens[kind][i]
            inc = ~np.asarray(sw.maps[i].excluded, dtype=bool)
            safe = inc & (s.verdict == SAFE_CONVERGED)
            out[f"maps_sw_{tag}_safe{label}"] = percent_phrase(safe.sum(), inc.sum(), np.sum(safe & s.at_dt))
            out[f"maps_sw_{tag}_inD{label}"] = _sens_count(inc & (s.verdict == ENTERED_D), s.at_dt)
        kept = [(~np.asarray(m.excluded, dtype=bool)) & s.consistent for m, s in zip(sw.maps, sens[kind])]
        shares = [np.sum(c) / np.sum(~np.asarray(m.excluded, dtype=bool)) for c, m in zip(kept, sw.maps)]
        j = int(np.argmin(shares))
        out[f"maps_sw_{tag}_consistent_min"] = percent_phrase(kept[j].sum(), np.sum(~sw.maps[j].excluded),
                                                              np.sum(kept[j] & sens[kind][j].either))
    return out
