"""The runs and studies behind the example chapters (Examples 2 and 3, chapters 6-8) and the
figure command.

Nothing here plots; :mod:`ssmc.book.plots.example_figures` draws what these functions compute,
and the book chapters and ``python -m ssmc figures`` call the same functions, so a figure in the
book and the file the command writes come from one code path.

* :func:`run` -- one closed-loop run of a paper example (robust, nominal or SMC without
  ``phi``), with the package's :class:`~ssmc.errors.SSMCWarning` captured, not printed.
* :func:`step_study` -- the same run at several Euler steps (does the verdict depend on ``dt``?);
  :func:`step_dependence` / :func:`step_dependence_phrase` say a verdict together with its
  dependence on the step, the only way the chapters quote a step-dependent verdict.
* :func:`W0_after_tf` -- how ``W0`` behaves after ``t_f`` over the recorded steps (monotone up to
  when, and by how much it rises later), never claimed beyond the interval checked.
* :func:`nominal_map`, :func:`zero_set_curves` -- where the nominal law is unbounded.
* :func:`channel_study` -- Example 3 with the scalar disturbance in each input channel.
* :func:`surface_grid`, :func:`projection_shadows` -- ``dD`` of Example 3 for 3-D figures.

The chapters' studies return their named results (``{glue name: value}``, glued by
:func:`ssmc.book.glue_all`): chapter 6 (Example 2) :func:`example2_parameters`,
:func:`example2_transients`, :func:`reaching_numbers`, :func:`figure4_numbers`,
:func:`isolated_arc`, :func:`example2_step_runs`, :func:`example2_metrics`, :func:`example2_step_study`,
:func:`example2_item4`, :func:`filippov_numbers`, :func:`regularized_table`,
:func:`example2_euler`, :func:`example2_robust_vs_arc`; chapter 7 (Example 3)
:func:`example3_parameters`, :func:`figure6_numbers`, :func:`example3_metrics`,
:func:`example3_step_study`, :func:`example3_channels`, :func:`example3_corrected`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .. import metrics, zero_set
from ..nominal_law import lie_splits, nominal_fields
from ..simulation import Trajectory, simulate
from ..symbolic import SplitFunction, lambdify
from ..systems import t as t_symbol
from ..tables import fmt_x0, markdown_table
from . import Table, captured, markdown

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
    """The controller object of ``kind`` (see :data:`KINDS`) with the example's parameters
    (:meth:`ssmc.problem.Problem.controller`; the robust law with the scenario's ``phi``)."""
    return ex.controller(kind, x0=x0)


def run(ex, x0, kind, *, dt=None, horizon=None, horizon_scale=1.0, record_every=1, **kwargs):
    """Simulate ``ex`` from ``x0`` with the controller ``kind``.

    ``dt`` and ``horizon`` default to the example's (the paper's ``1e-4`` and the chapter's
    horizon); ``horizon_scale`` shortens the horizon (the figure test uses it).  Warnings of
    category :class:`~ssmc.errors.SSMCWarning` are recorded in :attr:`Run.warnings` (their
    messages) instead of being shown: the chapters print them deliberately.  ``record_every``
    defaults to 1 because :class:`~ssmc.trajectory.Summary`'s barrier margin is computed from the
    recorded samples.
    """
    dt = ex.dt if dt is None else float(dt)
    horizon = (ex.horizon if horizon is None else float(horizon)) * float(horizon_scale)
    ctrl = controller_for(ex, kind, x0)
    tr, msgs = captured(simulate, ex.manifold, ctrl, x0, horizon, dt=dt, record_every=record_every, **kwargs, step_check=False)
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
        dfun = lambdify((t_symbol,) + tuple(ex.system.states), list(ex.system.delta), "numpy")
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
    :meth:`~ssmc.barrier.UnsafeSet.boundary_points` checks that on its own rays).  Returns three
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
    a_s, (b_s,), (gb_s,) = lie_splits(ex)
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



# --------------------------------------------------------------------------- shared helpers
def channel_warnings(study, width=100):
    """The warnings of :func:`channel_study`'s runs, ``"<channel>, <run>: <message>"`` wrapped to
    ``width`` (the "both" channel exceeds rho on purpose, and the chapter prints them)."""
    import textwrap

    from ..tables import fmt_x0

    return [textwrap.fill(f"{ch}, {r.kind} from {fmt_x0(r.x0)}: {w}", width, subsequent_indent="    ")
            for ch, res in study.items() for r in res.values() if isinstance(r, Run) for w in r.warnings]


def warning_lines(runs):
    """The recorded warnings of ``runs`` (an iterable of :class:`Run`), one line each, as
    ``"<label>: <message>"`` (the chapters print them: a warning on stderr fails the strict build)."""
    return [f"{r.label}: {w}" for r in runs for w in r.warnings]


def _labelled_rows(runs, unsafe=None, **labels):
    """:func:`summary_row` of each run, with ``labels`` (``key -> one value per run``) set on it."""
    rows = []
    for i, r in enumerate(runs):
        row = summary_row(r, unsafe)
        row.update({key: values[i] for key, values in labels.items()})
        rows.append(row)
    return rows


def _parameters(ex, prefix, names):
    """The example's scalar constants ``names`` as floats, keyed ``prefix + name``."""
    get = {"lam": lambda: ex.energy.lam, "kappa": lambda: ex.energy.kappa, "eta": lambda: ex.manifold.eta,
           "eps": lambda: ex.system.eps, "mu": lambda: ex.system.mu, "q": lambda: ex.q,
           "rho": lambda: ex.system.rho, "gamma": lambda: ex.gamma, "dt": lambda: ex.dt,
           "horizon": lambda: ex.horizon}
    return {prefix + name: float(get[name]()) for name in names}


def _md_table(rows, columns):
    """The chapters' table of ``rows`` (``None`` printed as ``-``), ready to glue: its cells are
    shown by the digits rule (:class:`ssmc.book.Table`)."""
    return Table(rows, columns, missing="-")


def _phrase(condition, yes, no):
    """A glued phrase of the prose: ``yes`` if ``condition`` else ``no``, as Markdown."""
    return markdown(yes if condition else no)


# --------------------------------------------------------------------------- chapter 6: Example 2
def example2_parameters(ex):
    """The constants chapter 6 quotes: the paper's ``lambda``, ``kappa``, the ``eta`` of ``F``
    (``-W0(2, -1)``), ``q``, ``rho``, ``gamma``, the Euler step and the horizon (``ex2_*``)."""
    return _parameters(ex, "ex2_", ("lam", "kappa", "eta", "q", "rho", "gamma", "dt", "horizon"))


def example2_transients(ex):
    """The planned transients ``phi = alpha + alpha cos t + beta sin t`` of Example 2.

    For each initial condition: ``sigma(x0)``, the paper's ``(alpha, beta)``, ``phi(0) = 2 alpha``,
    the exact first zero ``t_f`` and the ``t_f`` the paper prints (table ``tab_ex2_phi``), and,
    for the first one, ``sigma(x0)`` and ``phi(0)`` (``ex2_sigma0``, ``ex2_phi0``): they differ,
    so property P.2 fails there; the design rule ``alpha = sigma(x0)/2`` would give
    ``ex2_alpha_p2`` (chapter 5's transient from that state).
    """
    rows = []
    for x0 in ex.initial_conditions:
        phi = ex.default_transient(x0)
        rows.append({"x0": fmt_x0(x0), "sigma0": float(ex.manifold.sigma_at(x0)[0]),
                     "alpha": float(phi.a[0]), "beta": float(phi.c[0]), "phi0": float(phi(0.0)[0]),
                     "tf": phi.tf, "paper_tf": ex.notes["paper_tf_text"][tuple(x0)]})
    return {"ex2_sigma0": rows[0]["sigma0"], "ex2_phi0": rows[0]["phi0"], "ex2_alpha_p2": rows[0]["sigma0"] / 2,
            "tab_ex2_phi": _md_table(rows, [
                ("x0", "$x_0$", None), ("sigma0", r"$\sigma(x_0)$", "g"), ("alpha", r"$\alpha$", "g"),
                ("beta", r"$\beta$", "g"), ("phi0", r"$\phi(0) = 2\alpha$", "g"),
                ("tf", "$t_f$ (first zero of $\\phi$)", ".6f"), ("paper_tf", "$t_f$ printed", None)])}


def reaching_numbers(r):
    """The robust run's reaching phase when P.2 fails (the paper's remark on unknown initial
    conditions): the time from which ``sigma`` follows ``phi`` (``ex2_reach0``) and the gain
    ``k`` of Lemma 1 at ``t = 0`` (``ex2_k0``)."""
    return {"ex2_reach0": float(r.summary.reach_time), "ex2_k0": float(r.trajectory.gain[0])}


def figure4_numbers(robust, nominal):
    """What chapter 6 reads off Figure 4 (the first initial condition).

    From the robust run: ``t_f`` (``ex2_tf0``); how ``W0`` behaves after ``t_f`` (Theorem 1
    says it decreases), by :func:`W0_after_tf`: the time up to which it decreases at every
    recorded step (``ex2_mono_until``), the largest rise above its running minimum over the
    rest of the horizon and when it ends (``ex2_W0rise``, ``ex2_W0rise_t``); the final
    ``||x||`` (``ex2_final0``) and the narrow peak of ``u`` more than 0.5 s after ``t_f``: its
    time, its ``x1`` and the gain there (``ex2_spike_t``, ``ex2_spike_x1``, ``ex2_spike_k``).
    From the nominal run: the largest ``||x||`` after 10 s, the amplitude of the oscillation
    forced by ``delta`` (``ex2_nomamp``).
    """
    tr, s = robust.trajectory, robust.summary
    late = nominal.trajectory.t > 10.0
    after = np.flatnonzero(tr.t > s.tf + 0.5)
    i = after[np.argmax(np.abs(tr.u[after, 0]))]
    w = W0_after_tf(tr.t, tr.W0, s.tf)
    return {"ex2_tf0": float(s.tf), "ex2_mono_until": w["mono_until"], "ex2_W0rise": w["rise"],
            "ex2_W0rise_t": w["rise_t"], "ex2_final0": float(s.final_norm),
            "ex2_nomamp": float(nominal.trajectory.norm[late].max()),
            "ex2_spike_t": float(tr.t[i]), "ex2_spike_x1": float(tr.x[i, 0]), "ex2_spike_k": float(tr.gain[i])}


def W0_after_tf(t, W0, tf):
    """How ``W0`` behaves on the recorded steps from ``tf`` on: ``mono_until``, the time up to
    which it decreases at every step (the end of the record if it never rises), ``rise``, its
    largest rise above its running minimum from ``tf`` on (0 if it never rises), and ``rise_t``,
    the time where that rise is largest (``None`` if it never rises)."""
    t, W = np.asarray(t, dtype=float), np.asarray(W0, dtype=float)
    k = t >= tf
    tt, WW = t[k], W[k]
    up = np.flatnonzero(np.diff(WW) > 0)
    r = WW - np.minimum.accumulate(WW)
    return {"mono_until": float(tt[up[0]] if len(up) else tt[-1]), "rise": float(r.max()),
            "rise_t": float(tt[np.argmax(r)]) if r.max() > 0 else None}


def isolated_arc(ex, bounds=None, k=801):
    """The isolated arc of ``S_sf`` of Example 2, from the traced curve
    (:func:`ssmc.zero_set.spurious_arcs`, the same call as the check rows
    ``ex2.assumption2`` and ``ex2.dW0_on_Ssf``): its extent (``ex2_arc_x1lo`` ... ``ex2_arc_x2hi``)
    and the maximum of ``a = grad W0 . f`` along it (``ex2_arc_amax``).  Its existence means
    ``S_sf`` is not connected: Assumption 2 fails."""
    (arc,) = [a for a in zero_set.spurious_arcs(ex.manifold, bounds=bounds, k=k) if a["in_X"]]
    (x1lo, x1hi), (x2lo, x2hi) = arc["extent"]
    return {"ex2_arc_x1lo": float(x1lo), "ex2_arc_x1hi": float(x1hi), "ex2_arc_x2lo": float(x2lo),
            "ex2_arc_x2hi": float(x2hi), "ex2_arc_amax": float(arc["a_max"]["value"])}


def example2_metrics(ex, robust, nominal, step_runs):
    """Table ``tab_ex2_metrics`` of the six runs of Figures 4 and 5, and what the prose quotes.

    Each row is :func:`summary_row` with the first time in ``F`` (``F_time``), the time spent in
    ``F`` (``F_dur``, every step counted; inside ``F`` the condition of the book's remark
    ``ex2-lemma1-Fr`` fails, a condition the paper's Lemma 1 does not state) and, since a
    verdict is a result only with its dependence on the step, :func:`step_dependence` of the
    same run at the steps of ``step_runs`` (:func:`example2_step_runs`).  Also the smallest
    margin, longest reaching time and largest final ``||x||`` of the robust runs, the time in
    ``F`` of the robust run from the second initial condition, and the entry time into ``D``,
    largest ``|u|`` and step dependence of the nominal run from it (``ex2_rob_*``,
    ``ex2_nom1_*``).
    """
    rows = []
    for r in list(robust) + list(nominal):
        row = summary_row(r)
        row["steps"] = step_dependence(step_runs[(r.kind, r.x0)])
        row["x0s"] = fmt_x0(r.x0, compact=True)
        row["F_time"] = r.summary.entered_F_time
        inF = ex.manifold.F_contains(r.trajectory.x)
        row["F_dur"] = float(inF.sum() * r.dt)
        rows.append(row)
    rob_rows, nom_rows = rows[:len(robust)], rows[len(robust):]
    table = _md_table(rows, [
        ("x0s", "$x_0$", None), ("controller", "controller", None), ("safe", "safe", None),
        ("steps", "safe at the steps tried", None),
        ("first_unsafe_time", "in $\\mathcal{D}$ at [s]", ".4f"), ("min_margin", "min margin", ".4f"),
        ("reach_time", "reach [s]", ".4f"), ("F_time", "in $\\mathcal{F}$ at [s]", ".4f"),
        ("final_norm", "final $\\lVert x\\rVert$", ".1e"), ("max_abs_u", "max $\\lvert u\\rvert$", ".4g")])
    return {"tab_ex2_metrics": table,
            "ex2_rob_minmargin": min(r["min_margin"] for r in rob_rows),
            "ex2_rob_maxreach": max(r["reach_time"] for r in rob_rows),
            "ex2_rob_maxfinal": max(r["final_norm"] for r in rob_rows),
            "ex2_rob_Fdur1": rob_rows[1]["F_dur"],
            "ex2_nom1_tin": nom_rows[1]["first_unsafe_time"],
            "ex2_nom1_umax": nom_rows[1]["max_abs_u"],
            "ex2_nom1_steps": markdown(step_dependence_phrase(step_runs[(nominal[1].kind, nominal[1].x0)]))}


def step_verdict(r):
    """A run's verdict in a step table: ``"safe, <min margin>"`` or ``"unsafe, <entry time> s"``."""
    s = r.summary
    return f"safe, {s.min_barrier_margin:.4f}" if s.safe else f"unsafe, {s.first_unsafe_time:.4f} s"


#: The Euler steps of chapter 6's step study of the nominal runs (the robust ones use the
#: paper's step and half of it).
EX2_NOMINAL_STEPS = (2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5)


def _step_verdict(runs, all_safe, none_safe, some_safe):
    """The shared rule of :func:`step_dependence` and :func:`step_dependence_phrase`: the steps at
    which the runs are safe, put into one of three templates (``{n}``, ``{k}``, ``{dts}``)."""
    safe = [r.dt for r in runs if r.summary.safe]
    n = len(runs)
    template = all_safe if len(safe) == n else none_safe if not safe else some_safe
    return template.format(n=n, k=len(safe), dts=", ".join(f"{dt:g}" for dt in safe))


def step_dependence(runs):
    """A verdict with its dependence on the step, for the same run at several steps (``runs``,
    :class:`Run`): ``"yes at all n steps"``, ``"no at all n steps"``, or the steps where it is
    safe, e.g. ``"yes only at dt = 0.0001 (1 of 5)"``."""
    return _step_verdict(runs, "yes at all {n} steps", "no at all {n} steps", "yes only at dt = {dts} ({k} of {n})")


def step_dependence_phrase(runs):
    """:func:`step_dependence` for the prose: ``"safe at all n steps tried"``, ``"unsafe at all n
    steps tried"`` or ``"safe only at dt = ... (k of the n steps tried)"``."""
    return _step_verdict(runs, "safe at all {n} steps tried", "unsafe at all {n} steps tried",
                         "safe only at $dt$ = {dts} s ({k} of the {n} steps tried)")


def example2_step_runs(ex, dts=EX2_NOMINAL_STEPS, robust_dts=(1e-4, 5e-5), *, horizon_scale=1.0):
    """The runs of Example 2's step study: ``{(kind, x0): [Run at each step]}``, the robust law
    at ``robust_dts`` and the nominal one at ``dts`` (:func:`step_study`, the chapter's horizon
    times ``horizon_scale``), from each initial condition."""
    out = {}
    for x0 in ex.initial_conditions:
        key = tuple(float(v) for v in x0)          # as :attr:`Run.x0`
        out[("robust", key)] = step_study(ex, x0, "robust", list(robust_dts), horizon_scale=horizon_scale)
        out[("nominal", key)] = step_study(ex, x0, "nominal", list(dts), horizon_scale=horizon_scale)
    return out


def example2_step_study(ex, step_runs):
    """Does a verdict of Example 2 depend on the Euler step?

    From the runs of :func:`example2_step_runs` (``step_runs``), returns table ``tab_ex2_steps``
    (:func:`step_verdict` at each step, range of the largest ``|u|``) with the phrases and
    numbers of the prose: whether the robust verdicts are all "safe" at both steps and how much
    their margins move (``ex2_rob_stable``, ``ex2_rob_dmargin``); the same for the nominal run
    from the first initial condition (``ex2_nom0_*``); the range of the largest ``|u|`` of the
    other nominal runs (``ex2_nom_umin``, ``ex2_nom_umax``) and the initial conditions whose
    nominal verdict changes with the step (``ex2_nom_mixed``).
    """
    ics = [tuple(float(v) for v in x0) for x0 in ex.initial_conditions]
    dts = sorted({r.dt for rs in step_runs.values() for r in rs}, reverse=True)
    step_rows = []
    for (kind, x0), rs in step_runs.items():
        row = {"x0s": fmt_x0(x0, compact=True), "controller": kind}
        for r in rs:
            row[r.dt] = step_verdict(r)
        umax = [r.summary.max_abs_u for r in rs]
        row["umax"] = f"{min(umax):.4g} to {max(umax):.4g}"
        step_rows.append(row)
    table = _md_table(step_rows, [("x0s", "$x_0$", None), ("controller", "controller", None)]
                      + [(dt, f"$dt$ = {dt:g}", None) for dt in dts] + [("umax", "max $\\lvert u\\rvert$", None)])

    def verdicts(kind, x0):
        return {r.summary.safe for r in step_runs[(kind, x0)]}

    robust_stable = all(len(verdicts("robust", x0)) == 1 and verdicts("robust", x0) == {True} for x0 in ics)
    rob_margins = [[r.summary.min_barrier_margin for r in step_runs[("robust", x0)]] for x0 in ics]
    nom_first = [r.summary for r in step_runs[("nominal", ics[0])]]
    uu = [r.summary.max_abs_u for x0 in ics[1:] for r in step_runs[("nominal", x0)]]
    mixed = [fmt_x0(x0) for x0 in ics[1:] if len(verdicts("nominal", x0)) > 1]
    return {"tab_ex2_steps": table,
            "ex2_rob_stable": _phrase(robust_stable, "the same", "not the same"),
            "ex2_rob_dmargin": float(max(abs(a - b) for a, b in rob_margins)),
            "ex2_nom0_stable": _phrase(len({s.safe for s in nom_first}) == 1, "the same at every step", "step-dependent"),
            "ex2_nom0_dmargin": float(np.ptp([s.min_barrier_margin for s in nom_first])),
            "ex2_nom_umin": float(min(uu)),
            "ex2_nom_umax": float(max(uu)),
            "ex2_nom0_umax": float(max(s.max_abs_u for s in nom_first)),
            "ex2_nom_mixed": _phrase(mixed, " and ".join(f"${m}$" for m in mixed), "none")}


def arc_length(points):
    """The length of the polyline ``points`` (N x d; 0 for fewer than two points)."""
    p = np.asarray(points, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def zero_set_lengths(ex, curves):
    """The length of ``{b = 0}`` by :func:`classify_zero_set` label, over the curves of
    :func:`zero_set_curves` that meet ``X`` (``{"attracting", "repelling", "regular"}``)."""
    lengths = {"attracting": 0.0, "repelling": 0.0, "regular": 0.0}
    for c in curves:
        if not ex.energy.region.contains(c["points"]).any():
            continue
        for lab, segs in split_runs(c["points"], classify_zero_set(c)).items():
            lengths[lab] += sum(arc_length(sg) for sg in segs)
    return lengths


def example2_item4(ex, curves):
    """Item 4 of Assumption 1 for Example 2's ``W0``, and where the nominal law slides.

    From the package's grid check of item 4 (:meth:`~ssmc.energy.EnergyFunction.assumption1`):
    the largest ``a = grad W0 . f`` on ``{b = 0}`` outside ``D0`` and a point where it is
    attained (``ex2_amax``, ``ex2_cex1``, ``ex2_cex2``); from ``curves``
    (:func:`zero_set_curves`), the attracting and repelling shares of the length of
    ``{b = 0}``, in percent (``ex2_frac_attr``, ``ex2_frac_rep``).
    """
    item4 = ex.energy.assumption1()["4"]
    lengths = zero_set_lengths(ex, curves)
    total = sum(lengths.values())
    return {"ex2_amax": float(item4["max_a_on_b_zero"]),
            "ex2_cex1": float(item4["counterexample"][0]), "ex2_cex2": float(item4["counterexample"][1]),
            "ex2_frac_attr": 100 * lengths["attracting"] / total, "ex2_frac_rep": 100 * lengths["repelling"] / total}


def filippov_numbers(ex, filippov):
    """What chapter 6 quotes of the Filippov solutions of the nominal closed loop of Example 2.

    ``filippov``: ``{(x0, disturbance): FilippovRun}``, the chapter's
    :func:`ssmc.continuous.nominal_filippov` from each initial condition with and without
    ``delta``.  Returns table ``tab_ex2_filippov`` (sliding intervals on ``{b = 0}``, the rise of
    ``W0`` while sliding, safety, margin, final ``||x||``) and, of the run from the second initial
    condition: when it slides (``ex2_fil_t0``, ``ex2_fil_t1``), the ``x2`` of its first event
    (``ex2_fil_x2``), the rise of ``W0`` (item 4 of Assumption 1 fails; ``ex2_fil_rise``, and
    without ``delta`` ``ex2_filn_rise1``, ``ex2_filn_rise2`` for the second and third), the
    margin (``ex2_fil_margin``) and whether all six are safe (``ex2_fil_allsafe``: "safe" only if
    all six also reach the horizon).  A solution that stops early
    (:attr:`ssmc.continuous.FilippovRun.status`) shows it in its "safe" cell, with the time and
    the reason.
    """
    fil_rows = []
    for (x0, dist), fr in filippov.items():
        sl = fr.sliding_intervals
        # a solution that stops early says so, with its verdict on the computed part only
        safe = fr.safe if fr.finished else (f"{'yes' if fr.safe else 'no'} up to t = {fr.t_end:.4g} s "
                                            f"(stopped: {fr.stop_reason})")
        fil_rows.append({"x0": fmt_x0(x0), "dist": "yes" if dist else "no",
                         "sliding": ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in sl) if sl else "never",
                         "rise": fr.max_W0_rise if sl else None, "safe": safe, "margin": fr.min_margin,
                         "final": float(np.linalg.norm(fr.x[-1]))})
    f21 = filippov[(ex.initial_conditions[1], True)]
    return {"tab_ex2_filippov": _md_table(fil_rows, [
                ("x0", "$x_0$", None), ("dist", "$\\delta$", None), ("sliding", "slides on $b=0$ during [s]", None),
                ("rise", "rise of $W_0$ while sliding", ".3f"), ("safe", "safe", None), ("margin", "min margin", ".4f"),
                ("final", "final $\\lVert x\\rVert$", ".2e")]),
            "ex2_fil_t0": float(f21.sliding_intervals[0][0]),
            "ex2_fil_x2": float(f21.events[0][2][1]),
            "ex2_fil_t1": float(f21.sliding_intervals[0][1]),
            "ex2_fil_rise": float(f21.max_W0_rise),
            "ex2_fil_margin": float(f21.min_margin),
            "ex2_fil_allsafe": _phrase(all(fr.safe and fr.finished for fr in filippov.values()), "safe", "not all safe"),
            "ex2_filn_rise1": float(filippov[(ex.initial_conditions[1], False)].max_W0_rise),
            "ex2_filn_rise2": float(filippov[(ex.initial_conditions[2], False)].max_W0_rise)}


def regularized_table(deviation):
    """Table ``tab_ex2_regularized`` of chapter 6: ``deviation`` is ``{eps: max |x_eps - x_F|}``,
    the regularised nominal law's largest deviation from the Filippov reference."""
    rows = [{"eps": eps, "dev": float(dev)} for eps, dev in deviation.items()]
    return {"tab_ex2_regularized": _md_table(rows, [
        ("eps", "$\\epsilon$", "g"), ("dev", "max $\\lVert x_\\epsilon(t) - x_{F}(t)\\rVert_\\infty$ on $[0, 2]$ s", ".2e")])}


def euler_jump_rows(ex, x0, dts, horizon=1.0):
    """The nominal Euler run from ``x0`` at each step of ``dts`` over ``horizon``, recorded every
    ``1e-5`` s: whether it enters ``D``, when, its largest ``|u_nom|`` and the largest jump of one
    step, ``dt * max |u_nom|`` (of order one at every step: the jump does not shrink with ``dt``)."""
    rows = []
    for dt in dts:
        r = run(ex, x0, "nominal", dt=dt, horizon=horizon, record_every=max(1, int(round(1e-5 / dt))))
        s = r.summary
        rows.append({"dt": dt, "entered": not s.safe, "t_in": s.first_unsafe_time,
                     "umax": s.max_abs_u, "jump": dt * s.max_abs_u})
    return rows


def example2_euler(ex):
    """Table ``tab_ex2_euler``: :func:`euler_jump_rows` from the second initial condition at
    ``dt`` = 1e-4 down to 1e-7 s over the first second."""
    rows = euler_jump_rows(ex, ex.initial_conditions[1], (1e-4, 1e-5, 1e-6, 1e-7))
    return {"tab_ex2_euler": _md_table(rows, [
        ("dt", "$dt$ [s]", "g"), ("entered", "enters $\\mathcal{D}$", None),
        ("t_in", "first time in $\\mathcal{D}$ [s]", ".5f"),
        ("umax", "max $\\lvert u_{nom}\\rvert$", ".3g"), ("jump", "$dt \\cdot \\max\\lvert u_{nom}\\rvert$", ".3f")])}


def largest_W0(runs):
    """The largest ``W0`` along any of ``runs`` (float)."""
    return float(max(r.trajectory.W0.max() for r in runs))


def example2_robust_vs_arc(robust, curves):
    """How far the robust runs stay from the nominal law's trouble: their largest ``|u_nom|``
    (``ex2_rob_unom``) and their smallest distance to the attracting part of ``{b = 0}``
    (``ex2_rob_arcdist``; :func:`classify_zero_set` of ``curves``), where item 4 of
    Assumption 1 fails."""
    from scipy.spatial import cKDTree

    attracting = [seg for c in curves for seg in split_runs(c["points"], classify_zero_set(c)).get("attracting", [])]
    tree = cKDTree(np.concatenate(attracting))
    return {"ex2_rob_unom": float(max(np.abs(r.trajectory.u_nom).max() for r in robust)),
            "ex2_rob_arcdist": float(min(tree.query(r.trajectory.x)[0].min() for r in robust))}


# --------------------------------------------------------------------------- chapter 7: Example 3
#: How chapter 7 names the three controllers in its tables.
CONTROLLER_NAMES = {"robust": "robust", "nominal": "nominal", "smc": "SMC without $\\phi$"}


def example3_parameters(ex, x0):
    """The constants chapter 7 quotes (``ex3_*``): ``epsilon`` and ``mu`` of ``Delta_g``, the
    paper's ``lambda`` and ``kappa``, ``sigma(x0) = phi(0)`` (both components; P.2 holds) and
    ``t_f`` of the planned transient, ``q``, ``rho``, the Euler step and the horizon."""
    s0 = ex.manifold.sigma_at(x0)
    return {**_parameters(ex, "ex3_", ("eps", "mu", "lam", "kappa")),
            "ex3_s01": float(s0[0]), "ex3_s02": float(s0[1]), "ex3_tf": float(ex.default_transient(x0).tf),
            **_parameters(ex, "ex3_", ("q", "rho", "dt", "horizon"))}


def largest_W0_rise(W0):
    """The largest rise of ``W0`` above its running minimum (0 for a non-increasing signal)."""
    W = np.asarray(W0, dtype=float)
    return float(np.max(W - np.minimum.accumulate(W)))


def figure6_numbers(ex, robust, nominal):
    """What chapter 7 reads off Figure 6: the robust run's largest one-step rise of ``W0``
    after ``t_f`` (``ex3_rise``; Theorem 1 says ``W0`` decreases), :func:`W0_after_tf` (the time
    up to which ``W0`` decreases at every step, ``ex3_mono_until``, and its largest rise above its
    running minimum after ``t_f``, ``ex3_W0rise``) and final ``||x||`` (``ex3_final``); the nominal run's largest ``||x||`` over the second half of the horizon
    (``ex3_nomamp``) and the largest rise of its ``W0`` (``ex3_nomrise``, :func:`largest_W0_rise`)."""
    late = nominal.trajectory.t > 0.5 * ex.horizon
    tr = robust.trajectory
    w = W0_after_tf(tr.t, tr.W0, robust.summary.tf)
    return {"ex3_rise": float(robust.summary.max_W0_rise_after_tf), "ex3_final": float(robust.summary.final_norm),
            "ex3_mono_until": w["mono_until"], "ex3_W0rise": w["rise"],
            "ex3_nomamp": float(nominal.trajectory.norm[late].max()),
            "ex3_nomrise": largest_W0_rise(nominal.trajectory.W0)}


def heading_entry(r, top):
    """The first recorded sample of run ``r`` with heading ``x3 < top`` (the top of ``X``'s range
    of headings): ``(t, x1, x2)`` there."""
    i = int(np.argmax(r.trajectory.x[:, 2] < top))
    return float(r.trajectory.t[i]), float(r.trajectory.x[i, 0]), float(r.trajectory.x[i, 1])


def planar_speed(r, before=0.1):
    """The largest speed ``||(x1', x2')||`` (finite differences of the recorded samples) of run
    ``r`` over the steps that end before ``before`` s."""
    k_in = r.trajectory.t < before
    v = np.linalg.norm(np.diff(r.trajectory.x[:, :2], axis=0), axis=1) / r.dt
    return float(v[k_in[1:]].max())


def example3_metrics(ex, robust, nominal, smc):
    """Table ``tab_ex3_metrics`` of the three runs of Figures 6 and 7, and what the prose quotes.

    Rows are :func:`summary_row` (with the time spent in ``D``) and the first time in
    ``F = X`` (Remark 1).  The numbers: when the SMC run without ``phi`` enters ``D``, for how
    long, how deep and when it reaches ``{sigma = 0}`` (``ex3_smc_tin``, ``_dur``, ``_depth``,
    ``_reach``); the margins of the robust and nominal runs; when the robust run enters ``X``;
    for the SMC and robust runs, :func:`heading_entry` into ``X``'s range of headings
    (``ex3_{smc,rob}_tX``, ``_pX1``, ``_pX2``); the SMC run's top planar speed over the first
    0.1 s (``ex3_smc_speed``, :func:`planar_speed`).
    """
    rs = [robust, nominal, smc]
    mrows = _labelled_rows(rs, ex.energy.cbf.unsafe, F_time=[r.summary.entered_F_time for r in rs],
                           controller=[CONTROLLER_NAMES[r.kind] for r in rs])
    srow = mrows[2]
    out = {"tab_ex3_metrics": _md_table(mrows, [
               ("controller", "controller", None), ("safe", "safe", None),
               ("first_unsafe_time", "in $\\mathcal{D}$ at [s]", ".4f"), ("time_in_D", "time in $\\mathcal{D}$ [s]", ".4f"),
               ("min_margin", "min margin", ".4f"),
               ("reach_time", "reach [s]", ".4f"), ("F_time", "in $\\mathcal{X}$ at [s]", ".4f"),
               ("final_norm", "final $\\lVert x\\rVert$", ".1e"), ("max_abs_u", "max $\\lvert u\\rvert$", ".4g")]),
           "ex3_smc_tin": srow["first_unsafe_time"], "ex3_smc_dur": srow["time_in_D"],
           "ex3_smc_depth": -srow["min_margin"], "ex3_smc_reach": srow["reach_time"],
           "ex3_rob_margin": mrows[0]["min_margin"], "ex3_nom_margin": mrows[1]["min_margin"],
           "ex3_rob_Ft": mrows[0]["F_time"]}
    top = float(ex.energy.region.bounds_float()[2, 1])
    for name, r in (("smc", smc), ("rob", robust)):
        out[f"ex3_{name}_tX"], out[f"ex3_{name}_pX1"], out[f"ex3_{name}_pX2"] = heading_entry(r, top)
    out["ex3_smc_speed"] = planar_speed(smc)
    return out


def example3_step_study(ex, x0, runs, *, horizon_scale=1.0):
    """Example 3 at the paper's step (``runs``, ``{kind: Run}``) and at half of it.

    Returns table ``tab_ex3_steps``, whether the verdicts agree at both steps
    (``ex3_steps_same``), the SMC run's entry time into ``D`` at the half step
    (``ex3_smc_tin_half``) and the largest ``|u_nom|`` along each run at the paper's step
    (``ex3_unom_rob``, ``_nom``, ``_smc``: the nominal law stays bounded here).  The half-step
    runs use the chapter's horizon times ``horizon_scale``.
    """
    half = {k: run(ex, x0, k, dt=ex.dt / 2, horizon_scale=horizon_scale) for k in KINDS}
    pairs = [r for k in KINDS for r in (runs[k], half[k])]
    hrows = _labelled_rows(pairs, ex.energy.cbf.unsafe, controller=[r.kind for r in pairs])
    out = {"tab_ex3_steps": _md_table(hrows, [
               ("controller", "controller", None), ("dt", "$dt$ [s]", "g"), ("safe", "safe", None),
               ("first_unsafe_time", "in $\\mathcal{D}$ at [s]", ".4f"), ("time_in_D", "time in $\\mathcal{D}$ [s]", ".4f"),
               ("min_margin", "min margin", ".4f"), ("final_norm", "final $\\lVert x\\rVert$", ".1e")]),
           "ex3_steps_same": _phrase(all(runs[k].summary.safe == half[k].summary.safe for k in KINDS),
                                     "the same", "not the same"),
           "ex3_smc_tin_half": float(half["smc"].summary.first_unsafe_time)}
    for k in KINDS:
        out[f"ex3_unom_{k[:3]}"] = float(np.abs(runs[k].trajectory.u_nom).max())
    return out


def example3_channels(ex, x0, study, *, horizon_scale=1.0):
    """What chapter 7 says of :func:`channel_study` (``study``): through which input ``delta`` enters.

    Returns table ``tab_ex3_channels`` (each channel and controller, with the largest
    ``||delta||``), the largest ``||delta||`` of reading "both" (``ex3_both_dmax``, above
    ``rho = 5``), whether the verdicts are the same in every channel (``ex3_channels_same``),
    the range of the SMC run's entry times into ``D`` and depths over the channels
    (``ex3_smc_tmin``, ``_tmax``, ``_dmin``, ``_dmax``), the robust margins of the readings
    "first" and "second" (``ex3_rob_m1``, ``_m2``), and what the SMC run does without any
    disturbance (``ex3_smc_nodist``: the crossing comes from the reaching path, not from
    ``delta``; that run over the chapter's horizon times ``horizon_scale``).  Each run is
    repeated at half its step (column "safe at dt/2"; ``ex3_channels_half_same`` says whether
    every verdict is the same there), since a verdict is a result only with its dependence on
    the step.
    """
    from .. import examples

    crows = []
    half_same = True
    for ch, res in study.items():
        exc = examples.get("example3", channel=ch)
        unsafe = exc.energy.cbf.unsafe
        half = [run(exc, res[k].x0, k, dt=res[k].dt / 2, horizon=res[k].horizon) for k in KINDS]
        half_same &= all(h.summary.safe == res[k].summary.safe for h, k in zip(half, KINDS))
        crows += _labelled_rows([res[k] for k in KINDS], unsafe, channel=[ch] * len(KINDS),
                                controller=list(KINDS), dmax=[res["max_delta_norm"]] * len(KINDS),
                                safe_half=[h.summary.safe for h in half])
    verd = {ch: tuple(study[ch][k].summary.safe for k in KINDS) for ch in study}
    smc_t = [study[ch]["smc"].summary.first_unsafe_time for ch in study]
    depth = [-study[ch]["smc"].summary.min_barrier_margin for ch in study]
    rm = [study[ch]["robust"].summary.min_barrier_margin for ch in ("first", "second")]
    nd = run(ex, x0, "smc", horizon_scale=horizon_scale, disturbance=False).summary
    return {"tab_ex3_channels": _md_table(crows, [
                ("channel", "channel", None), ("dmax", "max $\\lVert\\delta\\rVert$", ".4f"), ("controller", "controller", None),
                ("safe", "safe", None), ("safe_half", "safe at $dt/2$", None),
                ("first_unsafe_time", "in $\\mathcal{D}$ at [s]", ".4f"),
                ("time_in_D", "time in $\\mathcal{D}$ [s]", ".4f"), ("min_margin", "min margin", ".4f"),
                ("final_norm", "final $\\lVert x\\rVert$", ".1e")]),
            "ex3_channels_half_same": _phrase(half_same, "the same", "not all the same"),
            "ex3_both_dmax": study["both"]["max_delta_norm"],
            "ex3_channels_same": _phrase(len(set(verd.values())) == 1, "identical", "not identical"),
            "ex3_smc_tmin": float(min(smc_t)), "ex3_smc_tmax": float(max(smc_t)),
            "ex3_smc_dmin": float(min(depth)), "ex3_smc_dmax": float(max(depth)),
            "ex3_rob_m1": rm[0], "ex3_rob_m2": rm[1],
            "ex3_smc_nodist": markdown("does not enter $\\mathcal{D}$" if nd.safe else
                                       f"enters $\\mathcal{{D}}$ as well, at $t = {nd.first_unsafe_time:.4f}$ s")}


def example3_corrected(ex, x0, runs, margin=10.0, *, horizon_scale=1.0):
    """Example 3 with the constants of the paper's own construction instead of the printed ones.

    ``kappa = -c1 c4`` and ``lambda`` = the bound ``(c2 c3 - c1 c4)/eps_B`` plus ``margin``,
    taken from the check rows ``ex3.kappa`` and ``ex3.lambda`` of :func:`ssmc.paper.check_rows`
    (the floats chapter 3 prints too, so both chapters print one number; the rows are those of the
    paper's Example 3, whatever the channel of ``ex``).  Returns the smallest ``W0`` on ``dD``
    with the paper's pair (negative: item 1 of Assumption 1 fails; ``ex3_minW_dD``), the
    corrected ``kappa``, the bound and ``lambda`` (``ex3_kappa_c``, ``ex3_lam_bound``,
    ``ex3_lam_c``), table ``tab_ex3_corrected`` (the three controllers with either pair; the
    paper's runs are ``runs``) and whether items 1 and 3 of Assumption 1 hold with the
    corrected pair (``ex3_c_item1``, ``ex3_c_item3``); item 1 holds with zero margin on the closure
    of ``D`` (``ex3_c_item1_margin`` says so; ``ex3_c_minW_dD`` = c1 c4 + kappa = 0 from the closed
    form, ``ex3_c_minW_dD_sampled`` from the boundary samples).  The corrected runs use the chapter's
    horizon times ``horizon_scale``.
    """
    from .. import examples, paper

    checks = {r.id: r for r in paper.check_rows()}
    lam_bound, kappa_c = float(checks["ex3.lambda"].computed), float(checks["ex3.kappa"].computed)
    lam_c = lam_bound + margin          # margin 10: the row ex3.corrected_pair
    out = {"ex3_minW_dD": float(ex.energy.assumption1()["1"]["min_W0_on_dD"]),
           "ex3_kappa_c": kappa_c, "ex3_lam_bound": lam_bound, "ex3_lam_c": lam_c}
    exc = examples.get("example3", lam=lam_c, kappa=kappa_c)
    corr = {k: run(exc, x0, k, horizon_scale=horizon_scale) for k in KINDS}
    crow = []
    for label, rs, e in (("paper", runs, ex), ("corrected", corr, exc)):
        crow += _labelled_rows([rs[k] for k in KINDS], e.energy.cbf.unsafe, pair=[label] * len(KINDS),
                               controller=list(KINDS))
    out["tab_ex3_corrected"] = _md_table(crow, [
        ("pair", "constants", None), ("controller", "controller", None), ("safe", "safe", None),
        ("first_unsafe_time", "in $\\mathcal{D}$ at [s]", ".4f"), ("min_margin", "min margin", ".4f"),
        ("final_norm", "final $\\lVert x\\rVert$", ".1e")])
    a1c = exc.energy.assumption1()
    i1 = a1c["1"]
    # min W0 on dD = c1 c4 + kappa = 0 by construction (closed form); the samples of dD miss the minimiser
    out["ex3_c_minW_dD"] = float(i1["min_W0_on_dD"])
    out["ex3_c_minW_dD_sampled"] = float(i1["min_W0_on_dD_sampled"])
    out["ex3_c_item1"] = _phrase(i1["holds"], "holds", "fails")
    out["ex3_c_item1_margin"] = _phrase(
        i1["holds"] and i1.get("zero_margin"),
        "holds with zero margin on the closure of $\\mathcal{D}$: $\\min_{\\partial\\mathcal{D}} W_0 = "
        "c_1 c_4 + \\kappa = 0$ by construction", "holds" if i1["holds"] else "fails")
    out["ex3_c_item3"] = _phrase(a1c["3"]["holds"], "holds", "fails")
    return out
