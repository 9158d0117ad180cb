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

from .control import RobustController
from .simulation import simulate
from .errors import SSMCError, SSMCWarning
from .transient import TrigTransient
from .digits import rounded


class DesignError(SSMCError):
    """No member of the family gives a safe design (an :class:`~ssmc.errors.SSMCError`)."""


@dataclass
class TransientDesign:
    """A planned transient chosen by :func:`auto_transient` or :func:`reaching_design`.

    Attributes
    ----------
    phi : TrigTransient
        The chosen transient.
    beta : ndarray
        Its ``beta`` (one per input).
    margin : float
        The smallest barrier margin of the reaching phase ``[0, t_f]``.
    tf : float
        ``phi``'s first zero.
    scanned : ndarray, shape (k, 2)
        ``beta`` (first component) and the reaching margin of every scanned candidate.
    paper_beta, paper_margin : float, optional
        The paper's ``beta`` for this start and its margin, when the paper gives one.
    verified : list of Summary, optional
        The whole run at ``dt`` and at ``dt/2`` (``auto_transient`` only).
    """

    phi: TrigTransient
    beta: np.ndarray
    margin: float
    tf: float
    scanned: np.ndarray       # (k, 2): beta (first component) and margin of the scan
    paper_beta: float | None = None
    paper_margin: float | None = None
    verified: list | None = None   # the Summaries of the whole run at dt and dt/2


def family(sigma0, beta):
    """``alpha (1 + cos t) + beta sin t`` with ``alpha = sigma0 / 2``.

    Parameters
    ----------
    sigma0 : float or array_like
        ``sigma(x0)``, one value per component.
    beta : float or array_like
        ``beta``, one value or one per component.

    Returns
    -------
    TrigTransient
        Labelled ``"auto"``.
    """
    s0 = np.atleast_1d(np.asarray(sigma0, dtype=float))
    b = np.broadcast_to(np.asarray(beta, dtype=float), s0.shape)
    return TrigTransient(s0 / 2, s0 / 2, b, label="auto")


def reaching_margin(example, x0, phi, dt=None, disturbance=True):
    """Smallest barrier margin over ``[0, t_f]`` with the robust controller and ``phi``.

    Parameters
    ----------
    example : Problem
        The problem (its manifold, ``q`` and ``gamma``).
    x0 : array_like
        The start.
    phi : TrigTransient
        The planned transient; the run lasts ``phi.tf``.
    dt : float, optional
        The Euler step (default: the example's).
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True).

    Returns
    -------
    float
        ``Summary.min_barrier_margin`` of the run (SSMCWarnings silenced, no check at ``dt/2``).

    Raises
    ------
    SSMCError
        When the run is refused (:func:`ssmc.simulation.simulate`), e.g. for an ``x0`` in the
        closure of ``D``.
    """
    dt = example.dt if dt is None else dt
    ctrl = RobustController(phi, q=example.q, gamma=example.gamma)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(example.manifold, ctrl, x0, phi.tf, dt=dt, disturbance=disturbance, check_phi=False, step_check=False)
    return tr.summary.min_barrier_margin


def reaching_design(example, x0, *, beta_range=(-10.0, 10.0), scan=41, dt=None, disturbance=True, tol=1e-3):
    """The member of the paper's family (one input) with the best reaching-phase margin from
    ``x0``: a scan of ``beta`` and a bounded refinement of an isolated maximum.

    This certifies the reaching phase ``[0, t_f]`` only, and from a start inside ``F`` the run
    after ``t_f`` may still enter ``D`` (the book's chapter 9 shows one).  It is the first
    step of :func:`auto_transient`, which also refuses such starts and verifies the whole run;
    use that.

    Parameters
    ----------
    example : Problem
        The problem; a single-input system.
    x0 : array_like
        The start, off the manifold.
    beta_range, scan, dt, disturbance, tol
        As for :func:`auto_transient`.

    Returns
    -------
    TransientDesign
        The best member and its reaching margin, which says whether its reaching phase stays
        out of ``D`` (``verified`` is ``None``).

    Raises
    ------
    DesignError
        For a start on the manifold.
    SSMCError
        For a system with more than one input, or bad arguments.
    """
    dt = example.dt if dt is None else float(dt)
    s0 = example.manifold.sigma_at(x0)
    if len(s0) != 1:
        raise SSMCError(f"x0: reaching_design scans the one-input family; the system has m = {len(s0)}")
    if np.allclose(s0, 0):
        raise DesignError("x0: sigma(x0) = 0, so x0 is already on the manifold; no transient is needed")
    lo, hi = (float(v) for v in beta_range)
    if not lo < hi:
        raise SSMCError(f"beta_range: need lo < hi, got {beta_range}")

    def margin_of(b):
        return reaching_margin(example, x0, family(s0, b), dt, disturbance)
    grid = np.linspace(lo, hi, scan)
    vals = np.array([margin_of(b) for b in grid])
    near = np.flatnonzero(vals >= vals.max() - tol)
    i = int(near[np.argmin(np.abs(grid[near]))])
    best_b, best_m = grid[i], vals[i]
    if len(near) == 1:
        a, c = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        from scipy import optimize
        res = optimize.minimize_scalar(lambda b: -margin_of(b), bounds=(a, c), method="bounded",
                                       options={"xatol": tol})
        if -res.fun > best_m:
            best_b, best_m = float(res.x), float(-res.fun)
    phi = family(s0, best_b)
    return TransientDesign(phi=phi, beta=np.array([best_b]), margin=float(best_m), tf=phi.tf,
                           scanned=np.column_stack([grid, vals]))


def _verify(example, x0, phi, dt, disturbance, horizon):
    """The whole run with ``phi`` at ``dt`` and ``dt/2``: ``(ok, [summary at dt, at dt/2])``."""
    ctrl = RobustController(phi, q=example.q, gamma=example.gamma)
    out = []
    for h in (dt, dt / 2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SSMCWarning)
            tr = simulate(example.manifold, ctrl, x0, horizon, dt=h, disturbance=disturbance, check_phi=False,
                          record_every=max(1, int(round(1e-4 / h))), step_check=False)
        out.append(tr.summary)
    return all(s.verdict == "safe and converged" for s in out), out


def auto_transient(example, x0, *, beta_range=(-10.0, 10.0), scan=41, dt=None, disturbance=True, tol=1e-3,
                   horizon=None, ratio_max=4.0, grid=9):
    """Choose the transient from ``x0``: safe over the whole run, at ``dt`` and at ``dt/2``.

    Candidates come from the family of the module docstring.  For one input, ``beta`` is
    scanned over ``beta_range`` (``scan`` points, then a bounded refinement of an isolated
    maximum), ranked by the reaching-phase margin.  For ``m > 1`` the candidates are
    ``beta = b alpha / ||alpha||`` (``b`` scanned over ``beta_range``: every component shares
    its first zero) and, so that the transient can detour round ``D``, ``beta_j = r_j alpha_j``
    with each ``r_j`` in ``[0, ratio_max]`` on a ``grid^m`` grid: then every component vanishes
    first at ``t_f = pi`` whatever the ``r_j`` (``alpha_j (1 + cos t) + beta_j sin t =
    2 cos(t/2) (alpha_j cos(t/2) + beta_j sin(t/2))``), so ``beta`` need not be parallel to
    ``alpha``.

    A candidate is returned only when the whole run (``horizon``, default the example's) is
    ``"safe and converged"`` (:mod:`ssmc.verdict`) at ``dt`` *and* at ``dt/2``: the reaching
    margin alone does not certify what happens after ``t_f``.

    Parameters
    ----------
    example : Problem
        The problem (its manifold, ``q``, ``gamma``, ``dt`` and horizon).
    x0 : array_like
        The start; outside ``F`` and ``D0``, and off the manifold.
    beta_range : (float, float), optional
        The interval of ``beta`` (or of ``b`` for ``m > 1``) scanned, ``lo < hi``.
    scan : int, optional
        Points of the scan (default 41).
    dt : float, optional
        The Euler step (default: the example's); the run is verified at ``dt`` and ``dt/2``.
    disturbance : bool, optional
        Design and verify with the disturbance on (default).
    tol : float, optional
        Tolerance of the refinement of ``beta``.
    horizon : float, optional
        The verified run's length (default: the example's).
    ratio_max, grid : float, int, optional
        ``m > 1`` only: the range ``[0, ratio_max]`` of each ``r_j`` and the points per axis.

    Returns
    -------
    TransientDesign
        The chosen ``phi`` with its ``beta``, reaching margin and ``t_f``, the scan, the paper's
        ``beta`` and margin for comparison when there is one, and the verified runs' summaries
        (``verified``).

    Raises
    ------
    DesignError
        For a start inside ``F`` or ``D0`` (Lemma 1 assumes ``x0`` outside ``D0``, and from
        inside ``F`` the reaching phase is not the only risk), a start on the manifold, or when
        no candidate is safe and converged over the whole run at both steps; the message says
        why.
    SSMCError
        For bad arguments (``beta_range`` with ``lo >= hi``, ...).
    """
    dt = example.dt if dt is None else float(dt)
    horizon = example.horizon if horizon is None else float(horizon)
    x0a, s0, lo, hi = _auto_start(example, x0, beta_range)
    m = len(s0)
    direction = s0 / 2 / np.linalg.norm(s0 / 2)  # beta = b * alpha/||alpha|| keeps a common zero for m > 1

    def beta_of(b):
        return b * direction if m > 1 else np.array([b])

    def margin_of(beta):
        return reaching_margin(example, x0, family(s0, beta), dt, disturbance)

    bgrid = np.linspace(lo, hi, scan)
    vals = np.array([margin_of(beta_of(b)) for b in bgrid])
    candidates, i = _scan_candidates(bgrid, vals, beta_of, margin_of, tol)
    if m > 1:
        axes = [np.linspace(0.0, ratio_max, grid)] * m
        for r in np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, m):
            beta = r * s0 / 2
            candidates.append((margin_of(beta), beta))
    preferred = (float(np.abs(beta_of(bgrid[i])).max()), vals[i])
    ok, sums, mg, beta, phi, reasons = _first_verified(example, x0, s0, _ordered(candidates, preferred, tol), dt,
                                                      disturbance, horizon)
    if not ok:
        best_m, best_b = max(candidates, key=lambda c: c[0])
        fam = ("beta parallel to alpha, or beta_j = r_j alpha_j with r_j in [0, %g]" % ratio_max) if m > 1 else \
            f"beta in [{lo:g}, {hi:g}]"
        why = (f"best reaching margin {best_m:.3g} at beta = {rounded(best_b, 4)}" if not best_m > 0 else
               "the safest reaching phases do not give a safe, converged run: " + "; ".join(reasons[:3]))
        raise DesignError(f"phi: no transient of the family ({fam}) gives a run that is safe and converged at dt "
                          f"and dt/2 from x0 = {x0a.tolist()} over {horizon:g} s; {why}. The family is the limit: "
                          "design phi by hand (P.1-P.3) or change the start")
    pb = pm = None
    key = tuple(np.round(x0a, 12))
    for k, p in example.transients.items():
        if np.allclose(k, key) and len(p.c) == 1:
            pb = float(p.c[0])
            pm = reaching_margin(example, x0, p, dt, disturbance)
    return TransientDesign(phi=phi, beta=np.atleast_1d(beta), margin=float(mg), tf=phi.tf,
                           scanned=np.column_stack([bgrid, vals]), paper_beta=pb, paper_margin=pm,
                           verified=sums)


def _auto_start(example, x0, beta_range):
    """Refuse a start :func:`auto_transient` is not for, and a bad ``beta_range``:
    ``(x0 as an array, sigma(x0), lo, hi)``."""
    man = example.manifold
    x0a = np.asarray(x0, dtype=float)
    W0 = float(man.energy.numeric("W0")(x0a))
    if man.region.contains(x0a) and W0 > 0:
        raise DesignError(f"x0: {x0a.tolist()} lies in D0 (W0 = {W0:.4g} > 0); Lemma 1 assumes x0 outside D0")
    if man.F_contains(x0a):
        raise DesignError(f"x0: {x0a.tolist()} lies in F (F = {man.F_kind}); the automatic transient is designed "
                          "for starts outside F, where Lemma 1's reaching phase applies; start outside F")
    s0 = man.sigma_at(x0)
    if np.allclose(s0, 0):
        raise DesignError("x0: sigma(x0) = 0, so x0 is already on the manifold; no transient is needed")
    lo, hi = (float(v) for v in beta_range)
    if not lo < hi:
        raise SSMCError(f"beta_range: need lo < hi, got {beta_range}")
    return x0a, s0, lo, hi


def _scan_candidates(bgrid, vals, beta_of, margin_of, tol):
    """The candidates ``(margin, beta)`` of the scan ``bgrid`` (margins ``vals``), with the
    refined maximum when it is isolated, and the index of the scan's choice."""
    candidates = [(float(v), beta_of(b)) for b, v in zip(bgrid, vals)]
    top = vals.max()
    # a plateau (margin attained at x0 itself, whatever beta) is common: among near-best betas
    # prefer the smallest |beta|, the gentlest transient; refine only an isolated maximum
    near = np.flatnonzero(vals >= top - tol)
    i = int(near[np.argmin(np.abs(bgrid[near]))])
    if len(near) == 1:
        a, c = bgrid[max(i - 1, 0)], bgrid[min(i + 1, len(bgrid) - 1)]
        from scipy import optimize
        res = optimize.minimize_scalar(lambda b: -margin_of(beta_of(b)), bounds=(a, c), method="bounded",
                                       options={"xatol": tol})
        if -res.fun > vals[i]:
            candidates.append((float(-res.fun), beta_of(float(res.x))))
    return candidates, i


def _ordered(candidates, preferred, tol):
    """The candidates in the order they are verified: the scan's choice ``preferred`` (its
    ``max |beta|`` and margin) first, then the best margin, within ``tol`` the gentlest."""
    def rank(c):   # best margin first; within tol of the scan's choice, the gentlest
        mg, beta = c
        return (-(round(mg / tol) * tol), float(np.abs(beta).max()))
    ordered = sorted(candidates, key=rank)
    ordered.sort(key=lambda c: 0 if (abs(c[0] - preferred[1]) < tol and
                                     abs(float(np.abs(c[1]).max()) - preferred[0]) < 1e-12) else 1)
    return ordered


def _first_verified(example, x0, s0, ordered, dt, disturbance, horizon):
    """The first of at most 8 candidates with a positive margin whose whole run is safe and
    converged at ``dt`` and ``dt/2``: ``(ok, summaries, margin, beta, phi, why the others failed)``."""
    tried, reasons, ok, sums = 0, [], False, None
    mg = beta = phi = None
    for mg, beta in ordered:
        if not mg > 0:
            break
        tried += 1
        phi = family(s0, beta)
        ok, sums = _verify(example, x0, phi, dt, disturbance, horizon)
        if ok:
            break
        reasons.append(f"beta = {rounded(beta, 4)}: {sums[0].verdict} at dt, {sums[1].verdict} at dt/2")
        if tried >= 8:
            break
    return ok, sums, mg, beta, phi, reasons
