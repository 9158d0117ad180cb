"""Every check of a design and hypothesis of a run, declared once: its wordings, how it is obtained, what evaluates it.

:data:`CHECKS` is one list of :class:`Check` entries.  Each names a hypothesis or condition of
the paper, holds its wording in the design table (``label``) and in a run's hypotheses
(``statement``), says how it is obtained (``obtained``: sampled, optimised, at a point, closed
form or along the run; nothing is proved over a set) and evaluates it (``evaluate``, on a
:class:`Subject`: a design, and a start or a run).  The two views are derived from it:

* :func:`ssmc.checks.check_design` -- the design table (``python -m ssmc check``): every entry
  with a ``row``, in list order, the ``"start"`` entries once per planned transient;
* :func:`ssmc.hypotheses.design_hypotheses` and :func:`ssmc.hypotheses.failed_hypotheses` -- a
  run's hypotheses: every entry with a ``record``.

An entry's ``row`` and ``record`` turn the same evaluation into the table's row and the run's
record, so a hypothesis checked in both views is evaluated by one function.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from . import loop_codes, manifold_checks, sampling
from .digits import rounded
from .tables import fmt_number, fmt_point

#: How a check is obtained: the words its ``how`` begins with.
OBTAINED = ("sampled", "optimised", "at a point", "closed form", "along the run")

#: Where an entry applies: ``"design"`` (the manifold alone), ``"start"`` (a planned transient
#: from a start, P.1-P.3) and ``"run"`` (a recorded run).
SCOPES = ("design", "start", "run")


@dataclass(frozen=True)
class Check:
    """One hypothesis or condition, with its wordings, how it is obtained and what evaluates it.

    ``replaces`` names a design hypothesis this one supersedes when a run has it (item 4 along
    the nominal run replaces its grid reading).

    Attributes
    ----------
    name : str
        The hypothesis's name in a run's records.
    label : str or None
        Its wording as a row of the design table (``None``: not in the table; a ``"start"`` label
        holds ``{x0}``).
    statement : str or None
        Its wording in a run's records (``None``: not among a run's hypotheses).
    obtained : tuple of str
        The kinds of :data:`OBTAINED` its ``how`` can begin with.
    scope : str
        One of :data:`SCOPES`.
    evaluate : callable
        ``evaluate(subject)`` returns the raw result (``None``: it does not apply to this subject).
    row : callable or None
        ``row(raw, subject)``: the table row's ``holds``, ``evidence``, ``where`` and ``how``.
    record : callable or None
        ``record(raw, subject)``: the run record's ``holds``, ``evidence`` and ``how``.
    replaces : str or None
        As above.
    """

    name: str
    label: Optional[str]
    statement: Optional[str]
    obtained: tuple
    scope: str
    evaluate: Callable
    row: Optional[Callable] = None
    record: Optional[Callable] = None
    replaces: Optional[str] = None

    def table_name(self, subject):
        """The row's name in the design table (``{x0}`` replaced by the subject's start).

        Parameters
        ----------
        subject : Subject
            What the check is evaluated on.

        Returns
        -------
        str
        """
        return self.label.replace("{x0}", _pts(subject.x0)) if self.scope == "start" else self.label


class Subject:
    """What the checks are evaluated on: a design (``manifold``, the sampled checks' ``budget``,
    the runs' ``horizon``), and for a start or a run ``x0``, its planned transient ``phi``, the
    ``controller`` and its loop ``mode`` (:mod:`ssmc.codegen`), and the ``trajectory``.  A
    computation several checks share (Assumption 1's items, the CBF conditions) is done once.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    budget : int, optional
        The point budget of the sampled checks.
    horizon : float, optional
        The runs' length in seconds.
    x0 : array_like, optional
        The start.
    phi : TrigTransient, optional
        Its planned transient.
    controller : NominalController, RobustController, UnitSMC or SafetyFilter, optional
        The run's law.
    mode : int, optional
        Its loop mode (:mod:`ssmc.codegen`).
    trajectory : Trajectory, optional
        The run, for the checks read along it.
    """

    def __init__(self, manifold, *, budget=None, horizon=None, x0=None, phi=None, controller=None, mode=None,
                 trajectory=None):
        self.manifold, self.budget, self.horizon = manifold, budget, horizon
        self.x0, self.phi, self.controller, self.mode, self.trajectory = x0, phi, controller, mode, trajectory
        self._done = {}

    def once(self, key, compute):
        """``compute()``, called on the first request of ``key`` only.

        Parameters
        ----------
        key : hashable
            The shared computation's name.
        compute : callable
            Computes it, with no arguments.

        Returns
        -------
        object
            What ``compute()`` returned on the first request.
        """
        if key not in self._done:
            self._done[key] = compute()
        return self._done[key]


def _pts(points, k=3):
    P = np.atleast_2d(np.asarray(points, dtype=float))
    if P.size == 0:
        return ""
    shown = ", ".join(fmt_point(p) for p in P[:k])
    return shown + (f" and {len(P) - k} more" if len(P) > k else "")


def _g(v):
    return "-" if v is None else fmt_number(v, 4)


def _sampled(holds, points):
    """The verdict of a sampled check over ``points`` points: ``"inconclusive"`` when it looked
    at none (a check over zero points never "holds"), else ``holds`` as a bool."""
    return "inconclusive" if int(points) == 0 else bool(holds)


def _row(holds, evidence, where="", how=""):
    return {"holds": holds, "evidence": evidence, "where": where, "how": how}


def _record(holds, evidence, how=""):
    return {"holds": holds, "evidence": evidence, "how": how}


# --- the CBF conditions (i)-(iii) and c4 ------------------------------------------------------

def _cbf(key):
    def evaluate(s):
        return s.once("cbf", lambda: s.manifold.energy.cbf.check_conditions(s.manifold.system,
                                                                             budget=s.budget))[key]
    return evaluate


def _cbf_i_row(c, s):
    # a sampled check that looked at no point of its set says nothing: "inconclusive"
    return _row(_sampled(c["holds"], c["points"]),
                f"min B on D = {fmt_number(c['min_B_on_D'], 4) if c['min_B_on_D'] is not None else '-'} "
                f"over {c['points']} points of D ({sampling.describe(c['sample'])} of X)"
                + ("" if c["points"] else "; no sample point fell in D, so nothing was checked: "
                   "D is thinner than the sample's spacing (raise the budget)"),
                "" if c["holds"] or c.get("where") is None else "B <= 0 at " + _pts(c["where"]),
                how=f"sampled ({c['points']} points of D)")


def _cbf_ii_row(c, s):
    worst = c['max_LfB_over_norm_gradB']
    return _row(_sampled(c["holds"], c["zero_points"]),
                f"max grad B . f / ||grad B|| = {fmt_number(worst, 4) if worst is not None else '-'} "
                f"at {c['zero_points']} zeros of grad B . g ({sampling.describe(c['sample'])} of X, refined)"
                + ("" if c["zero_points"] else "; no zero of grad B . g was found off D: the condition "
                   "is vacuous if there is none, which a sample cannot show"),
                "" if c["holds"] or c.get("where") is None else "grad B . f > 0 at " + _pts(c["where"]),
                how=f"sampled ({c['zero_points']} zeros of grad B . g, refined)")


def _cbf_iii_row(c, s):
    return _row(bool(c["holds"]), f"B(0) = {fmt_number(c['B_at_origin'], 4)}", how="at a point (the origin)")


def _c4_row(k, s):
    """c4 = min ||x||^2 on dD (the construction's kappa = -c1 c4 and the lambda bound rest on
    it): optimised, and KKT-certified or said not to be."""
    cert = k.c4_certificate
    # the minimiser to 4 decimals (a coordinate that is 0 up to rounding prints 0.0, never -6e-09)
    where = "(" + ", ".join(f"{v:g}" for v in rounded(k.c4_argmin, 4)) + ")"
    if cert["holds"]:
        return _row(True, f"c4 = {fmt_number(k.c4, 6)} at {where}, optimised (SLSQP from the 5 nearest of "
                          f"{cert['samples']} samples of dD); a KKT point (residuals within tolerance), not below "
                          "any sample", how="optimised (5 starts), KKT-certified")
    return _row("inconclusive",
                f"not certified: {'; '.join(cert['failed'])}. c4 = {fmt_number(k.c4, 6)} at {where} is the best point "
                f"found (SLSQP from samples), against {cert['samples']} samples of dD: a sampled bound, and "
                "kappa = -c1 c4 and the lambda bound rest on it", where,
                how=f"optimised (5 starts), not certified: a bound sampled at {cert['samples']} points of dD")


# --- Assumption 1 -----------------------------------------------------------------------------

def _a1(item):
    def evaluate(s):
        return s.once("assumption1", lambda: s.manifold.energy.assumption1(budget=s.budget))[item]
    return evaluate


def _a1_item1_row(i, s):
    closed = i["min_W0_on_dD_source"] == "closed form"
    return _row(bool(i["holds"]),
                f"min W0 on dD = {fmt_number(i['min_W0_on_dD'], 4)} "
                + ("(the closed form c1 c4 + kappa" if closed else f"(over {i['boundary_samples']} samples")
                + f" of dD), inside D {fmt_number(i['min_W0_inside_D'], 4)} (over {i['inside_points']} points)",
                "" if i["holds"] else "on dD, where W0 <= 0",
                how=("closed form on dD, sampled inside D" if closed else
                     f"sampled ({i['boundary_samples']} points of dD, {i['inside_points']} of D)"))


def _a1_item1_record(i, s):
    return _record(bool(i["holds"]), f"min W0 on dD = {_g(i['min_W0_on_dD'])}",
                   "closed form on dD" if i.get("min_W0_on_dD_source") == "closed form" else
                   f"sampled ({i.get('boundary_samples', '?')} points of dD)")


def _a1_item2_row(i, s):
    return _row(bool(i["holds"]), f"W0(0) = {fmt_number(i['W0_at_origin'], 4)}", how="at a point (the origin)")


def _a1_item2_record(i, s):
    return _record(bool(i["holds"]), f"W0(0) = {_g(i['W0_at_origin'])}", "at a point (the origin)")


def _a1_item3_row(i, s):
    return _row(bool(i["holds"]), f"max W0 on dX = {fmt_number(i['max_W0_on_dX'], 4)} (over {i['points']} points "
                                  "of the faces of X)", "" if i["holds"] else _pts(i["argmax"]),
                how=f"sampled ({i['points']} points of dX)")


def _a1_item3_record(i, s):
    return _record(bool(i["holds"]), f"max W0 on dX = {_g(i['max_W0_on_dX'])} at {rounded(i['argmax'], 4)}",
                   f"sampled ({i.get('points', '?')} points of dX)")


def _a1_item4_row(i, s):
    worst = i['max_a_on_b_zero']
    return _row(_sampled(i["holds_everywhere"], i["zero_points"]),
                f"max a = grad W0 . f at {i['zero_points']} zeros of b = grad W0 . g "
                f"({sampling.describe(i['sample'])}) = {fmt_number(worst, 4) if worst is not None else '-'}; "
                "the paper reads it along the nominal run",
                _pts(i["counterexample"]) if "counterexample" in i else "",
                how=f"sampled ({i['zero_points']} zeros of b)")


def _a1_item4_record(i, s):
    ev = f"max a = grad W0 . f over {i['zero_points']} zeros of b = grad W0 . g off D0 = {_g(i['max_a_on_b_zero'])}"
    if "counterexample" in i:
        ev += f", e.g. at {rounded(i['counterexample'], 4)}"
    return _record(bool(i["holds_everywhere"]), ev + " (on a grid; the paper states it along the nominal run)",
                   f"sampled ({i['zero_points']} zeros of b)")


# --- Assumption 2, g0 and the critical points of W0 -------------------------------------------

def _components(s):
    return manifold_checks.components(s.manifold, budget=s.budget)


def _a2_row(con, s):
    holds = {"holds": True, "fails": False}.get(con["verdict"], "inconclusive")
    where = ""
    if holds is not True and con["components"] > 1:
        where = "pieces near " + _pts(con["where"])
    return _row(holds, con["evidence"], where, how="sampled (the zero set traced, or grid cells)")


def _a2_record(con, s):
    ev = con["evidence"]
    if con["verdict"] == "inconclusive":
        ev += "; inconclusive: the grid within the point budget is too coarse to decide"
    return _record(con["verdict"] == "holds", ev, "sampled (the zero set traced, or grid cells)")


def _g0(s):
    return manifold_checks.g0_singularity(s.manifold, budget=s.budget)


def _g0_row(g0, s):
    n = len(s.manifold.states)
    pts = np.concatenate([np.atleast_2d(g0["singular_points"]).reshape(-1, n),
                          np.atleast_2d(g0["refined_zeros"]).reshape(-1, n)])
    return _row(bool(g0["holds"]),
                f"{g0['count']} sign-change cell(s), {len(g0['refined_zeros'])} zero(s) of |det g0| refined; "
                f"min |det g0| = {fmt_number(g0['min_abs_det'], 4)} ({sampling.describe(g0['sample'])})",
                _pts(pts), how=f"sampled ({sampling.describe(g0['sample'])}), zeros refined")


def _g0_record(g0, s):
    ev = (f"{g0['count']} sign-change cell(s) and {len(g0['refined_zeros'])} refined zero(s) of det g0 outside F; "
          f"min |det g0| = {_g(g0['min_abs_det'])} over {sampling.describe(g0['sample'])}")
    return _record(bool(g0["holds"]), ev, f"sampled ({sampling.describe(g0['sample'])}), zeros refined")


def _critical_points(s):
    return s.manifold.energy.critical_points(budget=s.budget)


def _critical_row(cp, s):
    kinds = ", ".join(f"{p['kind']} at {_pts(p['x'])}" for p in cp["points"]) or "none"
    return _row(bool(cp["holds"]), f"critical points other than 0: {kinds} ({cp['samples']} seeds sampled)",
                _pts([p["x"] for p in cp["points"] if p["kind"] in ("minimum", "degenerate")]),
                how=f"optimised (multistart, {cp['samples']} seeds)")


# --- the bounds of Section II ---------------------------------------------------------------

def _bounds(s):
    def compute():
        from scipy.stats import qmc

        b = s.manifold.region.bounds_float()
        X = qmc.scale(qmc.Sobol(len(b), scramble=True, seed=3).random(64), b[:, 0], b[:, 1])
        # the time window: the horizon of the runs when it is known (at least one period 2 pi),
        # with 64 samples per 2 pi
        t_end = 2 * np.pi if s.horizon is None else max(2 * np.pi, float(s.horizon))
        nt = int(np.ceil(64 * t_end / (2 * np.pi)))
        T = np.linspace(0.0, t_end, nt)
        window = ("[0, 2 pi]" if s.horizon is None or t_end == 2 * np.pi else
                  f"[0, {fmt_number(t_end, 4)}] s (the horizon)")
        return {"cb": s.manifold.system.check_bounds(X, T), "nt": nt, "window": window}
    return s.once("bounds", compute)


_OUTSIDE = ("; inside X only: a run checks both bounds at every step, wherever the state goes "
            "(simulate's hypotheses)")


def _delta_row(r, s):
    cb, nt, window = r["cb"], r["nt"], r["window"]
    return _row(bool(cb["delta_le_rho"]["holds"]),
                f"max ||delta|| - rho = {fmt_number(cb['delta_le_rho']['worst_excess'], 4)} on 64 x {nt} "
                f"samples of X x {window}" + _OUTSIDE, how=f"sampled (64 x {nt} points of X x {window})")


def _delta_g_row(r, s):
    cb, nt, window, system = r["cb"], r["nt"], r["window"], s.manifold.system
    return _row(bool(cb["Delta_g_le_eps"]["holds"] and cb["lambda_min_ge_mu"]["holds"]),
                f"max ||Delta_g|| = {fmt_number(cb['Delta_g_le_eps']['worst_norm'], 4)} (eps = "
                f"{fmt_number(system.eps, 4)}), min lambda_min = "
                f"{fmt_number(cb['lambda_min_ge_mu']['worst_lambda_min'], 4)} (mu = {fmt_number(system.mu, 4)}) "
                f"on 64 x {nt} samples of X x {window}" + _OUTSIDE,
                how=f"sampled (64 x {nt} points of X x {window})")


# --- P.1-P.3 of a planned transient from its start ----------------------------------------------

def _transient(s):
    return s.once("transient", lambda: s.phi.check(s.manifold, s.x0, warn=False))


def _p1_row(chk, s):
    return _row(bool(chk["P1"]), f"sigma outside F spans {rounded(chk['sigma_range_outside_F'][0], 4)} .. "
                                 f"{rounded(chk['sigma_range_outside_F'][1], 4)} (40000 samples)",
                how="sampled (40000 points)")


def _p1_record(chk, s):
    lo, hi = chk["sigma_range_outside_F"]
    return _record(bool(chk["P1"]), f"sigma outside F spans {rounded(lo, 4)} .. {rounded(hi, 4)} (sampled)",
                   "sampled (40000 points)")


def _p2_row(chk, s):
    return _row(bool(chk["P2"]), f"mismatch {fmt_number(chk['mismatch'], 4)}", how="at a point (x0)")


def _p2_record(chk, s):
    return _record(bool(chk["P2"]), f"phi(0) = {rounded(chk['phi0'], 6)}, sigma(x0) = "
                                    f"{rounded(chk['sigma0'], 6)}, mismatch {_g(chk['mismatch'])}",
                   "at a point (x0)")


def _p3_row(chk, s):
    return _row(bool(chk["P3"]), f"t_f = {fmt_number(chk['tf'], 6)}", how="closed form")


def _p3_record(chk, s):
    phi = s.phi
    return _record(bool(chk["P3"]), f"t_f = {_g(chk['tf'])}" + (
        "" if chk["P3"] else f", the first zero of phi is {_g(phi.tf_exact)}; phi jumps by {_g(phi.jump_at_tf)} at t_f"),
        "closed form")


# --- along a run ---------------------------------------------------------------------------

def _g0_along(s):
    return getattr(getattr(s.trajectory, "summary", None), "g0_along", None)


def _g0_along_record(g0, s):
    if g0["sign_change_time"] is not None:
        ev = (f"det g0 changed sign along the run at t = {_g(g0['sign_change_time'])} s, near x = "
              f"{rounded(g0['x_sign_change'], 4)}: the run crossed g0 = 0")
    else:
        ev = (f"min |det g0| along the run = {_g(g0['min_abs_det'])} at t = {_g(g0['t_min'])} s, near x = "
              f"{rounded(g0['x_min'], 4)} (every step; {_g(g0['abs_det_start'])} at the start)")
    return _record(g0["sign_change_time"] is None and not g0["near_singular"], ev, "along the run (every step)")


def _item4_along(s):
    tr = s.trajectory
    if s.mode != loop_codes.MODE_NOMINAL or tr is None or len(tr.x) <= 1:
        return None
    return s.manifold.energy.item4_along(tr.x, gamma=s.controller.gamma)


def _item4_along_record(i4, s):
    return _record(bool(i4["holds"]), f"max dW0/dt along the recorded run = {_g(i4['max_W0dot_along_trajectory'])}",
                   f"along the run ({len(s.trajectory.x)} recorded states)")


#: Every check, in the design table's order (the ``"start"`` entries come once per transient)
#: and in the order of a run's records (design, then start, then run).
CHECKS = (
    Check("CBF (i)", "CBF (i): B > 0 on D", None, ("sampled",), "design",
          _cbf("i_B_positive_on_D"), _cbf_i_row),
    Check("CBF (ii)", "CBF (ii): grad B . g = 0 => grad B . f <= 0", None, ("sampled",), "design",
          _cbf("ii_LgB_zero_implies_LfB_nonpositive"), _cbf_ii_row),
    Check("CBF (iii)", "CBF (iii): {B <= 0} is not empty", None, ("at a point",), "design",
          _cbf("iii_sublevel_nonempty"), _cbf_iii_row),
    Check("c4", "c4 = min ||x||^2 on dD: a certified minimum", None, ("optimised",), "design",
          lambda s: s.manifold.energy.constants(), _c4_row),
    Check("Assumption 1, item 1", "Assumption 1, item 1: W0 > 0 on D0 (D inside D0)",
          "W0 > 0 on D0, with D inside D0", ("closed form", "sampled"), "design",
          _a1("1"), _a1_item1_row, _a1_item1_record),
    Check("Assumption 1, item 2", "Assumption 1, item 2: U = {W0 <= 0} not empty",
          "U = {W0 <= 0} is not empty", ("at a point",), "design", _a1("2"), _a1_item2_row, _a1_item2_record),
    Check("Assumption 1, item 3", "Assumption 1, item 3: W0 < 0 on dX",
          "[R^n minus (D0 u U)] and [D0] are disjoint (W0 < 0 on dX)", ("sampled",), "design",
          _a1("3"), _a1_item3_row, _a1_item3_record),
    Check("Assumption 1, item 4 (grid)", "Assumption 1, item 4 (sampled): a < 0 where b = 0, off D0",
          "grad W0 . (f + g u_nom) < 0 off D0 u {0}", ("sampled",), "design",
          _a1("4"), _a1_item4_row, _a1_item4_record),
    Check("Assumption 2", "Assumption 2: S_sf connected, with the origin",
          "S_sf is connected and contains the origin", ("sampled",), "design", _components, _a2_row, _a2_record),
    Check("g0 non-singular", "g0 non-singular outside F",
          "g0 = (d sigma/dx) g is non-singular (relative degree one)", ("sampled",), "design",
          _g0, _g0_row, _g0_record),
    Check("no spurious local minimum of W0", "no spurious local minimum of W0 in X \\ [D]", None, ("optimised",),
          "design", _critical_points, _critical_row),
    Check("Section II, delta", "Section II: ||delta|| <= rho", None, ("sampled",), "design", _bounds, _delta_row),
    Check("Section II, Delta_g", "Section II: ||Delta_g|| <= eps < 1, lambda_min >= mu", None, ("sampled",),
          "design", _bounds, _delta_g_row),
    Check("P.1", "P.1 from x0 = {x0}: image of phi inside Sigma",
          "the image of phi lies in Sigma = {sigma(x) : x outside F}", ("sampled",), "start",
          _transient, _p1_row, _p1_record),
    Check("P.2", "P.2 from x0 = {x0}: phi(0) = sigma(x0)", "phi(0) = sigma(x0)", ("at a point",), "start",
          _transient, _p2_row, _p2_record),
    Check("P.3", "P.3 from x0 = {x0}: phi = 0 from t_f", "phi(t) = 0 for t >= t_f", ("closed form",), "start",
          _transient, _p3_row, _p3_record),
    Check("g0 non-singular along the run", None,
          "g0 = (d sigma/dx) g stays non-singular where the state goes (the law inverts it)", ("along the run",),
          "run", _g0_along, record=_g0_along_record),
    Check("Assumption 1, item 4", None, "grad W0 . (f + g u_nom) < 0 along x(t, x0), off D0 u {0}",
          ("along the run",), "run", _item4_along, record=_item4_along_record,
          replaces="Assumption 1, item 4 (grid)"),
)
