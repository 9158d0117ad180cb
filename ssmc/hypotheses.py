"""Which of the paper's hypotheses fail for a design and a start.

The paper's results hold under hypotheses that a design may break (the paper's own examples
break some: P.2 at ``x0 = (3.5, 1.5)``, Assumption 2 in Example 2, item 1 of Assumption 1 in
Example 3).  A run's verdict says what the run did; :func:`failed_hypotheses` says, next to it,
which hypotheses failed and on what evidence:

* **P.1-P.3** of the transient ``phi`` (robust controller only; :meth:`TrigTransient.check`);
* **Assumption 1**, items 1-3 (the design) and item 4: along the run itself when the run is the
  nominal closed loop (the paper states item 4 along the nominal solution ``x(t, x0)``),
  otherwise at the zeros of ``b = grad W0 . g`` on a grid;
* **Assumption 2**: ``S_sf`` connected and holding the origin (grid test);
* **g0 non-singular** (the relative-degree-one requirement the paper assumes "from now on").

The design-level checks are computed once per manifold and cached on it.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import codegen, manifold_checks, sampling
from .digits import rounded
from .tables import fmt_number


@dataclass(frozen=True)
class Hypothesis:
    """One hypothesis of the paper, whether it holds here, the evidence, and how it was obtained
    (``how``: sampled, optimised, at a point, or along the run, as :class:`ssmc.checks.CheckRow`)."""

    name: str
    statement: str
    holds: bool
    evidence: str
    how: str = ""

    def as_dict(self):
        return {"name": self.name, "statement": self.statement, "holds": self.holds, "evidence": self.evidence,
                "how": self.how}


def _g(v):
    return "-" if v is None else fmt_number(v, 4)


def design_hypotheses(manifold):
    """Assumption 1 (items 1-3 and item 4 on a grid), Assumption 2 and the non-singularity of
    ``g0`` for ``manifold``.

    Parameters
    ----------
    manifold : SafeManifold
        The design.

    Returns
    -------
    list of Hypothesis
        Each with its statement, whether it holds, its evidence and how it was obtained; cached
        on the manifold (and, for the built-in examples, on disk by :mod:`ssmc.memo`).
    """
    cache = manifold.__dict__.setdefault("_hypotheses", {})
    if "design" in cache:
        return cache["design"]
    # A built-in example is a function of the package's code alone, so its design hypotheses are
    # kept on disk (ssmc.memo: keyed on the code, the machine and what built the example).
    made_by = manifold.__dict__.get("_made_by")
    if made_by is not None:
        from . import memo

        stored = memo.cached("hypotheses.design", lambda: [h.as_dict() for h in _design_hypotheses(manifold)],
                             made_by, f"point budget {sampling.POINT_BUDGET}")
        cache["design"] = [Hypothesis(**d) for d in stored]
    else:
        cache["design"] = _design_hypotheses(manifold)
    return cache["design"]


def _design_hypotheses(manifold):
    a1 = manifold.energy.assumption1()
    out = []
    i1 = a1["1"]
    out.append(Hypothesis("Assumption 1, item 1", "W0 > 0 on D0, with D inside D0", bool(i1["holds"]),
                          f"min W0 on dD = {_g(i1['min_W0_on_dD'])}",
                          "closed form on dD" if i1.get("min_W0_on_dD_source") == "closed form" else
                          f"sampled ({i1.get('boundary_samples', '?')} points of dD)"))
    i2 = a1["2"]
    out.append(Hypothesis("Assumption 1, item 2", "U = {W0 <= 0} is not empty", bool(i2["holds"]),
                          f"W0(0) = {_g(i2['W0_at_origin'])}", "at a point (the origin)"))
    i3 = a1["3"]
    out.append(Hypothesis("Assumption 1, item 3", "[R^n minus (D0 u U)] and [D0] are disjoint (W0 < 0 on dX)",
                          bool(i3["holds"]), f"max W0 on dX = {_g(i3['max_W0_on_dX'])} at {rounded(i3['argmax'], 4)}",
                          f"sampled ({i3.get('points', '?')} points of dX)"))
    i4 = a1["4"]
    ev = f"max a = grad W0 . f over {i4['zero_points']} zeros of b = grad W0 . g off D0 = {_g(i4['max_a_on_b_zero'])}"
    if "counterexample" in i4:
        ev += f", e.g. at {rounded(i4['counterexample'], 4)}"
    out.append(Hypothesis("Assumption 1, item 4 (grid)", "grad W0 . (f + g u_nom) < 0 off D0 u {0}",
                          bool(i4["holds_everywhere"]), ev + " (on a grid; the paper states it along the nominal run)",
                          f"sampled ({i4['zero_points']} zeros of b)"))
    con = manifold_checks.components(manifold)
    ev = con["evidence"]
    if con["verdict"] == "inconclusive":
        ev += "; inconclusive: the grid within the point budget is too coarse to decide"
    out.append(Hypothesis("Assumption 2", "S_sf is connected and contains the origin", con["verdict"] == "holds", ev,
                          "sampled (the zero set traced, or grid cells)"))
    g0 = manifold_checks.g0_singularity(manifold)
    ev = (f"{g0['count']} sign-change cell(s) and {len(g0['refined_zeros'])} refined zero(s) of det g0 outside F; "
          f"min |det g0| = {_g(g0['min_abs_det'])} over {sampling.describe(g0['sample'])}")
    out.append(Hypothesis("g0 non-singular", "g0 = (d sigma/dx) g is non-singular (relative degree one)",
                          bool(g0["holds"]), ev, f"sampled ({sampling.describe(g0['sample'])}), zeros refined"))
    return out


def run_hypotheses(manifold, controller, x0, trajectory=None):
    """P.1-P.3 (robust controller) and item 4 along a nominal run: a list of :class:`Hypothesis`."""
    out = []
    args = controller.loop_args(manifold.system.m)
    if args.mode == codegen.MODE_ROBUST:
        chk = controller.phi.check(manifold, x0, warn=False)
        lo, hi = chk["sigma_range_outside_F"]
        out.append(Hypothesis("P.1", "the image of phi lies in Sigma = {sigma(x) : x outside F}", bool(chk["P1"]),
                              f"sigma outside F spans {rounded(lo, 4)} .. {rounded(hi, 4)} "
                              "(sampled)", "sampled (40000 points)"))
        out.append(Hypothesis("P.2", "phi(0) = sigma(x0)", bool(chk["P2"]),
                              f"phi(0) = {rounded(chk['phi0'], 6)}, sigma(x0) = "
                              f"{rounded(chk['sigma0'], 6)}, mismatch {_g(chk['mismatch'])}", "at a point (x0)"))
        out.append(Hypothesis("P.3", "phi(t) = 0 for t >= t_f", bool(chk["P3"]),
                              f"t_f = {_g(chk['tf'])}" + ("" if chk["P3"] else
                                                          f", the first zero of phi is {_g(controller.phi.tf_exact)}; "
                                                          f"phi jumps by {_g(controller.phi.jump_at_tf)} at t_f"),
                              "closed form"))
    g0 = getattr(getattr(trajectory, "summary", None), "g0_along", None)
    if g0 is not None:
        if g0["sign_change_time"] is not None:
            ev = (f"det g0 changed sign along the run at t = {_g(g0['sign_change_time'])} s, near x = "
                  f"{rounded(g0['x_sign_change'], 4)}: the run crossed g0 = 0")
        else:
            ev = (f"min |det g0| along the run = {_g(g0['min_abs_det'])} at t = {_g(g0['t_min'])} s, near x = "
                  f"{rounded(g0['x_min'], 4)} (every step; {_g(g0['abs_det_start'])} at the start)")
        out.append(Hypothesis("g0 non-singular along the run", "g0 = (d sigma/dx) g stays non-singular where the "
                              "state goes (the law inverts it)",
                              g0["sign_change_time"] is None and not g0["near_singular"], ev,
                              "along the run (every step)"))
    if args.mode == codegen.MODE_NOMINAL and trajectory is not None and len(trajectory.x) > 1:
        i4 = manifold.energy.item4_along(trajectory.x, gamma=controller.gamma)
        worst = i4["max_W0dot_along_trajectory"]
        out.append(Hypothesis("Assumption 1, item 4", "grad W0 . (f + g u_nom) < 0 along x(t, x0), off D0 u {0}",
                              bool(i4["holds"]), f"max dW0/dt along the recorded run = {_g(worst)}",
                              f"along the run ({len(trajectory.x)} recorded states)"))
    return out


def failed_hypotheses(manifold, controller, x0, trajectory=None):
    """The hypotheses of the paper that fail for this design and start.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController or UnitSMC
        The law of the run.
    x0 : array_like
        The start.
    trajectory : Trajectory, optional
        The run, for the hypotheses read along it (Section II's bounds, ``det g0``, and item 4
        along a nominal run, the paper's way, which then replaces the grid reading).

    Returns
    -------
    list of dict
        ``name``, ``statement``, ``holds``, ``evidence`` and ``how`` of each failing hypothesis.
    """
    design = design_hypotheses(manifold)
    run = run_hypotheses(manifold, controller, x0, trajectory)
    if any(h.name == "Assumption 1, item 4" for h in run):
        design = [h for h in design if h.name != "Assumption 1, item 4 (grid)"]
    return [h.as_dict() for h in design + run if not h.holds]
