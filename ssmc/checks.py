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

import numpy as np

from .checklist import CHECKS, Subject
from .errors import SSMCError, check_number
from .tables import markdown_table


@dataclass(frozen=True)
class CheckRow:
    """One check: its name, whether it holds (True, False or ``"inconclusive"``), the evidence,
    where it fails (points or a phrase; empty when it holds), and how it was obtained.

    ``how`` begins with ``"sampled"`` (N points, and where), ``"optimised"`` (from how many
    starts, and whether the optimum is certified), ``"at a point"`` or ``"closed form"``.  By
    default nothing here is proved over a whole set: a sampled or optimised "holds" is true at
    the points it looked at.  With ``check_design(..., certify=True)`` the rows the certifier
    covers (:mod:`ssmc.certify`) begin with ``"proved"``, ``"refuted"`` (at a verified point) or
    ``"undecided"`` (the boxes left, and the sampled reading).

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


#: The words a certified row's ``how`` begins with (:mod:`ssmc.certify`).
CERTIFIED = ("proved", "refuted", "undecided")


def check_design(manifold, transients=None, *, budget=None, horizon=None, certify=False, certify_budget=None):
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
    certify : bool, optional
        Also certify, by interval arithmetic (:func:`ssmc.certify.certify_design`), the rows that
        are inequalities over sets: their ``how`` becomes ``"proved ..."``, ``"refuted ..."`` (with
        the verified point) or ``"undecided ..."`` (with the boxes left, the sampled verdict kept),
        and rows for ``D`` inside ``X``, ``c3`` and the ``lambda`` bound are added.  Default False:
        the sampled table only.
    certify_budget : float, optional
        The certifier's total time budget in seconds (default
        :data:`ssmc.certify.DEFAULT_SECONDS`); only with ``certify``.

    Returns
    -------
    CheckTable
        One :class:`CheckRow` per check: the CBF conditions, ``c4``'s certificate, Assumption 1
        (items 1-4), Assumption 2, ``g0`` non-singular, the critical points of ``W0``, the
        bounds of Section II and P.1-P.3.  Every row says how it was obtained (``how``: sampled,
        with its points, optimised, at a point or closed form) and names the set and the number
        of points it looked at; a check that looked at no point is "inconclusive", never "holds".

    Raises
    ------
    SSMCError
        For a horizon that is not a positive number, a ``certify`` that is not True or False, a
        ``certify_budget`` without ``certify``, or a budget that is not a positive finite number.
    """
    if horizon is not None:
        horizon = check_number("check_design: horizon", horizon, positive=True)
    if not isinstance(certify, (bool, np.bool_)):
        raise SSMCError(f"check_design: certify must be True or False, got {certify!r}")
    if certify_budget is not None and not certify:
        raise SSMCError("check_design: certify_budget is the certifier's time budget; pass certify=True with it")
    if certify_budget is not None:
        from .certify import check_budget

        certify_budget = check_budget("check_design: certify_budget", certify_budget)
    from . import memo, sampling

    # the design's rows depend on the design, the budget and the horizon only: kept on disk
    # (ssmc.memo, keyed by the design's inputs and the package's code), so a later process that
    # builds the same design reads them
    subject = Subject(manifold, budget=budget, horizon=horizon)
    stored = memo.cached("checks.design", lambda: [r.as_dict() for r in _rows(subject, "design")],
                         memo.canonical(manifold), f"budget {sampling.resolve_budget(budget)}", f"horizon {horizon!r}")
    rows = CheckTable(CheckRow(**d) for d in stored)
    if certify:
        rows = certify_rows(rows, manifold, certify_budget)
    for x0, phi in (transients or {}).items():
        rows.extend(_rows(Subject(manifold, budget=budget, horizon=horizon, x0=x0, phi=phi), "start"))
    return rows


def _rows(subject, scope):
    """The table's rows of the entries of :data:`ssmc.checklist.CHECKS` of ``scope``, evaluated on
    ``subject``, in the list's order."""
    return [CheckRow(check.table_name(subject), **check.row(check.evaluate(subject), subject))
            for check in CHECKS if check.scope == scope and check.row is not None]


#: The design rows the certifier covers: the check's name in :data:`ssmc.checklist.CHECKS`.
CERTIFIED_CHECKS = ("CBF (i)", "CBF (ii)", "c4", "Assumption 1, item 1", "Assumption 1, item 2",
                    "Assumption 1, item 3", "g0 non-singular", "no spurious local minimum of W0")

#: The rows a certified table adds after the design's rows, with their names.
CERTIFIED_EXTRA = (("D inside X", "D inside X (closure of D inside the open X)"),
                   ("c3", "c3 = max ||x||^2 on dX (closed form)"),
                   ("lambda bound", "lambda > (c2 c3 - c1 c4) / eps"))


def certify_rows(rows, manifold, seconds=None):
    """The design rows of :func:`check_design` with the certifier's verdicts (:func:`ssmc.certify.certify_design`).

    The certificates are kept on disk (:mod:`ssmc.memo`) under the design and the time budget: a
    proof read back is still a proof.

    Parameters
    ----------
    rows : CheckTable
        The design's sampled rows (``check_design(manifold)``).
    manifold : SafeManifold
        The design.
    seconds : float, optional
        The certifier's time budget (default :data:`ssmc.certify.DEFAULT_SECONDS`).

    Returns
    -------
    CheckTable
        The rows the certifier covers with their certified ``how`` (proved, refuted or undecided),
        the others as they were, then the rows of :data:`CERTIFIED_EXTRA`.

    Raises
    ------
    SSMCError
        For a bad budget.
    """
    from . import certify, memo

    seconds = certify.DEFAULT_SECONDS if seconds is None else certify.check_budget("check_design: certify_budget",
                                                                                   seconds)
    stored = memo.cached("certify.design",
                         lambda: {k: v.as_dict() for k, v in certify.certify_design(manifold, seconds).items()},
                         memo.canonical(manifold), f"certify True, seconds {seconds!r}")
    certs = {k: certify.Certificate.from_dict(v) for k, v in stored.items()}
    label = {c.label: c.name for c in CHECKS if c.scope == "design" and c.label}
    out = CheckTable()
    for r in rows:
        cert = certs.get(label.get(r.name)) if label.get(r.name) in CERTIFIED_CHECKS else None
        out.append(r if cert is None else _certified_row(r, cert))
    for key, name in CERTIFIED_EXTRA:
        if key in certs:
            out.append(_certified_row(CheckRow(name, "inconclusive", "", how="closed form"), certs[key]))
    return out


def _cost(cert):
    return f"{cert.boxes} boxes, {cert.seconds:.2g} s"


def _certified_row(row, cert):
    """``row`` with the certificate ``cert``: proved, refuted (where: the point) or undecided
    (the sampled verdict kept, the boxes left named)."""
    from .certify import outward

    ev = [cert.statement]
    if cert.enclosure is not None:
        ev.append(f"enclosure {outward(*cert.enclosure, 10)}")
    ev.extend(cert.notes)
    evidence = (row.evidence + "; certified: " if row.evidence else "") + "; ".join(ev)
    if cert.status == "proved":
        return CheckRow(row.name, True, evidence, "", f"{cert.how} ({_cost(cert)})")
    if cert.status == "refuted":
        if cert.point is None:      # a numeric inequality (the lambda bound): no point to give
            return CheckRow(row.name, False, evidence, "the enclosures themselves", f"{cert.how} ({_cost(cert)})")
        from .tables import fmt_point

        pt = fmt_point(cert.point, ".9g")
        return CheckRow(row.name, False, evidence, f"at x = {pt}", f"{cert.how}, at x = {pt} ({_cost(cert)})")
    rem = cert.remaining
    left = (f"; {rem['count']} boxes left (volume {rem['volume']:.3g}, largest width {rem['largest_width']:.3g}) inside "
            + " x ".join(f"[{a:.6g}, {b:.6g}]" for a, b in rem["bounding_box"])) if rem else ""
    return CheckRow(row.name, row.holds, evidence, row.where,
                    f"{cert.how}{left} ({_cost(cert)}); sampled: {row.how or '-'}")
