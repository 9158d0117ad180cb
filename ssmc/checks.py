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

The checks are declared once, with the hypotheses of a run, in :data:`ssmc.checklist.CHECKS`;
this table is one of its two views (the other is :mod:`ssmc.hypotheses`).
"""
from __future__ import annotations

from dataclasses import dataclass

from .checklist import CHECKS, Subject
from .errors import check_number
from .tables import markdown_table


@dataclass(frozen=True)
class CheckRow:
    """One check: its name, whether it holds (True, False or ``"inconclusive"``), the evidence,
    where it fails (points or a phrase; empty when it holds), and how it was obtained.

    ``how`` begins with ``"sampled"`` (N points, and where), ``"optimised"`` (from how many
    starts, and whether the optimum is certified), ``"at a point"`` or ``"closed form"``.  Nothing
    here is proved over a whole set: a sampled or optimised "holds" is true at the points it
    looked at.

    Attributes
    ----------
    name : str
        The check.
    holds : bool or str
        True, False or ``"inconclusive"``.
    evidence : str
        The numbers behind it.
    where : str
        Where it fails (empty when it holds).
    how : str
        How it was obtained, as above.
    """

    name: str
    holds: object
    evidence: str
    where: str = ""
    how: str = ""

    def as_dict(self):
        """The row as a dict.

        Returns
        -------
        dict
            ``name``, ``holds``, ``evidence``, ``where`` and ``how``.
        """
        return {"name": self.name, "holds": self.holds, "evidence": self.evidence, "where": self.where,
                "how": self.how}


class CheckTable(list):
    """A list of :class:`CheckRow` with a Markdown and a plain-text form.

    Attributes
    ----------
    failed : list of CheckRow
        The rows that do not hold (False or ``"inconclusive"``).
    """

    @property
    def failed(self):
        return [r for r in self if r.holds is not True]

    def markdown(self):
        """The table in Markdown: check, holds, how, evidence, where it fails.

        Returns
        -------
        str
        """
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
    if horizon is not None:
        horizon = check_number("check_design: horizon", horizon, positive=True)
    from . import memo, sampling

    # the design's rows depend on the design, the budget and the horizon only: kept on disk
    # (ssmc.memo, keyed by the design's inputs and the package's code), so a later process that
    # builds the same design reads them
    subject = Subject(manifold, budget=budget, horizon=horizon)
    stored = memo.cached("checks.design", lambda: [r.as_dict() for r in _rows(subject, "design")],
                         memo.canonical(manifold), f"budget {sampling.resolve_budget(budget)}", f"horizon {horizon!r}")
    rows = CheckTable(CheckRow(**d) for d in stored)
    for x0, phi in (transients or {}).items():
        rows.extend(_rows(Subject(manifold, budget=budget, horizon=horizon, x0=x0, phi=phi), "start"))
    return rows


def _rows(subject, scope):
    """The table's rows of the entries of :data:`ssmc.checklist.CHECKS` of ``scope``, evaluated on
    ``subject``, in the list's order."""
    return [CheckRow(check.table_name(subject), **check.row(check.evaluate(subject), subject))
            for check in CHECKS if check.scope == scope and check.row is not None]
