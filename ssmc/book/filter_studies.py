"""The layout of the chapter "Safe SMC against the mainstream" (chapter 12): the laws' names,
the tables of guarantees, runs, maps and sweeps.

The chapter computes in visible cells (:mod:`ssmc.filters`, :func:`ssmc.simulate`,
:func:`ssmc.maps.safety_map`, :func:`ssmc.maps.slice_map`, :func:`ssmc.metrics.input_measures`);
this module only names the laws and lays out what the cells computed.  Nothing here simulates
or plots (:mod:`ssmc.book.plots.filter_figures`).
"""
from __future__ import annotations

import math

import numpy as np

from . import Table, Template

#: The laws of the chapter, by key: the paper's robust law (safe SMC), the four filters on the
#: CLF-only nominal law (tier A) and one filter on that law plus the unit-vector term (tier B).
LABELS = {"robust": "safe SMC", "cbf-qp": "CBF-QP", "robust-cbf": "robust CBF", "issf": "ISSf",
          "tissf": "TISSf", "cbf-qp+smc": "CBF-QP + unit term"}

#: The paper's hypotheses for safe SMC, in words (chapters 2-5).
PAPER_ASSUMES = ("the matched bounds ||delta|| <= rho, ||Delta_g|| <= eps, lambda_min >= mu, known; "
                 "Assumption 1 (W0 = V + lambda B + kappa: items 1-4) and Assumption 2 (S_sf connected), "
                 "g0 non-singular off F, a planned phi with P.1-P.3 (reaching outside F_r)")
PAPER_GUARANTEES = ("sigma = phi from t = 0 (Lemma 1), so the solution stays out of D and converges to the "
                    "origin (Theorem 1), for every disturbance within the declared bounds")


def order_of_magnitude(value):
    """``~10^k`` (Markdown math) for a positive count or sum, ``0`` for zero: what survives of a
    chattering quantity."""
    v = float(value)
    if v == 0:
        return "0"
    return f"$\\sim 10^{{{int(math.floor(math.log10(abs(v)) + 1e-9))}}}$"


def guarantees_table(rows):
    """Rows ``{"law", "assumes", "guarantees"}`` (texts) as a :class:`~ssmc.book.Table`."""
    return Table(rows, [("law", "law"), ("assumes", "what it assumes"), ("guarantees", "what it guarantees")])


def runs_table(rows):
    """One row per law from one start: verdicts at ``dt`` and ``dt/2``, the smallest ``psi`` and
    margin, whether ``D`` was entered, the input measures, the ultimate bound and the reaching
    time (``None`` prints as a dash); chattering columns as orders of magnitude."""
    cols = [("law", "law"), ("verdict", "verdict"), ("verdict_half", "at $dt/2$"),
            ("min_psi", "min $\\psi$"), ("margin", "min margin"), ("entered", "entered $\\mathcal{D}$"),
            ("effort", "$\\int \\lVert u\\rVert^2 dt$"), ("max_u", "max $\\lVert u\\rVert$"),
            ("tv", "TV($u$)", order_of_magnitude), ("switches", "sign switches", order_of_magnitude),
            ("bound", "$\\lVert x\\rVert$, last 2 s"), ("reach", "reaching time [s]")]
    return Table(rows, cols, missing="-")


def counts_table(rows):
    """One row per map: cells, out of ``D`` at both steps, safe and converged, entered ``D``,
    changes at ``dt/2``, at rest away from the origin."""
    cols = [("law", "law"), ("cells", "cells"), ("out", "out of $\\mathcal{D}$ at $dt$ and $dt/2$"),
            ("converged", "safe and converged"), ("entered", "entered $\\mathcal{D}$"),
            ("changes", "changes at $dt/2$"), ("stalled", "at rest away from 0")]
    return Table(rows, cols)


def sweep_table(rows):
    """One row per swept parameter: the law, the parameter, per value the starts kept out of
    ``D`` at the paper's step, and the value chosen."""
    cols = [("law", "law"), ("param", "parameter"), ("shares", "starts out of $\\mathcal{D}$ at $dt$, per value"),
            ("chosen", "chosen", Template("**{}**"))]
    return Table(rows, cols)


def counts_text(values, counts):
    """``"0.0001: 24, 0.001: 24, ..."``: a sweep's counts of cells as one text cell."""
    return ", ".join(f"{v:g}: {int(n)}" for v, n in zip(values, counts))


def best_value(values, shares, default=1.0):
    """The sweep's best value: the largest share; among ties, the value nearest ``default`` in
    decades (then the larger).  The rule the chapter states."""
    shares = np.asarray(shares, dtype=float)
    top = [v for v, s in zip(values, shares) if s == shares.max()]
    return min(top, key=lambda v: (abs(math.log10(v / default)), -v))
