"""The ideal sliding motion ``sigma(t) = phi(t)`` of the robust loop: the continuous-time solution its Euler runs approximate when P.2 holds.

:func:`sliding_reference` integrates the equivalent-control dynamics of Theorem 1's proof from
the generated module's ``dyn`` and ``evaluate``; :func:`state_error` measures a run against it.
"""
from __future__ import annotations

import numpy as np

from . import codegen, digits
from .errors import check_finite_vector, SSMCError


def sliding_reference(manifold, phi, x0, horizon, *, rtol=1e-11, atol=1e-12, method="DOP853"):
    """The ideal sliding motion ``sigma(x(t)) = phi(t)`` from ``x0`` (P.2 must hold).

    With ``sigma`` held on ``phi`` the equivalent control gives (Theorem 1's proof)

        x' = (I - g g0^{-1} d sigma/dx) f + g g0^{-1} phi'(t),

    which depends neither on ``delta`` nor on ``Delta_g``: it is the continuous-time (Filippov)
    solution of the robust loop when the sliding mode exists from ``t = 0``.  ``f``, ``g`` and
    ``d sigma/dx`` come from the generated module's ``dyn`` and ``evaluate``.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    phi : TrigTransient
        The planned transient; ``phi(0)`` must equal ``sigma(x0)``.
    x0 : array_like
        The start.
    horizon : float
        The final time.
    rtol, atol : float, optional
        The tolerances of ``scipy.integrate.solve_ivp``.
    method : str, optional
        Its method (default ``"DOP853"``).

    Returns
    -------
    scipy.integrate OdeResult
        The ``solve_ivp`` solution, with ``dense_output``.

    Raises
    ------
    SSMCError
        When P.2 fails (``phi(0) != sigma(x0)``), or for a bad ``x0``.
    """
    x0 = digits.perturbed(check_finite_vector(x0, manifold.system.n, "x0"))   # (ssmc.digits)
    s0 = manifold.sigma_at(x0)
    if not np.allclose(s0, phi(0.0), rtol=0, atol=1e-9 * max(1.0, float(np.abs(s0).max()))):
        raise SSMCError(f"phi: phi(0) = {phi(0.0).tolist()} differs from sigma(x0) = {s0.tolist()}; "
                         "the ideal sliding motion starts on phi only when P.2 holds")
    mod = codegen.load(manifold, "numba")
    n, m = manifold.system.n, manifold.system.m
    dy = np.zeros(mod.DY_SIZE)
    e = np.zeros(mod.E_SIZE)

    def field(t, x):
        x = np.ascontiguousarray(x, dtype=float)
        mod.dyn(float(t), x, dy)
        mod.evaluate(x, e)
        f = dy[:n].copy()
        g = dy[n:n + n * m].reshape(n, m)
        J = e[2 + n + m:2 + n + m + m * n].reshape(m, n)
        g0 = J @ g
        return f - g @ np.linalg.solve(g0, J @ f - phi.derivative(t))

    # phi' jumps at t_f: integrate the two pieces separately
    pieces = [(0.0, min(phi.tf, horizon))] + ([(phi.tf, horizon)] if horizon > phi.tf else [])
    sols = []
    y = x0
    for a, b in pieces:
        from scipy.integrate import solve_ivp
        sol = solve_ivp(field, (a, b), y, method=method, rtol=rtol, atol=atol, dense_output=True)
        if sol.status != 0:
            raise RuntimeError(f"sliding reference: {sol.message}")
        sols.append(sol)
        y = sol.y[:, -1]
    return _Piecewise(sols)


class _Piecewise:
    """Dense output of consecutive ``solve_ivp`` solutions."""

    def __init__(self, sols):
        self.sols = sols
        self.t_end = float(sols[-1].t[-1])

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((len(t), self.sols[0].y.shape[0]))
        for k, sol in enumerate(self.sols):
            lo = sol.t[0]
            mask = t >= lo if k else np.ones(len(t), bool)
            if np.any(mask):
                out[mask] = sol.sol(np.minimum(t[mask], sol.t[-1])).T
        return out

    @property
    def nfev(self):
        return int(sum(s.nfev for s in self.sols))


def state_error(tr, reference):
    """``max_t ||x(t) - x_ref(t)||`` over the recorded samples of ``tr`` (``reference`` from
    :func:`sliding_reference`).

    Parameters
    ----------
    tr : Trajectory
        The run.
    reference : callable
        ``reference(t)``: the reference states at the times ``t``.

    Returns
    -------
    float
    """
    return float(np.linalg.norm(tr.x - reference(tr.t), axis=1).max())

