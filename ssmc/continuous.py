"""Continuous-time views of the closed loop: the vector field, and the reference solutions.

The Euler loop of :mod:`ssmc.simulate` is one discretisation of a discontinuous closed loop.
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
from scipy.integrate import solve_ivp

from . import codegen, metrics
from .control import loop_args
from .loop_template import sontag_numerator
from .manifold import SafeManifold
from .symbolic import Split, SplitFunction
from .systems import check_finite_vector, SSMCError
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
        self._eps, self._mu = float(sys_.eps), float(sys_.mu)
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
        if rc == 2:
            raise SSMCError(f"g0 is singular at t = {float(t)}, x = {x.tolist()}")
        return {"xdot": xdot, "u": u, "u_nom": un, "sigma": sigma, "phi": phi, "gain": float(aux[0]),
                "err": float(aux[1])}

    def __call__(self, t, x):
        self.nfev += 1
        return self.evaluate(t, x)["xdot"]


def closed_loop_rhs(manifold, controller, disturbance=True):
    """The closed-loop vector field ``f(t, x)`` of :func:`~ssmc.simulate.simulate` (see
    :class:`ClosedLoop`); pass it to ``scipy.integrate.solve_ivp``."""
    return ClosedLoop(manifold, controller, disturbance)


_SOLVERS = {"RK45": "RK45", "LSODA": "LSODA", "DOP853": "DOP853", "Radau": "Radau", "BDF": "BDF", "RK23": "RK23"}


def variable_step_run(manifold, controller, x0, horizon, method="RK45", *, rtol=1e-3, atol=None,
                      budget=150_000, reference=None, disturbance=True):
    """Integrate the closed loop (:func:`closed_loop_rhs`) with a ``scipy.integrate`` solver.

    The solver is stepped by hand so that it can be stopped after ``budget`` right-hand-side
    evaluations; the result says how far it got.  Returns a dict with the accepted times and
    states, the step sizes, the evaluation count, ``status`` (``"finished"``, ``"budget"`` or the
    solver's failure message) and, with a ``reference`` (:func:`sliding_reference`), the largest
    state error over the accepted points.
    """
    from scipy import integrate

    if method not in _SOLVERS:
        raise SSMCError(f"method: expected one of {', '.join(_SOLVERS)}, got {method!r}")
    atol = rtol * 1e-3 if atol is None else atol
    rhs = closed_loop_rhs(manifold, controller, disturbance)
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
    ``d sigma/dx`` come from the generated module's ``dyn`` and ``evaluate``.  Returns the
    ``solve_ivp`` solution (with ``dense_output``).
    """
    x0 = check_finite_vector(x0, manifold.system.n, "x0")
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
        self._in = sp.lambdify(self.states, [s.inner for s in splits], "math")
        self._out = sp.lambdify(self.states, [s.outer for s in splits], "math")
        self._reg = sp.lambdify(self.states, list(region.constraints), "math")

    def __call__(self, x):
        if all(c < 0 for c in self._reg(*x)):
            try:
                v = self._in(*x)
                if all(math.isfinite(e) for e in v):
                    return v
            except (OverflowError, ZeroDivisionError, ValueError):
                pass
        return self._out(*x)


def _lie_splits(ex):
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
    """The continuous-time nominal closed loop (see :func:`nominal_filippov`)."""

    x0: tuple
    t: np.ndarray
    x: np.ndarray
    sliding: np.ndarray          # bool per sample: on {b = 0} with a > 0
    events: list                 # (t, kind, x) for every phase change
    W0: np.ndarray
    entered_unsafe: bool
    min_margin: float
    min_margin_time: float
    sliding_intervals: list
    max_W0_rise: float           # largest increase of W0 over a sliding interval

    @property
    def safe(self):
        return not self.entered_unsafe


def nominal_filippov(ex, x0, horizon=None, *, horizon_scale=1.0, max_step=1e-3, rtol=1e-10, atol=1e-12,
                     disturbance=True, max_phases=200):
    """The Filippov solution of the nominal closed loop of a single-input example.

    Where ``b = grad W0 . g`` tends to 0 while ``a = grad W0 . f > 0``, the Sontag-like law
    behaves like ``u_nom ~ -2 a / b``: unbounded, and of opposite signs on the two sides of
    ``{b = 0}``.  If ``g0b = grad b . g > 0`` there, both sides push the state onto
    ``{b = 0}`` in finite time and the solution *slides* on it, with the equivalent dynamics
    ``x' = f - g (grad b . f) / (grad b . g)`` (the disturbance is matched and drops out) and
    ``dW0/dt = a > 0``.  This function integrates the regular phases with an adaptive
    Runge-Kutta solver (``rtol``, ``atol``, ``max_step``), detects the arrival on ``{b = 0}``
    as an event, integrates the sliding phase until ``a`` or ``grad b . g`` vanishes, and so on.

    Only for ``m = 1`` and ``Delta_g = 0`` (Example 2).  An Euler run of the same loop with a
    fixed step cannot represent the sliding phase: the control alternates between values
    ``~ 2a/|b|`` that grow without bound as ``b`` approaches 0.
    """
    S = ex.system
    if S.m != 1 or any(v != 0 for v in S.Delta_g):
        raise SSMCError("nominal_filippov: implemented for one input and Delta_g = 0 (Example 2)")
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    a_s, (b_s,), (gb_s,) = _lie_splits(ex)
    n = S.n
    fsplit = Split(S.f, S.f)
    gsplit = Split(S.g[:, 0], S.g[:, 0])
    ev = _Branches([a_s, b_s] + [gb_s.map(lambda M, i=i: M[0, i]) for i in range(n)], S.states, ex.energy.region)
    ff = sp.lambdify(S.states, list(fsplit.inner), "math")
    gf = sp.lambdify(S.states, list(gsplit.inner), "math")
    df = sp.lambdify((t_symbol,) + tuple(S.states), S.delta[0], "math")
    gamma = float(ex.gamma)
    unsafe = ex.energy.cbf.unsafe

    def parts(x):
        v = ev(x)
        a, b = v[0], v[1]
        gb = v[2:]
        f = ff(*x)
        g = gf(*x)
        return a, b, gb, f, g

    def u_nom(a, b):
        bb = b * b
        if bb == 0.0:
            return 0.0
        return -sontag_numerator(a, bb, gamma) / b

    def rhs_regular(t, x):
        a, b, gb, f, g = parts(x)
        u = u_nom(a, b) + (df(t, *x) if disturbance else 0.0)
        return [f[i] + g[i] * u for i in range(n)]

    def rhs_sliding(t, x):
        a, b, gb, f, g = parts(x)
        lf = sum(gb[i] * f[i] for i in range(n))
        lg = sum(gb[i] * g[i] for i in range(n))
        return [f[i] - g[i] * lf / lg for i in range(n)]

    def ev_b(t, x):
        return parts(x)[1]
    ev_b.terminal = True

    def ev_a(t, x):
        return parts(x)[0]
    ev_a.terminal = True

    def ev_fold(t, x):
        a, b, gb, f, g = parts(x)
        return sum(gb[i] * g[i] for i in range(n))
    ev_fold.terminal = True

    ts, xs, slide = [np.array([0.0])], [np.asarray(x0, dtype=float)[None, :]], [np.array([False])]
    events = []
    t0, y0 = 0.0, np.asarray(x0, dtype=float)
    mode = "regular"
    for _ in range(max_phases):
        if t0 >= horizon:
            break
        if mode == "regular":
            sol = solve_ivp(rhs_regular, (t0, horizon), y0, events=[ev_b], rtol=rtol, atol=atol, max_step=max_step)
        else:
            sol = solve_ivp(rhs_sliding, (t0, horizon), y0, events=[ev_a, ev_fold], rtol=rtol, atol=atol,
                            max_step=max_step)
        if sol.status < 0:
            raise RuntimeError(f"nominal_filippov: the solver failed at t = {sol.t[-1]:.6g}: {sol.message}")
        ts.append(sol.t[1:])
        xs.append(sol.y.T[1:])
        slide.append(np.full(len(sol.t) - 1, mode == "sliding"))
        if sol.status == 0:
            break
        t0 = float(sol.t[-1])
        y0 = sol.y[:, -1].copy()
        a, b, gb, f, g = parts(y0)
        lg = sum(gb[i] * g[i] for i in range(n))
        if mode == "regular":
            if a > 0 and lg > 0:
                mode = "sliding"
                events.append((t0, "reaches b = 0 with a > 0: sliding starts", y0.copy()))
            else:
                events.append((t0, "crosses b = 0 with a <= 0", y0.copy()))
                # step across the (transversal) crossing so the event does not re-fire at once
                sol2 = solve_ivp(rhs_regular, (t0, min(horizon, t0 + 1e-6)), y0, rtol=rtol, atol=atol)
                t0, y0 = float(sol2.t[-1]), sol2.y[:, -1].copy()
        else:
            which = "a = 0" if len(sol.t_events[0]) else "grad b . g = 0"
            events.append((t0, f"sliding ends ({which})", y0.copy()))
            mode = "regular"
            sol2 = solve_ivp(rhs_regular, (t0, min(horizon, t0 + 1e-6)), y0, rtol=rtol, atol=atol)
            t0, y0 = float(sol2.t[-1]), sol2.y[:, -1].copy()
    else:
        raise RuntimeError(f"nominal_filippov: more than {max_phases} phase changes before t = {horizon}")
    T = np.concatenate(ts)
    Xs = np.concatenate(xs)
    SL = np.concatenate(slide)
    W = ex.energy.numeric("W0")(Xs)
    entered = bool(np.any(unsafe.contains(Xs)))
    margin, i = metrics.min_margin(unsafe, Xs)
    intervals = []
    rise = 0.0
    for k, j in metrics.true_runs(SL):
        lo = max(k - 1, 0)
        intervals.append((float(T[lo]), float(T[j])))
        rise = max(rise, float(W[j] - W[lo]))
    return FilippovRun(tuple(float(v) for v in x0), T, Xs, SL, events, W, entered, float(margin), float(T[i]),
                       intervals, rise)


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
    a_s, (b_s,), _ = _lie_splits(ex)
    ev = _Branches([a_s, b_s], S.states, ex.energy.region)
    ff = sp.lambdify(S.states, list(S.f), "math")
    gf = sp.lambdify(S.states, list(S.g[:, 0]), "math")
    df = sp.lambdify((t_symbol,) + tuple(S.states), S.delta[0], "math")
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

