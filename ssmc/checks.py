"""Every check of a design, in one table: what holds, on what evidence, and where it fails.

:func:`check_design` (and :meth:`ssmc.problem.Problem.check`) runs, for one safe manifold:

* the CBF conditions (i)-(iii) of Romdlony and Jayawardhana;
* Assumption 1, items 1-4 (item 4 at the zeros of ``b = grad W0 . g`` on a sample; the paper
  states it along the nominal solution, which :func:`ssmc.simulation.simulate` checks per run);
* Assumption 2 (``S_sf`` connected, with the origin);
* ``g0`` non-singular outside ``F``;
* the critical points of ``W0`` in ``X`` outside ``[D]`` (a spurious local minimum fails: the
  robust law can stall there);
* the disturbance bounds of Section II on a sample of ``X`` and of one period of time;
* P.1-P.3 for every initial condition with a planned transient.

What a construction cannot survive (the origin in ``[X]``, ``D`` not inside ``X``, a barrier or
CLF that is not C^2, an ``f`` or ``g`` that is not Lipschitz, foreign symbols) is refused when the
objects are built; these checks are what remains to be *verified*.  Every row says how many
points it looked at.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tables import fmt_number, markdown_table
from .digits import rounded


@dataclass(frozen=True)
class CheckRow:
    """One check: its name, whether it holds (True, False or ``"inconclusive"``), the evidence,
    where it fails (points or a phrase; empty when it holds), and how it was obtained: ``how``
    begins with ``"sampled"`` (N points, and where), ``"optimised"`` (from how many starts, and
    whether the optimum is certified), ``"at a point"`` or ``"closed form"``.  Nothing here is
    proved over a whole set: a sampled or optimised "holds" is true at the points it looked at."""

    name: str
    holds: object
    evidence: str
    where: str = ""
    how: str = ""

    def as_dict(self):
        return {"name": self.name, "holds": self.holds, "evidence": self.evidence, "where": self.where,
                "how": self.how}


class CheckTable(list):
    """A list of :class:`CheckRow` with a Markdown and a plain-text form."""

    @property
    def failed(self):
        return [r for r in self if r.holds is not True]

    def markdown(self):
        rows = [{"name": r.name, "holds": {True: "yes", False: "**no**"}.get(r.holds, str(r.holds)),
                 "how": r.how or "-", "evidence": r.evidence, "where": r.where or "-"} for r in self]
        return markdown_table(rows, [("name", "check"), ("holds", "holds"), ("how", "how"), ("evidence", "evidence"),
                                     ("where", "where it fails")])

    def __str__(self):
        w = max(len(r.name) for r in self) if self else 0
        out = []
        for r in self:
            mark = {True: "holds", False: "FAILS"}.get(r.holds, str(r.holds).upper())
            out.append(f"{r.name:<{w}}  {mark:<12}  [{r.how}] {r.evidence}" + (f"  [where: {r.where}]" if r.where else ""))
        return "\n".join(out)

    def _repr_markdown_(self):
        return self.markdown()


def _pts(points, k=3):
    P = np.atleast_2d(np.asarray(points, dtype=float))
    if P.size == 0:
        return ""
    shown = ", ".join("(" + ", ".join(f"{v:.4g}" for v in p) + ")" for p in P[:k])
    return shown + (f" and {len(P) - k} more" if len(P) > k else "")


def _sampled(holds, points):
    """The verdict of a sampled check over ``points`` points: ``"inconclusive"`` when it looked
    at none (a check over zero points never "holds"), else ``holds`` as a bool."""
    return "inconclusive" if int(points) == 0 else bool(holds)


def _c4_row(energy):
    """c4 = min ||x||^2 on dD (the construction's kappa = -c1 c4 and the lambda bound rest on
    it): optimised, and KKT-certified or said not to be."""
    k = energy.constants()
    cert = k.c4_certificate
    # the minimiser to 4 decimals (a coordinate that is 0 up to rounding prints 0.0, never -6e-09)
    where = "(" + ", ".join(f"{v:g}" for v in rounded(k.c4_argmin, 4)) + ")"
    if cert["holds"]:
        return CheckRow("c4 = min ||x||^2 on dD: a certified minimum", True,
                        f"c4 = {fmt_number(k.c4, 6)} at {where}, optimised (SLSQP from the 5 nearest of "
                        f"{cert['samples']} samples of dD); a KKT point (residuals within tolerance), not below "
                        "any sample", how="optimised (5 starts), KKT-certified")
    return CheckRow("c4 = min ||x||^2 on dD: a certified minimum", "inconclusive",
                    f"not certified: {'; '.join(cert['failed'])}. c4 = {fmt_number(k.c4, 6)} at {where} is the best point "
                    f"found (SLSQP from samples), against {cert['samples']} samples of dD: a sampled bound, and "
                    "kappa = -c1 c4 and the lambda bound rest on it", where,
                    how=f"optimised (5 starts), not certified: a bound sampled at {cert['samples']} points of dD")


def check_design(manifold, transients=None, *, budget=None, horizon=None):
    """Every check of a design, as one table: what holds, on what evidence, and where it fails.

    Parameters
    ----------
    manifold : SafeManifold
        The design: its system, energy function and set ``F``.
    transients : dict, optional
        ``x0 -> TrigTransient``: adds P.1-P.3 of each planned transient from its start.
    budget : int, optional
        The points of each sampled check (default: :mod:`ssmc.sampling`'s budget, 2e6).
    horizon : float, optional
        The runs' length in seconds, when known: the time-dependent bounds of Section II are
        then sampled over ``[0, horizon]`` (else over one period, ``[0, 2 pi]``).

    Returns
    -------
    CheckTable
        One :class:`CheckRow` per check: the CBF conditions, ``c4``'s certificate, Assumption 1
        (items 1-4), Assumption 2, ``g0`` non-singular, the critical points of ``W0``, the
        bounds of Section II and P.1-P.3.  Every row says how it was obtained (``how``: sampled,
        with its points, optimised, at a point or closed form) and names the set and the number
        of points it looked at; a check that looked at no point is "inconclusive", never "holds".
    """
    from . import manifold_checks, sampling

    energy, system = manifold.energy, manifold.system
    rows = CheckTable()
    cbf = energy.cbf.check_conditions(system, budget=budget)
    c = cbf["i_B_positive_on_D"]
    # a sampled check that looked at no point of its set says nothing: "inconclusive"
    rows.append(CheckRow("CBF (i): B > 0 on D", _sampled(c["holds"], c["points"]),
                         f"min B on D = {fmt_number(c['min_B_on_D'], 4) if c['min_B_on_D'] is not None else '-'} "
                         f"over {c['points']} points of D ({sampling.describe(c['sample'])} of X)"
                         + ("" if c["points"] else "; no sample point fell in D, so nothing was checked: "
                            "D is thinner than the sample's spacing (raise the budget)"),
                         how=f"sampled ({c['points']} points of D)"))
    c = cbf["ii_LgB_zero_implies_LfB_nonpositive"]
    rows.append(CheckRow("CBF (ii): grad B . g = 0 => grad B . f <= 0", _sampled(c["holds"], c["zero_points"]),
                         f"max grad B . f / ||grad B|| = {fmt_number(c['max_LfB_over_norm_gradB'], 4) if c['max_LfB_over_norm_gradB'] is not None else '-'} "
                         f"at {c['zero_points']} zeros of grad B . g ({sampling.describe(c['sample'])} of X, refined)"
                         + ("" if c["zero_points"] else "; no zero of grad B . g was found off D: the condition "
                            "is vacuous if there is none, which a sample cannot show"),
                         how=f"sampled ({c['zero_points']} zeros of grad B . g, refined)"))
    c = cbf["iii_sublevel_nonempty"]
    rows.append(CheckRow("CBF (iii): {B <= 0} is not empty", bool(c["holds"]), f"B(0) = {fmt_number(c['B_at_origin'], 4)}",
                         how="at a point (the origin)"))
    rows.append(_c4_row(energy))
    a1 = energy.assumption1(budget=budget)
    i = a1["1"]
    rows.append(CheckRow("Assumption 1, item 1: W0 > 0 on D0 (D inside D0)", bool(i["holds"]),
                         f"min W0 on dD = {fmt_number(i['min_W0_on_dD'], 4)} "
                         + ("(the closed form c1 c4 + kappa" if i["min_W0_on_dD_source"] == "closed form" else
                            f"(over {i['boundary_samples']} samples")
                         + f" of dD), inside D {fmt_number(i['min_W0_inside_D'], 4)} (over {i['inside_points']} points)",
                         "" if i["holds"] else "on dD, where W0 <= 0",
                         how=("closed form on dD, sampled inside D" if i["min_W0_on_dD_source"] == "closed form" else
                              f"sampled ({i['boundary_samples']} points of dD, {i['inside_points']} of D)")))
    i = a1["2"]
    rows.append(CheckRow("Assumption 1, item 2: U = {W0 <= 0} not empty", bool(i["holds"]),
                         f"W0(0) = {fmt_number(i['W0_at_origin'], 4)}", how="at a point (the origin)"))
    i = a1["3"]
    rows.append(CheckRow("Assumption 1, item 3: W0 < 0 on dX", bool(i["holds"]),
                         f"max W0 on dX = {fmt_number(i['max_W0_on_dX'], 4)} (over {i['points']} points of the faces "
                         "of X)", "" if i["holds"] else _pts(i["argmax"]), how=f"sampled ({i['points']} points of dX)"))
    i = a1["4"]
    rows.append(CheckRow("Assumption 1, item 4 (sampled): a < 0 where b = 0, off D0",
                         _sampled(i["holds_everywhere"], i["zero_points"]),
                         f"max a = grad W0 . f at {i['zero_points']} zeros of b = grad W0 . g "
                         f"({sampling.describe(i['sample'])}) = {fmt_number(i['max_a_on_b_zero'], 4) if i['max_a_on_b_zero'] is not None else '-'}; "
                         "the paper reads it along the nominal run",
                         _pts(i["counterexample"]) if "counterexample" in i else "",
                         how=f"sampled ({i['zero_points']} zeros of b)"))
    con = manifold_checks.components(manifold, budget=budget)
    holds = {"holds": True, "fails": False}.get(con["verdict"], "inconclusive")
    ev = con["evidence"]
    where = ""
    if holds is not True and con["components"] > 1:
        where = "pieces near " + _pts(con["where"])
    rows.append(CheckRow("Assumption 2: S_sf connected, with the origin", holds, ev, where,
                         how="sampled (the zero set traced, or grid cells)"))
    g0 = manifold_checks.g0_singularity(manifold, budget=budget)
    pts = np.concatenate([np.atleast_2d(g0["singular_points"]).reshape(-1, len(manifold.states)),
                          np.atleast_2d(g0["refined_zeros"]).reshape(-1, len(manifold.states))])
    rows.append(CheckRow("g0 non-singular outside F", bool(g0["holds"]),
                         f"{g0['count']} sign-change cell(s), {len(g0['refined_zeros'])} zero(s) of |det g0| refined; "
                         f"min |det g0| = {fmt_number(g0['min_abs_det'], 4)} ({sampling.describe(g0['sample'])})",
                         _pts(pts), how=f"sampled ({sampling.describe(g0['sample'])}), zeros refined"))
    cp = energy.critical_points(budget=budget)
    kinds = ", ".join(f"{p['kind']} at {_pts(p['x'])}" for p in cp["points"]) or "none"
    rows.append(CheckRow("no spurious local minimum of W0 in X \\ [D]", bool(cp["holds"]),
                         f"critical points other than 0: {kinds} ({cp['samples']} seeds sampled)",
                         _pts([p["x"] for p in cp["points"] if p["kind"] in ("minimum", "degenerate")]),
                         how=f"optimised (multistart, {cp['samples']} seeds)"))
    b = manifold.region.bounds_float()
    from scipy.stats import qmc

    X = qmc.scale(qmc.Sobol(len(b), scramble=True, seed=3).random(64), b[:, 0], b[:, 1])
    # the time window: the horizon of the runs when it is known (at least one period 2 pi), with
    # 64 samples per 2 pi
    t_end = 2 * np.pi if horizon is None else max(2 * np.pi, float(horizon))
    nt = int(np.ceil(64 * t_end / (2 * np.pi)))
    T = np.linspace(0.0, t_end, nt)
    window = "[0, 2 pi]" if horizon is None or t_end == 2 * np.pi else f"[0, {fmt_number(t_end, 4)}] s (the horizon)"
    cb = system.check_bounds(X, T)
    outside = ("; inside X only: a run checks both bounds at every step, wherever the state goes "
               "(simulate's hypotheses)")
    rows.append(CheckRow("Section II: ||delta|| <= rho", bool(cb["delta_le_rho"]["holds"]),
                         f"max ||delta|| - rho = {fmt_number(cb['delta_le_rho']['worst_excess'], 4)} on 64 x {nt} "
                         f"samples of X x {window}" + outside, how=f"sampled (64 x {nt} points of X x {window})"))
    rows.append(CheckRow("Section II: ||Delta_g|| <= eps < 1, lambda_min >= mu",
                         bool(cb["Delta_g_le_eps"]["holds"] and cb["lambda_min_ge_mu"]["holds"]),
                         f"max ||Delta_g|| = {fmt_number(cb['Delta_g_le_eps']['worst_norm'], 4)} (eps = "
                         f"{fmt_number(system.eps, 4)}), min lambda_min = "
                         f"{fmt_number(cb['lambda_min_ge_mu']['worst_lambda_min'], 4)} (mu = {fmt_number(system.mu, 4)}) "
                         f"on 64 x {nt} samples of X x {window}" + outside,
                         how=f"sampled (64 x {nt} points of X x {window})"))
    for x0, phi in (transients or {}).items():
        chk = phi.check(manifold, x0, warn=False)
        x0s = _pts(x0)
        for p, text in (("P1", "image of phi inside Sigma"), ("P2", "phi(0) = sigma(x0)"), ("P3", "phi = 0 from t_f")):
            ev = {"P1": f"sigma outside F spans {rounded(chk['sigma_range_outside_F'][0], 4)} .. "
                        f"{rounded(chk['sigma_range_outside_F'][1], 4)} (40000 samples)",
                  "P2": f"mismatch {fmt_number(chk['mismatch'], 4)}",
                  "P3": f"t_f = {fmt_number(chk['tf'], 6)}"}[p]
            how = {"P1": "sampled (40000 points)", "P2": "at a point (x0)", "P3": "closed form"}[p]
            rows.append(CheckRow(f"P.{p[1]} from x0 = {x0s}: {text}", bool(chk[p]), ev, how=how))
    return rows
