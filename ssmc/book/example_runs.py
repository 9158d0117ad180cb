"""The runs and studies behind the example chapters (Examples 2 and 3, chapters 6-8) and the
figure command.

Nothing here plots; :mod:`ssmc.book.plots.example_figures` draws what these functions compute,
and the book chapters and ``python -m ssmc figures`` call the same functions, so a figure in the
book and the file the command writes come from one code path.

* :func:`run` -- one closed-loop run of a paper example (robust, nominal or SMC without
  ``phi``), with the package's :class:`~ssmc.systems.SSMCWarning` captured, not printed.
* :func:`step_study` -- the same run at several Euler steps (does the verdict depend on ``dt``?).
* :func:`nominal_map`, :func:`zero_set_curves` -- where the nominal law is unbounded.
* :func:`channel_study` -- Example 3 with the scalar disturbance in each input channel.
* :func:`surface_grid`, :func:`projection_shadows` -- ``dD`` of Example 3 for 3-D figures.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .. import metrics
from ..continuous import _lie_splits, nominal_fields
from ..control import NominalController, RobustController, UnitSMC
from ..simulate import Trajectory, simulate
from ..symbolic import SplitFunction
from ..systems import t as t_symbol
from . import captured

#: Controller kinds understood by :func:`run`, in the order the chapters list them.
KINDS = ("robust", "nominal", "smc")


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
    tr, msgs = captured(simulate, ex.manifold, ctrl, x0, horizon, dt=dt, record_every=record_every, **kwargs)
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


def _plane_fields(ex, bounds, k, who):
    """:func:`~ssmc.continuous.nominal_fields` on a ``k x k`` grid of a 2-D single-input example:
    ``(x1, x2, X1, X2, fields)``."""
    if ex.system.n != 2 or ex.system.m != 1:
        raise ValueError(f"{who}: for the 2-D single-input example only")
    b = np.asarray(bounds, dtype=float)
    x1 = np.linspace(b[0, 0], b[0, 1], k)
    x2 = np.linspace(b[1, 0], b[1, 1], k)
    X1, X2 = np.meshgrid(x1, x2, indexing="xy")
    return x1, x2, X1, X2, nominal_fields(ex, np.stack([X1, X2], axis=-1))


def nominal_map(ex, bounds, k=401):
    """:func:`nominal_fields` on a ``k x k`` grid over ``bounds`` (2-D examples only).

    Returns ``x1, x2`` (1-D axes), ``a``, ``b`` (k x k, scalar input), ``abs_u`` and, for the
    set ``{b = 0}``, the grid points nearest it split by the sign of ``a``.
    """
    x1, x2, X1, X2, F = _plane_fields(ex, bounds, k, "nominal_map")
    return {"x1": x1, "x2": x2, "a": F["a"], "b": F["b"][..., 0], "abs_u": np.abs(F["u_nom"][..., 0]),
            "W0dot": F["W0dot"]}


def channel_study(channels=("first", "second", "both"), kinds=KINDS, *, dt=None, horizon=None, horizon_scale=1.0):
    """Example 3 with the scalar disturbance in each channel; ``{channel: {kind: Run}}``.

    Also reports, per channel, the largest ``||delta(t)||`` over one period against
    ``rho = 5`` (key ``"max_delta_norm"``).
    """
    from .. import examples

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
    from .. import examples

    ex = examples.get("example2")
    return {kind: [run(ex, x0, kind, dt=dt, horizon_scale=horizon_scale) for x0 in ex.initial_conditions]
            for kind in kinds}


def example3_runs(channel="first", kinds=KINDS, *, dt=None, horizon_scale=1.0):
    """Example 3 from the paper's initial condition: ``{kind: Run}``."""
    from .. import examples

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

    x1, x2, X1, X2, F = _plane_fields(ex, bounds, k, "zero_set_curves")
    lines = contourpy.contour_generator(X1, X2, F["b"][..., 0]).lines(0.0)
    a_s, (b_s,), (gb_s,) = _lie_splits(ex)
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

