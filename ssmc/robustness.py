"""Robustness and numerics of the safe SMC loop (the book's chapter 10).

Nothing here plots; :mod:`ssmc.plotting.robustness` draws what these functions compute.

* :func:`rebuild` -- the same ``V``, CBF, ``lambda``, ``kappa``, ``F`` and scenario on a modified
  system (another disturbance, another declared bound).
* :func:`closed_loop_rhs` -- the closed-loop vector field ``x' = F(t, x)`` of the generated Euler
  loop, rebuilt from the symbolic core, for other integrators (``scipy.integrate.solve_ivp``).
* :func:`sliding_reference` -- the ideal sliding motion ``sigma(t) = phi(t)`` (equivalent
  control), integrated with a high-order adaptive method: the continuous-time solution the Euler
  runs of the robust loop approximate when P.2 holds.
* :func:`sliding_metrics` -- chattering and tracking numbers of one run.
* :func:`disturbance_study`, :func:`step_study`, :func:`boundary_layer_study`,
  :func:`variable_step_study` -- the studies of the chapter, one row (a dict) per run.
"""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from .control import NominalController, RobustController, UnitSMC
from .energy import EnergyFunction
from .manifold import SafeManifold
from .simulate import simulate
from .systems import SSMCWarning, check_finite_vector
from .systems import t as t_symbol


# --------------------------------------------------------------------------- rebuilding an example
def rebuild(ex, *, delta=None, Delta_g=None, name=None, **bounds):
    """``ex`` on a copy of its system with another ``delta`` / ``Delta_g`` / declared bounds.

    ``bounds`` may hold ``rho``, ``eps`` and ``mu`` (the values the controller is told).  The
    energy function keeps ``V``, the CBF, ``lambda`` and ``kappa`` of ``ex``; the manifold keeps
    its ``F`` (the same number ``eta``, or ``"X"`` / ``"D0"``) and its ``sigma_from``, so the
    closed loops differ only in the plant's uncertainty and the gain's bound.
    """
    system = ex.system.with_disturbance(delta=delta, Delta_g=Delta_g, **bounds)
    energy = EnergyFunction(system, ex.energy.V, ex.energy.cbf, lam=ex.energy.lam, kappa=ex.energy.kappa)
    F = ex.manifold.eta if ex.manifold.F_kind == "eta" else ex.manifold.F_kind
    manifold = SafeManifold(energy, F=F, sigma_from=ex.manifold.sigma_from)
    return dataclasses.replace(ex, name=name or ex.name + " (modified)", system=system, energy=energy,
                               manifold=manifold)


def _run(manifold, controller, x0, horizon, dt, **kw):
    """:func:`~ssmc.simulate.simulate` with SSMCWarning captured; returns ``(trajectory, messages)``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SSMCWarning)
        tr = simulate(manifold, controller, x0, horizon, dt=dt, **kw)
    msgs = []
    for w in caught:
        if issubclass(w.category, SSMCWarning):
            msgs.append(str(w.message))
        else:  # not ours to hide
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return tr, msgs


def robust_controller(ex, x0, boundary_layer=0.0):
    """The robust controller of ``ex`` from ``x0`` (the example's ``phi`` for ``x0``)."""
    return RobustController(ex.default_transient(x0), q=ex.q, gamma=ex.gamma, boundary_layer=boundary_layer)


# --------------------------------------------------------------------------- the vector field
class ClosedLoopRHS:
    """``x' = F(t, x)`` of the generated Euler loop (:mod:`ssmc.codegen`), as a Python callable.

    The expressions come from the symbolic core (the system, ``W0`` and the manifold), lambdified
    for scalar arguments; the controller arithmetic follows the generated loop operation by
    operation: the Sontag-like ``u_nom`` in its cancellation-free form, ``g0 = J g``, ``phi`` and
    ``phi'`` (zero from ``t_f`` on, and always zero for :class:`~ssmc.control.UnitSMC`),
    ``s = g0^T (sigma - phi)``, the gain of Lemma 1 and ``u = u_nom - k s / max(||s||, bl)``.
    Inside ``X`` the inner branch is used unless one of its values is not finite.

    ``nfev`` counts the calls (the work a variable-step solver does).
    """

    def __init__(self, manifold, controller, disturbance=True):
        if not isinstance(manifold, SafeManifold):
            raise ValueError(f"manifold: expected a SafeManifold, got {type(manifold).__name__}")
        sys_ = manifold.system
        self.manifold = manifold
        self.controller = controller
        self.disturbance = bool(disturbance)
        self.n, self.m = n, m = sys_.n, sys_.m
        st = sys_.states
        e = manifold.energy

        def energy_list(branch):
            G = getattr(e.grad, branch)
            S = getattr(manifold.sigma, branch)
            J = getattr(manifold.jacobian, branch)
            return [getattr(e.split, branch), getattr(e.cbf.split, branch)] + [G[0, i] for i in range(n)] + \
                [S[i, 0] for i in range(m)] + [J[i, j] for i in range(m) for j in range(n)]

        def fn(args, exprs):
            return sp.lambdify(args, exprs, "math", cse=True)

        self._inner = fn(st, energy_list("inner"))
        self._outer = fn(st, energy_list("outer"))
        self._region = fn(st, list(manifold.region.constraints))
        args = (t_symbol,) + tuple(st)
        self._f = fn(args, list(sys_.f))
        self._g = fn(args, [sys_.g[i, j] for i in range(n) for j in range(m)])
        self._delta = fn(args, list(sys_.delta))
        self._Dg = fn(args, [sys_.Delta_g[i, j] for i in range(m) for j in range(m)])
        self._rho = fn(args, sys_.rho)
        self.eps, self.mu = sys_.eps, sys_.mu
        if isinstance(controller, NominalController):
            self.mode, self.q, self.bl = 0, 1.0, 0.0
        elif isinstance(controller, RobustController):
            self.mode, self.q, self.bl = 1, controller.q, controller.boundary_layer
            if controller.phi.m != m:
                raise ValueError(f"phi: has {controller.phi.m} components, the system has m = {m} inputs")
            pa, pb, pc, self._tf = controller.phi.as_arrays()
            self._pa, self._pb, self._pc = (v.tolist() for v in (pa, pb, pc))
        elif isinstance(controller, UnitSMC):
            self.mode, self.q, self.bl = 2, controller.q, controller.boundary_layer
        else:
            raise ValueError(f"controller: expected NominalController, RobustController or UnitSMC, "
                             f"got {type(controller).__name__}")
        self.gamma = controller.gamma
        self.nfev = 0

    def energy_values(self, x):
        """``[W0, B, grad W0 (n), sigma (m), J (m*n)]`` at ``x`` and whether ``x`` is in ``X``."""
        inX = all(c < 0.0 for c in self._region(*x))
        if inX:
            try:
                e = [float(v) for v in self._inner(*x)]
                if all(math.isfinite(v) for v in e):
                    return e, True
            except (OverflowError, ZeroDivisionError, ValueError):
                pass
        return [float(v) for v in self._outer(*x)], inX

    def evaluate(self, t, x):
        """Everything the loop computes at ``(t, x)``: a dict with ``xdot``, ``u``, ``u_nom``,
        ``sigma``, ``phi``, ``gain`` and ``err = ||sigma - phi||``."""
        n, m = self.n, self.m
        x = [float(v) for v in x]
        t = float(t)
        f = [float(v) for v in self._f(t, *x)]
        gflat = [float(v) for v in self._g(t, *x)]
        g = [[gflat[i * m + j] for j in range(m)] for i in range(n)]
        rho = float(self._rho(t, *x))
        e, _ = self.energy_values(x)
        G = e[2:2 + n]
        S = e[2 + n:2 + n + m]
        J = [[e[2 + n + m + i * n + l] for l in range(n)] for i in range(m)]
        a = 0.0
        for i in range(n):
            a = a + G[i] * f[i]
        b = []
        for j in range(m):
            acc = 0.0
            for i in range(n):
                acc = acc + G[i] * g[i][j]
            b.append(acc)
        bb = 0.0
        for j in range(m):
            bb = bb + b[j] * b[j]
        if bb > 0.0:
            r = math.sqrt(a * a + self.gamma * bb * bb)
            num = a + r if a > 0.0 else self.gamma * bb * bb / (r - a)
            un = [-num / bb * b[j] for j in range(m)]
        else:
            un = [0.0] * m
        gain, err = 0.0, 0.0
        u = list(un)
        phi = [0.0] * m
        if self.mode != 0:
            gs = [[0.0] * m for _ in range(m)]
            for i in range(m):
                for j in range(m):
                    acc = 0.0
                    for l in range(n):
                        acc = acc + J[i][l] * g[l][j]
                    gs[i][j] = acc
            dphi = [0.0] * m
            if self.mode == 1 and t < self._tf:
                pa, pb, pc = self._pa, self._pb, self._pc
                c, s_ = math.cos(t), math.sin(t)
                phi = [pa[j] + pb[j] * c + pc[j] * s_ for j in range(m)]
                dphi = [-pb[j] * s_ + pc[j] * c for j in range(m)]
            s = []
            for j in range(m):
                acc = 0.0
                for i in range(m):
                    acc = acc + gs[i][j] * (S[i] - phi[i])
                s.append(acc)
            fl = []
            for l in range(n):
                acc = f[l]
                for j in range(m):
                    acc = acc + g[l][j] * un[j]
                fl.append(acc)
            v = []
            for i in range(m):
                acc = 0.0
                for l in range(n):
                    acc = acc + J[i][l] * fl[l]
                v.append(acc)
            if m == 1:
                if not abs(gs[0][0]) > 1e-300:
                    raise ValueError(f"g0 is singular at t = {t}, x = {x}")
                w = [v[0] / gs[0][0]]
                z = [dphi[0] / gs[0][0]]
            elif m == 2:
                det = gs[0][0] * gs[1][1] - gs[0][1] * gs[1][0]
                if not abs(det) > 1e-300:
                    raise ValueError(f"g0 is singular at t = {t}, x = {x}")
                w = [(v[0] * gs[1][1] - gs[0][1] * v[1]) / det, (gs[0][0] * v[1] - gs[1][0] * v[0]) / det]
                z = [(dphi[0] * gs[1][1] - gs[0][1] * dphi[1]) / det, (gs[0][0] * dphi[1] - gs[1][0] * dphi[0]) / det]
            else:
                try:
                    w = list(np.linalg.solve(np.array(gs), v))
                    z = list(np.linalg.solve(np.array(gs), dphi))
                except np.linalg.LinAlgError:
                    raise ValueError(f"g0 is singular at t = {t}, x = {x}") from None
            for j in range(m):
                err = err + (S[j] - phi[j]) ** 2
            nw = nz = nun = ns = 0.0
            for j in range(m):
                nw = nw + w[j] * w[j]
            for j in range(m):
                nz = nz + z[j] * z[j]
            for j in range(m):
                nun = nun + un[j] * un[j]
            for j in range(m):
                ns = ns + s[j] * s[j]
            rho0 = math.sqrt(nw) + self.eps * math.sqrt(nun) + rho
            gain = (rho0 + math.sqrt(nz) + self.q) / (1.0 + self.mu)
            ns = math.sqrt(ns)
            err = math.sqrt(err)
            den = ns if ns > self.bl else self.bl
            if den > 0.0:
                u = [un[j] - gain * s[j] / den for j in range(m)]
        if self.disturbance:
            dl = [float(v) for v in self._delta(t, *x)]
            Dflat = [float(v) for v in self._Dg(t, *x)]
            tmp = []
            for j in range(m):
                acc = u[j] + dl[j]
                for l in range(m):
                    acc = acc + Dflat[j * m + l] * u[l]
                tmp.append(acc)
        else:
            tmp = list(u)
        xdot = []
        for i in range(n):
            acc = f[i]
            for j in range(m):
                acc = acc + g[i][j] * tmp[j]
            xdot.append(acc)
        return {"xdot": np.array(xdot), "u": np.array(u), "u_nom": np.array(un), "sigma": np.array(S),
                "phi": np.array(phi), "gain": gain, "err": err}

    def __call__(self, t, x):
        self.nfev += 1
        return self.evaluate(t, x)["xdot"]


def closed_loop_rhs(manifold, controller, disturbance=True):
    """The closed-loop vector field ``f(t, x)`` of :func:`~ssmc.simulate.simulate` (see
    :class:`ClosedLoopRHS`); pass it to ``scipy.integrate.solve_ivp``."""
    return ClosedLoopRHS(manifold, controller, disturbance)


# --------------------------------------------------------------------------- ideal sliding motion
def sliding_reference(manifold, phi, x0, horizon, *, rtol=1e-11, atol=1e-12, method="DOP853"):
    """The ideal sliding motion ``sigma(x(t)) = phi(t)`` from ``x0`` (P.2 must hold).

    With ``sigma`` held on ``phi`` the equivalent control gives (Theorem 1's proof)

        x' = (I - g g0^{-1} d sigma/dx) f + g g0^{-1} phi'(t),

    which depends neither on ``delta`` nor on ``Delta_g``: it is the continuous-time (Filippov)
    solution of the robust loop when the sliding mode exists from ``t = 0``.  Returns the
    ``solve_ivp`` solution (with ``dense_output``).
    """
    x0 = check_finite_vector(x0, manifold.system.n, "x0")
    s0 = manifold.sigma_at(x0)
    if not np.allclose(s0, phi(0.0), rtol=0, atol=1e-9 * max(1.0, float(np.abs(s0).max()))):
        raise ValueError(f"phi: phi(0) = {phi(0.0).tolist()} differs from sigma(x0) = {s0.tolist()}; "
                         "the ideal sliding motion starts on phi only when P.2 holds")
    rhs = ClosedLoopRHS(manifold, NominalController(), disturbance=False)
    n, m = rhs.n, rhs.m

    def field(t, x):
        f = np.array(rhs._f(t, *x), dtype=float)
        g = np.array(rhs._g(t, *x), dtype=float).reshape(n, m)
        e, _ = rhs.energy_values(x)
        J = np.array(e[2 + n + m:], dtype=float).reshape(m, n)
        g0 = J @ g
        return f - g @ np.linalg.solve(g0, J @ f - phi.derivative(t))

    # phi' jumps at t_f: integrate the two pieces separately
    pieces = [(0.0, min(phi.tf, horizon))] + ([(phi.tf, horizon)] if horizon > phi.tf else [])
    ts, xs, sols = [], [], []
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


# --------------------------------------------------------------------------- metrics of one run
def sliding_metrics(manifold, tr, band_factor=4.0):
    """Chattering and tracking numbers of one robust (or plain SMC) run ``tr``.

    ``band`` is the reach of one Euler step, ``band_factor * dt * ||g0(x)|| * k`` (the band of
    :class:`~ssmc.simulate.Summary`).  ``reach`` is the *first* recorded time at which
    ``||sigma - phi||`` is inside it (0 when P.2 holds).  From ``reach`` on:

    * ``err_max``, ``err_rms``: the largest and the root-mean-square ``||sigma - phi||`` (the
      tracking error of the reaching phase and the chattering of the sliding phase together;
      ``err_max_after_tf`` is the largest ``||sigma||`` from ``t_f`` on);
    * ``frac_out``: the fraction of the time spent outside the band (the sliding mode is lost);
    * ``du_max``, ``u_tv``: the largest change of ``u`` between two recorded samples and the total
      variation of ``u`` per second (meaningful for ``record_every = 1``); ``u_tv_outside_X`` the
      same rate over the time spent outside ``X``.
    """
    s = tr.summary
    err, band = error_and_band(manifold, tr, band_factor)
    inside = np.flatnonzero(err <= band)
    i0 = int(inside[0]) if len(inside) else None
    tf = s.tf if s.tf is not None else 0.0
    out = {"x0": tuple(s.x0), "dt": s.dt, "safe": s.safe, "min_margin": s.min_barrier_margin,
           "final_norm": s.final_norm, "max_abs_u": s.max_abs_u, "tf": s.tf, "status": s.status,
           "reach": None if i0 is None else float(tr.t[i0])}
    k = 0 if i0 is None else i0
    e = err[k:]
    out["err_max"] = float(e.max())
    out["err_rms"] = float(np.sqrt(np.mean(e ** 2)))
    after = tr.t >= tf
    out["err_max_after_tf"] = float(err[after].max()) if np.any(after) else None
    out["frac_out"] = float(np.mean(err[k:] > band[k:]))
    du = np.linalg.norm(np.diff(tr.u[k:], axis=0), axis=1)
    span = float(tr.t[-1] - tr.t[k])
    out["du_max"] = float(du.max()) if len(du) else 0.0
    out["u_tv"] = float(du.sum() / span) if span > 0 else 0.0
    outX = ~manifold.region.contains(tr.x[k:])
    pair = outX[1:] & outX[:-1]
    t_out = float(np.sum(np.diff(tr.t[k:])[pair]))
    out["u_tv_outside_X"] = float(du[pair].sum() / t_out) if t_out > 0 else None
    return out


def error_and_band(manifold, tr, band_factor=4.0):
    """``||sigma - phi||`` and the Euler band ``band_factor * dt * ||g0|| * k`` at each recorded
    sample of ``tr``; the sliding mode is lost where the first exceeds the second."""
    err = np.linalg.norm(tr.sigma - tr.phi, axis=1)
    g0 = manifold.numeric("g0")(tr.x).reshape(len(tr.t), -1)
    return err, band_factor * tr.summary.dt * np.linalg.norm(g0, axis=1) * tr.gain


def state_error(tr, reference):
    """``max_t ||x(t) - x_ref(t)||`` over the recorded samples of ``tr`` (``reference`` from
    :func:`sliding_reference`)."""
    return float(np.linalg.norm(tr.x - reference(tr.t), axis=1).max())


# --------------------------------------------------------------------------- the studies
def run_robust(ex, x0, *, dt=None, horizon=None, boundary_layer=0.0, record_every=None, disturbance=True):
    """The robust run of ``ex`` from ``x0`` and its :func:`sliding_metrics` (a dict with
    ``trajectory`` and ``warnings`` added).  ``record_every`` defaults to one sample per
    ``1e-4`` s of simulated time."""
    dt = ex.dt if dt is None else float(dt)
    horizon = ex.horizon if horizon is None else float(horizon)
    rec = max(1, int(round(1e-4 / dt))) if record_every is None else int(record_every)
    tr, msgs = _run(ex.manifold, robust_controller(ex, x0, boundary_layer), x0, horizon, dt,
                    record_every=rec, disturbance=disturbance)
    row = sliding_metrics(ex.manifold, tr)
    row.update(trajectory=tr, warnings=msgs, boundary_layer=float(boundary_layer))
    return row


@dataclasses.dataclass
class Case:
    """One uncertainty scenario: what the plant does (``delta``, ``Delta_g``) and what the
    controller is told (``rho``, ``eps``, ``mu``); ``None`` keeps the example's."""

    label: str
    delta: object = None
    Delta_g: object = None
    rho: object = None
    eps: float | None = None
    mu: float | None = None

    def build(self, ex):
        bounds = {k: v for k, v in (("rho", self.rho), ("eps", self.eps), ("mu", self.mu)) if v is not None}
        if self.delta is None and self.Delta_g is None and not bounds:
            return ex
        return rebuild(ex, delta=self.delta, Delta_g=self.Delta_g, name=f"{ex.name}: {self.label}", **bounds)


def sine_disturbance(amplitude, frequency=10):
    """``delta(t) = -amplitude sin(frequency t)`` (Example 2's disturbance has amplitude 5)."""
    return [-sp.nsimplify(amplitude) * sp.sin(frequency * t_symbol)]


def uncertainty_study(ex, cases, x0s=None, *, dt=None, horizon=None):
    """The robust runs of ``ex`` under each :class:`Case`, from each ``x0`` (default: the
    example's initial conditions).  Returns ``{label: [row per x0]}`` (rows of :func:`run_robust`)."""
    x0s = ex.initial_conditions if x0s is None else x0s
    out = {}
    for case in cases:
        exc = case.build(ex)
        out[case.label] = [run_robust(exc, x0, dt=dt, horizon=horizon) for x0 in x0s]
    return out


def worst_case(rows):
    """One row summarising several runs: all safe? the smallest margin, the largest errors, the
    largest final ``||x||`` and fraction of time out of the band."""
    return {"runs": len(rows), "safe": all(r["safe"] for r in rows),
            "min_margin": min(r["min_margin"] for r in rows),
            "err_max": max(r["err_max"] for r in rows),
            "err_rms": max(r["err_rms"] for r in rows),
            "err_max_after_tf": max(r["err_max_after_tf"] for r in rows),
            "frac_out": max(r["frac_out"] for r in rows),
            "final_norm": max(r["final_norm"] for r in rows),
            "max_abs_u": max(r["max_abs_u"] for r in rows),
            "u_tv": max(r["u_tv"] for r in rows),
            "u_tv_outside_X": max((r["u_tv_outside_X"] for r in rows if r["u_tv_outside_X"] is not None), default=None)}


def step_study(ex, dts, x0s=None, *, horizon=None, references=None, nominal=True):
    """Robust (and nominal) runs of ``ex`` at each Euler step in ``dts``.

    Returns a list of rows (dicts): the :func:`sliding_metrics` of each robust run, with
    ``state_err`` against ``references[x0]`` when given (see :func:`sliding_reference`), and the
    nominal verdict from the same ``x0`` at the same step (``nominal_safe``,
    ``nominal_margin``, ``nominal_max_u``).
    """
    x0s = ex.initial_conditions if x0s is None else x0s
    horizon = ex.horizon if horizon is None else float(horizon)
    rows = []
    for dt in dts:
        for x0 in x0s:
            row = run_robust(ex, x0, dt=dt, horizon=horizon)
            tr = row.pop("trajectory")
            if references is not None and tuple(x0) in references:
                row["state_err"] = state_error(tr, references[tuple(x0)])
            if nominal:
                rec = max(1, int(round(1e-4 / dt)))
                ntr, _ = _run(ex.manifold, NominalController(gamma=ex.gamma), x0, horizon, dt, record_every=rec)
                ns = ntr.summary
                row.update(nominal_safe=ns.safe, nominal_margin=ns.min_barrier_margin,
                           nominal_first_unsafe=ns.first_unsafe_time, nominal_max_u=ns.max_abs_u)
            rows.append(row)
    return rows


def by_step(rows):
    """The rows of :func:`step_study` grouped by ``dt``: one row per step with the worst case over
    the initial conditions (:func:`worst_case`), the largest ``state_err`` and the nominal
    verdict from each ``x0`` (``nominal``: a tuple of booleans, True = safe)."""
    out = []
    for dt in sorted({r["dt"] for r in rows}, reverse=True):
        rs = [r for r in rows if r["dt"] == dt]
        row = {"dt": dt} | worst_case(rs)
        errs = [r["state_err"] for r in rs if r.get("state_err") is not None]
        row["state_err"] = max(errs) if errs else None
        if all("nominal_safe" in r for r in rs):
            row["nominal"] = tuple(bool(r["nominal_safe"]) for r in rs)
        out.append(row)
    return out


def loglog_slope(x, y):
    """Least-squares slope of ``log y`` against ``log x`` (the observed order in ``dt``)."""
    x, y = np.log(np.asarray(x, dtype=float)), np.log(np.asarray(y, dtype=float))
    return float(np.polyfit(x, y, 1)[0])


def boundary_layer_study(ex, x0s, layers, *, dt=None, horizon=None):
    """Robust runs with the saturated unit control ``s / max(||s||, bl)`` for each ``bl`` in
    ``layers`` (0: the paper's discontinuous law), every step recorded.  Returns
    ``{bl: [row per x0]}`` with the rows of :func:`run_robust`."""
    return {float(bl): [run_robust(ex, x0, dt=dt, horizon=horizon, boundary_layer=bl, record_every=1)
                        for x0 in x0s] for bl in layers}


# --------------------------------------------------------------------------- variable-step solvers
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
        raise ValueError(f"method: expected one of {', '.join(_SOLVERS)}, got {method!r}")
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


def variable_step_rows(study):
    """One table row per run of :func:`variable_step_study` (solvers first, then Euler):
    ``solver`` (method and setting), ``reached`` (the time reached, marked ``(budget)`` when the
    evaluation budget ran out), ``nfev``, ``steps``, ``h_min``, ``state_err``, ``safe``."""
    rows = []
    for r in study["runs"]:
        reached = f"{r['t_end']:.4g}" + ("" if r["status"] == "finished" else f" ({r['status']})")
        rows.append({"solver": f"{r['method']}, rtol {r['rtol']:g}", "reached": reached, "nfev": r["nfev"],
                     "steps": r["steps"], "h_min": r["h_min"], "state_err": r.get("state_err"), "safe": r["safe"]})
    for e in study["euler"]:
        rows.append({"solver": f"Euler, dt {e['dt']:g}", "reached": f"{e['t_end']:.4g}", "nfev": e["nfev"],
                     "steps": e["nfev"], "h_min": e["dt"], "state_err": e["state_err"], "safe": e["safe"]})
    return rows


def variable_step_study(ex, x0, horizon, solvers, *, budget=150_000, euler_dts=(1e-4, 1e-5)):
    """The robust loop of ``ex`` from ``x0`` (P.2 must hold) by variable-step solvers and by
    Euler, against the ideal sliding motion.

    ``solvers`` is a list of ``(method, rtol)``.  Returns ``{"reference": ..., "runs": [...],
    "euler": [...]}``; each run is a :func:`variable_step_run` dict, each Euler row has the
    number of evaluations (one per step) and the largest state error.
    """
    ctrl = robust_controller(ex, x0)
    ref = sliding_reference(ex.manifold, ctrl.phi, x0, horizon)
    runs = [variable_step_run(ex.manifold, ctrl, x0, horizon, m, rtol=r, budget=budget, reference=ref)
            for m, r in solvers]
    euler = []
    for dt in euler_dts:
        tr, _ = _run(ex.manifold, ctrl, x0, horizon, dt)
        euler.append({"method": "Euler", "dt": float(dt), "nfev": tr.summary.steps, "t_end": float(tr.t[-1]),
                      "state_err": state_error(tr, ref), "safe": tr.summary.safe,
                      "err_max": float(np.abs(tr.sigma - tr.phi).max())})
    # the ideal sliding motion is a smooth ODE: count what the high-order solver spent on it
    return {"reference": ref, "runs": runs, "euler": euler, "reference_nfev": ref.nfev,
            "reference_steps": int(sum(len(s.t) - 1 for s in ref.sols))}


def tv_profile(tr, bin_width=0.5):
    """Total variation of ``u`` per second in consecutive bins of ``bin_width`` s: ``(mids, tv)``."""
    du = np.linalg.norm(np.diff(tr.u, axis=0), axis=1)
    edges = np.arange(0.0, tr.t[-1] + 0.5 * bin_width, bin_width)
    idx = np.clip(np.digitize(tr.t[1:], edges) - 1, 0, len(edges) - 2)
    tv = np.bincount(idx, du, minlength=len(edges) - 1)[: len(edges) - 1] / bin_width
    return 0.5 * (edges[:-1] + edges[1:]), tv


# --------------------------------------------------------------------------- small formulas
def excess_fraction(amplitude, rho, q):
    """Fraction of the time ``|amplitude sin(omega t)| > rho + q``: where Lemma 1's margin
    ``q + rho - |delta(t)|`` (gain at its bound, ``Delta_g = 0``) is negative."""
    A, lim = float(amplitude), float(rho) + float(q)
    if A <= lim:
        return 0.0
    return 1.0 - 2.0 / math.pi * math.asin(lim / A)


def layer_ratio(manifold, tr, boundary_layer):
    """``dt k ||g0||^2 / bl`` along ``tr``: inside the boundary layer the unit control is the
    linear feedback ``-k g0^T (sigma - phi) / bl``, and one Euler step of
    ``sigma' = -k g0 g0^T (sigma - phi) / bl`` is stable only where this ratio is below 2."""
    bl = float(boundary_layer)
    if not bl > 0:
        raise ValueError(f"boundary_layer: must be positive, got {boundary_layer!r}")
    g0 = manifold.numeric("g0")(tr.x).reshape(len(tr.t), -1)
    return tr.summary.dt * tr.gain * np.sum(g0 ** 2, axis=1) / bl


def first_sign_change_of_b(ex, tr):
    """The first recorded sample at which ``b = grad W0 . g`` changes sign along ``tr`` (one input):
    ``{"t", "x", "a", "b"}`` there, or ``None``.  With ``a = grad W0 . f > 0`` at that point the
    Sontag-like ``u_nom ~ -2a/b`` is unbounded (chapter 6)."""
    from .studies import nominal_fields

    F = nominal_fields(ex, tr.x)
    b = F["b"][:, 0]
    idx = np.flatnonzero(np.sign(b[1:]) * np.sign(b[:-1]) < 0)
    if not len(idx):
        return None
    i = int(idx[0]) + 1
    return {"t": float(tr.t[i]), "x": tr.x[i].tolist(), "a": float(F["a"][i]), "b": float(b[i])}
