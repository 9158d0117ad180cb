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

The design-level checks are computed once per manifold and cached on it.  Every hypothesis is
declared once, with the design table's checks, in :data:`ssmc.checklist.CHECKS`; these records
are one of its two views (the other is :func:`ssmc.checks.check_design`).
"""
from __future__ import annotations

from dataclasses import dataclass

from . import loop_codes, sampling
from .checklist import CHECKS, Subject


@dataclass(frozen=True)
class Hypothesis:
    """One hypothesis of the paper, whether it holds here, the evidence, and how it was obtained
    (``how``: sampled, optimised, at a point, or along the run, as :class:`ssmc.checks.CheckRow`).

    Attributes
    ----------
    name : str
        A short name.
    statement : str
        The hypothesis, in words.
    holds : bool
        Whether it holds here.
    evidence : str
        The numbers behind it.
    how : str
        How it was obtained.
    """

    name: str
    statement: str
    holds: bool
    evidence: str
    how: str = ""

    def as_dict(self):
        """The hypothesis as a dict.

        Returns
        -------
        dict
            ``name``, ``statement``, ``holds``, ``evidence`` and ``how``.
        """
        return {"name": self.name, "statement": self.statement, "holds": self.holds, "evidence": self.evidence,
                "how": self.how}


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
        on the manifold, and on disk by :mod:`ssmc.memo`, keyed by the design's inputs
        (:func:`ssmc.memo.canonical`), the point budget and the package's code.
    """
    cache = manifold.__dict__.setdefault("_hypotheses", {})
    if "design" not in cache:
        from . import memo

        stored = memo.cached("hypotheses.design", lambda: [h.as_dict() for h in _design_hypotheses(manifold)],
                             memo.canonical(manifold), f"point budget {sampling.POINT_BUDGET}")
        cache["design"] = [Hypothesis(**d) for d in stored]
    return cache["design"]


def _design_hypotheses(manifold):
    subject = Subject(manifold)
    return [_hypothesis(check, check.evaluate(subject), subject) for check in CHECKS
            if check.scope == "design" and check.record is not None]


def _hypothesis(check, raw, subject):
    return Hypothesis(check.name, check.statement, **check.record(raw, subject))


def run_hypotheses(manifold, controller, x0, trajectory=None):
    """P.1-P.3 (robust controller) and item 4 along a nominal run: a list of :class:`Hypothesis`.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController, UnitSMC or SafetyFilter
        The run's law; P.1-P.3 only for the robust one, with its ``phi``.
    x0 : array_like
        The run's start.
    trajectory : Trajectory, optional
        The run, for the checks read along it (item 4 only for a nominal run).

    Returns
    -------
    list of Hypothesis
        One per check of the run that applies and gives a result.
    """
    mode = controller.loop_args(manifold.system.m).mode
    robust = mode == loop_codes.MODE_ROBUST
    subject = Subject(manifold, x0=x0, phi=controller.phi if robust else None, controller=controller, mode=mode,
                      trajectory=trajectory)
    out = []
    for check in CHECKS:
        if check.record is None or check.scope == "design" or (check.scope == "start" and not robust):
            continue
        raw = check.evaluate(subject)
        if raw is not None:
            out.append(_hypothesis(check, raw, subject))
    return out


def failed_hypotheses(manifold, controller, x0, trajectory=None):
    """The hypotheses of the paper that fail for this design and start.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController, UnitSMC or SafetyFilter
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
    from .filters import SafetyFilter

    if isinstance(controller, SafetyFilter):
        return filter_hypotheses(controller, trajectory)
    design = design_hypotheses(manifold)
    run = run_hypotheses(manifold, controller, x0, trajectory)
    # a reading along the run replaces the design's (item 4 along the nominal run, the paper's way)
    names = {h.name for h in run}
    replaced = {check.replaces for check in CHECKS if check.replaces and check.name in names}
    design = [h for h in design if h.name not in replaced]
    return [h.as_dict() for h in design + run if not h.holds]


def filter_hypotheses(controller, trajectory=None):
    """What a safety filter's run assumes, in place of the paper's hypotheses (which are not
    applicable to a filter): the paper's as one entry "not applicable", then each of the
    filter's assumptions (:func:`ssmc.filters.assumptions`) with whether it held along the run.

    Parameters
    ----------
    controller : SafetyFilter
        The filter.
    trajectory : Trajectory, optional
        The run (its summary's ``safety_filter``, ``status`` and ``bounds``).

    Returns
    -------
    list of dict
        ``name``, ``statement``, ``holds`` (True, False, or ``"not applicable"``), ``evidence``
        and ``how`` of each.
    """
    from .filters import assumptions
    from .trajectory import BOUND_TOL

    s = None if trajectory is None else trajectory.summary
    out = [{"name": "the paper's hypotheses", "statement": "P.1-P.3, Assumptions 1-2, g0 non-singular",
            "holds": "not applicable",
            "evidence": f"{controller.name} is a safety filter on the CLF-only law, not safe SMC: the paper's "
                        "guarantees do not cover it", "how": "by construction"}]
    for name, statement in assumptions(controller.kind):
        holds, evidence, how = True, "", "by construction"
        if name == "relative degree one" and s is not None:
            f = s.safety_filter or {}
            infeasible = s.status == "filter infeasible"
            holds = not infeasible
            least = f.get("min_active_Lg_psi")
            evidence = (f"active at {f.get('active_steps', 0)} of {s.steps + 1} steps"
                        + ("" if least is None else f"; smallest ||L_g psi|| there {least:.4g}")
                        + f" (tolerance {controller.a_tol:g}); max |u| {s.max_abs_u:.4g}"
                        + ("; infeasible where the run stopped" if infeasible else ""))
            how = "along the run (every step)"
        elif name == "a known rho" and s is not None:
            if not s.bounds:
                holds, evidence, how = "not applicable", "the run had no disturbance", "along the run"
            else:
                worst = {k: b["excess"] for k, b in s.bounds.items()}
                holds = all(e <= BOUND_TOL for e in worst.values())
                evidence = "; ".join(f"{k}: largest excess {e:.4g}" for k, e in worst.items())
                how = "along the run (every step, with the disturbance on)"
        elif name == "psi in C^1":
            evidence = "the design's barrier is C^2 on X (checked when it was built)"
        out.append({"name": name, "statement": statement, "holds": holds, "evidence": evidence, "how": how})
    return out
