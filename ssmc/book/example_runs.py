"""The runs and studies behind the example chapters (Examples 2 and 3, chapters 6-8) and the
figure command.

The chapters compute what they quote in their own cells; this module keeps what several pages,
tests or ``python -m ssmc figures`` share, and the layout of the chapters' tables.  Nothing here plots
(:mod:`ssmc.book.plots.example_figures` does).

* :func:`run` -- one closed-loop run (robust, nominal or SMC without ``phi``), its
  :class:`~ssmc.errors.SSMCWarning` messages recorded, not printed; :func:`step_study`,
  :func:`example2_step_runs` the same at several Euler steps, and :func:`step_dependence` /
  :func:`step_dependence_phrase` say a verdict with its dependence on the step.
* :func:`nominal_map`, :func:`zero_set_curves` -- where Example 2's nominal law is unbounded.
* :func:`channel_study` -- Example 3 with the scalar disturbance in each input channel.
* :func:`surface_grid`, :func:`projection_shadows` -- ``dD`` of Example 3 for 3-D figures.
* :data:`COLUMNS`, :func:`table` -- the chapters' tables.
"""
from __future__ import annotations

import textwrap
from dataclasses import dataclass, field

import numpy as np

from .. import examples, metrics
from ..general_plots import unsafe_projection
from ..nominal_law import lie_splits, nominal_fields
from ..simulation import simulate
from ..trajectory import Trajectory
from ..symbolic import SplitFunction, lambdify
from ..systems import t as t_symbol
from ..tables import fmt_x0
from . import Table, captured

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


def run(ex, x0, kind, *, dt=None, horizon=None, horizon_scale=1.0, record_every=1, **kwargs):
    """Simulate ``ex`` from ``x0`` with the controller ``kind`` (:meth:`ssmc.problem.Problem.controller`).

    ``dt`` and ``horizon`` default to the example's; ``horizon_scale`` shortens the horizon.
    ``record_every`` defaults to 1: :class:`~ssmc.trajectory.Summary`'s time in ``D`` is read
    off the recorded samples.
    """
    dt = ex.dt if dt is None else float(dt)
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    tr, msgs = captured(simulate, ex.manifold, ex.controller(kind, x0=x0), x0, horizon, dt=dt,
                        record_every=record_every, **kwargs, step_check=False)
    return Run(ex.name, tuple(float(v) for v in x0), kind, dt, horizon, tr, msgs)


def step_study(ex, x0, kind, dts, *, horizon=None, horizon_scale=1.0):
    """:func:`run` at each Euler step in ``dts``; returns the list of :class:`Run`."""
    return [run(ex, x0, kind, dt=dt, horizon=horizon, horizon_scale=horizon_scale) for dt in dts]


def summary_row(r: Run, unsafe=None):
    """The chapter's metrics of one run as a dict (times in s); with ``unsafe``, also the
    intervals spent in ``D`` and their total length."""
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


def example2_runs(kinds=("robust", "nominal"), *, dt=None, horizon_scale=1.0):
    """Example 2 from each of the paper's initial conditions: ``{kind: [Run, ...]}``."""
    ex = examples.get("example2")
    return {kind: [run(ex, x0, kind, dt=dt, horizon_scale=horizon_scale) for x0 in ex.initial_conditions]
            for kind in kinds}


def example3_runs(channel="first", kinds=KINDS, *, dt=None, horizon_scale=1.0):
    """Example 3 from the paper's initial condition: ``{kind: Run}``."""
    ex = examples.get("example3", channel=channel)
    x0 = ex.initial_conditions[0]
    return {kind: run(ex, x0, kind, dt=dt, horizon_scale=horizon_scale) for kind in kinds}


def warning_lines(runs):
    """The recorded warnings of ``runs``, one line each, ``"<label>: <message>"`` (the chapters
    print them: a warning on stderr fails the strict build)."""
    return [f"{r.label}: {w}" for r in runs for w in r.warnings]


def W0_after_tf(t, W0, tf):
    """How ``W0`` behaves on the recorded steps from ``tf`` on: ``mono_until``, the time up to
    which it decreases at every step (the end of the record if it never rises), ``rise``, its
    largest rise above its running minimum (0 if none), and ``rise_t``, where that rise is
    largest (``None`` if it never rises)."""
    t, W = np.asarray(t, dtype=float), np.asarray(W0, dtype=float)
    k = t >= tf
    tt, WW = t[k], W[k]
    up = np.flatnonzero(np.diff(WW) > 0)
    r = WW - np.minimum.accumulate(WW)
    return {"mono_until": float(tt[up[0]] if len(up) else tt[-1]), "rise": float(r.max()),
            "rise_t": float(tt[np.argmax(r)]) if r.max() > 0 else None}


# --------------------------------------------------------------------------- the step
#: The Euler steps of chapter 6's step study of the nominal runs (the robust ones use the
#: paper's step and half of it).
EX2_NOMINAL_STEPS = (2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5)


def example2_step_runs(ex, dts=EX2_NOMINAL_STEPS, robust_dts=(1e-4, 5e-5), *, horizon_scale=1.0):
    """Example 2's step study: ``{(kind, x0): [Run at each step]}``, the robust law at
    ``robust_dts`` and the nominal one at ``dts``, from each initial condition."""
    out = {}
    for x0 in ex.initial_conditions:
        key = tuple(float(v) for v in x0)          # as :attr:`Run.x0`
        out[("robust", key)] = step_study(ex, x0, "robust", list(robust_dts), horizon_scale=horizon_scale)
        out[("nominal", key)] = step_study(ex, x0, "nominal", list(dts), horizon_scale=horizon_scale)
    return out


def step_verdict(r):
    """A run's verdict in a step table: ``"safe, <min margin>"`` or ``"unsafe, <entry time> s"``."""
    s = r.summary
    return f"safe, {s.min_barrier_margin:.4f}" if s.safe else f"unsafe, {s.first_unsafe_time:.4f} s"


def _step_verdict(runs, all_safe, none_safe, some_safe):
    """The steps at which ``runs`` are safe, put into one of three templates (``{n}``, ``{k}``, ``{dts}``)."""
    safe = [r.dt for r in runs if r.summary.safe]
    n = len(runs)
    template = all_safe if len(safe) == n else none_safe if not safe else some_safe
    return template.format(n=n, k=len(safe), dts=", ".join(f"{dt:g}" for dt in safe))


def step_dependence(runs):
    """A verdict with its dependence on the step, for the same run at several steps:
    ``"yes at all n steps"``, ``"no at all n steps"`` or ``"yes only at dt = ... (k of n)"``."""
    return _step_verdict(runs, "yes at all {n} steps", "no at all {n} steps", "yes only at dt = {dts} ({k} of {n})")


def step_dependence_phrase(runs):
    """:func:`step_dependence` for the prose: ``"safe at all n steps tried"``, ``"unsafe at all n
    steps tried"`` or ``"safe only at dt = ... (k of the n steps tried)"``."""
    return _step_verdict(runs, "safe at all {n} steps tried", "unsafe at all {n} steps tried",
                         "safe only at $dt$ = {dts} s ({k} of the {n} steps tried)")


# --------------------------------------------------------------------------- Example 2: the nominal law
def _plane_fields(ex, bounds, k, who):
    """:func:`~ssmc.nominal_law.nominal_fields` on a ``k x k`` grid of a 2-D single-input
    example: ``(x1, x2, X1, X2, fields)``."""
    if ex.system.n != 2 or ex.system.m != 1:
        raise ValueError(f"{who}: for the 2-D single-input example only")
    b = np.asarray(bounds, dtype=float)
    x1 = np.linspace(b[0, 0], b[0, 1], k)
    x2 = np.linspace(b[1, 0], b[1, 1], k)
    X1, X2 = np.meshgrid(x1, x2, indexing="xy")
    return x1, x2, X1, X2, nominal_fields(ex, np.stack([X1, X2], axis=-1))


def nominal_map(ex, bounds, k=401):
    """The nominal law on a ``k x k`` grid over ``bounds``: the axes ``x1``, ``x2`` and
    ``a``, ``b``, ``abs_u`` (``|u_nom|``), ``W0dot`` on the grid."""
    x1, x2, X1, X2, F = _plane_fields(ex, bounds, k, "nominal_map")
    return {"x1": x1, "x2": x2, "a": F["a"], "b": F["b"][..., 0], "abs_u": np.abs(F["u_nom"][..., 0]),
            "W0dot": F["W0dot"]}


def zero_set_curves(ex, bounds, k=801):
    """The curves of ``{b = 0}`` (``b = grad W0 . g``, scalar input) in a 2-D box: dicts with
    ``points`` (N x 2), ``a`` and ``g0b`` (``grad b . g``) at every vertex.  On ``{b = 0}``,
    ``dW0/dt = a``; where ``a > 0`` the law is unbounded on approach (``u_nom ~ -2a/b``)."""
    import contourpy

    x1, x2, X1, X2, F = _plane_fields(ex, bounds, k, "zero_set_curves")
    lines = contourpy.contour_generator(X1, X2, F["b"][..., 0]).lines(0.0)
    a_s, (b_s,), (gb_s,) = lie_splits(ex)
    gbf = SplitFunction(gb_s.map(lambda M: M * ex.system.g), ex.system.states, ex.energy.region)
    out = []
    for L in lines:
        L = np.asarray(L, dtype=float)
        if len(L) < 2:
            continue
        out.append({"points": L, "a": nominal_fields(ex, L)["a"], "g0b": gbf(L).reshape(len(L))})
    return out


def split_runs(points, labels):
    """Split a polyline into maximal runs of equal ``labels``: ``{label: [segment, ...]}``;
    consecutive runs share their boundary vertex, so the drawn pieces join up."""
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
    ``"repelling"`` (``a > 0``, ``grad b . g < 0``) or ``"regular"`` (``a <= 0``)."""
    a, g = curve["a"], curve["g0b"]
    return np.where(a > 0, np.where(g > 0, "attracting", "repelling"), "regular")


# --------------------------------------------------------------------------- Example 3
def channel_study(channels=("first", "second", "both"), kinds=KINDS, *, dt=None, horizon=None, horizon_scale=1.0):
    """Example 3 with the scalar disturbance in each channel: ``{channel: {kind: Run}}``, with,
    per channel, the largest ``||delta(t)||`` over one period (``"max_delta_norm"``) and ``"rho"``."""
    out = {}
    tt = np.linspace(0.0, 2 * np.pi / 10, 20001)
    for ch in channels:
        ex = examples.get("example3", channel=ch)
        x0 = ex.initial_conditions[0]
        dfun = lambdify((t_symbol,) + tuple(ex.system.states), list(ex.system.delta), "numpy")
        vals = np.array([np.broadcast_to(np.asarray(v, dtype=float), tt.shape) for v in dfun(tt, *x0)])
        res = {kind: run(ex, x0, kind, dt=dt, horizon=horizon, horizon_scale=horizon_scale) for kind in kinds}
        res["max_delta_norm"] = float(np.linalg.norm(vals, axis=0).max())
        res["rho"] = float(ex.system.rho)
        out[ch] = res
    return out


def channel_warnings(study, width=100):
    """The warnings of :func:`channel_study`'s runs, ``"<channel>, <run>: <message>"`` wrapped to
    ``width`` (the "both" channel exceeds rho on purpose, and the chapter prints them)."""
    return [textwrap.fill(f"{ch}, {r.kind} from {fmt_x0(r.x0)}: {w}", width, subsequent_indent="    ")
            for ch, res in study.items() for r in res.values() if isinstance(r, Run) for w in r.warnings]


def surface_grid(unsafe, n_theta=48, n_phi=24, bisections=60):
    """Points of ``dD`` on a structured grid of rays from :attr:`UnsafeSet.center`, for
    ``Axes3D.plot_surface``: three ``(n_phi, n_theta)`` arrays ``X, Y, Z``.

    Directions ``(cos th sin ph, sin th sin ph, cos ph)``, ``th`` in ``[0, 2 pi]`` (first and last
    coincide, closing the surface), ``ph`` in ``[0, pi]``; the crossing of ``d = 0`` by
    bisection (``D`` is star-shaped about its center, as
    :meth:`~ssmc.barrier.UnsafeSet.boundary_points` checks).
    """
    if len(unsafe.states) != 3:
        raise ValueError("surface_grid: for three-dimensional unsafe sets")
    c = np.asarray(unsafe.center, dtype=float)
    TH, PH = np.meshgrid(np.linspace(0.0, 2 * np.pi, n_theta), np.linspace(0.0, np.pi, n_phi), indexing="xy")
    U = np.stack([np.cos(TH) * np.sin(PH), np.sin(TH) * np.sin(PH), np.cos(PH)], axis=-1).reshape(-1, 3)
    b = unsafe.region.bounds_float()
    with np.errstate(divide="ignore", invalid="ignore"):
        r_hi = np.where(U > 0, (b[:, 1] - c) / U, np.inf)
        r_lo = np.where(U < 0, (b[:, 0] - c) / U, np.inf)
    lo = np.zeros(len(U))
    hi = np.min(np.minimum(r_hi, r_lo), axis=1) * (1 - 1e-12)
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        v = unsafe.level_value(c[None, :] + mid[:, None] * U)
        inside = np.isfinite(v) & (v < 0)
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    P = (c[None, :] + (0.5 * (lo + hi))[:, None] * U).reshape(n_phi, n_theta, 3)
    return P[..., 0], P[..., 1], P[..., 2]


def projection_shadows(unsafe, k=161, k_other=61, pairs=((0, 1), (0, 2), (1, 2))):
    """The shadow of a 3-D ``D`` on each coordinate plane (:func:`ssmc.general_plots.unsafe_projection`
    over ``X``, ``k_other - 2`` inner samples of the missing coordinate): ``{(i, j): (G_i, G_j, L)}``,
    ``L < 0`` where the line through the node along the missing axis meets ``D``."""
    b = unsafe.region.bounds_float()
    return {(i, j): unsafe_projection(unsafe, (i, j), b[[i, j]], k=k, k_other=k_other - 2) for i, j in pairs}


# --------------------------------------------------------------------------- the chapters' tables
_D, _X = "$\\mathcal{D}$", "$\\mathcal{X}$"
_IN_D = ("first_unsafe_time", f"in {_D} at [s]", ".4f")
_TIME_IN_D = ("time_in_D", f"time in {_D} [s]", ".4f")
_MARGIN = ("min_margin", "min margin", ".4f")
_FINAL = ("final_norm", "final $\\lVert x\\rVert$", ".1e")
_UMAX = ("max_abs_u", "max $\\lvert u\\rvert$", ".4g")
_CONTROLLER = ("controller", "controller", None)
_SAFE = ("safe", "safe", None)

#: The columns ``(key, header, format)`` of each table of chapters 6 and 7, by glue name
#: (``"dts"`` in ``tab_ex2_steps``: one column per Euler step, given to :func:`table`).
COLUMNS = {
    "tab_ex2_phi": [("x0", "$x_0$", None), ("sigma0", r"$\sigma(x_0)$", "g"), ("alpha", r"$\alpha$", "g"),
                    ("beta", r"$\beta$", "g"), ("phi0", r"$\phi(0) = 2\alpha$", "g"),
                    ("tf", "$t_f$ (first zero of $\\phi$)", ".6f"), ("paper_tf", "$t_f$ printed", None)],
    "tab_ex2_metrics": [("x0s", "$x_0$", None), _CONTROLLER, _SAFE, ("steps", "safe at the steps tried", None),
                        _IN_D, _MARGIN, ("reach_time", "reach [s]", ".4f"),
                        ("F_time", "in $\\mathcal{F}$ at [s]", ".4f"), _FINAL, _UMAX],
    "tab_ex2_steps": [("x0s", "$x_0$", None), _CONTROLLER, "dts", ("umax", "max $\\lvert u\\rvert$", None)],
    "tab_ex2_filippov": [("x0", "$x_0$", None), ("dist", "$\\delta$", None),
                         ("sliding", "slides on $b=0$ during [s]", None),
                         ("rise", "rise of $W_0$ while sliding", ".3f"), _SAFE, ("margin", "min margin", ".4f"),
                         ("final", "final $\\lVert x\\rVert$", ".2e")],
    "tab_ex2_regularized": [("eps", "$\\epsilon$", "g"),
                            ("dev", "max $\\lVert x_\\epsilon(t) - x_{F}(t)\\rVert_\\infty$ on $[0, 2]$ s", ".2e")],
    "tab_ex2_euler": [("dt", "$dt$ [s]", "g"), ("entered", f"enters {_D}", None), ("t_in", f"first time in {_D} [s]", ".5f"),
                      ("umax", "max $\\lvert u_{nom}\\rvert$", ".3g"),
                      ("jump", "$dt \\cdot \\max\\lvert u_{nom}\\rvert$", ".3f")],
    "tab_ex3_metrics": [_CONTROLLER, _SAFE, _IN_D, _TIME_IN_D, _MARGIN, ("reach_time", "reach [s]", ".4f"),
                        ("F_time", f"in {_X} at [s]", ".4f"), _FINAL, _UMAX],
    "tab_ex3_steps": [_CONTROLLER, ("dt", "$dt$ [s]", "g"), _SAFE, _IN_D, _TIME_IN_D, _MARGIN, _FINAL],
    "tab_ex3_channels": [("channel", "channel", None), ("dmax", "max $\\lVert\\delta\\rVert$", ".4f"), _CONTROLLER,
                         _SAFE, ("safe_half", "safe at $dt/2$", None), _IN_D, _TIME_IN_D, _MARGIN, _FINAL],
    "tab_ex3_corrected": [("pair", "constants", None), _CONTROLLER, _SAFE, _IN_D, _MARGIN, _FINAL],
}

#: How chapter 7 names the three controllers in its tables.
CONTROLLER_NAMES = {"robust": "robust", "nominal": "nominal", "smc": "SMC without $\\phi$"}


def table(name, rows, dts=()):
    """The table ``name`` of :data:`COLUMNS` with ``rows`` (``None`` printed as ``-``), ready to
    glue: its cells are shown by the digits rule (:class:`ssmc.book.Table`)."""
    cols = []
    for c in COLUMNS[name]:
        cols += [(dt, f"$dt$ = {dt:g}", None) for dt in dts] if c == "dts" else [c]
    return Table(rows, cols, missing="-")
