"""The nominal law in continuous time: ``a = grad W0 . f``, ``b = grad W0 . g`` and the Sontag-like ``u_nom`` (Section IV, eq. (12)) at points, and the loop with ``u_nom`` regularised near ``b = 0``.

The Sontag-like law is written once, as :func:`ssmc.loop_template.sontag_numerator`.  The
Filippov solution of the same loop, which slides on ``{b = 0, a > 0}``, is
:func:`ssmc.filippov.nominal_filippov`.
"""
from __future__ import annotations

import math

import numpy as np
import sympy as sp

from .loop_template import sontag_numerator
from .symbolic import Split, SplitFunction, lambdify
from .errors import SSMCError
from .systems import t as t_symbol


class Branches:
    """Fast scalar evaluation of a list of Split expressions (inner in X if finite, else outer).

    Parameters
    ----------
    splits : list of Split
        The expressions, evaluated together: a call returns the list of their values at a point.
    states : sequence of sympy.Symbol
        The states they depend on.
    region : Region
        ``X``, where the inner expressions hold.
    """

    def __init__(self, splits, states, region):
        self.states = tuple(states)
        self._in = lambdify(self.states, [s.inner for s in splits], "math")
        self._out = lambdify(self.states, [s.outer for s in splits], "math")
        self._reg = lambdify(self.states, list(region.constraints), "math")

    def __call__(self, x):
        if all(c < 0 for c in self._reg(*x)):
            try:
                v = self._in(*x)
                if all(math.isfinite(e) for e in v):
                    return v
            except (OverflowError, ZeroDivisionError, ValueError):
                pass
        return self._out(*x)


def lie_splits(ex):
    """``a``, ``b_j`` and the gradient of each ``b_j``, as Split expressions (W0 is piecewise).

    Parameters
    ----------
    ex : Problem
        The problem.

    Returns
    -------
    a : Split
        ``grad W0 . f``.
    bs : list of Split
        ``b_j = grad W0 . g_j``, one per input.
    gb : list of Split
        The gradient (a 1 x n matrix) of each ``b_j``.
    """
    E, S = ex.energy, ex.system
    st = S.states
    G = E.grad
    a = G.map(lambda M: (M * S.f)[0])
    bs = [G.map(lambda M, j=j: (M * S.g[:, j])[0]) for j in range(S.m)]
    gb = [Split(sp.Matrix([b.inner]).jacobian(st), sp.Matrix([b.outer]).jacobian(st)) for b in bs]
    return a, bs, gb


def nominal_fields(ex, points, gamma=None):
    """``a``, ``b`` (shape (..., m)) and ``u_nom`` (shape (..., m)) at ``points`` (..., n).

    ``u_nom = -(a + sqrt(a^2 + gamma |b|^4)) / |b|^2 b`` where ``b != 0`` and 0 elsewhere (the
    paper's eq. for ``u_nom``, in the cancellation-free form of the simulator).  Also returns
    ``W0dot = a + b . u_nom``.

    Parameters
    ----------
    ex : Problem
        The problem.
    points : array_like
        Shape (..., n).
    gamma : float, optional
        The ``gamma`` of ``u_nom`` (default: the problem's).

    Returns
    -------
    dict
        ``"a"`` (shape (...)), ``"b"`` and ``"u_nom"`` (shape (..., m)) and ``"W0dot"`` (shape (...)).

    Notes
    -----
    ``u_nom`` is eq. (12) of the paper.
    """
    gamma = ex.gamma if gamma is None else float(gamma)
    E, S = ex.energy, ex.system
    pts = np.asarray(points, dtype=float)
    lead = pts.shape[:-1]
    flat = pts.reshape(-1, S.n)
    af = SplitFunction(E.grad.map(lambda G: G * S.f), S.states, E.region)
    bf = SplitFunction(E.grad.map(lambda G: G * S.g), S.states, E.region)
    a = af(flat).reshape(len(flat))
    b = bf(flat).reshape(len(flat), S.m)
    bb = np.sum(b * b, axis=1)
    coef = np.zeros(len(flat))
    for i in np.flatnonzero(bb > 0):
        coef[i] = -sontag_numerator(float(a[i]), float(bb[i]), gamma) / bb[i]
    u = coef[:, None] * b
    wdot = a + np.sum(b * u, axis=1)
    return {"a": a.reshape(lead), "b": b.reshape(lead + (S.m,)), "u_nom": u.reshape(lead + (S.m,)),
            "W0dot": wdot.reshape(lead)}



def nominal_regularized(ex, x0, horizon, eps, *, disturbance=True, rtol=1e-8, atol=1e-10, samples=2001):
    """The nominal loop with ``u_nom`` regularised near ``b = 0``, by an implicit adaptive solver.

    ``u_eps = -N(a, b) b / (b^2 + eps^2)``, with the numerator ``N`` of the Sontag-like law
    (:func:`~ssmc.loop_template.sontag_numerator`), equals the Sontag-like law up to
    a factor ``b^2/(b^2 + eps^2)`` and is bounded by ``~ a/eps``; the closed loop is then an
    ordinary (stiff) ODE, integrated with Radau.  As ``eps -> 0`` its solutions approach the
    Filippov solution of :func:`ssmc.filippov.nominal_filippov`: an independent check of that reference.
    Single input, ``Delta_g = 0``.

    Parameters
    ----------
    ex : Problem
        A single-input problem with ``Delta_g = 0``.
    x0 : array_like
        The start.
    horizon : float
        The final time.
    eps : float
        The regularisation.
    disturbance : bool, optional
        Whether ``delta(t)`` acts (default True).
    rtol, atol : float, optional
        Radau's tolerances (default ``1e-8``, ``1e-10``).
    samples : int, optional
        The number of equally spaced output times (default 2001).

    Returns
    -------
    t : numpy.ndarray
        ``samples`` times from 0 to ``horizon``.
    x : numpy.ndarray
        The states there, shape (samples, n).

    Raises
    ------
    SSMCError
        For a problem that is not single-input with ``Delta_g = 0``.
    RuntimeError
        When the solver fails.
    """
    S = ex.system
    if S.m != 1 or any(v != 0 for v in S.Delta_g):
        raise SSMCError("nominal_regularized: implemented for one input and Delta_g = 0 (Example 2)")
    a_s, (b_s,), _ = lie_splits(ex)
    ev = Branches([a_s, b_s], S.states, ex.energy.region)
    ff = lambdify(S.states, list(S.f), "math")
    gf = lambdify(S.states, list(S.g[:, 0]), "math")
    df = lambdify((t_symbol,) + tuple(S.states), S.delta[0], "math")
    gamma, e2 = float(ex.gamma), float(eps) ** 2

    def rhs(t, x):
        a, b = ev(x)
        bb = b * b
        u = -sontag_numerator(a, bb, gamma) * b / (bb + e2) if bb > 0.0 else 0.0
        u += df(t, *x) if disturbance else 0.0
        f, g = ff(*x), gf(*x)
        return [f[i] + g[i] * u for i in range(S.n)]

    from scipy.integrate import solve_ivp
    sol = solve_ivp(rhs, (0.0, float(horizon)), np.asarray(x0, dtype=float), method="Radau", rtol=rtol, atol=atol,
                    dense_output=True)
    if sol.status != 0:
        raise RuntimeError(f"nominal_regularized: the solver failed: {sol.message}")
    tt = np.linspace(0.0, float(horizon), samples)
    return tt, sol.sol(tt).T
