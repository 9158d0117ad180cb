"""What a run did, in one word: the verdict, shared by :mod:`ssmc.simulation`, :mod:`ssmc.batch`
and :mod:`ssmc.maps`, so that a map cell and its single run agree.

=========================  =====================================================================
verdict                    rule (checked in this order)
=========================  =====================================================================
``"entered D"``            the state was in ``D`` at some step (Definition 1 is broken)
``"numerical failure"``    a non-finite state, or ``g0`` singular where the law needs its inverse
``"diverged"``             the run ended outside the divergence box, or escaped far beyond it
``"safe and converged"``   the run ended within the convergence radius of the origin
``"safe, not converged"``  it stayed out of ``[D]`` but ended farther out, e.g. stalled at a
                           spurious critical point of ``W0`` or still on its way
=========================  =====================================================================

**Convergence** is one scale-aware rule: the run ends with ``||x|| <= r`` where
``r = CONVERGENCE_FRACTION * dist(0, [X])`` (:func:`convergence_radius`), *and* it is still
approaching the origin: a run whose state moved by at most ``STALL_FRACTION`` of its final
``||x||`` over the last tenth of the run has come to rest away from the origin (a zero of the
closed-loop field, e.g. where the input has no effect), and is never converged, unless it ended
within ``AT_ORIGIN * r`` of the origin itself (:func:`stalled`).  ``X`` excludes the
origin, so ``r > 0``; it scales with the problem's geometry (0.1 for Example 2, where
``dist(0, X) = 1``).  An early stop at ``||x|| < conv_tol`` ends the run there, so it is
converged whenever ``conv_tol <= r``.

**Divergence**: the divergence box is the bounding box of ``X``, the start and the origin,
``DIVERGENCE_FACTOR`` times as large about its centre.  A run that *ends* outside it diverged.
A state may leave it for a while and come back (one Euler step of the unbounded nominal law
near ``{b = 0}`` can jump tens of units, and the next brings it back), so the loop stops only
when the state leaves the far larger escape box, ``ESCAPE_FACTOR`` times the same bounding box:
then it has diverged, and going on would only overflow.
"""
from __future__ import annotations

import numpy as np

from . import loop_codes
from .errors import SSMCError

#: The convergence radius as a fraction of the distance from the origin to ``X``.
CONVERGENCE_FRACTION = 0.1
#: The divergence box: the bounding box of ``X``, ``x0`` and 0, scaled by this factor.
DIVERGENCE_FACTOR = 10.0
#: The escape box, where the loop stops a run as diverged: the same box scaled by this factor.
ESCAPE_FACTOR = 1000.0

#: The verdicts, by code (the codes of :meth:`ssmc.batch.BatchResult.verdict`).
#: "filter infeasible": a safety filter's constraint was active where no input can meet it
#: (:mod:`ssmc.filters`).
VERDICTS = ("safe and converged", "entered D", "safe, not converged", "numerical failure", "diverged",
            "filter infeasible")
SAFE_CONVERGED, ENTERED_D, NOT_CONVERGED, NUMERICAL_FAILURE, DIVERGED, FILTER_INFEASIBLE = range(6)


def convergence_radius(region):
    """``CONVERGENCE_FRACTION * dist(0, [X])`` for a box ``X`` (see module docstring).

    Parameters
    ----------
    region : Region
        ``X``, a box.

    Returns
    -------
    float

    Raises
    ------
    SSMCError
        When ``X`` is not a box, or its closure contains the origin.
    """
    b = region.require_box("the convergence radius (a fraction of dist(0, X))")
    nearest = np.clip(0.0, b[:, 0], b[:, 1])
    d = float(np.linalg.norm(nearest))
    if not d > 0:
        raise SSMCError(f"{region.name}: its closure contains the origin, so no convergence radius can be "
                        "tied to dist(0, X); the construction needs X to exclude the origin")
    return CONVERGENCE_FRACTION * d


def divergence_box(region, x0, factor=DIVERGENCE_FACTOR):
    """``(lo, hi)``: the bounding box of ``X``, ``x0`` and the origin, ``factor`` times as large
    about its centre (each half-width at least half the largest, so a flat box is not
    degenerate).  ``factor=ESCAPE_FACTOR`` gives the escape box.

    Parameters
    ----------
    region : Region
        ``X``, a box.
    x0 : array_like
        The start.
    factor : float, optional
        The scale (default :data:`DIVERGENCE_FACTOR`).

    Returns
    -------
    lo, hi : numpy.ndarray
        The box's corners, shape (n,) each.

    Raises
    ------
    SSMCError
        When ``X`` is not a box.
    """
    b = region.require_box("the divergence box (around X and x0)")
    x0 = np.asarray(x0, dtype=float)
    lo = np.minimum(np.minimum(b[:, 0], x0), 0.0)
    hi = np.maximum(np.maximum(b[:, 1], x0), 0.0)
    c = 0.5 * (lo + hi)
    h = np.maximum(0.5 * (hi - lo), 0.5 * float(np.max(hi - lo)))
    return c - factor * h, c + factor * h


def outside(box, x):
    """Whether the states ``x`` (..., n) lie outside the box ``(lo, hi)``.

    Parameters
    ----------
    box : tuple of numpy.ndarray
        ``(lo, hi)``, as :func:`divergence_box` returns.
    x : array_like
        States, shape (..., n).

    Returns
    -------
    numpy.ndarray of bool
        Shape (...): True where some coordinate is ``<= lo`` or ``>= hi``.
    """
    lo, hi = box
    x = np.asarray(x, dtype=float)
    return ~np.all((x > lo) & (x < hi), axis=-1)


#: A run whose state moved by at most this fraction of its final distance from the origin over
#: the last tenth of the run is at rest there: stalled, never converged.
STALL_FRACTION = 0.01
#: ... unless it ended within this fraction of the convergence radius of the origin itself.
AT_ORIGIN = 1e-6


def stalled(final_norm, tail_moved, radius):
    """Whether runs came to rest away from the origin (see :data:`STALL_FRACTION`).

    Parameters
    ----------
    final_norm : array_like
        ``||x||`` at the end of each run.
    tail_moved : array_like
        How far each state moved over the last tenth of its run.
    radius : float
        The convergence radius.

    Returns
    -------
    numpy.ndarray of bool
        True where ``tail_moved <= STALL_FRACTION * final_norm`` and
        ``final_norm > AT_ORIGIN * radius``.
    """
    final_norm = np.asarray(final_norm, dtype=float)
    tail_moved = np.asarray(tail_moved, dtype=float)
    return (tail_moved <= STALL_FRACTION * final_norm) & (final_norm > AT_ORIGIN * radius)


def classify(status, entered, final_norm, radius, ended_outside=False, tail_moved=None):
    """The verdict code (index into :data:`VERDICTS`) of one run, or of arrays of runs.

    ``ended_outside``: the final state lies outside the divergence box (:func:`outside`).
    ``tail_moved``: how far the state moved over the last tenth of the run; a run that ends
    within the convergence radius but at rest away from the origin (:func:`stalled`) is "safe,
    not converged", whatever the radius.

    Parameters
    ----------
    status : int or array_like
        The loop's status code(s) (:mod:`ssmc.loop_codes`).
    entered : bool or array_like
        Whether the run entered ``D``: its verdict is "entered D", whatever else.
    final_norm : float or array_like
        ``||x||`` at the end.
    radius : float
        The convergence radius (:func:`convergence_radius`).
    ended_outside : bool or array_like, optional
        As above (default False).
    tail_moved : float or array_like, optional
        As above (default: no stall test).

    Returns
    -------
    int or numpy.ndarray of int
        An int for one run, an array for arrays of runs.
    """
    status = np.asarray(status)
    entered = np.asarray(entered, dtype=bool)
    final_norm = np.asarray(final_norm, dtype=float)
    rest = False if tail_moved is None else stalled(final_norm, tail_moved, radius)
    v = np.where((final_norm <= radius) & ~np.asarray(rest, dtype=bool), SAFE_CONVERGED, NOT_CONVERGED)
    v = np.where((status == loop_codes.STATUS_DIVERGED) | np.asarray(ended_outside, dtype=bool), DIVERGED, v)
    v = np.where((status == loop_codes.STATUS_NONFINITE) | (status == loop_codes.STATUS_SINGULAR), NUMERICAL_FAILURE, v)
    v = np.where(status == loop_codes.STATUS_INFEASIBLE, FILTER_INFEASIBLE, v)
    v = np.where(entered, ENTERED_D, v)
    return v if v.ndim else int(v)
