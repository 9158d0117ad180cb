"""The studies of the robustness and numerics chapter (chapter 10).

* :func:`rebuild` -- the same ``V``, CBF, ``lambda``, ``kappa``, ``F`` and scenario on a modified
  system (another disturbance, another declared bound).
* :func:`sliding_metrics` -- chattering and tracking numbers of one run.
* :func:`uncertainty_study`, :func:`euler_step_study`, :func:`boundary_layer_study`,
  :func:`variable_step_study` -- the studies of the chapter, one row (a dict) per run.

The vector field and the reference solutions they use are the library's
(:mod:`ssmc.continuous`); nothing here plots (:mod:`ssmc.book.plots.robustness_figures`).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import sympy as sp

from .. import metrics
from ..simulate import simulate
from ..continuous import nominal_fields, sliding_reference, state_error, variable_step_run
from ..control import NominalController, RobustController
from ..energy import EnergyFunction
from ..manifold import SafeManifold
from ..systems import t as t_symbol
from . import captured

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
    return RobustController(ex.default_transient(x0), q=ex.q, gamma=ex.gamma, boundary_layer=boundary_layer)


def sliding_metrics(manifold, tr, band_factor=4.0):
    """Chattering and tracking numbers of one robust (or plain SMC) run ``tr``.

    ``band`` is the reach of one Euler step, ``band_factor * dt * ||g0(x)|| * k`` (the band of
    :class:`~ssmc.simulate.Summary`).  ``reach`` is the *first* recorded time at which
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
                    record_every=rec, disturbance=disturbance)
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
                ntr, _ = captured(simulate, ex.manifold, NominalController(gamma=ex.gamma), x0, horizon, dt, record_every=rec)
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
        tr, _ = captured(simulate, ex.manifold, ctrl, x0, horizon, dt)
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
