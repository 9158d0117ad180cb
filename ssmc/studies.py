"""The numerical studies behind the example chapters (Examples 2 and 3) and the figure script.

Nothing here plots; :mod:`ssmc.plotting.examples` draws what these functions compute, and the
book chapters and ``python -m ssmc figures`` call the same functions, so a figure in the book
and the file the command writes come from one code path.

* :func:`run` -- one closed-loop run of a paper example (robust, nominal or SMC without
  ``phi``), with the package's :class:`~ssmc.systems.SSMCWarning` captured, not printed.
* :func:`step_study` -- the same run at several Euler steps (does the verdict depend on ``dt``?).
* :func:`nominal_fields` / :func:`nominal_map` -- ``a = grad W0 . f``, ``b = grad W0 . g`` and
  the Sontag-like ``u_nom`` on points or on a grid: where the nominal law is unbounded.
* :func:`nominal_filippov` -- the continuous-time (Filippov) nominal closed loop of a
  single-input example, integrated with an adaptive solver that treats the attractive part of
  ``{b = 0, a > 0}`` as a sliding surface.  This is the reference the Euler runs of the
  nominal law are compared with.
* :func:`channel_study` -- Example 3 with the scalar disturbance in each input channel.
* :func:`surface_grid` -- a structured (theta, phi) grid of points on ``dD`` by ray casting,
  for ``plot_surface``.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from . import metrics
from .control import NominalController, RobustController, UnitSMC
from .simulate import Trajectory, simulate
from .systems import SSMCWarning, t as t_symbol

#: Controller kinds understood by :func:`run`, in the order the chapters list them.
KINDS = ("robust", "nominal", "smc")


# --------------------------------------------------------------------------- closed-loop runs
@dataclass
class Run:
    """One simulation of a paper example and what it warned about."""

    example: str
    x0: tuple
    kind: str
    dt: float
    horizon: float
    trajectory: Trajectory
    warnings: list = field(default_factory=list)

    @property
    def summary(self):
        return self.trajectory.summary

    @property
    def label(self):
        return f"{self.kind} from {tuple(float(v) for v in self.x0)}"


def controller_for(ex, kind, x0=None):
    """The controller object of ``kind`` (see :data:`KINDS`) with the example's parameters."""
    if kind == "nominal":
        return NominalController(gamma=ex.gamma)
    if kind == "smc":
        return UnitSMC(q=ex.q, gamma=ex.gamma)
    if kind == "robust":
        if x0 is None:
            raise ValueError("x0: the robust controller needs x0 to pick its transient phi")
        return RobustController(ex.default_transient(x0), q=ex.q, gamma=ex.gamma)
    raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")


def run(ex, x0, kind, *, dt=None, horizon=None, horizon_scale=1.0, record_every=1, **kwargs):
    """Simulate ``ex`` from ``x0`` with the controller ``kind``.

    ``dt`` and ``horizon`` default to the example's (the paper's ``1e-4`` and the chapter's
    horizon); ``horizon_scale`` shortens the horizon (the figure test uses it).  Warnings of
    category :class:`~ssmc.systems.SSMCWarning` are recorded in :attr:`Run.warnings` (their
    messages) instead of being shown: the chapters print them deliberately.  ``record_every``
    defaults to 1 because :class:`~ssmc.simulate.Summary`'s barrier margin is computed from the
    recorded samples.
    """
    dt = ex.dt if dt is None else float(dt)
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    ctrl = controller_for(ex, kind, x0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SSMCWarning)
        tr = simulate(ex.manifold, ctrl, x0, horizon, dt=dt, record_every=record_every, **kwargs)
    msgs = []
    for w in caught:
        if issubclass(w.category, SSMCWarning):
            msgs.append(str(w.message))
        else:  # anything else is not ours to hide
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return Run(ex.name, tuple(float(v) for v in x0), kind, dt, horizon, tr, msgs)


def step_study(ex, x0, kind, dts, *, horizon=None, horizon_scale=1.0):
    """:func:`run` at each Euler step in ``dts``; returns the list of :class:`Run`."""
    return [run(ex, x0, kind, dt=dt, horizon=horizon, horizon_scale=horizon_scale) for dt in dts]


def summary_row(r: Run, unsafe=None):
    """The chapter's metrics of one run as a dict (times in s)."""
    s = r.summary
    row = {"x0": r.x0, "controller": r.kind, "dt": r.dt, "safe": s.safe,
           "first_unsafe_time": s.first_unsafe_time, "min_margin": s.min_barrier_margin,
           "min_margin_time": s.min_barrier_margin_time, "reach_time": s.reach_time,
           "final_norm": s.final_norm, "max_abs_u": s.max_abs_u, "tf": s.tf}
    if unsafe is not None:
        iv = metrics.time_inside(unsafe, r.trajectory.t, r.trajectory.x)
        row["intervals_in_D"] = iv
        row["time_in_D"] = float(sum(b - a + r.dt for a, b in iv))
    return row


def markdown_table(rows, columns):
    """A GitHub/MyST Markdown table.  ``columns`` is a list of ``(header, key, format)``;
    ``format`` is a format spec, a callable, or ``None`` (``str``); ``None`` values print as -."""
    head = "| " + " | ".join(h for h, _, _ in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    lines = [head, sep]
    for r in rows:
        cells = []
        for _, key, fmt in columns:
            v = r.get(key)
            if v is None:
                cells.append("-")
            elif callable(fmt):
                cells.append(fmt(v))
            elif isinstance(v, bool):
                cells.append("yes" if v else "no")
            elif fmt:
                cells.append(format(v, fmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fmt_x0(x0, compact=False):
    """``(3.5, 1.5)``; ``compact=True`` drops the space (for narrow table columns)."""
    return "(" + ("," if compact else ", ").join(f"{v:g}" for v in x0) + ")"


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
    from .symbolic import Split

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
    from .symbolic import SplitFunction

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
    with np.errstate(all="ignore"):
        r = np.sqrt(a * a + gamma * bb * bb)
        num = np.where(a > 0, a + r, gamma * bb * bb / (r - a))
        coef = np.where(bb > 0, -num / bb, 0.0)
    u = coef[:, None] * b
    wdot = a + np.sum(b * u, axis=1)
    return {"a": a.reshape(lead), "b": b.reshape(lead + (S.m,)), "u_nom": u.reshape(lead + (S.m,)),
            "W0dot": wdot.reshape(lead)}


def nominal_map(ex, bounds, k=401):
    """:func:`nominal_fields` on a ``k x k`` grid over ``bounds`` (2-D examples only).

    Returns ``x1, x2`` (1-D axes), ``a``, ``b`` (k x k, scalar input), ``abs_u`` and, for the
    set ``{b = 0}``, the grid points nearest it split by the sign of ``a``.
    """
    if ex.system.n != 2 or ex.system.m != 1:
        raise ValueError("nominal_map: for the 2-D single-input example only")
    b = np.asarray(bounds, dtype=float)
    x1 = np.linspace(b[0, 0], b[0, 1], k)
    x2 = np.linspace(b[1, 0], b[1, 1], k)
    X1, X2 = np.meshgrid(x1, x2, indexing="xy")
    F = nominal_fields(ex, np.stack([X1, X2], axis=-1))
    return {"x1": x1, "x2": x2, "a": F["a"], "b": F["b"][..., 0], "abs_u": np.abs(F["u_nom"][..., 0]),
            "W0dot": F["W0dot"]}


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
        raise ValueError("nominal_filippov: implemented for one input and Delta_g = 0 (Example 2)")
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    a_s, (b_s,), (gb_s,) = _lie_splits(ex)
    from .symbolic import Split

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
        r = math.sqrt(a * a + gamma * bb * bb)
        num = a + r if a > 0 else gamma * bb * bb / (r - a)
        return -num / b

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

    ``u_eps = -(a + sqrt(a^2 + gamma b^4)) b / (b^2 + eps^2)`` equals the Sontag-like law up to
    a factor ``b^2/(b^2 + eps^2)`` and is bounded by ``~ a/eps``; the closed loop is then an
    ordinary (stiff) ODE, integrated with Radau.  As ``eps -> 0`` its solutions approach the
    Filippov solution of :func:`nominal_filippov`: an independent check of that reference.
    Returns ``(t, x)`` on ``samples`` equally spaced times.  Single input, ``Delta_g = 0``.
    """
    S = ex.system
    if S.m != 1 or any(v != 0 for v in S.Delta_g):
        raise ValueError("nominal_regularized: implemented for one input and Delta_g = 0 (Example 2)")
    a_s, (b_s,), _ = _lie_splits(ex)
    ev = _Branches([a_s, b_s], S.states, ex.energy.region)
    ff = sp.lambdify(S.states, list(S.f), "math")
    gf = sp.lambdify(S.states, list(S.g[:, 0]), "math")
    df = sp.lambdify((t_symbol,) + tuple(S.states), S.delta[0], "math")
    gamma, e2 = float(ex.gamma), float(eps) ** 2

    def rhs(t, x):
        a, b = ev(x)
        r = math.sqrt(a * a + gamma * b ** 4)
        num = a + r if a > 0 else (gamma * b ** 4 / (r - a) if r > a else 0.0)
        u = -num * b / (b * b + e2) + (df(t, *x) if disturbance else 0.0)
        f, g = ff(*x), gf(*x)
        return [f[i] + g[i] * u for i in range(S.n)]

    sol = solve_ivp(rhs, (0.0, float(horizon)), np.asarray(x0, dtype=float), method="Radau", rtol=rtol, atol=atol,
                    dense_output=True)
    if sol.status != 0:
        raise RuntimeError(f"nominal_regularized: the solver failed: {sol.message}")
    tt = np.linspace(0.0, float(horizon), samples)
    return tt, sol.sol(tt).T


# --------------------------------------------------------------------------- Example 3
def channel_study(channels=("first", "second", "both"), kinds=KINDS, *, dt=None, horizon=None, horizon_scale=1.0):
    """Example 3 with the scalar disturbance in each channel; ``{channel: {kind: Run}}``.

    Also reports, per channel, the largest ``||delta(t)||`` over one period against
    ``rho = 5`` (key ``"max_delta_norm"``).
    """
    from . import examples

    out = {}
    tt = np.linspace(0.0, 2 * np.pi / 10, 20001)
    for ch in channels:
        ex = examples.get("example3", channel=ch)
        x0 = ex.initial_conditions[0]
        dfun = sp.lambdify((t_symbol,) + tuple(ex.system.states), list(ex.system.delta), "numpy")
        vals = np.array([np.broadcast_to(np.asarray(v, dtype=float), tt.shape) for v in dfun(tt, *x0)])
        res = {kind: run(ex, x0, kind, dt=dt, horizon=horizon, horizon_scale=horizon_scale) for kind in kinds}
        res["max_delta_norm"] = float(np.linalg.norm(vals, axis=0).max())
        res["rho"] = float(ex.system.rho)
        out[ch] = res
    return out


def surface_grid(unsafe, n_theta=48, n_phi=24, bisections=60):
    """Points of ``dD`` on a structured grid of rays from :attr:`UnsafeSet.center`.

    Ray directions are ``(cos th sin ph, sin th sin ph, cos ph)`` for ``n_theta`` azimuths
    ``th`` in ``[0, 2 pi]`` (the first and last coincide, closing the surface) and ``n_phi``
    polar angles ``ph`` in ``[0, pi]``.  Along each ray the first crossing of ``d = 0`` is found
    by bisection (``D`` is star-shaped about its center: the package's
    :meth:`~ssmc.energy.UnsafeSet.boundary_points` checks that on its own rays).  Returns three
    ``(n_phi, n_theta)`` arrays ``X, Y, Z`` for ``Axes3D.plot_surface``.
    """
    if len(unsafe.states) != 3:
        raise ValueError("surface_grid: for three-dimensional unsafe sets")
    c = np.asarray(unsafe.center, dtype=float)
    th = np.linspace(0.0, 2 * np.pi, n_theta)
    ph = np.linspace(0.0, np.pi, n_phi)
    TH, PH = np.meshgrid(th, ph, indexing="xy")
    U = np.stack([np.cos(TH) * np.sin(PH), np.sin(TH) * np.sin(PH), np.cos(PH)], axis=-1).reshape(-1, 3)
    b = unsafe.region.bounds_float()
    with np.errstate(divide="ignore", invalid="ignore"):
        r_hi = np.where(U > 0, (b[:, 1] - c) / U, np.inf)
        r_lo = np.where(U < 0, (b[:, 0] - c) / U, np.inf)
    rmax = np.min(np.minimum(r_hi, r_lo), axis=1) * (1 - 1e-12)
    lo = np.zeros(len(U))
    hi = rmax.copy()
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        v = unsafe.level_value(c[None, :] + mid[:, None] * U)
        inside = np.isfinite(v) & (v < 0)
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    P = c[None, :] + (0.5 * (lo + hi))[:, None] * U
    P = P.reshape(n_phi, n_theta, 3)
    return P[..., 0], P[..., 1], P[..., 2]


def projection_shadows(unsafe, k=161, k_other=61, pairs=((0, 1), (0, 2), (1, 2))):
    """The shadow of a 3-D ``D`` on each coordinate plane, as a level function on a grid.

    For the plane ``(x_i, x_j)`` the value at a grid node is the minimum of ``D``'s level
    ``d`` over ``k_other`` samples of the remaining coordinate across ``X``: it is negative
    exactly where the line through the node along the missing axis meets ``D`` (up to the
    sampling).  Returns ``{(i, j): (G_i, G_j, L)}`` for ``contourf(..., levels=[-inf, 0])``.
    """
    b = unsafe.region.bounds_float()
    out = {}
    for i, j in pairs:
        (l,) = [v for v in range(3) if v not in (i, j)]
        gi = np.linspace(b[i, 0], b[i, 1], k)
        gj = np.linspace(b[j, 0], b[j, 1], k)
        gl = np.linspace(b[l, 0], b[l, 1], k_other)[1:-1]
        Gi, Gj = np.meshgrid(gi, gj, indexing="xy")
        P = np.zeros(Gi.shape + (len(gl), 3))
        P[..., i] = Gi[..., None]
        P[..., j] = Gj[..., None]
        P[..., l] = gl
        L = unsafe.level_value(P).min(axis=-1)
        out[(i, j)] = (Gi, Gj, np.where(np.isfinite(L), L, 1e3))
    return out


def example2_runs(kinds=("robust", "nominal"), *, dt=None, horizon_scale=1.0):
    """Example 2 from each of the paper's initial conditions: ``{kind: [Run, ...]}``."""
    from . import examples

    ex = examples.get("example2")
    return {kind: [run(ex, x0, kind, dt=dt, horizon_scale=horizon_scale) for x0 in ex.initial_conditions]
            for kind in kinds}


def example3_runs(channel="first", kinds=KINDS, *, dt=None, horizon_scale=1.0):
    """Example 3 from the paper's initial condition: ``{kind: Run}``."""
    from . import examples

    ex = examples.get("example3", channel=channel)
    x0 = ex.initial_conditions[0]
    return {kind: run(ex, x0, kind, dt=dt, horizon_scale=horizon_scale) for kind in kinds}


def zero_set_curves(ex, bounds, k=801):
    """The curves of ``{b = 0}`` (``b = grad W0 . g``, scalar input) in a 2-D box, with ``a`` and
    ``grad b . g`` at every vertex.

    Returns a list of dicts with ``points`` (N x 2), ``a`` (N) and ``g0b`` (N); on ``{b = 0}``
    the Sontag-like law gives ``dW0/dt = a``, and where ``a > 0`` the law is unbounded on
    approach (``u_nom ~ -2a/b``); if also ``g0b > 0`` both sides push the state onto the curve.
    """
    import contourpy

    if ex.system.n != 2 or ex.system.m != 1:
        raise ValueError("zero_set_curves: for the 2-D single-input example only")
    bnd = np.asarray(bounds, dtype=float)
    x1 = np.linspace(bnd[0, 0], bnd[0, 1], k)
    x2 = np.linspace(bnd[1, 0], bnd[1, 1], k)
    X1, X2 = np.meshgrid(x1, x2, indexing="xy")
    F = nominal_fields(ex, np.stack([X1, X2], axis=-1))
    lines = contourpy.contour_generator(X1, X2, F["b"][..., 0]).lines(0.0)
    a_s, (b_s,), (gb_s,) = _lie_splits(ex)
    from .symbolic import SplitFunction

    gbf = SplitFunction(gb_s.map(lambda M: M * ex.system.g), ex.system.states, ex.energy.region)
    out = []
    for L in lines:
        L = np.asarray(L, dtype=float)
        if len(L) < 2:
            continue
        fv = nominal_fields(ex, L)
        out.append({"points": L, "a": fv["a"], "g0b": gbf(L).reshape(len(L))})
    return out


def split_runs(points, labels):
    """Split a polyline into maximal runs of equal ``labels``: ``{label: [segment, ...]}``.

    Consecutive runs share their boundary vertex, so the drawn pieces join up.
    """
    labels = np.asarray(labels)
    out = {}
    k = 0
    while k < len(labels):
        j = k
        while j + 1 < len(labels) and labels[j + 1] == labels[k]:
            j += 1
        out.setdefault(labels[k].item(), []).append(points[max(k - 1, 0): j + 1])
        k = j + 1
    return out


def classify_zero_set(curve):
    """Label each vertex of a :func:`zero_set_curves` curve: ``"attracting"`` (``a > 0`` and
    ``grad b . g > 0``: the nominal solution slides on it with ``dW0/dt = a > 0``),
    ``"repelling"`` (``a > 0``, ``grad b . g < 0``) or ``"regular"`` (``a <= 0``: ``u_nom`` is
    bounded and ``dW0/dt < 0`` nearby)."""
    a, g = curve["a"], curve["g0b"]
    return np.where(a > 0, np.where(g > 0, "attracting", "repelling"), "regular")
