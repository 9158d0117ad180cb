"""Automatic design of the planned transient ``phi`` (the paper picks ``beta`` by hand).

The family is the paper's, written for any number of inputs::

    phi(t) = alpha (1 + cos t) + beta sin t,   alpha = sigma(x0)/2,   beta = -r alpha,

so that P.2 holds exactly (``phi(0) = sigma(x0)``) and every component vanishes at the same
first zero ``t_f = 2 atan(1/r)`` for ``r > 0`` (``t_f = pi`` for ``r <= 0``), which gives P.3.
For one input ``beta`` is the paper's parameter; the scan is over ``beta``.

The design maximises the smallest barrier margin (signed distance to ``dD``) over the reaching
phase ``[0, t_f]`` of the simulated closed loop with the robust controller: a coarse scan
followed by a bounded golden-section refinement.  If no member of the family keeps the
reaching phase out of ``D``, :class:`DesignError` says so; nothing unsafe is returned.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from .control import RobustController
from .simulate import simulate
from .systems import SSMCWarning
from .transient import TrigTransient


class DesignError(ValueError):
    """No member of the family gives a safe reaching phase."""


@dataclass
class TransientDesign:
    phi: TrigTransient
    beta: np.ndarray
    margin: float
    tf: float
    scanned: np.ndarray       # (k, 2): beta (first component) and margin of the scan
    paper_beta: float | None = None
    paper_margin: float | None = None


def family(sigma0, beta):
    """``alpha (1 + cos t) + beta sin t`` with ``alpha = sigma0 / 2``."""
    s0 = np.atleast_1d(np.asarray(sigma0, dtype=float))
    b = np.broadcast_to(np.asarray(beta, dtype=float), s0.shape)
    return TrigTransient(s0 / 2, s0 / 2, b, label="auto")


def reaching_margin(example, x0, phi, dt=None, disturbance=True):
    """Smallest barrier margin over ``[0, t_f]`` with the robust controller and ``phi``."""
    dt = example.dt if dt is None else dt
    ctrl = RobustController(phi, q=example.q, gamma=example.gamma)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(example.manifold, ctrl, x0, phi.tf, dt=dt, disturbance=disturbance, check_phi=False)
    return tr.summary.min_barrier_margin


def auto_transient(example, x0, *, beta_range=(-10.0, 10.0), scan=41, dt=None, disturbance=True, tol=1e-3):
    """Choose ``beta`` to maximise the reaching-phase margin from ``x0``.

    Returns a :class:`TransientDesign` (with the paper's ``beta`` and its margin when ``x0`` is
    one of the paper's initial conditions).  Raises :class:`DesignError` if the best margin is
    not positive.
    """
    s0 = example.manifold.sigma_at(x0)
    if np.allclose(s0, 0):
        raise DesignError("x0: sigma(x0) = 0, so x0 is already on the manifold; no transient is needed")
    lo, hi = (float(v) for v in beta_range)
    if not lo < hi:
        raise ValueError(f"beta_range: need lo < hi, got {beta_range}")
    direction = s0 / 2 / np.linalg.norm(s0 / 2)  # beta = b * alpha/||alpha|| keeps a common zero for m > 1

    def margin_of(b):
        phi = family(s0, b * direction if len(s0) > 1 else b)
        return reaching_margin(example, x0, phi, dt, disturbance)

    grid = np.linspace(lo, hi, scan)
    vals = np.array([margin_of(b) for b in grid])
    top = vals.max()
    # a plateau (margin attained at x0 itself, whatever beta) is common: among near-best betas
    # take the smallest |beta|, the gentlest transient; refine only an isolated maximum
    near = np.flatnonzero(vals >= top - tol)
    i = int(near[np.argmin(np.abs(grid[near]))])
    best_b, best_m = grid[i], vals[i]
    if len(near) == 1:
        a, c = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        res = optimize.minimize_scalar(lambda b: -margin_of(b), bounds=(a, c), method="bounded",
                                       options={"xatol": tol})
        if -res.fun > best_m:
            best_b, best_m = float(res.x), float(-res.fun)
    if not best_m > 0:
        raise DesignError(f"phi: no beta in [{lo:g}, {hi:g}] keeps the reaching phase out of D from x0 = "
                          f"{np.asarray(x0, dtype=float).tolist()} (best margin {best_m:.3g} at beta = {best_b:.4g})")
    beta = best_b * direction if len(s0) > 1 else np.array([best_b])
    phi = family(s0, beta)
    pb = pm = None
    key = tuple(np.round(np.asarray(x0, dtype=float), 12))
    for k, p in example.transients.items():
        if np.allclose(k, key) and len(p.c) == 1:
            pb = float(p.c[0])
            pm = reaching_margin(example, x0, p, dt, disturbance)
    return TransientDesign(phi=phi, beta=np.atleast_1d(beta), margin=float(best_m), tf=phi.tf,
                           scanned=np.column_stack([grid, vals]), paper_beta=pb, paper_margin=pm)
