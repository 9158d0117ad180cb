"""Newton projection of points onto the zero set ``{fun = 0}`` of a numeric function.

One routine, :func:`project_to_zero_set`, moves points onto a zero set: the crossings of
``{sigma = 0}`` with ``dX`` and the seeds of the checks (Gauss-Newton), the vertices of the traced
curve ``{sigma = 0}`` and single points of an arc (Newton along ``grad sigma``), the zeros of
``grad B . g`` and of ``grad W0 . g``.  Its options keep each use's own arithmetic (the step, when
it stops, what happens to a point that does not converge), so that every result stays the one it
has always been, bit for bit.
"""
from __future__ import annotations

import numpy as np

from .digits import rounded
from .errors import SSMCError

#: The steps of :func:`project_to_zero_set`.
STEPS = ("pinv", "gradient", "gradient-point")
#: When :func:`project_to_zero_set` stops.
STOPS = ("fixed", "after", "before")
#: What :func:`project_to_zero_set` does with a point that does not converge.
FAILED = ("drop", "restore", "raise")


def _fd_jacobian(fun, x, h=1e-7):
    F0 = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
    J = np.empty((len(x), F0.shape[1], x.shape[1]))
    for j in range(x.shape[1]):
        xp = x.copy()
        step = h * np.maximum(1.0, np.abs(x[:, j]))
        xp[:, j] += step
        J[:, :, j] = (np.asarray(fun(xp), dtype=float).reshape(len(x), -1) - F0) / step[:, None]
    return J


def _newton_step(step, F, J, tol):
    """``(delta, ok, converged)`` at the points of values ``F`` (k, m) and Jacobians ``J`` (k, m, n).

    ``delta`` is the step to subtract (zero where not ``ok``), ``ok`` the points that can step and
    ``converged`` the points already on the zero set, each in the arithmetic of ``step``."""
    if step == "pinv":
        ok = np.all(np.isfinite(F), axis=1) & np.all(np.isfinite(J), axis=(1, 2))
        delta = np.zeros((len(F), J.shape[2]))
        delta[ok] = np.einsum("kij,kj->ki", np.linalg.pinv(J[ok]), F[ok])
        with np.errstate(invalid="ignore"):
            converged = np.linalg.norm(F, axis=1) < tol
        return delta, ok, converged
    s, g = F[:, 0], J[:, 0, :]
    if step == "gradient":
        gg = np.sum(g * g, axis=1)
        ok = np.isfinite(s) & (gg > 0)
        delta = np.where(ok[:, None], (s / np.where(ok, gg, 1.0))[:, None] * g, 0.0)
        with np.errstate(invalid="ignore"):
            converged = np.abs(s) <= tol * np.maximum(1.0, np.sqrt(gg))
        return delta, ok, converged
    # "gradient-point": each point on its own, unguarded (a zero or non-finite gradient gives a
    # non-finite step, and the point does not converge)
    gg = np.array([float(r @ r) for r in g])
    delta = s[:, None] * g / gg[:, None]
    norms = np.array([float(np.linalg.norm(r)) for r in g])
    converged = np.abs(s) <= tol * np.maximum(1.0, norms)
    return delta, np.ones(len(F), dtype=bool), converged


def project_to_zero_set(fun, jac, seeds, *, tol=1e-10, iters=30, step="pinv", stop="fixed", failed="drop",
                        max_move=None):
    """Newton projection of ``seeds`` (k, n) onto ``{fun = 0}``.

    Parameters
    ----------
    fun : callable
        ``fun(points)`` returns the (k, m) values at (k, n) points.
    jac : callable or None
        ``jac(points)`` returns the (k, m, n) Jacobians; ``None``: forward differences.
    seeds : array_like
        The (k, n) starting points.
    tol : float, optional
        The convergence tolerance: ``||fun|| < tol`` for ``step="pinv"``, ``|fun| <= tol
        max(1, ||grad fun||)`` for the gradient steps.
    iters : int, optional
        The most steps taken.
    step : {"pinv", "gradient", "gradient-point"}, optional
        ``"pinv"``: Gauss-Newton, ``x - pinv(J) F`` (any ``m``); a point with a non-finite value
        or Jacobian cannot step.  ``"gradient"`` (``m = 1``): ``x - (s / ||g||^2) g`` with
        ``||g||^2`` the row sums of ``g * g``; a point with a non-finite ``s`` or a zero gradient
        cannot step.  ``"gradient-point"`` (``m = 1``): ``x - s g / (g . g)``, each point's dot
        product on its own, unguarded.
    stop : {"fixed", "after", "before"}, optional
        ``"fixed"``: ``iters`` steps.  ``"after"``: stop after the step from points that had all
        converged (among those that can step).  ``"before"``: stop, without stepping, as soon as
        every point has converged.
    failed : {"drop", "restore", "raise"}, optional
        ``"drop"``: a point that cannot step is dropped, and only the points with ``||fun|| <
        tol`` at the end are returned.  ``"restore"``: a point that cannot step stays where it
        is, and a point that ends non-finite or moved by more than ``max_move`` goes back to its
        seed.  ``"raise"``: :class:`~ssmc.errors.SSMCError` unless the stopping rule was met.
    max_move : float, optional
        The largest move of a point for ``failed="restore"`` (default: no limit).

    Returns
    -------
    numpy.ndarray
        The projected points: the converged ones for ``failed="drop"``, one per seed otherwise.

    Raises
    ------
    SSMCError
        With ``failed="raise"``, when the points have not converged after ``iters`` steps.
    """
    if step not in STEPS or stop not in STOPS or failed not in FAILED:
        raise SSMCError(f"project_to_zero_set: step in {STEPS}, stop in {STOPS}, failed in {FAILED}; "
                        f"got {step!r}, {stop!r}, {failed!r}")
    if jac is None:
        def jac(p):
            return _fd_jacobian(fun, p)
    x = np.array(seeds, dtype=float, copy=True)
    start = x.copy()
    done = False
    for _ in range(iters):
        F = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
        J = np.asarray(jac(x), dtype=float).reshape(len(x), F.shape[1], x.shape[1])
        if failed == "drop" and step == "pinv":
            ok = np.all(np.isfinite(F), axis=1) & np.all(np.isfinite(J), axis=(1, 2))
            x, F, J = x[ok], F[ok], J[ok]
            if len(x) == 0:
                return x
        delta, ok, converged = _newton_step(step, F, J, tol)
        if stop == "before" and np.all(converged):
            done = True
            break
        if failed == "drop":
            x, delta, converged, ok = x[ok], delta[ok], converged[ok], ok[ok]
            if len(x) == 0:
                return x
        x = x - delta
        if stop == "after" and np.all(converged[ok]):
            done = True
            break
    if failed == "drop":
        F = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
        return x[np.all(np.isfinite(F), axis=1) & (np.linalg.norm(F, axis=1) < tol)]
    if failed == "raise" and not done:
        F = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
        raise SSMCError(f"project_to_zero_set: no convergence from {rounded(x[0] if len(x) == 1 else x, 6)} "
                        f"after {iters} steps (fun = {rounded(F[:, 0] if len(x) > 1 else F[0, 0], 3)})")
    if failed == "restore":
        moved = np.linalg.norm(x - start, axis=1)
        bad = ~np.all(np.isfinite(x), axis=1) | (moved > (np.inf if max_move is None else max_move))
        x[bad] = start[bad]
    return x
