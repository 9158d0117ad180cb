"""Continuous-time views of the closed loop: the vector field, and the reference solutions.

The Euler loop of :mod:`ssmc.simulation` is one discretisation of a discontinuous closed loop.
This module gives the others, all from the same generated module (:mod:`ssmc.codegen`) or the
same sympy expressions:

* :class:`ClosedLoop` / :func:`closed_loop_rhs` -- the closed-loop vector field ``x' = F(t, x)``
  of the generated loop (its ``closed_loop`` function: one Euler step of ``run`` is
  ``x + dt F(t, x)``), for ``scipy.integrate`` solvers; :func:`variable_step_run` steps such a
  solver under an evaluation budget.
* :func:`sliding_reference` -- the ideal sliding motion ``sigma(t) = phi(t)`` (equivalent
  control, Theorem 1's proof), the continuous-time solution the robust Euler runs approximate
  when P.2 holds.
* :func:`nominal_fields` -- ``a = grad W0 . f``, ``b = grad W0 . g`` and the Sontag-like
  ``u_nom`` (Section IV, eq. (12)) at points.
* :func:`nominal_filippov` -- the Filippov solution of the nominal loop of a single-input
  problem, which slides on ``{b = 0, a > 0}`` where ``u_nom`` is unbounded;
  :func:`nominal_regularized` -- the same loop with ``u_nom`` regularised near ``b = 0``.

The Sontag-like law is written once, as :func:`ssmc.loop_template.sontag_numerator`; the
generated loop and every function here call it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.integrate import RK45, solve_ivp
from scipy.optimize import brentq

from . import codegen, digits, metrics
from .control import loop_args
from .loop_template import sontag_numerator
from .manifold import SafeManifold
from .symbolic import Split, SplitFunction, lambdify
from .errors import check_finite_vector, SSMCError
from .systems import t as t_symbol


# --------------------------------------------------------------------------- the vector field
class ClosedLoop:
    """``x' = F(t, x)`` of the generated Euler loop, as a Python callable.

    Calls the generated, compiled ``closed_loop`` of :func:`ssmc.codegen.load`: the same
    arithmetic as one step of ``run`` (the Sontag-like ``u_nom``, ``g0 = (d sigma/dx) g``,
    ``phi`` and ``phi'`` (zero from ``t_f`` on, always zero for
    :class:`~ssmc.control.UnitSMC`), ``s = g0^T (sigma - phi)``, the gain of Lemma 1 and
    ``u = u_nom - k s / max(||s||, bl)``), so ``x + dt F(t, x)`` is the loop's Euler step.

    ``nfev`` counts the calls (the work a variable-step solver does).
    """

    def __init__(self, manifold, controller, disturbance=True):
        if not isinstance(manifold, SafeManifold):
            raise SSMCError(f"manifold: expected a SafeManifold, got {type(manifold).__name__}")
        sys_ = manifold.system
        self.manifold = manifold
        self.controller = controller
        self.n, self.m = sys_.n, sys_.m
        self.args = loop_args(controller, self.m)
        self.disturbance = bool(disturbance)
        self._mod = codegen.load(manifold, "numba")
        self._eps, self._mu = digits.parameter(sys_.eps), digits.parameter(sys_.mu)
        self._out = [np.zeros(self.n)] + [np.zeros(self.m) for _ in range(4)] + [np.zeros(2)]
        self.nfev = 0

    def evaluate(self, t, x):
        """Everything the loop computes at ``(t, x)``: a dict with ``xdot``, ``u``, ``u_nom``,
        ``sigma``, ``phi``, ``gain`` and ``err = ||sigma - phi||``."""
        a = self.args
        x = np.ascontiguousarray(x, dtype=float)
        xdot, u, un, sigma, phi, aux = (np.zeros_like(v) for v in self._out)
        rc = self._mod.closed_loop(float(t), x, a.mode, a.pa, a.pb, a.pc, a.tf, a.q, a.gamma, self._eps, self._mu,
                                   1.0 if self.disturbance else 0.0, a.boundary_layer, xdot, u, un, sigma, phi, aux)
        if rc == codegen.STATUS_SINGULAR:
            raise SSMCError(f"g0 is singular at t = {float(t)}, x = {x.tolist()}")
        return {"xdot": xdot, "u": u, "u_nom": un, "sigma": sigma, "phi": phi, "gain": float(aux[0]),
                "err": float(aux[1])}

    def xdot(self, t, x, out=None):
        """``F(t, x)`` written into ``out`` (a float array of length ``n``, allocated if
        ``None``) and returned: the same compiled call as :meth:`evaluate` without its other
        outputs, for loops that call the field many times.  Raises ``SSMCError`` where ``g0``
        is singular.  ``x`` must be a contiguous float array."""
        a = self.args
        out = np.zeros(self.n) if out is None else out
        _, u, un, sigma, phi, aux = self._out
        rc = self._mod.closed_loop(float(t), x, a.mode, a.pa, a.pb, a.pc, a.tf, a.q, a.gamma, self._eps, self._mu,
                                   1.0 if self.disturbance else 0.0, a.boundary_layer, out, u, un, sigma, phi, aux)
        if rc == codegen.STATUS_SINGULAR:
            raise SSMCError(f"g0 is singular at t = {float(t)}, x = {np.asarray(x).tolist()}")
        self.nfev += 1
        return out

    def __call__(self, t, x):
        return self.xdot(t, np.ascontiguousarray(x, dtype=float))


def closed_loop_rhs(manifold, controller, disturbance=True):
    """The closed-loop vector field ``f(t, x)`` of :func:`~ssmc.simulation.simulate`.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController or UnitSMC
        The law.
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True).

    Returns
    -------
    ClosedLoop
        A callable ``f(t, x)``, the loop's step as a vector field (the generated, compiled
        ``closed_loop``); pass it to ``scipy.integrate.solve_ivp``.
    """
    return ClosedLoop(manifold, controller, disturbance)


_SOLVERS = {"RK45": "RK45", "LSODA": "LSODA", "DOP853": "DOP853", "Radau": "Radau", "BDF": "BDF", "RK23": "RK23"}


def variable_step_run(manifold, controller, x0, horizon, method="RK45", *, rtol=1e-3, atol=None,
                      budget=150_000, reference=None, disturbance=True):
    """Integrate the closed loop (:func:`closed_loop_rhs`) with a ``scipy.integrate`` solver.

    The solver is stepped by hand so that it can be stopped after ``budget`` right-hand-side
    evaluations; the result says how far it got.

    Parameters
    ----------
    manifold, controller
        As for :func:`closed_loop_rhs`.
    x0 : array_like
        The start.
    horizon : float
        The final time.
    method : {"RK45", "LSODA", "DOP853", "Radau", "BDF", "RK23"}, optional
        The ``scipy.integrate`` solver (default ``"RK45"``).
    rtol, atol : float, optional
        The solver's tolerances (``atol`` defaults to ``rtol * 1e-3``).
    budget : int, optional
        Right-hand-side evaluations before the solver is stopped (default 150 000).
    reference : dict, optional
        A :func:`sliding_reference` to measure the state error against.
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True).

    Returns
    -------
    dict
        The accepted times and states, the step sizes, the evaluation count, ``status``
        (``"finished"``, ``"budget"`` or the solver's failure message) and, with a
        ``reference``, the largest state error over the accepted points.
    """
    from scipy import integrate

    if method not in _SOLVERS:
        raise SSMCError(f"method: expected one of {', '.join(_SOLVERS)}, got {method!r}")
    atol = rtol * 1e-3 if atol is None else atol
    rhs = closed_loop_rhs(manifold, controller, disturbance)
    x0 = digits.perturbed(check_finite_vector(x0, manifold.system.n, "x0"))   # (ssmc.digits)
    cls = getattr(integrate, _SOLVERS[method])
    solver = cls(rhs, 0.0, np.asarray(x0, dtype=float), float(horizon), rtol=rtol, atol=atol)
    ts, xs, counts = [0.0], [np.asarray(x0, dtype=float)], [0]
    status = "finished"
    while solver.status == "running":
        if rhs.nfev >= budget:
            status = "budget"
            break
        msg = solver.step()
        if solver.status == "failed":
            status = f"failed: {msg}"
            break
        ts.append(float(solver.t))
        xs.append(np.array(solver.y))
        counts.append(rhs.nfev)
    t = np.array(ts)
    x = np.array(xs)
    err = np.array([rhs.evaluate(tk, xk)["err"] for tk, xk in zip(t, x)])
    out = {"method": method, "rtol": rtol, "atol": atol, "status": status, "t_end": float(t[-1]),
           "nfev": int(rhs.nfev), "nfev_cum": np.array(counts), "steps": len(t) - 1, "t": t, "x": x, "h": np.diff(t), "err": err,
           "safe": not bool(np.any(manifold.energy.cbf.unsafe.contains(x)))}
    out["h_min"] = float(out["h"].min()) if len(t) > 1 else None
    out["h_median"] = float(np.median(out["h"])) if len(t) > 1 else None
    if reference is not None:
        out["state_err"] = float(np.linalg.norm(x - reference(t), axis=1).max())
    return out



# --------------------------------------------------------------------------- ideal sliding motion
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
    :func:`sliding_reference`)."""
    return float(np.linalg.norm(tr.x - reference(tr.t), axis=1).max())



# --------------------------------------------------------------------------- the nominal law
class _Branches:
    """Fast scalar evaluation of a list of Split expressions (inner in X if finite, else outer)."""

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
    """``a``, ``b_j`` and the gradient of each ``b_j``, as Split expressions (W0 is piecewise)."""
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


#: Default half-width of the arrival band ``|b| <= h`` of :func:`nominal_filippov`, relative to
#: ``||grad W0(x0)|| ||g(x0)||``.
FILIPPOV_BAND = 1e-6
#: :func:`nominal_filippov`: a solver failure where ``{b = 0}`` attracts and ``|b|`` is within
#: this many band half-widths of it counts as an arrival.
FILIPPOV_FALLBACK = 1e3


def _root(fun, lo, hi):
    """The root of ``fun`` in ``[lo, hi]`` (Brent, to 4 eps of ``t``); if the signs at the ends
    do not differ (the root is at an end, to rounding), the end where ``|fun|`` is smaller."""
    f_lo, f_hi = fun(lo), fun(hi)
    if f_lo * f_hi > 0 or not (math.isfinite(f_lo) and math.isfinite(f_hi)):
        return lo if abs(f_lo) < abs(f_hi) else hi
    return float(brentq(fun, lo, hi, xtol=4 * np.finfo(float).eps * max(1.0, abs(hi))))


class _NotFinite(ArithmeticError):
    """A vector field of :func:`nominal_filippov` is not finite (the solution cannot go on)."""


def _step(solver):
    """One step of a ``scipy.integrate`` solver: ``(t, y)`` before it, whether it failed (the
    solver's own failure, or a vector field that is not finite) and why."""
    t_old, y_old = float(solver.t), solver.y.copy()
    try:
        msg = solver.step()
    except _NotFinite as e:
        return t_old, y_old, True, str(e)
    return t_old, y_old, solver.status == "failed", msg


def _project_along_g(parts, x, scale, max_iter=30):
    """Newton's method for ``b(x) = 0`` along ``g``: ``x <- x - g b / (grad b . g)``.

    Under the unbounded matched input the fast motion onto ``{b = 0}`` is along ``g``; every
    iterate re-evaluates ``g``, ``b`` and ``grad b``.  Stops when ``|b| <= 16 eps scale``
    (``scale``: the size of the terms of ``b``), when the step is at the rounding level of ``x``
    (``||dx|| <= 4 eps ||x||``), or when ``|b|`` stops decreasing.  Returns ``(x, |b|, ok)``;
    ``ok`` is False if ``grad b . g <= 0`` or a value is not finite on the way.
    """
    eps = np.finfo(float).eps
    x = np.array(x, dtype=float)
    _, b, gb, _, g = parts(x)
    for _ in range(max_iter):
        if abs(b) <= 16 * eps * scale:
            break
        lg = sum(gb[i] * g[i] for i in range(len(x)))
        if not (lg > 0 and math.isfinite(lg) and math.isfinite(b)):
            return x, abs(b), False
        dx = -np.asarray(g, dtype=float) * (b / lg)
        y = x + dx
        _, b_new, gb_new, _, g_new = parts(y)
        if not math.isfinite(b_new) or abs(b_new) >= abs(b):
            break                                      # no further progress: rounding level
        x, b, gb, g = y, b_new, gb_new, g_new
        if np.linalg.norm(dx) <= 4 * eps * np.linalg.norm(x):
            break
    return x, abs(b), True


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
    """
    S = ex.system
    if S.m != 1 or any(v != 0 for v in S.Delta_g):
        raise SSMCError("nominal_filippov: implemented for one input and Delta_g = 0 (Example 2)")
    n = S.n
    x0 = digits.perturbed(check_finite_vector(x0, n, "x0"))   # the identity unless a digits study perturbs inputs
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    a_s, (b_s,), (gb_s,) = lie_splits(ex)
    ev = _Branches([a_s, b_s] + [gb_s.map(lambda M, i=i: M[0, i]) for i in range(n)], S.states, ex.energy.region)
    gradW = _Branches([ex.energy.grad.map(lambda M, i=i: M[0, i]) for i in range(n)], S.states, ex.energy.region)
    ff = lambdify(S.states, list(S.f), "math")
    gf = lambdify(S.states, list(S.g[:, 0]), "math")
    df = lambdify((t_symbol,) + tuple(S.states), S.delta[0], "math")
    gamma = float(ex.gamma)
    unsafe = ex.energy.cbf.unsafe

    def parts(x):
        v = ev(x)
        return v[0], v[1], v[2:], ff(*x), gf(*x)

    def dot(u, v):
        return sum(u[i] * v[i] for i in range(n))

    def term_scale(x):
        # ||grad W0|| ||g||: the size of the terms whose sum is b = grad W0 . g
        return float(np.linalg.norm(gradW(x)) * np.linalg.norm(gf(*x)))

    def finite(t, x, v, phase):
        if not all(math.isfinite(c) for c in v):
            raise _NotFinite(f"the {phase} vector field is not finite at t = {t:.6g}, x = {np.asarray(x).tolist()}")
        return v

    def rhs_regular(t, x):
        a, b, gb, f, g = parts(x)
        bb = b * b
        u = -sontag_numerator(a, bb, gamma) / b if bb > 0.0 else 0.0
        if disturbance:
            u += df(t, *x)
        return finite(t, x, [f[i] + g[i] * u for i in range(n)], "regular")

    def rhs_sliding(t, x):
        # x' = f - g (grad b . f) / (grad b . g): b' = grad b . x' = 0, and delta drops out
        a, b, gb, f, g = parts(x)
        lf, lg = dot(gb, f), dot(gb, g)
        return finite(t, x, [f[i] - g[i] * lf / lg for i in range(n)] if lg != 0 else [math.inf], "sliding")

    scale0 = term_scale(x0)
    h = float(band) * (scale0 if math.isfinite(scale0) and scale0 > 0 else 1.0)

    # samples: times, states, sliding flags and, per sample k >= 1, a dense output valid on
    # [t_{k-1}, t_k] (for the margin between samples)
    T, X, SL, dense = [0.0], [x0.copy()], [False], [None]
    events, intervals = [], []
    stop = None                                   # (phase, reason)

    def arrive(t, x, how):
        """Project ``x`` onto {b = 0} along g; it replaces the last sample.  The state, or None."""
        y, res, ok = _project_along_g(parts, x, term_scale(x))
        if not ok or res > 1e-3 * h:
            return None
        X[-1], SL[-1] = y, True
        events.append((t, f"reaches b = 0 with a > 0 and grad b . g > 0 ({how}): sliding starts", y.copy()))
        return y

    def regular(t0, y0):
        """One regular phase from (t0, y0): ("arrival" | "finished" | "failed", t, y, detail).

        With ``after_slide`` the phase starts where a sliding phase ended (a = 0 or
        grad b . g = 0 on {b = 0}): until a < 0, grad b . g < 0 or |b| > h, no arrival is taken
        (the sliding motion has just left that point)."""
        nonlocal after_slide
        try:
            solver = RK45(rhs_regular, t0, y0, horizon, rtol=rtol, atol=atol, max_step=max_step)
        except _NotFinite as e:
            return "failed", t0, y0, str(e)
        limit, redone, off_slide = max_step, 0, after_slide
        a, b, gb, f, g = parts(y0)
        q = 2.0 * b * dot(gb, solver.f)
        while True:
            # heading: {b = 0} attracts and b^2 falls, at q = d(b^2)/dt = 2 b (grad b . x') < 0;
            # then no step is longer than half the time left to the arrival, b^2 / |q|
            heading = a > 0 and dot(gb, g) > 0 and q < 0 and not after_slide
            solver.max_step = min(limit, 0.5 * b * b / -q) if heading else limit
            t_old, y_old, failed, msg = _step(solver)
            if failed:
                return "failed", t_old, y_old, msg
            t1, y1 = float(solver.t), solver.y.copy()
            a1, b1, gb1, f1, g1 = parts(y1)
            lg1 = dot(gb1, g1)
            q1 = 2.0 * b1 * dot(gb1, solver.f)
            if b * b1 < 0 and heading:
                # the step jumped over the arrival (b cannot change sign where the flow heads
                # onto {b = 0} and it attracts): redo it, four times shorter
                redone += 1
                if redone > 60:
                    return "failed", t_old, y_old, "the steps keep jumping over b = 0 where it attracts"
                limit = 0.25 * (t1 - t_old)
                solver = RK45(rhs_regular, t_old, y_old, horizon, rtol=rtol, atol=atol, max_step=limit)
                continue
            if after_slide and (a1 < 0 or lg1 < 0 or b1 * b1 > h * h):
                after_slide = False
            sol = solver.dense_output()
            if b * b1 < 0 and not (off_slide and t_old == t0):
                # a crossing (not the first step off a sliding phase, which starts at b ~ 0)
                tc = _root(lambda s: parts(sol(s))[1], t_old, t1)
                events.append((tc, "crosses b = 0 where it does not attract", sol(tc)))
            T.append(t1), X.append(y1), SL.append(False), dense.append(sol)
            a, b, gb, f, g, q = a1, b1, gb1, f1, g1, q1
            if not (a1 > 0 and lg1 > 0 and q1 < 0 and not after_slide):
                limit = max_step
            elif b1 * b1 <= h * h:
                return "arrival", t1, y1, "at |b| <= h"
            elif b1 * b1 / -q1 <= 1024 * abs(np.spacing(t1)):
                # the time left to the arrival is at the rounding level of t
                return "arrival", t1, y1, f"{b1 * b1 / -q1:.2g} s before it, at |b| = {abs(b1):.2g}"
            if solver.status == "finished":
                return "finished", t1, y1, None

    def a_and_lg(x):
        a, _, gb, _, g = parts(x)
        return a, dot(gb, g)

    def sliding(t0, y0):
        """One sliding phase from (t0, y0), until a or grad b . g falls to 0 (the root on the
        step's dense output): ("ends" | "finished" | "failed", t, y, detail)."""
        try:
            solver = RK45(rhs_sliding, t0, y0, horizon, rtol=rtol, atol=atol, max_step=max_step)
        except _NotFinite as e:
            return "failed", t0, y0, str(e)
        v = a_and_lg(y0)
        if not (v[0] > 0 and v[1] > 0):              # the projected point: it does not attract
            return "ends", t0, y0, "a = 0" if v[0] <= 0 else "grad b . g = 0"
        while True:
            t_old, y_old, failed, msg = _step(solver)
            if failed:
                return "failed", t_old, y_old, msg
            t1, y1 = float(solver.t), solver.y.copy()
            v1 = a_and_lg(y1)
            sol = solver.dense_output()
            ends = [k for k in (0, 1) if v1[k] <= 0]
            if ends:
                tr, k = min((_root(lambda s, k=k: a_and_lg(sol(s))[k], t_old, t1), k) for k in ends)
                yr = sol(tr)
                T.append(float(tr)), X.append(yr), SL.append(True), dense.append(sol)
                return "ends", float(tr), yr, ("a = 0", "grad b . g = 0")[k]
            T.append(t1), X.append(y1), SL.append(True), dense.append(sol)
            v = v1
            if solver.status == "finished":
                return "finished", t1, y1, None

    t0, y0, mode, after_slide, slide_from = 0.0, x0.copy(), "regular", False, None
    a, b, gb, f, g = parts(x0)
    if a > 0 and dot(gb, g) > 0 and b * b <= h * h:
        y = arrive(0.0, x0, "from x0")
        if y is None:
            stop = ("regular", "the projection of x0 onto b = 0 along g failed")
        else:
            y0, mode, slide_from = y, "sliding", (0.0, y.copy())
    phases = 0
    while stop is None and t0 < horizon:
        if phases >= max_phases:
            stop = (mode, f"more than max_phases = {max_phases} phases")
            break
        phases += 1
        if mode == "regular":
            out, t0, y0, detail = regular(t0, y0)
            if out == "finished":
                break
            if out == "failed":
                a, b, gb, f, g = parts(y0)
                try:
                    q = 2.0 * b * dot(gb, rhs_regular(t0, y0))
                except _NotFinite:
                    q = math.nan
                if (a > 0 and dot(gb, g) > 0 and q < 0 and abs(b) <= FILIPPOV_FALLBACK * h
                        and not after_slide):
                    # the solver cannot continue next to {b = 0} where it attracts: the arrival
                    detail = f"solver fallback at |b| = {abs(b):.3g}: {detail}"
                else:
                    stop = ("regular", f"the solver cannot continue: {detail}")
                    break
            y = arrive(t0, y0, detail)
            if y is None:
                stop = ("regular", "the projection onto b = 0 along g failed")
                break
            y0, mode, slide_from = y, "sliding", (t0, y.copy())
        else:
            out, t0, y0, detail = sliding(t0, y0)
            intervals.append((slide_from, (t0, y0.copy())))
            if out == "failed":
                stop = ("sliding", f"the solver cannot continue: {detail}")
            elif out == "ends":
                events.append((t0, f"sliding ends ({detail})", y0.copy()))
                mode, after_slide = "regular", True
    if stop is not None:
        events.append((t0, f"stopped: {stop[1]}", y0.copy()))
    T, Xs, SLa = np.array(T), np.array(X), np.array(SL)
    Wf = ex.energy.numeric("W0")
    W = Wf(Xs)
    margin, t_margin = _min_margin_dense(unsafe, T, Xs, dense)
    entered = bool(np.any(unsafe.contains(Xs))) or margin < 0
    rise = max((float(Wf(e[1])) - float(Wf(s[1])) for s, e in intervals), default=0.0)
    return FilippovRun(tuple(float(v) for v in x0), T, Xs, SLa, events, W, entered, margin, t_margin,
                       [(s[0], e[0]) for s, e in intervals], rise,
                       status="finished" if stop is None else "stopped", t_end=float(t0), horizon=horizon,
                       stop_phase=None if stop is None else stop[0], stop_reason=None if stop is None else stop[1],
                       band=h)


def nominal_regularized(ex, x0, horizon, eps, *, disturbance=True, rtol=1e-8, atol=1e-10, samples=2001):
    """The nominal loop with ``u_nom`` regularised near ``b = 0``, by an implicit adaptive solver.

    ``u_eps = -N(a, b) b / (b^2 + eps^2)``, with the numerator ``N`` of the Sontag-like law
    (:func:`~ssmc.loop_template.sontag_numerator`), equals the Sontag-like law up to
    a factor ``b^2/(b^2 + eps^2)`` and is bounded by ``~ a/eps``; the closed loop is then an
    ordinary (stiff) ODE, integrated with Radau.  As ``eps -> 0`` its solutions approach the
    Filippov solution of :func:`nominal_filippov`: an independent check of that reference.
    Returns ``(t, x)`` on ``samples`` equally spaced times.  Single input, ``Delta_g = 0``.
    """
    S = ex.system
    if S.m != 1 or any(v != 0 for v in S.Delta_g):
        raise SSMCError("nominal_regularized: implemented for one input and Delta_g = 0 (Example 2)")
    a_s, (b_s,), _ = lie_splits(ex)
    ev = _Branches([a_s, b_s], S.states, ex.energy.region)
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

    sol = solve_ivp(rhs, (0.0, float(horizon)), np.asarray(x0, dtype=float), method="Radau", rtol=rtol, atol=atol,
                    dense_output=True)
    if sol.status != 0:
        raise RuntimeError(f"nominal_regularized: the solver failed: {sol.message}")
    tt = np.linspace(0.0, float(horizon), samples)
    return tt, sol.sol(tt).T

