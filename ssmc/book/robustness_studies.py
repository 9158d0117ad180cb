"""The studies of the robustness and numerics chapter (chapter 10) and the numbers of the
own-system chapter (chapter 11).

The chapters run the studies in visible cells; this module holds what they compute with:

* :class:`Case`, :func:`sine_disturbance` -- Example 2 with another uncertainty;
* :func:`sliding_metrics`, :func:`worst_case` -- the chattering and tracking numbers of a run,
  the worst case over runs;
* :func:`tv_profile` -- the switching activity of a run, per time bin;
* ``*_table``, ``*_phrases``, :func:`bound_warnings` -- table layout and the verdicts as words.

Nothing here plots (:mod:`ssmc.book.plots.robustness_figures`).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy as sp

from .. import metrics, tables
from ..energy import EnergyFunction
from ..manifold import SafeManifold
from ..systems import t as t_symbol
from . import Table, markdown


def sliding_metrics(manifold, tr, band_factor=4.0):
    """The chattering and tracking numbers of one robust run ``tr``, from the first sample where
    ``||sigma - phi||`` is inside the band one Euler step can cross (:func:`ssmc.metrics.euler_band`)
    on: the largest and the RMS ``||sigma - phi||`` (``err_max``, ``err_rms``), the share of the
    time outside the band (``frac_out``: the sliding mode is lost), the largest jump of ``u`` and
    its total variation per second, over the run and outside ``X`` (``du_max``, ``u_tv``,
    ``u_tv_outside_X``: meaningful with every step recorded), with the run's summary numbers."""
    s = tr.summary
    err, band = metrics.tracking_error(tr), metrics.euler_band(manifold, tr, band_factor)
    inside = np.flatnonzero(err <= band)
    k = int(inside[0]) if len(inside) else 0
    du = np.linalg.norm(np.diff(tr.u[k:], axis=0), axis=1)
    span = float(tr.t[-1] - tr.t[k])
    outX = ~manifold.region.contains(tr.x[k:])
    pair = outX[1:] & outX[:-1]
    t_out = float(np.sum(np.diff(tr.t[k:])[pair]))
    return {"x0": tuple(s.x0), "dt": s.dt, "safe": s.safe, "min_margin": s.min_barrier_margin,
            "final_norm": s.final_norm, "max_abs_u": s.max_abs_u,
            "err_max": float(err[k:].max()), "err_rms": float(np.sqrt(np.mean(err[k:] ** 2))),
            "frac_out": float(np.mean(err[k:] > band[k:])), "du_max": float(du.max()) if len(du) else 0.0,
            "u_tv": float(du.sum() / span) if span > 0 else 0.0,
            "u_tv_outside_X": float(du[pair].sum() / t_out) if t_out > 0 else None}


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
        """``ex`` with this uncertainty (``ex`` itself if the case changes nothing), keeping ``V``,
        the CBF, ``lambda``, ``kappa``, ``F`` and ``sigma_from``: the loops differ only in the
        uncertainty and the gain."""
        bounds = {k: v for k, v in (("rho", self.rho), ("eps", self.eps), ("mu", self.mu)) if v is not None}
        if self.delta is None and self.Delta_g is None and not bounds:
            return ex
        system = ex.system.with_disturbance(delta=self.delta, Delta_g=self.Delta_g, **bounds)
        energy = EnergyFunction(system, ex.energy.V, ex.energy.cbf, lam=ex.energy.lam, kappa=ex.energy.kappa)
        F = ex.manifold.eta if ex.manifold.F_kind == "eta" else ex.manifold.F_kind
        manifold = SafeManifold(energy, F=F, sigma_from=ex.manifold.sigma_from)
        return dataclasses.replace(ex, name=f"{ex.name}: {self.label}", system=system, energy=energy,
                                   manifold=manifold)


def sine_disturbance(amplitude, frequency=10):
    """``delta(t) = -amplitude sin(frequency t)`` (Example 2's disturbance has amplitude 5)."""
    return [-sp.nsimplify(amplitude) * sp.sin(frequency * t_symbol)]


def worst_case(rows):
    """The worst case over several runs (rows of :func:`sliding_metrics`): whether all are safe,
    the smallest margin, the largest of the other numbers."""
    tv_out = [r["u_tv_outside_X"] for r in rows if r["u_tv_outside_X"] is not None]
    return ({"runs": len(rows), "safe": all(r["safe"] for r in rows), "min_margin": min(r["min_margin"] for r in rows)}
            | {k: max(r[k] for r in rows) for k in ("err_max", "err_rms", "frac_out", "final_norm", "max_abs_u", "u_tv")}
            | {"u_tv_outside_X": max(tv_out, default=None)})


def tv_profile(tr, bin_width=0.5):
    """Total variation of ``u`` per second in consecutive bins of ``bin_width`` s: ``(mids, tv)``."""
    du = np.linalg.norm(np.diff(tr.u, axis=0), axis=1)
    edges = np.arange(0.0, tr.t[-1] + 0.5 * bin_width, bin_width)
    idx = np.clip(np.digitize(tr.t[1:], edges) - 1, 0, len(edges) - 2)
    tv = np.bincount(idx, du, minlength=len(edges) - 1)[: len(edges) - 1] / bin_width
    return 0.5 * (edges[:-1] + edges[1:]), tv


# =========================================================================== chapter 10's results
#: The columns of the uncertainty tables of chapter 10 (``tab_rb_dist``, ``tab_rb_dg``).
UNCERTAINTY_COLUMNS = [("case", "case", None), ("safe", "all safe", None), ("min_margin", "min margin", ".4f"),
                       ("err_max", "max $\\lVert\\sigma-\\phi\\rVert$ after reach", ".3g"),
                       ("frac_pct", "time outside the band [%]", ".1f"),
                       ("final_norm", "largest final $\\lVert x\\rVert$", ".2e"),
                       ("max_abs_u", "max $\\lvert u\\rvert$", ".4g")]


def uncertainty_table(study):
    """The table of :data:`UNCERTAINTY_COLUMNS` of a study ``{case label: [row per x0]}``: the
    worst case of each case (:func:`worst_case`), the time out of the band in per cent."""
    worst = {label: worst_case(rows) for label, rows in study.items()}
    return Table([{"case": label, "frac_pct": 100 * w["frac_out"]} | w for label, w in worst.items()],
                 UNCERTAINTY_COLUMNS, missing="-")


def nominal_verdicts(flags):
    """``"safe, enters $\\mathcal{D}$, ..."``: the nominal verdicts (True = safe) as table text."""
    return ", ".join("safe" if f else "enters $\\mathcal{D}$" for f in flags)


def step_table(by_dt, x0s):
    """The table of the Euler-step study (one row per step): the robust worst case and the
    nominal verdict from each ``x0`` in ``x0s``, per step."""
    rows = [r | {"nominal_text": nominal_verdicts(r["nominal"])} for r in by_dt]
    return Table(rows, [
        ("dt", "$dt$ [s]", "g"), ("safe", "robust: all safe", None), ("min_margin", "min margin", ".4f"),
        ("err_max", "max $\\lVert\\sigma-\\phi\\rVert$ after reach", ".3g"),
        ("err_rms", "RMS $\\lVert\\sigma-\\phi\\rVert$", ".3g"),
        ("state_err", "max state error", ".2e"),
        ("nominal_text", "nominal from " + ", ".join(tables.fmt_x0(x) for x in x0s), None)], missing="-")


def step_phrases(by_dt, x0s):
    """The verdicts of the Euler-step study (one row per step) as the prose words them:
    ``rb_steps_allsafe`` (the robust runs), ``rb_nom0`` (the nominal run from the first ``x0``)
    and ``rb_nom_flip``, the initial states whose nominal verdict depends on the step."""
    flips = [tables.fmt_x0(x) for j, x in enumerate(x0s) if len({r["nominal"][j] for r in by_dt}) > 1]
    return {"rb_steps_allsafe": markdown("all safe" if all(r["safe"] for r in by_dt) else "not all safe"),
            "rb_nom0": markdown("safe at every step" if all(r["nominal"][0] for r in by_dt)
                                else "not safe at every step"),
            "rb_nom_flip": markdown(" and ".join(f"${f}$" for f in flips) if flips else "none")}


def boundary_layer_table(study):
    """The table of the boundary-layer study: the worst case (:func:`worst_case`) per layer."""
    return Table([{"bl": b} | worst_case(rows) for b, rows in study.items()], [
        ("bl", "$b_l$", "g"), ("safe", "all safe", None), ("min_margin", "min margin", ".4f"),
        ("err_rms", "RMS $\\lVert\\sigma-\\phi\\rVert$", ".3g"), ("err_max", "max $\\lVert\\sigma-\\phi\\rVert$", ".3g"),
        ("final_norm", "largest final $\\lVert x\\rVert$", ".2e"), ("u_tv", "TV of $u$ [1/s]", ".3g"),
        ("u_tv_outside_X", "TV of $u$ outside $\\mathcal{X}$ [1/s]", ".3g")], missing="-")


def variable_step_table(study):
    """The table of the variable-step study (``runs`` of :func:`ssmc.variable_step_run`, then the
    ``euler`` rows): evaluations, the time reached (``(budget)``: the budget ran out), the
    smallest step, the state error and the verdict of each."""
    rows = [{"solver": f"{r['method']}, rtol {r['rtol']:g}", "nfev": r["nfev"], "h_min": r["h_min"],
             "reached": f"{r['t_end']:.4g}" + ("" if r["status"] == "finished" else f" ({r['status']})"),
             "state_err": r.get("state_err"), "safe": r["safe"]} for r in study["runs"]]
    rows += [{"solver": f"Euler, dt {e['dt']:g}", "reached": f"{e['t_end']:.4g}", "nfev": e["nfev"], "h_min": e["dt"],
              "state_err": e["state_err"], "safe": e["safe"]} for e in study["euler"]]
    return Table(rows, [
        ("solver", "solver", None), ("reached", "reached $t$ [s]", None), ("nfev", "evaluations", ","),
        ("h_min", "smallest step [s]", ".2e"), ("state_err", "max state error", ".2e"),
        ("safe", "out of $\\mathcal{D}$", None)], missing="-")


# =========================================================================== chapter 11's tables
def own_constants_table(energy):
    """Chapter 11's table of the ``W0`` construction: ``c1`` to ``c4`` (with where ``c3`` and
    ``c4`` are attained), the bound ``(c2 c3 - c1 c4)/eps`` on ``lambda``, ``lambda``, ``kappa``."""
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
    return Table(rows, [("name", "constant", None), ("value", "value", None), ("where", "attained at", None)],
                 missing="-")


#: The table names of the three controllers of chapter 11, by controller role.
OWN_CONTROLLER_NAMES = {"robust": "$u_{nom} + u_{rob}$ (safe SMC)", "smc": "SMC without $\\phi$",
                        "nominal": "$u_{nom}$"}


def own_runs_table(runs, half):
    """Chapter 11's table of the runs ``{role: trajectory}`` at the paper's step, with whether
    each enters ``D`` at both steps (``half``: the same runs at half the step), so that a verdict
    that depends on the step is never shown alone."""
    yn = lambda v: "yes" if v else "no"  # noqa: E731
    rows = [{"kind": OWN_CONTROLLER_NAMES[kind], "t_in": s.first_unsafe_time, "margin": s.min_barrier_margin,
             "enters": f"{yn(s.entered_unsafe)} / {yn(half[kind].summary.entered_unsafe)}",
             "margin_t": s.min_barrier_margin_time, "final": s.final_norm, "umax": s.max_abs_u}
            for kind, s in ((kind, run.summary) for kind, run in runs.items())]
    return Table(rows, [
        ("kind", "controller", None), ("enters", "enters $\\mathcal{D}$ at $dt$ / $dt/2$", None),
        ("t_in", "first time in $\\mathcal{D}$ [s]", ".4f"), ("margin", "min margin", ".4f"),
        ("margin_t", "at $t$ [s]", ".3f"), ("final", "final $\\lVert x\\rVert$", ".2e"),
        ("umax", "max $\\lvert u\\rvert$", ".4g")], missing="-")


def nominal_phrases(nom, nom_half):
    """The nominal verdict of chapter 11 at both steps (``own_nom_verdict``) and how it depends
    on the step (``own_nom_step``), from the two runs' summaries, as Markdown."""
    def phrase(s, step):
        between = " between two steps outside it" if s.entered_between_steps else ""
        return (f"enters $\\mathcal{{D}}${between} at {step} (at $t = {s.first_unsafe_time:.3f}$ s)" if s.entered_unsafe
                else f"stays out of $\\mathcal{{D}}$ at {step} (by {s.min_barrier_margin:.3f})")
    verdict = phrase(nom, "$dt = 10^{-4}$") + " and " + phrase(nom_half, "$dt/2$")
    if nom.entered_unsafe != nom_half.entered_unsafe:
        step = "whether it enters $\\mathcal{D}$ is a property of the step, not of the loop"
    elif not nom.entered_unsafe:
        step = "it stays out at both steps"
    elif nom.entered_between_steps or nom_half.entered_between_steps:
        step = ("it enters at both steps, but not the same way: a single Euler step of the unbounded law "
                "can carry the state across $\\mathcal{D}$ with no step inside it, and the Euler solution, the "
                "polygon through the steps, is judged on every segment")
    else:
        step = "it enters at both steps"
    return {"own_nom_verdict": markdown(verdict), "own_nom_step": markdown(step)}


def bound_warnings(study, width=100):
    """The bound warnings ``simulate`` issued in a study ``{case label: [row per x0]}``, one per
    case and bound, wrapped to ``width``: the chapter exceeds the declared bounds on purpose and
    prints them (a warning on stderr fails the strict build)."""
    import textwrap

    out = []
    for label, rows in study.items():
        seen = set()
        for r in rows:
            for w in r["warnings"]:
                bound = w.split(":", 1)[0]
                if "exceeded along the run" in w and bound not in seen:
                    seen.add(bound)
                    out.append(textwrap.fill(f"{label}, from x0 = {tables.fmt_x0(r['x0'])}: {w}", width,
                                             subsequent_indent="    "))
    return out
