"""The Filippov solution of the nominal loop of a single-input problem: :func:`nominal_filippov`, which slides on ``{b = 0, a > 0}`` where ``u_nom`` is unbounded, and its result, :class:`FilippovRun`.

The phases are stepped by :class:`ssmc.filippov_solver.FilippovSolver`; here are the
solution's inputs, its verdicts (``D`` entered, the barrier margin along the dense output, the
rise of ``W0`` while sliding) and what they cover.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import digits, metrics
from .errors import check_finite_vector, SSMCError
from .filippov_solver import FILIPPOV_BAND, FilippovSolver


@dataclass
class FilippovRun:
    """The continuous-time nominal closed loop from ``x0`` (see :func:`nominal_filippov`).

    Attributes
    ----------
    x0 : tuple of float
        The initial state.
    t, x : numpy.ndarray
        Sample times (increasing; the solver's accepted steps) and states, shapes ``(N,)`` and
        ``(N, n)``.
    sliding : numpy.ndarray of bool
        Per sample: on ``{b = 0}`` in a sliding phase.
    events : list of tuple
        ``(t, kind, x)`` for every change of phase, in time order: the arrivals on ``{b = 0}``
        (``x`` the state projected onto it), the ends of the sliding phases, the crossings of
        ``{b = 0}`` where it does not attract, and a stop.
    W0 : numpy.ndarray
        ``W0`` at the samples.
    entered_unsafe : bool
        Whether the computed solution enters ``D`` (a sample in ``D``, or a negative margin).
    min_margin, min_margin_time : float
        The smallest barrier margin (:func:`ssmc.metrics.min_margin`) along the solution, and
        when: over the samples, then refined on the dense output of the steps around the
        smallest (so it does not depend on where the steps fall).
    sliding_intervals : list of tuple
        ``(t_start, t_end)`` of every sliding phase.
    max_W0_rise : float
        The largest increase of ``W0`` over one sliding interval (``dW0/dt = a > 0`` there).
    status : str
        ``"finished"`` (computed up to ``horizon``) or ``"stopped"`` (the solution could not be
        continued: see ``stop_phase`` and ``stop_reason``).
    t_end : float
        The last time computed.  Every verdict above covers ``[0, t_end]`` only.
    horizon : float
        The final time asked for.
    stop_phase, stop_reason : str or None
        For a stopped run: the phase it was in (``"regular"`` or ``"sliding"``) and why.
    band : float
        The half-width ``h`` of the band ``|b| <= h`` where an arrival on ``{b = 0}`` is taken.
    """

    x0: tuple
    t: np.ndarray
    x: np.ndarray
    sliding: np.ndarray
    events: list
    W0: np.ndarray
    entered_unsafe: bool
    min_margin: float
    min_margin_time: float
    sliding_intervals: list
    max_W0_rise: float
    status: str = "finished"
    t_end: float = math.nan
    horizon: float = math.nan
    stop_phase: str | None = None
    stop_reason: str | None = None
    band: float = math.nan

    @property
    def safe(self):
        """The solution stays out of ``D`` -- on ``[0, t_end]``, all of it only when finished."""
        return not self.entered_unsafe

    @property
    def finished(self):
        """Whether the solution was computed up to the horizon."""
        return self.status == "finished"

    @property
    def coverage(self):
        """What the verdicts cover, in words: ``"[0, 15]"``, or ``"[0, 3.2] only (stopped ...)"``."""
        if self.finished:
            return f"[0, {self.t_end:g}]"
        return f"[0, {self.t_end:.6g}] only (stopped in the {self.stop_phase} phase: {self.stop_reason})"


def _min_margin_dense(unsafe, T, X, dense):
    """The smallest barrier margin along a solution, and when.

    Over the samples ``X`` at ``T`` (:func:`ssmc.metrics.min_margin`), then over 129 points of
    the dense output of the steps on both sides of the smallest sample, then by a bounded
    scalar minimisation (to 1e-9 s: the margin is quadratic in ``t`` there, so that is exact to
    rounding) around the smallest of those.  ``dense[k]`` is valid on ``[T[k-1], T[k]]``."""
    from scipy.optimize import minimize_scalar

    margin, i = metrics.min_margin(unsafe, X)
    margin, t_best = float(margin), float(T[i])
    lo, hi = float(T[max(i - 1, 0)]), float(T[min(i + 1, len(T) - 1)])
    if not (hi > lo and math.isfinite(margin)):
        return margin, t_best

    def at(t):
        t = np.atleast_1d(t)
        k = np.clip(np.searchsorted(T, t), 1, len(T) - 1)
        return np.array([np.asarray(dense[kk](tk), dtype=float) for kk, tk in zip(k, t)])

    tt = np.linspace(lo, hi, 129)
    m, j = metrics.min_margin(unsafe, at(tt))
    if m < margin:
        margin, t_best = float(m), float(tt[j])
    res = minimize_scalar(lambda t: float(metrics.min_margin(unsafe, at(t))[0]),
                          bounds=(tt[max(j - 1, 0)], tt[min(j + 1, len(tt) - 1)]), method="bounded",
                          options={"xatol": 1e-9})
    if res.fun < margin:
        margin, t_best = float(res.fun), float(res.x)
    return margin, t_best


def nominal_filippov(ex, x0, horizon=None, *, horizon_scale=1.0, max_step=1e-3, rtol=1e-10, atol=1e-12,
                     disturbance=True, max_phases=200, band=FILIPPOV_BAND):
    """The Filippov solution of the nominal closed loop of a single-input example.

    Where ``b = grad W0 . g`` tends to 0 while ``a = grad W0 . f > 0``, the Sontag-like law
    behaves like ``u_nom ~ -2 a / b``: unbounded, and of opposite signs on the two sides of
    ``{b = 0}``.  If ``grad b . g > 0`` there, both sides push the state onto ``{b = 0}`` in
    finite time (``d(b^2)/dt ~ -4 a (grad b . g)``: ``b^2`` falls linearly up to the arrival)
    and the solution *slides* on it, with the equivalent dynamics
    ``x' = f - g (grad b . f) / (grad b . g)`` (the disturbance is matched and drops out) and
    ``dW0/dt = a > 0``.  Where ``a <= 0`` the law is bounded near ``b = 0``
    (``u_nom ~ -gamma b^3 / (2|a|)``) and the solution crosses, or turns back, regularly.

    A terminal event at ``b = 0`` in an adaptive solver does not do: ``b`` behaves like
    ``sqrt(t* - t)`` before the arrival ``t*``, and whether the step size collapses ("less than
    spacing between numbers") before the event fires, or a step jumps over it, depends on the
    last bits of libm.  So both phases are stepped here (``scipy.integrate.RK45``, ``rtol``,
    ``atol``, ``max_step``), and:

    * *regular*: ``x' = f + g (u_nom + delta)``.  Where the surface attracts and ``b^2`` falls at
      the rate ``q = d(b^2)/dt = 2 b (grad b . x') < 0``, no step is longer than half the time
      left to the arrival, ``b^2 / (2|q|)``: ``b^2`` about halves per step and no step (nor a
      stage) reaches the singularity.  A step that still changes the sign of ``b`` there (it
      cannot, where the surface attracts) is redone a quarter as long.  The arrival is the
      first step that ends, with ``a > 0`` and ``grad b . g > 0``, in the band ``|b| <= h``,
      ``h = band * ||grad W0(x0)|| ||g(x0)||`` (the size of the terms of ``b``; ``band = 1e-6``
      by default), or with the time left ``b^2/|q|`` below ``1024`` spacings of ``t``.  Where the
      surface does not attract ``b`` may change sign: a crossing, recorded at the root of ``b``
      on the step's dense output.
    * *arrival*: the state is moved onto ``{b = 0}`` along ``g`` at that time, by Newton's method
      (``x <- x - g b / (grad b . g)``, until ``|b| <= 16 eps ||grad W0|| ||g||`` or the step is
      at rounding level; it fails, and the run stops, if ``|b|`` stays above ``1e-3 h``).  The
      fast motion under the unbounded matched input is along ``g``: the approach left out lasts
      ``<= h^2 / |q|`` and moves the state by ``-g b / (grad b . g) + O(h^2)``, so the arrival
      state and time are off by ``O(h^2)``, ``~ 1e-12`` relative by default (measured on
      Example 2: ten times ``band`` moves the arrival time a hundred times more; ``band = 1e-6``
      and ``1e-7`` differ by 2e-14 s), or, where the time left fell below 1024 spacings of ``t``
      first, by about that time left.  ``|b|`` after the projection: ``~ 3e-14``.
    * *sliding*: the equivalent dynamics, until ``a`` or ``grad b . g`` falls to 0 (the root on
      the step's dense output); then regular again, from ``b ~ 0``.  There no arrival is taken
      until ``a < 0``, ``grad b . g < 0`` or ``|b| > h``: the sliding motion has just left that
      point.  ``b`` drifts by the integration error only (``~ 1e-9`` over Example 2's slide).
    * fallback: a solver failure in the regular phase where the surface attracts and
      ``|b| <= 1e3 h`` is an arrival (error ``O((1e3 h)^2)``, said in the event).  Any other
      failure (a step size collapse, a vector field that is not finite), or more than
      ``max_phases`` phases, *stops* the solution: the run records ``status = "stopped"``, the
      phase, the time and the reason; its verdict and margin cover ``[0, t_end]`` only
      (:attr:`FilippovRun.coverage`).  Nothing is raised (but :class:`~ssmc.errors.SSMCError`
      for a problem that is not single-input with ``Delta_g = 0``, or an ``x0`` that is not a
      finite vector).

    Only for ``m = 1`` and ``Delta_g = 0`` (Example 2).  An Euler run of the same loop with a
    fixed step cannot represent the sliding phase: the control alternates between values
    ``~ 2a/|b|`` that grow without bound as ``b`` approaches 0.

    Parameters
    ----------
    ex : ssmc.problem.Problem
        A single-input problem with ``Delta_g = 0``.
    x0 : sequence of float
        The initial state.
    horizon : float, optional
        The final time (``ex.horizon`` by default), times ``horizon_scale``.
    horizon_scale : float
    max_step, rtol, atol : float
        Of the RK45 steps of both phases.
    disturbance : bool
        Whether ``delta(t)`` acts (it drops out while sliding).
    max_phases : int
        The most phases (regular or sliding stretches) computed; one more stops the solution.
    band : float
        ``h`` relative to ``||grad W0(x0)|| ||g(x0)||``.

    Returns
    -------
    FilippovRun

    Raises
    ------
    SSMCError
        For a problem that is not single-input with ``Delta_g = 0``, or an ``x0`` that is not a
        finite vector of length n.
    """
    S = ex.system
    if S.m != 1 or any(v != 0 for v in S.Delta_g):
        raise SSMCError("nominal_filippov: implemented for one input and Delta_g = 0 (Example 2)")
    n = S.n
    x0 = digits.perturbed(check_finite_vector(x0, n, "x0"))   # the identity unless a digits study perturbs inputs
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    sv = FilippovSolver(ex, x0, horizon, max_step, rtol, atol, disturbance, band)
    t0 = sv.solve(x0, max_phases)
    stop, intervals = sv.stop, sv.intervals
    unsafe = ex.energy.cbf.unsafe
    T, Xs, SLa = np.array(sv.T), np.array(sv.X), np.array(sv.SL)
    Wf = ex.energy.numeric("W0")
    W = Wf(Xs)
    margin, t_margin = _min_margin_dense(unsafe, T, Xs, sv.dense)
    entered = bool(np.any(unsafe.contains(Xs))) or margin < 0
    rise = max((float(Wf(e[1])) - float(Wf(s[1])) for s, e in intervals), default=0.0)
    return FilippovRun(tuple(float(v) for v in x0), T, Xs, SLa, sv.events, W, entered, margin, t_margin,
                       [(s[0], e[0]) for s, e in intervals], rise,
                       status="finished" if stop is None else "stopped", t_end=float(t0), horizon=horizon,
                       stop_phase=None if stop is None else stop[0], stop_reason=None if stop is None else stop[1],
                       band=sv.h)
