"""Sample sets for the numerical checks, sized by a point budget so that they scale with ``n``.

Every sampled check (the CBF conditions, Assumption 1, Assumption 2, the singularity of ``g0``,
the crossings of ``{sigma = 0}`` with ``dX``) chooses its resolution from a budget of points,
:data:`POINT_BUDGET` by default (settable per call, or globally with :func:`set_point_budget`):

* where the check's own grid fits the budget -- as for both paper examples -- that grid is used
  unchanged, so no number the book prints moves;
* beyond it, a pointwise check uses quasi-random points (a scrambled Sobol sequence from
  ``scipy.stats.qmc`` with a fixed seed: deterministic) as many as the budget allows, and a
  check that needs a grid (connectivity) uses the finest grid within the budget.

Each check reports how many points it used.  Every grid of a check is built here: :func:`axes`,
:func:`grid` (a box) and :func:`face_grid` (a face of a box), whose points come in C order of
the axes; :func:`points` (a box) and :func:`face_points` (a face) give the grid or, beyond the
budget, quasi-random points.  A check that evaluates several numbers at each point (the join of
the barrier on ``dX``: its value, gradient and Hessian) counts each of them against the budget.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import SSMCError, check_number

#: Default number of points a sampled check may evaluate.
POINT_BUDGET = 2_000_000
_SEED = 20240601


def set_point_budget(budget):
    """Set the default :data:`POINT_BUDGET` (an integer of at least 1000); returns the old one.

    Parameters
    ----------
    budget : int
        The new default.

    Returns
    -------
    int
        The old default.

    Raises
    ------
    SSMCError
        When ``budget`` is not a whole number ``>= 1000`` (:func:`resolve_budget`).
    """
    global POINT_BUDGET
    old = POINT_BUDGET
    POINT_BUDGET = resolve_budget(budget)
    return old


def resolve_budget(budget=None):
    """``budget`` as an int (``None``: the default), refusing what is not a count >= 1000.

    Parameters
    ----------
    budget : int, optional
        A number of points (default: :data:`POINT_BUDGET`).

    Returns
    -------
    int

    Raises
    ------
    SSMCError
        When ``budget`` is not a finite whole number ``>= 1000``.
    """
    if budget is None:
        return POINT_BUDGET
    v = check_number("budget", budget, positive=True)
    if v != int(v) or v < 1000:
        raise SSMCError(f"budget: expected a whole number of points >= 1000, got {budget!r}")
    return int(v)


def grid_side(k, n, budget=None):
    """The grid side to use: ``k`` if ``k**n`` fits the budget, else the largest that does.

    Parameters
    ----------
    k : int
        The side the check asks for.
    n : int
        The grid's dimension.
    budget : int, optional
        The point budget (:func:`resolve_budget`).

    Returns
    -------
    int
        ``k``, or the largest side whose ``n``-th power fits, but at least 2.

    Raises
    ------
    SSMCError
        When the budget is refused (:func:`resolve_budget`).
    """
    budget = resolve_budget(budget)
    if k ** n <= budget:
        return int(k)
    return max(2, int(math.floor(budget ** (1.0 / n) + 1e-9)))


def axes(bounds, k, *, interior=False):
    """The ``k`` grid values of each axis of the box ``bounds`` (n x 2), ends included, or with
    ``interior`` the ``k`` values strictly inside (those of ``k + 2`` without the ends).

    Parameters
    ----------
    bounds : array_like
        The box, shape (n, 2).
    k : int
        Values per axis.
    interior : bool, optional
        Leave out the ends (default False).

    Returns
    -------
    list of numpy.ndarray
        ``n`` arrays of ``k`` values.
    """
    return [np.linspace(lo, hi, k + 2)[1:-1] if interior else np.linspace(lo, hi, k)
            for lo, hi in np.asarray(bounds, dtype=float)]


def grid(bounds, k, *, interior=False):
    """The ``k^n`` grid of the box ``bounds`` as rows (C order of the axes), and its axes
    (:func:`axes`).

    Parameters
    ----------
    bounds : array_like
        The box, shape (n, 2).
    k : int
        Values per axis.
    interior : bool, optional
        Leave out the ends of every axis (default False).

    Returns
    -------
    points : numpy.ndarray
        Shape (k**n, n).
    axes : list of numpy.ndarray
        The values of each axis.
    """
    ax = axes(bounds, k, interior=interior)
    mesh = np.meshgrid(*ax, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1), ax


def face_grid(bounds, i, side, k, *, interior=False):
    """The grid points of the face ``x_i = bounds[i][side]`` of a box: the :func:`grid` of the
    other axes (``k`` values each, strictly inside with ``interior``), as rows of the full
    dimension with coordinate ``i`` set to the face's.

    Parameters
    ----------
    bounds : array_like
        The box, shape (n, 2).
    i : int
        The axis normal to the face.
    side : {0, 1}
        The lower or the upper face.
    k : int
        Values per other axis.
    interior : bool, optional
        Leave out the ends of the other axes (default False).

    Returns
    -------
    numpy.ndarray
        Shape (k**(n-1), n).
    """
    b = np.asarray(bounds, dtype=float)
    others = [j for j in range(len(b)) if j != i]
    return _on_face(b, i, side, grid(b[others], k, interior=interior)[0] if others else np.zeros((1, 0)))


def _on_face(b, i, side, Q):
    """The rows ``Q`` of the axes other than ``i`` as rows of the full dimension, with coordinate
    ``i`` set to the face's, ``b[i, side]``."""
    P = np.empty((len(Q), len(b)))
    P[:, [j for j in range(len(b)) if j != i]] = Q
    P[:, i] = b[i, side]
    return P


def face_points(bounds, i, side, k, budget=None):
    """Sample points strictly inside the face ``x_i = bounds[i][side]`` of a box: its
    :func:`face_grid` of ``k`` interior values per other axis if that grid fits the budget, else
    quasi-random points of the face (as :func:`points` does for a box).

    Parameters
    ----------
    bounds : array_like
        The box, shape (n, 2).
    i : int
        The axis normal to the face.
    side : {0, 1}
        The lower or the upper face.
    k : int
        The grid's values per other axis.
    budget : int, optional
        The number of points this face may have (:func:`resolve_budget`).

    Returns
    -------
    points : numpy.ndarray
        Shape (count, n), coordinate ``i`` the face's: the grid (C order of the other axes), or
        the largest power of 2 of scrambled Sobol points (fixed seed) within the budget.
    info : dict
        As for :func:`points`.

    Raises
    ------
    SSMCError
        When the budget is refused (:func:`resolve_budget`).
    """
    b = np.asarray(bounds, dtype=float)
    n = len(b)
    budget = resolve_budget(budget)
    if k ** (n - 1) <= budget:
        P = face_grid(b, i, side, k, interior=True)
        return P, {"kind": "grid", "points": int(len(P)), "side": int(k)}
    others = [j for j in range(n) if j != i]
    P = _on_face(b, i, side, points(b[others], k, budget, interior=True)[0])   # k**(n-1) > budget: Sobol points
    return P, {"kind": "sobol", "points": int(len(P)), "side": None}


def points(bounds, k, budget=None, *, interior=False):
    """Sample points of the box ``bounds`` (n x 2): the ``k^n`` grid if it fits the budget, else
    quasi-random points.  ``interior`` drops the grid's outer layer (for open sets).

    Parameters
    ----------
    bounds : array_like
        The box, shape (n, 2).
    k : int
        The grid's values per axis.
    budget : int, optional
        The point budget (:func:`resolve_budget`).
    interior : bool, optional
        Only points strictly inside (default False).

    Returns
    -------
    points : numpy.ndarray
        Shape (count, n): the grid, or the largest power of 2 of scrambled Sobol points (fixed
        seed) within the budget.
    info : dict
        ``kind`` (``"grid"`` or ``"sobol"``), the count (``points``) and the grid ``side``
        (``None`` for Sobol points).

    Raises
    ------
    SSMCError
        When the budget is refused (:func:`resolve_budget`).
    """
    b = np.asarray(bounds, dtype=float)
    n = len(b)
    budget = resolve_budget(budget)
    kk = k + 2 if interior else k
    if kk ** n <= budget:
        pts, _ = grid(b, k, interior=interior)
        return pts, {"kind": "grid", "points": int(len(pts)), "side": int(k)}
    m = 2 ** int(math.floor(math.log2(budget)))
    from scipy.stats import qmc
    s = qmc.Sobol(n, scramble=True, seed=_SEED).random(m)
    pts = qmc.scale(s, b[:, 0], b[:, 1])
    return pts, {"kind": "sobol", "points": int(len(pts)), "side": None}


def describe(info):
    """``"a grid of 641601 points"`` or ``"1048576 quasi-random points"``.

    Parameters
    ----------
    info : dict
        The ``info`` of :func:`points`.

    Returns
    -------
    str
    """
    if info["kind"] == "grid":
        return f"a grid of {info['points']} points"
    return f"{info['points']} quasi-random points"
