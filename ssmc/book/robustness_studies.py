"""The studies of the robustness and numerics chapter (chapter 10) and the numbers of the
own-system chapter (chapter 11).

* :func:`rebuild` -- the same ``V``, CBF, ``lambda``, ``kappa``, ``F`` and scenario on a modified
  system (another disturbance, another declared bound).
* :func:`sliding_metrics` -- chattering and tracking numbers of one run.
* :func:`uncertainty_study`, :func:`euler_step_study`, :func:`boundary_layer_study`,
  :func:`variable_step_study` -- the studies of the chapter, one row (a dict) per run.
* :func:`declared_bound_results`, :func:`disturbance_results`, :func:`gain_results`, :func:`unsafe_counts`,
  :func:`step_table`, :func:`step_results`, :func:`boundary_layer_table`,
  :func:`boundary_layer_results`, :func:`variable_step_table`, :func:`variable_step_results` --
  the named results chapter 10 glues (``ssmc.book.glue_all``), one function per section.
* :func:`own_constants_results`, :func:`own_evidence_results`, :func:`own_runs_results` -- the
  named results of chapter 11 (a double integrator round a box obstacle).

The vector field and the reference solutions they use are the library's
(:mod:`ssmc.continuous`); nothing here plots (:mod:`ssmc.book.plots.robustness_figures`).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import sympy as sp

from .. import metrics, tables
from ..simulation import simulate
from ..continuous import variable_step_run
from ..nominal_law import nominal_fields
from ..sliding import sliding_reference, state_error
from ..control import NominalController
from ..energy import EnergyFunction
from ..manifold import SafeManifold
from ..systems import t as t_symbol
from . import Table, captured, markdown

def rebuild(ex, *, delta=None, Delta_g=None, name=None, **bounds):
    """``ex`` on a copy of its system with another ``delta`` / ``Delta_g`` / declared bounds.

    ``bounds`` may hold ``rho``, ``eps`` and ``mu`` (the values the controller is told).  The
    energy function keeps ``V``, the CBF, ``lambda`` and ``kappa`` of ``ex``; the manifold keeps
    its ``F`` (the same number ``eta``, or ``"X"`` / ``"D0"``) and its ``sigma_from``, so the
    closed loops differ only in the plant's uncertainty and the gain's bound.
    """
    system = ex.system.with_disturbance(delta=delta, Delta_g=Delta_g, **bounds)
    energy = EnergyFunction(system, ex.energy.V, ex.energy.cbf, lam=ex.energy.lam, kappa=ex.energy.kappa)
    F = ex.manifold.eta if ex.manifold.F_kind == "eta" else ex.manifold.F_kind
    manifold = SafeManifold(energy, F=F, sigma_from=ex.manifold.sigma_from)
    return dataclasses.replace(ex, name=name or ex.name + " (modified)", system=system, energy=energy,
                               manifold=manifold)


def robust_controller(ex, x0, boundary_layer=0.0):
    """The robust controller of ``ex`` from ``x0`` (the example's ``phi`` for ``x0``)."""
    return ex.controller("robust", x0=x0, boundary_layer=boundary_layer)


def sliding_metrics(manifold, tr, band_factor=4.0):
    """Chattering and tracking numbers of one robust (or plain SMC) run ``tr``.

    ``band`` is the reach of one Euler step, ``band_factor * dt * ||g0(x)|| * k`` (the band of
    :class:`~ssmc.trajectory.Summary`).  ``reach`` is the *first* recorded time at which
    ``||sigma - phi||`` is inside it (0 when P.2 holds).  From ``reach`` on:

    * ``err_max``, ``err_rms``: the largest and the root-mean-square ``||sigma - phi||`` (the
      tracking error of the reaching phase and the chattering of the sliding phase together;
      ``err_max_after_tf`` is the largest ``||sigma||`` from ``t_f`` on);
    * ``frac_out``: the fraction of the time spent outside the band (the sliding mode is lost);
    * ``du_max``, ``u_tv``: the largest change of ``u`` between two recorded samples and the total
      variation of ``u`` per second (meaningful for ``record_every = 1``); ``u_tv_outside_X`` the
      same rate over the time spent outside ``X``.
    """
    s = tr.summary
    err, band = metrics.tracking_error(tr), metrics.euler_band(manifold, tr, band_factor)
    inside = np.flatnonzero(err <= band)
    i0 = int(inside[0]) if len(inside) else None
    tf = s.tf if s.tf is not None else 0.0
    out = {"x0": tuple(s.x0), "dt": s.dt, "safe": s.safe, "min_margin": s.min_barrier_margin,
           "final_norm": s.final_norm, "max_abs_u": s.max_abs_u, "tf": s.tf, "status": s.status,
           "reach": None if i0 is None else float(tr.t[i0])}
    k = 0 if i0 is None else i0
    e = err[k:]
    out["err_max"] = float(e.max())
    out["err_rms"] = float(np.sqrt(np.mean(e ** 2)))
    after = tr.t >= tf
    out["err_max_after_tf"] = float(err[after].max()) if np.any(after) else None
    out["frac_out"] = float(np.mean(err[k:] > band[k:]))
    du = np.linalg.norm(np.diff(tr.u[k:], axis=0), axis=1)
    span = float(tr.t[-1] - tr.t[k])
    out["du_max"] = float(du.max()) if len(du) else 0.0
    out["u_tv"] = float(du.sum() / span) if span > 0 else 0.0
    outX = ~manifold.region.contains(tr.x[k:])
    pair = outX[1:] & outX[:-1]
    t_out = float(np.sum(np.diff(tr.t[k:])[pair]))
    out["u_tv_outside_X"] = float(du[pair].sum() / t_out) if t_out > 0 else None
    return out


def run_robust(ex, x0, *, dt=None, horizon=None, boundary_layer=0.0, record_every=None, disturbance=True):
    """The robust run of ``ex`` from ``x0`` and its :func:`sliding_metrics` (a dict with
    ``trajectory`` and ``warnings`` added).  ``record_every`` defaults to one sample per
    ``1e-4`` s of simulated time."""
    dt = ex.dt if dt is None else float(dt)
    horizon = ex.horizon if horizon is None else float(horizon)
    rec = max(1, int(round(1e-4 / dt))) if record_every is None else int(record_every)
    tr, msgs = captured(simulate, ex.manifold, robust_controller(ex, x0, boundary_layer), x0, horizon, dt,
                    record_every=rec, disturbance=disturbance, step_check=False)
    row = sliding_metrics(ex.manifold, tr)
    row.update(trajectory=tr, warnings=msgs, boundary_layer=float(boundary_layer))
    return row


@dataclasses.dataclass
class Case:
    """One uncertainty scenario: what the plant does (``delta``, ``Delta_g``) and what the
    controller is told (``rho``, ``eps``, ``mu``); ``None`` keeps the example's."""

    label: str
    delta: object = None
    Delta_g: object = None
    rho: object = None
    eps: float | None = None
    mu: float | None = None

    def build(self, ex):
        bounds = {k: v for k, v in (("rho", self.rho), ("eps", self.eps), ("mu", self.mu)) if v is not None}
        if self.delta is None and self.Delta_g is None and not bounds:
            return ex
        return rebuild(ex, delta=self.delta, Delta_g=self.Delta_g, name=f"{ex.name}: {self.label}", **bounds)


def sine_disturbance(amplitude, frequency=10):
    """``delta(t) = -amplitude sin(frequency t)`` (Example 2's disturbance has amplitude 5)."""
    return [-sp.nsimplify(amplitude) * sp.sin(frequency * t_symbol)]


def uncertainty_study(ex, cases, x0s=None, *, dt=None, horizon=None):
    """The robust runs of ``ex`` under each :class:`Case`, from each ``x0`` (default: the
    example's initial conditions).  Returns ``{label: [row per x0]}`` (rows of :func:`run_robust`)."""
    x0s = ex.initial_conditions if x0s is None else x0s
    out = {}
    for case in cases:
        exc = case.build(ex)
        out[case.label] = [run_robust(exc, x0, dt=dt, horizon=horizon) for x0 in x0s]
    return out


def worst_case(rows):
    """One row summarising several runs: all safe? the smallest margin, the largest errors, the
    largest final ``||x||`` and fraction of time out of the band."""
    return {"runs": len(rows), "safe": all(r["safe"] for r in rows),
            "min_margin": min(r["min_margin"] for r in rows),
            "err_max": max(r["err_max"] for r in rows),
            "err_rms": max(r["err_rms"] for r in rows),
            "err_max_after_tf": max(r["err_max_after_tf"] for r in rows),
            "frac_out": max(r["frac_out"] for r in rows),
            "final_norm": max(r["final_norm"] for r in rows),
            "max_abs_u": max(r["max_abs_u"] for r in rows),
            "u_tv": max(r["u_tv"] for r in rows),
            "u_tv_outside_X": max((r["u_tv_outside_X"] for r in rows if r["u_tv_outside_X"] is not None), default=None)}


def euler_step_study(ex, dts, x0s=None, *, horizon=None, references=None, nominal=True):
    """Robust (and nominal) runs of ``ex`` at each Euler step in ``dts``.

    Returns a list of rows (dicts): the :func:`sliding_metrics` of each robust run, with
    ``state_err`` against ``references[x0]`` when given (see :func:`sliding_reference`), and the
    nominal verdict from the same ``x0`` at the same step (``nominal_safe``,
    ``nominal_margin``, ``nominal_max_u``).
    """
    x0s = ex.initial_conditions if x0s is None else x0s
    horizon = ex.horizon if horizon is None else float(horizon)
    rows = []
    for dt in dts:
        for x0 in x0s:
            row = run_robust(ex, x0, dt=dt, horizon=horizon)
            tr = row.pop("trajectory")
            if references is not None and tuple(x0) in references:
                row["state_err"] = state_error(tr, references[tuple(x0)])
            if nominal:
                rec = max(1, int(round(1e-4 / dt)))
                ntr, _ = captured(simulate, ex.manifold, NominalController(gamma=ex.gamma), x0, horizon, dt, record_every=rec, step_check=False)
                ns = ntr.summary
                row.update(nominal_safe=ns.safe, nominal_margin=ns.min_barrier_margin,
                           nominal_first_unsafe=ns.first_unsafe_time, nominal_max_u=ns.max_abs_u)
            rows.append(row)
    return rows


def by_step(rows):
    """The rows of :func:`euler_step_study` grouped by ``dt``: one row per step with the worst case over
    the initial conditions (:func:`worst_case`), the largest ``state_err`` and the nominal
    verdict from each ``x0`` (``nominal``: a tuple of booleans, True = safe)."""
    out = []
    for dt in sorted({r["dt"] for r in rows}, reverse=True):
        rs = [r for r in rows if r["dt"] == dt]
        row = {"dt": dt} | worst_case(rs)
        errs = [r["state_err"] for r in rs if r.get("state_err") is not None]
        row["state_err"] = max(errs) if errs else None
        if all("nominal_safe" in r for r in rs):
            row["nominal"] = tuple(bool(r["nominal_safe"]) for r in rs)
        out.append(row)
    return out


def loglog_slope(x, y):
    """Least-squares slope of ``log y`` against ``log x`` (the observed order in ``dt``)."""
    x, y = np.log(np.asarray(x, dtype=float)), np.log(np.asarray(y, dtype=float))
    return float(np.polyfit(x, y, 1)[0])


def boundary_layer_study(ex, x0s, layers, *, dt=None, horizon=None):
    """Robust runs with the saturated unit control ``s / max(||s||, bl)`` for each ``bl`` in
    ``layers`` (0: the paper's discontinuous law), every step recorded.  Returns
    ``{bl: [row per x0]}`` with the rows of :func:`run_robust`."""
    return {float(bl): [run_robust(ex, x0, dt=dt, horizon=horizon, boundary_layer=bl, record_every=1)
                        for x0 in x0s] for bl in layers}


def variable_step_rows(study):
    """One table row per run of :func:`variable_step_study` (solvers first, then Euler):
    ``solver`` (method and setting), ``reached`` (the time reached, marked ``(budget)`` when the
    evaluation budget ran out), ``nfev``, ``steps``, ``h_min``, ``state_err``, ``safe``."""
    rows = []
    for r in study["runs"]:
        reached = f"{r['t_end']:.4g}" + ("" if r["status"] == "finished" else f" ({r['status']})")
        rows.append({"solver": f"{r['method']}, rtol {r['rtol']:g}", "reached": reached, "nfev": r["nfev"],
                     "steps": r["steps"], "h_min": r["h_min"], "state_err": r.get("state_err"), "safe": r["safe"]})
    for e in study["euler"]:
        rows.append({"solver": f"Euler, dt {e['dt']:g}", "reached": f"{e['t_end']:.4g}", "nfev": e["nfev"],
                     "steps": e["nfev"], "h_min": e["dt"], "state_err": e["state_err"], "safe": e["safe"]})
    return rows


def variable_step_study(ex, x0, horizon, solvers, *, budget=150_000, euler_dts=(1e-4, 1e-5)):
    """The robust loop of ``ex`` from ``x0`` (P.2 must hold) by variable-step solvers and by
    Euler, against the ideal sliding motion.

    ``solvers`` is a list of ``(method, rtol)``.  Returns ``{"reference": ..., "runs": [...],
    "euler": [...]}``; each run is a :func:`variable_step_run` dict, each Euler row has the
    number of evaluations (one per step) and the largest state error.
    """
    ctrl = robust_controller(ex, x0)
    ref = sliding_reference(ex.manifold, ctrl.phi, x0, horizon)
    runs = [variable_step_run(ex.manifold, ctrl, x0, horizon, m, rtol=r, budget=budget, reference=ref)
            for m, r in solvers]
    euler = []
    for dt in euler_dts:
        tr, _ = captured(simulate, ex.manifold, ctrl, x0, horizon, dt, step_check=False)
        euler.append({"method": "Euler", "dt": float(dt), "nfev": tr.summary.steps, "t_end": float(tr.t[-1]),
                      "state_err": state_error(tr, ref), "safe": tr.summary.safe,
                      "err_max": float(np.abs(tr.sigma - tr.phi).max())})
    # the ideal sliding motion is a smooth ODE: count what the high-order solver spent on it
    return {"reference": ref, "runs": runs, "euler": euler, "reference_nfev": ref.nfev,
            "reference_steps": int(sum(len(s.t) - 1 for s in ref.sols))}


def tv_profile(tr, bin_width=0.5):
    """Total variation of ``u`` per second in consecutive bins of ``bin_width`` s: ``(mids, tv)``."""
    du = np.linalg.norm(np.diff(tr.u, axis=0), axis=1)
    edges = np.arange(0.0, tr.t[-1] + 0.5 * bin_width, bin_width)
    idx = np.clip(np.digitize(tr.t[1:], edges) - 1, 0, len(edges) - 2)
    tv = np.bincount(idx, du, minlength=len(edges) - 1)[: len(edges) - 1] / bin_width
    return 0.5 * (edges[:-1] + edges[1:]), tv


def excess_fraction(amplitude, rho, q):
    """Fraction of the time ``|amplitude sin(omega t)| > rho + q``: where Lemma 1's margin
    ``q + rho - |delta(t)|`` (gain at its bound, ``Delta_g = 0``) is negative."""
    A, lim = float(amplitude), float(rho) + float(q)
    if A <= lim:
        return 0.0
    return 1.0 - 2.0 / math.pi * math.asin(lim / A)


def layer_ratio(manifold, tr, boundary_layer):
    """``dt k ||g0||^2 / bl`` along ``tr``: inside the boundary layer the unit control is the
    linear feedback ``-k g0^T (sigma - phi) / bl``, and one Euler step of
    ``sigma' = -k g0 g0^T (sigma - phi) / bl`` is stable only where this ratio is below 2."""
    bl = float(boundary_layer)
    if not bl > 0:
        raise ValueError(f"boundary_layer: must be positive, got {boundary_layer!r}")
    g0 = manifold.numeric("g0")(tr.x).reshape(len(tr.t), -1)
    return tr.summary.dt * tr.gain * np.sum(g0 ** 2, axis=1) / bl


def first_sign_change_of_b(ex, tr):
    """The first recorded sample at which ``b = grad W0 . g`` changes sign along ``tr`` (one input):
    ``{"t", "x", "a", "b"}`` there, or ``None``.  With ``a = grad W0 . f > 0`` at that point the
    Sontag-like ``u_nom ~ -2a/b`` is unbounded (chapter 6)."""
    F = nominal_fields(ex, tr.x)
    b = F["b"][:, 0]
    idx = np.flatnonzero(np.sign(b[1:]) * np.sign(b[:-1]) < 0)
    if not len(idx):
        return None
    i = int(idx[0]) + 1
    return {"t": float(tr.t[i]), "x": tr.x[i].tolist(), "a": float(F["a"][i]), "b": float(b[i])}



def median_sin_out_of_band(manifold, rows):
    """The median of ``sin t`` over the recorded samples where ``||sigma - phi||`` is outside the
    Euler band (:func:`ssmc.metrics.euler_band`), over the runs ``rows`` (rows of
    :func:`run_robust` with ``trajectory``): where in the disturbance's period the sliding mode
    is lost."""
    vals = []
    for r in rows:
        tr = r["trajectory"]
        out = metrics.tracking_error(tr) > metrics.euler_band(manifold, tr)
        vals.append(np.sin(tr.t[out]))
    return float(np.median(np.concatenate(vals)))


# =========================================================================== chapter 10's results
#: The columns of the uncertainty tables of chapter 10 (``tab_rb_dist``, ``tab_rb_dg``): the worst
#: case over the initial states of each :class:`Case` (rows of :func:`worst_case`).
UNCERTAINTY_COLUMNS = [("case", "case", None), ("safe", "all safe", None), ("min_margin", "min margin", ".4f"),
                       ("err_max", "max $\\lVert\\sigma-\\phi\\rVert$ after reach", ".3g"),
                       ("frac_pct", "time outside the band [%]", ".1f"),
                       ("final_norm", "largest final $\\lVert x\\rVert$", ".2e"),
                       ("max_abs_u", "max $\\lvert u\\rvert$", ".4g")]


def declared_bound_results(ex, amplitudes=(8, 12)):
    """The declared bounds of ``ex`` and, for each amplitude ``A`` of ``delta = -A sin 10t``, the
    percentage of the time during which Lemma 1's margin ``q + rho - |delta(t)|`` is negative
    (:func:`excess_fraction`).  Keys ``rb_rho``, ``rb_q``, ``rb_frac<A>``."""
    out = {"rb_rho": float(ex.system.rho), "rb_q": float(ex.q)}
    for A in amplitudes:
        out[f"rb_frac{A}"] = 100 * excess_fraction(A, ex.system.rho, ex.q)
    return out


def worst_by_case(study):
    """``{label: worst_case(rows)}`` for a ``{label: [row per x0]}`` study (:func:`uncertainty_study`)."""
    return {label: worst_case(rows) for label, rows in study.items()}


def uncertainty_table(worst):
    """The Markdown table of :data:`UNCERTAINTY_COLUMNS`, one row per case of ``worst``
    (:func:`worst_by_case`); the fraction of time out of the band in per cent."""
    rows = [{"case": label, "frac_pct": 100 * w["frac_out"]} | w for label, w in worst.items()]
    return Table(rows, UNCERTAINTY_COLUMNS, missing="-")


def _unpack(values, k, what):
    values = list(values)
    if len(values) != k:
        raise ValueError(f"{what}: expected {k} cases, got {len(values)}")
    return values


def disturbance_results(study):
    """The named results of the matched-disturbance study of chapter 10.

    ``study``: :func:`uncertainty_study` over five cases, in this order: ``A = 2``, ``A = 5`` (the
    paper), ``A = 8``, ``A = 12`` (all with the declared ``rho = 5``) and ``A = 12`` with
    ``rho = 12`` declared.  Returns the table ``tab_rb_dist`` and the worst-case numbers the prose
    cites (``rb_d<A>_*``; ``rb_d12r_*`` for the declared case): within the declared bound Lemma 1
    keeps ``sigma`` on ``phi``, beyond it the sliding mode is lost.
    """
    worst = worst_by_case(study)
    w2, w5, w8, w12, w12r = _unpack(worst.values(), 5, "study")
    return {"tab_rb_dist": uncertainty_table(worst),
            "rb_d2_err": w2["err_max"], "rb_d5_err": w5["err_max"],
            "rb_d5_final": max(w2["final_norm"], w5["final_norm"]),
            "rb_d8_frac": 100 * w8["frac_out"], "rb_d8_err": w8["err_max"], "rb_d8_final": w8["final_norm"],
            "rb_d12_err": w12["err_max"], "rb_d12_final": w12["final_norm"],
            "rb_d12_margin": min(w8["min_margin"], w12["min_margin"]), "rb_d12_umax": w12["max_abs_u"],
            "rb_d12r_err": w12r["err_max"], "rb_d12r_final": w12r["final_norm"]}


def gain_results(ex, cases, study):
    """The named results of the input-gain uncertainty study of chapter 10.

    ``cases``: four :class:`Case`, in this order: ``Delta_g = 0.3 sin t`` declared and undeclared,
    ``Delta_g = -0.9`` undeclared and declared; ``study``: their :func:`uncertainty_study`.
    Returns the table ``tab_rb_dg`` and the numbers ``rb_g<i>_*`` of case ``i``: for the
    undeclared ``0.3 sin t`` the median of ``sin t`` where the sliding mode is lost
    (:func:`median_sin_out_of_band`), for the undeclared loss the number of unsafe runs and the
    first entry into ``D``, for the declared loss the gain factor ``1/(1 + mu)`` of Lemma 1.
    """
    worst = worst_by_case(study)
    g1, g2, g3, g4 = _unpack(worst.values(), 4, "study")
    runs = list(study.values())
    return {"tab_rb_dg": uncertainty_table(worst),
            "rb_g1_err": g1["err_max"], "rb_g1_umax": g1["max_abs_u"],
            "rb_g2_err": g2["err_max"], "rb_g2_frac": 100 * g2["frac_out"], "rb_g2_margin": g2["min_margin"],
            "rb_g2_sin": median_sin_out_of_band(cases[1].build(ex).manifold, runs[1]),
            "rb_g3_margin": g3["min_margin"], "rb_g3_unsafe": sum(not r["safe"] for r in runs[2]),
            "rb_g3_unsafe_phrase": markdown(runs_enter_phrase(sum(not r["safe"] for r in runs[2]), len(runs[2]))),
            # the earliest entry among the runs that enter D (how many do is step- and perturbation-sensitive)
            "rb_g3_first": min((r["trajectory"].summary.first_unsafe_time for r in runs[2]
                                if r["trajectory"].summary.first_unsafe_time is not None), default=math.nan),
            "rb_g4_margin": g4["min_margin"], "rb_g4_factor": 1.0 / (1.0 + cases[3].mu),
            "rb_g4_umax": g4["max_abs_u"]}


_NUMBER_WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")


def count_words(k, n):
    """``k`` of ``n`` in words for the prose: ``"all three"`` (``"both"`` for two), ``"none"``,
    or ``"two of the three"``; numbers past ten as digits."""
    word = lambda v: _NUMBER_WORDS[v] if 0 <= v < len(_NUMBER_WORDS) else str(v)  # noqa: E731
    if not 0 <= k <= n:
        raise ValueError(f"count_words: need 0 <= k <= n, got k = {k}, n = {n}")
    if k == n:
        return "both" if n == 2 else f"all {word(n)}"
    return "none" if k == 0 else f"{word(k)} of the {word(n)}"


def runs_enter_phrase(k, n):
    """``k`` of ``n`` runs entering ``D``, subject and verb agreeing: ``"all three runs enter"``,
    ``"one of the three runs enters"``, ``"none of the three runs enters"`` (``"neither run
    enters"`` of two, ``"the run enters"`` / ``"the run does not enter"`` of one)."""
    words = count_words(k, n)
    if n == 1:
        return "the run enters" if k else "the run does not enter"
    if k == 0:
        return "neither run enters" if n == 2 else f"none of the {count_words(n, n).split()[-1]} runs enters"
    return f"{words} runs {'enters' if k == 1 else 'enter'}"


def unsafe_counts(study):
    """``{case label: number of runs that enter D}`` of an :func:`uncertainty_study` (to set a
    count at one step beside the same count at another: a count that changes with the step is
    stated with both)."""
    return {label: int(sum(not r["safe"] for r in rows)) for label, rows in study.items()}


def ideal_sliding_references(ex, x0s=None, horizon=None):
    """``{x0: sliding_reference(...)}``: the ideal sliding motion of ``ex`` (the formula in the
    proof of Theorem 1, :func:`ssmc.continuous.sliding_reference`) from each ``x0`` where P.2
    holds, ``phi(0) = sigma(x0)`` with the example's ``phi``; the others are left out."""
    x0s = ex.initial_conditions if x0s is None else x0s
    horizon = ex.horizon if horizon is None else horizon
    return {x0: sliding_reference(ex.manifold, ex.default_transient(x0), x0, horizon)
            for x0 in x0s if np.allclose(ex.manifold.sigma_at(x0), ex.default_transient(x0)(0.0))}


def nominal_verdicts(flags):
    """``"safe, enters $\\mathcal{D}$, ..."``: the nominal verdicts (True = safe) as table text."""
    return ", ".join("safe" if f else "enters $\\mathcal{D}$" for f in flags)


def step_table(by_dt, x0s):
    """The Markdown table of the Euler-step study: one row per step (rows of :func:`by_step`),
    the robust worst case and the nominal verdict from each ``x0`` in ``x0s`` (in that order)."""
    rows = [r | {"nominal_text": nominal_verdicts(r["nominal"])} for r in by_dt]
    return Table(rows, [
        ("dt", "$dt$ [s]", "g"), ("safe", "robust: all safe", None), ("min_margin", "min margin", ".4f"),
        ("err_max", "max $\\lVert\\sigma-\\phi\\rVert$ after reach", ".3g"),
        ("err_rms", "RMS $\\lVert\\sigma-\\phi\\rVert$", ".3g"),
        ("state_err", "max state error", ".2e"),
        ("nominal_text", "nominal from " + ", ".join(tables.fmt_x0(x) for x in x0s), None)], missing="-")


def step_results(by_dt, x0s):
    """The named results of the Euler-step study (rows of :func:`by_step`, steps ``1e-3`` down
    to ``1e-5`` s with ``1e-4`` among them).

    The fitted orders in ``dt`` (:func:`loglog_slope`: ``rb_slope_rms`` over all steps,
    ``rb_slope_max`` and ``rb_slope_state`` for ``dt <= 1e-4``), the errors at ``1e-3``,
    ``1e-4`` and ``1e-5`` s, the robust verdicts and margins over all steps, and the nominal
    verdicts: ``rb_nom0`` for the first ``x0``, ``rb_nom_flip`` the initial states whose nominal
    verdict depends on the step.
    """
    small = [r for r in by_dt if r["dt"] <= 1e-4]
    at = {r["dt"]: r for r in by_dt}
    nom_first = [r["nominal"][0] for r in by_dt]
    flips = [tables.fmt_x0(x) for j, x in enumerate(x0s) if len({r["nominal"][j] for r in by_dt}) > 1]
    return {"rb_slope_rms": loglog_slope([r["dt"] for r in by_dt], [r["err_rms"] for r in by_dt]),
            "rb_slope_max": loglog_slope([r["dt"] for r in small], [r["err_max"] for r in small]),
            "rb_slope_state": loglog_slope([r["dt"] for r in small], [r["state_err"] for r in small]),
            "rb_err_1e4": at[1e-4]["err_max"], "rb_err_1e5": at[1e-5]["err_max"],
            "rb_err_1e3": at[1e-3]["err_max"], "rb_state_1e4": at[1e-4]["state_err"],
            "rb_ratio_1e3": at[1e-3]["err_max"] / at[1e-4]["err_max"],
            "rb_steps_allsafe": markdown("all safe" if all(r["safe"] for r in by_dt) else "not all safe"),
            "rb_steps_mlo": min(r["min_margin"] for r in by_dt),
            "rb_steps_mhi": max(r["min_margin"] for r in by_dt),
            "rb_nom0": markdown("safe at every step" if all(nom_first) else "not safe at every step"),
            "rb_nom_flip": markdown(" and ".join(f"${f}$" for f in flips) if flips else "none")}


def boundary_layer_rows(study):
    """One row per layer of a :func:`boundary_layer_study`: ``{"bl": bl} | worst_case(rows)``."""
    return [{"bl": b} | worst_case(rows) for b, rows in study.items()]


def boundary_layer_table(study):
    """The Markdown table of the boundary-layer study (:func:`boundary_layer_rows`)."""
    return Table(boundary_layer_rows(study), [
        ("bl", "$b_l$", "g"), ("safe", "all safe", None), ("min_margin", "min margin", ".4f"),
        ("err_rms", "RMS $\\lVert\\sigma-\\phi\\rVert$", ".3g"), ("err_max", "max $\\lVert\\sigma-\\phi\\rVert$", ".3g"),
        ("final_norm", "largest final $\\lVert x\\rVert$", ".2e"), ("u_tv", "TV of $u$ [1/s]", ".3g"),
        ("u_tv_outside_X", "TV of $u$ outside $\\mathcal{X}$ [1/s]", ".3g")], missing="-")


def row_from(rows, x0):
    """The row of ``rows`` (one per initial state, with ``x0``) that starts at ``x0``."""
    for r in rows:
        if np.allclose(r["x0"], x0):
            return r
    raise ValueError(f"x0: no run starts at {tuple(x0)}")


def boundary_layer_results(ex, study, x0=(2.0, 1.0), amplitude=5, frequency=10):
    """The named results of the boundary-layer study of chapter 10.

    ``study``: :func:`boundary_layer_study` with the layers ``0, 0.01, 0.1, 1`` among others.
    Returns the switching activity (total variation of ``u`` per second outside ``X``, ``rb_bl*_tv``,
    against the ``2 A omega / pi`` per second of the disturbance ``A sin(omega t)``,
    ``rb_bl_dist_tv``), the tracking cost (``rb_bl*_rms``, ``rb_bl*_final``), the margins over all
    layers, and, for ``b_l = 0.1`` from ``x0``, where one Euler step of the linear feedback inside
    the layer is unstable (:func:`layer_ratio` above 2: ``rb_bl_bad_lo`` to ``rb_bl_bad_hi``),
    the largest ``|g0|`` there and the ratio everywhere and outside ``X``.  Where that largest
    ``|g0|`` is reached: ``rb_bl_g0max_t``, ``rb_bl_g0max_x1``/``rb_bl_g0max_x2`` and
    ``rb_bl_g0max_sigma``, ``sigma`` there (the state is then off ``S_sf``, where ``sigma = 0``:
    the range of ``g0`` on ``S_sf`` itself is chapter 4's).
    """
    rows = boundary_layer_rows(study)
    by = {r["bl"]: r for r in rows}
    b0, b001, b01, b1 = by[0.0], by[0.01], by[0.1], by[1.0]
    tr = row_from(study[0.1], x0)["trajectory"]
    ratio = layer_ratio(ex.manifold, tr, 0.1)
    bad = tr.t[ratio > 2]
    g0abs = np.abs(ex.manifold.numeric("g0")(tr.x).reshape(-1))
    i = int(np.argmax(g0abs))
    return {"rb_bl0_tv": b0["u_tv_outside_X"], "rb_bl001_tv": b001["u_tv_outside_X"],
            "rb_bl_dist_tv": amplitude * frequency * 2 / np.pi,
            "rb_bl0_rms": b0["err_rms"], "rb_bl01_rms": b01["err_rms"], "rb_bl1_rms": b1["err_rms"],
            "rb_bl1_final": b1["final_norm"], "rb_bl0_final": b0["final_norm"],
            "rb_bl_mlo": min(r["min_margin"] for r in rows), "rb_bl_mhi": max(r["min_margin"] for r in rows),
            "rb_bl001_tvall": b001["u_tv"],
            "rb_bl_bad_lo": float(bad.min()), "rb_bl_bad_hi": float(bad.max()),
            "rb_bl_g0max": float(g0abs.max()), "rb_bl_ratio_max": float(ratio.max()),
            "rb_bl_g0max_t": tr.t[i], "rb_bl_g0max_x1": tr.x[i][0],
            "rb_bl_g0max_x2": tr.x[i][1], "rb_bl_g0max_sigma": ex.manifold.sigma_at(tr.x[i])[0],
            "rb_bl_ratio_out": float(ratio[~ex.energy.region.contains(tr.x)].max())}


def variable_step_table(study):
    """The Markdown table of :func:`variable_step_study` (rows of :func:`variable_step_rows`)."""
    return Table(variable_step_rows(study), [
        ("solver", "solver", None), ("reached", "reached $t$ [s]", None), ("nfev", "evaluations", ","),
        ("h_min", "smallest step [s]", ".2e"), ("state_err", "max state error", ".2e"),
        ("safe", "out of $\\mathcal{D}$", None)], missing="-")


def variable_step_results(ex, study):
    """The named results of the variable-step study of chapter 10.

    ``study``: :func:`variable_step_study` with RK45 and LSODA at ``rtol = 1e-3`` and ``1e-6`` and
    Euler at ``1e-4`` and ``1e-5`` s.  Returns evaluations, errors and reached times of each run
    (``rb_vs_<method><digits>_*``), the evaluations of the high-order solver on the ideal sliding
    motion (``rb_vs_ref_nfev``) and, for RK45 at ``1e-3``, when it first enters ``D``, its
    largest step and the evaluations it had spent until then.
    """
    run = {(r["method"], r["rtol"]): r for r in study["runs"]}
    rk3, rk6, ls3, ls6 = (run[k] for k in (("RK45", 1e-3), ("RK45", 1e-6), ("LSODA", 1e-3), ("LSODA", 1e-6)))
    euler = {e["dt"]: e for e in study["euler"]}
    eu4, eu5 = euler[1e-4], euler[1e-5]
    i_in = int(np.flatnonzero(ex.energy.cbf.unsafe.contains(rk3["x"]))[0])
    return {"rb_vs_ref_nfev": study["reference_nfev"],
            "rb_vs_rk3_nfev": rk3["nfev"], "rb_vs_rk3_err": rk3["state_err"],
            "rb_vs_rk3_tin": float(rk3["t"][i_in]), "rb_vs_rk3_hmax": float(rk3["h"][:i_in].max()),
            "rb_vs_rk3_early": int(rk3["nfev_cum"][i_in]), "rb_vs_ls6_hmin": ls6["h_min"],
            "rb_vs_ls3_nfev": ls3["nfev"], "rb_vs_ls3_err": ls3["state_err"], "rb_vs_ls3_hmin": ls3["h_min"],
            "rb_vs_rk6_t": rk6["t_end"], "rb_vs_ls6_t": ls6["t_end"],
            "rb_vs_eu4_nfev": eu4["nfev"], "rb_vs_eu4_err": eu4["state_err"], "rb_vs_eu5_err": eu5["state_err"]}


# =========================================================================== chapter 11's results
#: The table names of the three controllers of chapter 11, by controller role.
OWN_CONTROLLER_NAMES = {"robust": "$u_{nom} + u_{rob}$ (safe SMC)", "smc": "SMC without $\\phi$",
                        "nominal": "$u_{nom}$"}


def own_constants_results(P, energy):
    """The LQR matrix ``P`` (``V = x^T P x``) and the constants of the ``W0`` construction of
    :class:`~ssmc.energy.EnergyFunction` for the double integrator of chapter 11.

    Returns ``own_P11``, ``own_P12``, ``own_line`` (``P22 / P12``: the LQR line is
    ``x1 + own_line x2 = 0``), ``own_lam``, ``own_lam_bound``, ``own_kappa`` and the table
    ``tab_own_constants`` of ``c1`` to ``c4`` (with where ``c3`` and ``c4`` are attained), the
    bound ``(c2 c3 - c1 c4)/eps`` on ``lambda``, ``lambda`` and ``kappa = -c1 c4``.
    """
    k = energy.constants()
    rows = [
        {"name": "$c_1$, $c_2$ (eigenvalues of $P$)", "value": f"{k.c1:.6g}, {k.c2:.6g}", "where": "-"},
        {"name": "$c_3 = \\max_{\\partial\\mathcal{X}} \\lVert x\\rVert^2$", "value": f"{k.c3:.6g}",
         "where": tables.fmt_x0(k.c3_argmax)},
        {"name": "$c_4 = \\min_{\\partial\\mathcal{D}} \\lVert x\\rVert^2$", "value": f"{k.c4:.6g}",
         "where": tables.fmt_x0([round(float(v), 6) + 0.0 for v in k.c4_argmin])},
        {"name": "bound $(c_2 c_3 - c_1 c_4)/\\epsilon$ on $\\lambda$", "value": f"{k.lam_bound:.6g}", "where": "-"},
        {"name": "$\\lambda$ (1.25 times the bound)", "value": f"{float(energy.lam):.6g}", "where": "-"},
        {"name": "$\\kappa = -c_1 c_4$", "value": f"{float(energy.kappa):.6g}", "where": "-"}]
    return {"own_P11": float(P[0, 0]), "own_P12": float(P[0, 1]), "own_line": float(P[1, 1] / P[0, 1]),
            "own_lam": float(energy.lam), "own_lam_bound": float(k.lam_bound), "own_kappa": float(energy.kappa),
            "tab_own_constants": Table(
                rows, [("name", "constant", None), ("value", "value", None), ("where", "attained at", None)],
                missing="-")}


def own_evidence_results(assumption1, singular, robust_item4=None):
    """The evidence of the checks of chapter 11: ``assumption1`` from
    :meth:`~ssmc.energy.EnergyFunction.assumption1` with the *nominal* run (item 4 read along the
    nominal solution, the paper's way), ``singular`` from
    :func:`ssmc.manifold_checks.g0_singularity` and ``robust_item4`` (optional) from
    :meth:`~ssmc.energy.EnergyFunction.item4_along` on the robust run, an extra reading.

    Returns the largest ``a = grad W0 . f`` on ``{b = 0}`` and a point where it is positive
    (item 4 fails there on the grid: ``own_a_max``, ``own_cex1``, ``own_cex2``); along the nominal
    run the largest ``W0'`` (``own_wdot``, positive where item 4 fails), the number of crossings
    of ``b = 0`` (``own_nom_crossings``) and whether item 4 holds (``own_item4_nom``, Markdown
    ``holds``/``fails``); with ``robust_item4`` the same along the robust run (``own_wdot_rob``,
    ``own_item4_rob``); ``min W0`` on ``dD`` (item 1), ``max W0`` on ``dX`` (item 3) and
    ``min |det g0|``.
    """
    item4 = assumption1["4"]
    out = {"own_a_max": float(item4["max_a_on_b_zero"]),
           "own_cex1": float(item4["counterexample"][0]), "own_cex2": float(item4["counterexample"][1]),
           "own_wdot": float(item4["max_W0dot_along_trajectory"]),
           "own_nom_crossings": int(item4.get("crossings_of_b_zero", 0)),
           "own_item4_nom": markdown("holds" if item4["holds"] else "fails"),
           "own_minW0_dD": float(assumption1["1"]["min_W0_on_dD"]),
           "own_maxW0_dX": float(assumption1["3"]["max_W0_on_dX"]),
           "own_g0det": float(singular["min_abs_det"])}
    if robust_item4 is not None:
        out["own_wdot_rob"] = float(robust_item4["max_W0dot_along_trajectory"])
        out["own_item4_rob"] = markdown("holds" if robust_item4["holds"] else "fails")
    return out


def own_runs_results(problem, runs, design, horizon, half=None):
    """The named results of the runs of chapter 11.

    ``runs``: ``{"robust": ..., "smc": ..., "nominal": ...}`` trajectories of the three
    controllers at the paper's step; ``half``: the same at half the step (optional);
    ``design``: the :func:`ssmc.design.auto_transient` result the robust run used.
    Returns the table ``tab_own_runs`` (whether the run enters ``D`` -- at both steps when
    ``half`` is given, so that a verdict that depends on the step is never shown alone --, first
    time in ``D``, smallest margin and when, final ``||x||``, largest ``|u|``), the design
    (``own_beta``, ``own_alpha``, ``own_tf``, ``own_reach_margin``), the robust and plain-SMC
    numbers the prose cites (``own_smc_depth``: how deep the plain-SMC run goes into ``D``, a
    positive distance), the nominal verdict as a phrase (with both steps when ``half`` is
    given), and where the nominal run first meets ``{b = 0}`` (:func:`first_sign_change_of_b`:
    with ``a > 0`` there ``u_nom`` is unbounded).
    """
    yn = lambda v: "yes" if v else "no"  # noqa: E731
    rows = []
    for kind, run in runs.items():
        s = run.summary
        enters = yn(s.entered_unsafe) if half is None else \
            f"{yn(s.entered_unsafe)} / {yn(half[kind].summary.entered_unsafe)}"
        rows.append({"kind": OWN_CONTROLLER_NAMES[kind], "enters": enters, "t_in": s.first_unsafe_time,
                     "margin": s.min_barrier_margin, "margin_t": s.min_barrier_margin_time,
                     "final": s.final_norm, "umax": s.max_abs_u})
    head = "enters $\\mathcal{D}$" + ("" if half is None else " at $dt$ / $dt/2$")
    table = Table(rows, [
        ("kind", "controller", None), ("enters", head, None), ("t_in", "first time in $\\mathcal{D}$ [s]", ".4f"),
        ("margin", "min margin", ".4f"), ("margin_t", "at $t$ [s]", ".3f"),
        ("final", "final $\\lVert x\\rVert$", ".2e"), ("umax", "max $\\lvert u\\rvert$", ".4g")], missing="-")
    rob, smc, nom = (runs[k].summary for k in ("robust", "smc", "nominal"))

    def phrase(s, step):
        between = " between two steps outside it" if s.entered_between_steps else ""
        return (f"enters $\\mathcal{{D}}${between} at {step} (at $t = {s.first_unsafe_time:.3f}$ s)" if s.entered_unsafe
                else f"stays out of $\\mathcal{{D}}$ at {step} (by {s.min_barrier_margin:.3f})")
    verdict = phrase(nom, "$dt = 10^{-4}$")
    if half is not None:
        verdict += " and " + phrase(half["nominal"].summary, "$dt/2$")
    b0 = first_sign_change_of_b(problem, runs["nominal"])
    out = {"tab_own_runs": table,
           "own_beta": float(design.beta[0]), "own_alpha": float(design.phi.a[0]), "own_tf": float(design.tf),
           "own_reach_margin": float(design.margin),
           "own_rob_margin": rob.min_barrier_margin, "own_rob_margin_t": rob.min_barrier_margin_time,
           "own_rob_final": rob.final_norm, "own_horizon": float(horizon),
           "own_smc_tin": smc.first_unsafe_time, "own_smc_margin": smc.min_barrier_margin,
           "own_smc_depth": -float(smc.min_barrier_margin), "own_smc_reach": smc.reach_time,
           "own_nom_verdict": markdown(verdict), "own_nom_final": nom.final_norm, "own_nom_umax": nom.max_abs_u,
           "own_nom_b0_t": b0["t"], "own_nom_b0_a": b0["a"],
           "own_rob_unom": float(abs(runs["robust"].u_nom).max()),
           "own_rob_inX": markdown("never enters" if rob.entered_F_time is None else "enters")}
    if half is not None:
        out["own_smc_tin2"] = half["smc"].summary.first_unsafe_time
        out["own_rob_margin2"] = half["robust"].summary.min_barrier_margin
        out["own_smc_depth2"] = -float(half["smc"].summary.min_barrier_margin)
        changes = bool(nom.entered_unsafe != half["nominal"].summary.entered_unsafe)
        out["own_nom_verdict_changes"] = changes
        if changes:
            step = "whether it enters $\\mathcal{D}$ is a property of the step, not of the loop"
        elif nom.entered_unsafe:
            step = ("it enters at both steps, but not the same way: a single Euler step of the unbounded law "
                    "can carry the state across $\\mathcal{D}$ with no step inside it, and the Euler solution, the "
                    "polygon through the steps, is judged on every segment" if
                    (nom.entered_between_steps or half["nominal"].summary.entered_between_steps) else
                    "it enters at both steps")
        else:
            step = "it stays out at both steps"
        out["own_nom_step"] = markdown(step)
    return out


def bound_warnings(study, width=100):
    """The Section II bound warnings that ``simulate`` issued in an :func:`uncertainty_study`,
    one per case and bound (the first run that raised it), wrapped to ``width``: the chapter
    exceeds the declared bounds on purpose and prints the warnings deliberately (a warning on
    stderr fails the strict build)."""
    import textwrap

    from ..tables import fmt_x0

    out = []
    for label, rows in study.items():
        seen = set()
        for r in rows:
            for w in r["warnings"]:
                bound = w.split(":", 1)[0]
                if "exceeded along the run" in w and bound not in seen:
                    seen.add(bound)
                    out.append(textwrap.fill(f"{label}, from x0 = {fmt_x0(r['x0'])}: {w}", width,
                                             subsequent_indent="    "))
    return out
