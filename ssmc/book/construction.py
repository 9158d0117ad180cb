"""The studies behind the chapters on the construction (chapters 2-5).

What the chapters on the problem, ``W0``, the safe manifold and the transient compute beyond one
call of the library:

* :func:`linear_sliding_manifold` -- a *classical* linear sliding manifold ``c1 x1 + x2 = 0``
  designed by eigenvalue placement (python-control) on the regular form of the linearisation,
  wrapped as a :class:`~ssmc.manifold.SafeManifold` so that :func:`ssmc.simulate.simulate` runs
  the unit control on it (Figure 1a), and :func:`figure1_runs`;
* :func:`manifold_branches` and :func:`eta_window` -- the pieces of ``{sigma = 0}`` inside ``X``
  and the range of ``eta`` for which ``F = {W0 > -eta}`` would separate them;
* :func:`connectivity_cells` -- the grid test of Assumption 2 with the cells of every component;
* :func:`F_visits` -- when, where and how deep a trajectory enters ``F``;
* :func:`item4_along` -- Assumption 1, item 4, along a nominal run;
* :func:`beta_runs`, :func:`phi_rows`, :func:`unknown_initial_condition` -- the transient ``phi``.

Nothing here draws; :mod:`ssmc.book.plots.construction_figures` draws what these return.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .. import metrics
from ..energy import EnergyFunction
from ..manifold import SafeManifold
from ..systems import UncertainSystem

#: The weight of the barrier in the "classical" energy of Figure 1a.  The classical design knows
#: nothing about ``D``; ``EnergyFunction`` needs a positive ``lambda``, so the barrier is kept
#: at a weight whose effect on ``u_nom`` is below rounding.
CLASSICAL_BARRIER_WEIGHT = 1e-12


def linearization(system: UncertainSystem):
    """``(A, B)`` of ``x' = f(x) + g(x) u`` at the origin, as float arrays."""
    zero = {s: 0 for s in system.states}
    A = np.array(system.f.jacobian(system.states).subs(zero).evalf(), dtype=float)
    B = np.array(system.g.subs(zero).evalf(), dtype=float)
    return A, B


@dataclass
class LinearManifoldDesign:
    """A linear sliding manifold ``sigma = c . x = 0`` designed by eigenvalue placement.

    ``A, B`` is the linearisation at the origin; in regular form the first ``n - 1`` states obey
    ``x1' = A11 x1 + A12 x_n`` and ``x_n`` acts as their input.  Placing the eigenvalues of
    ``A11 - A12 K`` at ``poles`` gives ``c = (K, 1)``: on ``sigma = 0``, ``x_n = -K x1`` and the
    reduced dynamics is ``x1' = (A11 - A12 K) x1``.
    """

    poles: np.ndarray
    K: np.ndarray
    c: np.ndarray
    A: np.ndarray
    B: np.ndarray
    reduced_eigenvalues: np.ndarray
    V: sp.Expr
    manifold: SafeManifold
    chord: dict = field(default_factory=dict)

    def sigma(self, points):
        """``c . x`` at points (..., n)."""
        return np.asarray(points, dtype=float) @ self.c


def _line_chord(unsafe, c, samples=20001):
    """The segment of ``{c . x = 0}`` (2-D) inside ``D``: entry, exit, length and deepest point."""
    b = unsafe.region.bounds_float()
    x1 = np.linspace(b[0, 0], b[0, 1], samples)
    pts = np.column_stack([x1, -c[0] * x1 / c[1]])
    lev = unsafe.level_value(pts)
    inside = np.flatnonzero(lev < 0)
    if len(inside) == 0:
        return {"pierces": False, "length": 0.0, "entry": None, "exit": None, "deepest": None,
                "min_level": float(np.min(lev[np.isfinite(lev)])) if np.any(np.isfinite(lev)) else None}

    def refine(i_out, i_in):
        lo, hi = x1[i_out], x1[i_in]          # lo outside, hi inside
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            p = np.array([mid, -c[0] * mid / c[1]])
            if unsafe.level_value(p) < 0:
                hi = mid
            else:
                lo = mid
        m = 0.5 * (lo + hi)
        return np.array([m, -c[0] * m / c[1]])
    entry = refine(inside[0] - 1, inside[0])
    exit_ = refine(inside[-1] + 1, inside[-1])
    j = inside[int(np.argmin(lev[inside]))]
    return {"pierces": True, "length": float(np.linalg.norm(exit_ - entry)), "entry": entry, "exit": exit_,
            "deepest": pts[j], "min_level": float(lev[j])}


def piercing_pole_range(unsafe, count=4000):
    """Poles ``p`` for which the line ``x2 = p x1`` (2-D, through the origin) crosses ``D``.

    A line through the origin meets ``D`` iff its slope lies between the smallest and largest
    slope ``x2/x1`` over ``dD`` (``D`` lies in ``x1 > 0``).  The classical design of
    :func:`linear_sliding_manifold` with one pole ``p`` gives exactly the line ``x2 = p x1``, so
    this is the range of poles whose manifold pierces ``D``; only ``p < 0`` is a stable design.
    Returns ``(slope_min, slope_max)``.
    """
    pts = unsafe.boundary_points(count)
    if np.any(pts[:, 0] <= 0):
        raise ValueError("D: expected D in the half-plane x1 > 0")
    slopes = pts[:, 1] / pts[:, 0]
    return float(slopes.min()), float(slopes.max())


def linear_sliding_manifold(example, poles, method="place"):
    """A classical linear sliding manifold for a single-input system in regular form.

    ``poles`` are the desired eigenvalues of the sliding dynamics (``n - 1`` of them),
    placed with ``control.place`` (or ``control.acker`` with ``method="acker"``).  The result
    carries a :class:`~ssmc.manifold.SafeManifold` with ``sigma = c . x`` everywhere
    (``sigma_from="V"`` with ``V = (c . x)^2 / 2 + ||x1||^2 / 2``, whose derivative along ``g``
    is ``c . x``) and ``F = X``; its nominal control is the Sontag-like law for that ``V``,
    which does not know about ``D`` (the barrier enters with weight
    :data:`CLASSICAL_BARRIER_WEIGHT`).
    """
    import control

    system = example.system
    A, B = linearization(system)
    n, m = B.shape
    if m != 1:
        raise ValueError(f"poles: the regular-form design here is single-input, got m = {m}")
    if np.any(B[:-1, 0] != 0) or B[-1, 0] == 0:
        raise ValueError(f"B: expected the regular form B = (0, ..., 0, b), got {B.ravel().tolist()}")
    poles = np.atleast_1d(np.asarray(poles, dtype=float))
    if len(poles) != n - 1:
        raise ValueError(f"poles: expected {n - 1} eigenvalues for the sliding dynamics, got {len(poles)}")
    if np.any(poles >= 0):
        raise ValueError(f"poles: the sliding dynamics must be stable, got {poles.tolist()}")
    A11, A12 = A[:-1, :-1], A[:-1, -1:]
    if method == "place":
        K = np.atleast_2d(control.place(A11, A12, poles))
    elif method == "acker":
        K = np.atleast_2d(control.acker(A11, A12, poles))
    else:
        raise ValueError(f"method: expected 'place' or 'acker', got {method!r}")
    reduced = np.linalg.eigvals(A11 - A12 @ K)
    c = np.r_[K.ravel(), 1.0]
    xs = sp.Matrix(system.states)
    s_expr = sum(sp.Float(ci) * xi for ci, xi in zip(c, xs))
    V = s_expr ** 2 / 2 + sum(xi ** 2 for xi in xs[:-1]) / 2
    energy = EnergyFunction(system, V, example.energy.cbf, lam=CLASSICAL_BARRIER_WEIGHT, kappa=0)
    manifold = SafeManifold(energy, F="X", sigma_from="V")
    chord = _line_chord(example.energy.cbf.unsafe, c) if n == 2 else {}
    return LinearManifoldDesign(poles=poles, K=K, c=c, A=A, B=B, reduced_eigenvalues=np.sort(reduced.real),
                                V=sp.expand(V), manifold=manifold, chord=chord)


#: The defaults of Figure 1: the sliding pole of the classical design and the two initial states.
FIGURE1_DEFAULTS = {"pole": -0.25, "x0_classical": (3.5, 1.5), "x0_safe": (2.0, 1.0), "horizon": 15.0}


def figure1_runs(example=None, pole=None, x0_classical=None, x0_safe=None, horizon=None, record_every=10):
    """The three simulations of Figure 1 (Example 2's system, the paper's ``q``).

    (a) unit SMC on the classical linear manifold placed at ``pole`` from ``x0_classical``;
    (b) SMC without ``phi`` and the robust controller with the example's ``phi``, both on the
    safe manifold, from ``x0_safe``.  Defaults: :data:`FIGURE1_DEFAULTS`.  Returns a dict with
    the design, the three trajectories and the parameters used.
    """
    from .. import examples
    from ..control import RobustController, UnitSMC
    from ..simulate import simulate

    ex = examples.get("example2") if example is None else example
    d = FIGURE1_DEFAULTS
    pole = d["pole"] if pole is None else pole
    xa = d["x0_classical"] if x0_classical is None else tuple(x0_classical)
    xb = d["x0_safe"] if x0_safe is None else tuple(x0_safe)
    hz = d["horizon"] if horizon is None else horizon
    design = linear_sliding_manifold(ex, [pole])
    classical = simulate(design.manifold, UnitSMC(ex.q, gamma=ex.gamma), xa, hz, record_every=record_every)
    smc = simulate(ex.manifold, UnitSMC(ex.q, gamma=ex.gamma), xb, hz, record_every=record_every)
    phi = ex.default_transient(xb)
    robust = simulate(ex.manifold, RobustController(phi, ex.q, gamma=ex.gamma), xb, hz, record_every=record_every)
    return {"design": design, "classical": classical, "smc": smc, "robust": robust, "phi": phi,
            "pole": pole, "x0_classical": xa, "x0_safe": xb, "horizon": hz}


@dataclass
class Branch:
    """One curve of ``{sigma = 0}`` inside ``X`` (2-D, scalar ``sigma``), sampled as a polyline.

    ``kind`` is ``"safe"`` for the curve that meets ``dX`` at the crossings of
    :meth:`~ssmc.manifold.SafeManifold.eta_from_crossings` (it continues the outer line through
    the origin) and ``"unsafe"`` for the others (they never leave ``X``).
    """

    points: np.ndarray
    kind: str
    closed: bool
    W0: np.ndarray
    in_D: np.ndarray
    in_F: np.ndarray
    g0: np.ndarray

    @property
    def W0_range(self):
        return float(self.W0.min()), float(self.W0.max())

    def length(self, mask=None):
        """Arc length of the polyline, or of its segments whose two ends both satisfy ``mask``."""
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        if mask is None:
            return float(seg.sum())
        m = np.asarray(mask, dtype=bool)
        return float(seg[m[:-1] & m[1:]].sum())

    def runs(self, mask):
        """Index runs (start, stop inclusive) where ``mask`` holds along the polyline."""
        idx = np.flatnonzero(mask)
        if len(idx) == 0:
            return []
        cuts = np.flatnonzero(np.diff(idx) > 1) + 1
        return [(int(r[0]), int(r[-1])) for r in np.split(idx, cuts)]


def manifold_branches(manifold: SafeManifold, k=2001, inset=5e-4):
    """The curves of ``{sigma = 0}`` inside the box ``X`` (2-D, one input), classified.

    ``sigma`` is evaluated on a ``k x k`` grid over ``X`` shrunk by ``inset`` (``X`` is open and
    the inner formulas are singular on ``dX``) and contoured with contourpy.
    """
    import contourpy

    if len(manifold.states) != 2 or manifold.system.m != 1:
        raise ValueError("manifold: branches are traced for 2-D single-input systems only")
    b = manifold.region.bounds_float()
    xs = np.linspace(b[0, 0] + inset, b[0, 1] - inset, k)
    ys = np.linspace(b[1, 0] + inset, b[1, 1] - inset, k)
    XX, YY = np.meshgrid(xs, ys)
    S = manifold.numeric("sigma")(np.stack([XX, YY], -1)).reshape(XX.shape)
    lines = contourpy.contour_generator(XX, YY, S).lines(0.0)
    crossings = manifold.eta_from_crossings()["points"] if manifold.F_kind == "eta" else np.zeros((0, 2))
    W = manifold.energy.numeric("W0")
    G = manifold.numeric("g0")
    unsafe = manifold.energy.cbf.unsafe
    tol = 20 * inset + 4 * max(xs[1] - xs[0], ys[1] - ys[0])
    out = []
    for pts in lines:
        pts = np.asarray(pts, dtype=float)
        if len(pts) < 2:
            continue
        closed = bool(np.allclose(pts[0], pts[-1]))
        ends = pts[[0, -1]]
        near = [np.min(np.linalg.norm(crossings - e, axis=1)) < tol if len(crossings) else False for e in ends]
        kind = "safe" if (not closed and any(near)) else "unsafe"
        out.append(Branch(points=pts, kind=kind, closed=closed, W0=W(pts), in_D=unsafe.contains(pts),
                          in_F=manifold.F_contains(pts), g0=G(pts).reshape(len(pts))))
    out.sort(key=lambda br: (br.kind != "safe", -len(br.points)))
    return out


def eta_window(manifold: SafeManifold, branches=None):
    """For which ``eta`` would ``F = {x in X : W0 > -eta}`` separate the branches of ``{sigma = 0}``?

    ``F`` contains every unsafe branch iff ``eta > -min W0`` over them (``eta_lower``; the traced
    minimum is refined by SLSQP on ``{sigma = 0}``), and misses
    the safe branch iff ``W0 <= -eta`` on it, i.e. ``eta <= -sup W0`` over it (``eta_upper``).
    The supremum on the safe branch is approached at its end on ``dX``: for Example 2 at the
    crossing (2, -1), where ``W0 = -eta_paper``; it is reported from the crossing itself
    (``eta_upper``) and from the traced polyline (``eta_upper_traced``, slightly larger since the
    trace stops ``inset`` short of ``dX``).
    """
    branches = manifold_branches(manifold) if branches is None else branches
    safe = [br for br in branches if br.kind == "safe"]
    unsafe = [br for br in branches if br.kind == "unsafe"]
    if not safe:
        raise ValueError("manifold: no branch of {sigma = 0} reaches the crossings on dX")
    eta_info = manifold.eta_from_crossings()
    sup_safe_traced = max(float(br.W0.max()) for br in safe)
    sup_safe = max(sup_safe_traced, float(eta_info["W0"][0]))
    lower = -min(float(br.W0.min()) for br in unsafe) if unsafe else -np.inf
    j_min = None
    if unsafe:
        # refine the traced minimum: minimise W0 subject to sigma = 0 from the best polyline point
        from scipy import optimize

        br = min(unsafe, key=lambda b_: b_.W0.min())
        start = br.points[int(np.argmin(br.W0))]
        W = manifold.energy.numeric("W0")
        S = manifold.numeric("sigma")
        res = optimize.minimize(lambda x: float(W(x)), start, method="SLSQP",
                                constraints=[{"type": "eq", "fun": lambda x: float(S(x).reshape(-1)[0])}],
                                options={"ftol": 1e-14, "maxiter": 500})
        if res.success and abs(float(S(res.x).reshape(-1)[0])) < 1e-9:
            lower, j_min = -float(res.fun), res.x
        else:
            j_min = start
    return {"eta_lower": lower, "eta_upper": -sup_safe, "eta_upper_traced": -sup_safe_traced,
            "exists": bool(lower < -sup_safe), "eta_paper": manifold.eta,
            "argmin_W0_unsafe": j_min, "sup_W0_safe": sup_safe}


def unsafe_branch_outside_F(manifold: SafeManifold, branches=None):
    """The arcs of the unsafe branches that lie outside ``F`` (hence belong to ``S_sf``).

    Each arc: its end points, the lowest ``W0 + eta`` on it (how far below the level of ``F``),
    whether any point is in ``D``, its length.
    """
    branches = manifold_branches(manifold) if branches is None else branches
    arcs = []
    for br in branches:
        if br.kind != "unsafe":
            continue
        for i, j in br.runs(~br.in_F):
            seg = br.points[i:j + 1]
            arcs.append({"start": seg[0], "end": seg[-1], "points": seg,
                         "min_W0_plus_eta": float((br.W0[i:j + 1] + manifold.eta).min()),
                         "in_D": bool(br.in_D[i:j + 1].any()),
                         "length": float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1)))})
    return arcs


def connectivity_cells(manifold: SafeManifold, bounds=None, k=None):
    """:meth:`SafeManifold.connectivity` plus what is needed to draw its cells.

    Adds ``cells`` (per component, the cell centres; the same as ``points``) and
    ``cell_size`` (the grid spacing along each axis).
    """
    result = manifold.connectivity(bounds=bounds, k=k)
    b = np.asarray(result["bounds"], dtype=float)
    result["cells"] = result["points"]
    result["cell_size"] = ((b[:, 1] - b[:, 0]) / (result["grid"] - 1)).tolist()
    return result


def F_visits(manifold: SafeManifold, trajectory, tf=None):
    """The time intervals a recorded trajectory spends in ``F``.

    For each visit: start and end time, duration (from the recorded samples), the largest
    ``W0 + eta`` reached (how deep into ``F``; ``eta = 0`` for ``F = D0``), the state there, the
    phase (``"reaching"`` if it starts before ``tf``, else ``"sliding"``) and the smallest signed
    distance to ``dD`` during the visit.
    """
    t = np.asarray(trajectory.t)
    x = np.asarray(trajectory.x)
    tf = trajectory.summary.tf if tf is None else tf
    inF = manifold.F_contains(x)
    eta = 0.0 if manifold.F_kind != "eta" else manifold.eta
    W = manifold.energy.numeric("W0")(x)
    dt_rec = float(t[1] - t[0]) if len(t) > 1 else 0.0
    visits = []
    idx = np.flatnonzero(inF)
    if len(idx):
        cuts = np.flatnonzero(np.diff(idx) > 1) + 1
        for r in np.split(idx, cuts):
            depth = W[r] + eta
            j = r[int(np.argmax(depth))]
            visits.append({"t_start": float(t[r[0]]), "t_end": float(t[r[-1]]),
                           "duration": float(len(r) * dt_rec), "max_depth": float(depth.max()),
                           "x_at_max": x[j], "phase": "reaching" if (tf is not None and t[r[0]] < tf) else "sliding",
                           "min_margin": float(metrics.min_margin(manifold.energy.cbf.unsafe, x[r])[0])})
    return visits


def run_rows(items, unsafe):
    """One dict per ``(label, trajectory)``: what a run did with respect to ``D``.

    Keys: ``label``, ``x0``, ``entered`` (D), ``first_unsafe_time``, ``time_in_D`` (total, from
    the recorded samples), ``min_margin`` (signed distance to ``dD``; minus the depth inside),
    ``reach_time``, ``final_state``, ``final_norm``.
    """
    rows = []
    for label, tr in items:
        s = tr.summary
        intervals = metrics.time_inside(unsafe, tr.t, tr.x)
        dt_rec = float(tr.t[1] - tr.t[0]) if len(tr.t) > 1 else 0.0
        rows.append({"label": label, "x0": tuple(s.x0), "entered": s.entered_unsafe,
                     "first_unsafe_time": s.first_unsafe_time,
                     "time_in_D": float(sum(b - a + dt_rec for a, b in intervals)),
                     "min_margin": s.min_barrier_margin, "reach_time": s.reach_time,
                     "final_state": tuple(float(v) for v in tr.x[-1]), "final_norm": s.final_norm})
    return rows


def item4_along(energy, trajectory, exclude_radius=1e-3, gamma=2.0):
    """Assumption 1, item 4, along a recorded *nominal* run, two ways.

    * ``formula``: :meth:`EnergyFunction.assumption1`'s check along the samples (the identity
      ``dW0/dt = -sqrt(a^2 + gamma b^4)`` where ``b != 0``, and ``a`` where ``b`` changes sign,
      i.e. where the nominal motion slides on ``{b = 0}``);
    * ``observed``: the largest increase of ``W0`` between consecutive samples that are both
      outside ``D0`` and away from the origin, with the time and state where it happens, and
      ``a = grad W0 . f`` there.

    A rise with ``a > 0`` at its place is a genuine failure of item 4 (the run chatters across
    ``{b = 0}`` where ``a > 0``); a tiny rise with ``a < 0`` is a ripple of the Euler step.
    """
    x = np.asarray(trajectory.x)
    t = np.asarray(trajectory.t)
    W = np.asarray(trajectory.W0)
    inD0 = energy.region.contains(x) & (W > 0)
    near0 = np.linalg.norm(x, axis=1) <= exclude_radius
    ok = ~inD0[:-1] & ~inD0[1:] & ~near0[:-1] & ~near0[1:]
    d = np.diff(W)
    d = np.where(ok, d, -np.inf)
    i = int(np.argmax(d))
    item = energy.assumption1(trajectory=x, gamma=gamma)["4"]
    a_f = energy.grad.map(lambda G: G * energy.system.f)
    from ..symbolic import SplitFunction

    a_at = float(SplitFunction(a_f, energy.states, energy.region)(x[i]).reshape(-1)[0])
    return {"formula_max_W0dot": item.get("max_W0dot_along_trajectory"), "formula_holds": item["holds"],
            "observed_max_rise": float(d[i]), "observed_t": float(t[i]), "observed_x": x[i],
            "a_there": a_at, "observed_holds": bool(d[i] <= 0), "entered_D0": bool(inD0.any()),
            "entered_D": trajectory.summary.entered_unsafe}


def F_visits_by_phase(manifold: SafeManifold, trajectory, tf=None):
    """:func:`F_visits` aggregated per phase: count, total time, deepest point, closest approach to ``dD``.

    Returns one dict per phase that has visits (``"reaching"`` before ``t_f``, ``"sliding"``
    after), with ``visits``, ``first``/``last`` start times, ``total_time``, ``max_depth``, the
    state at the deepest visit ``x_at_max`` and ``min_margin`` (smallest signed distance to
    ``dD`` while in ``F``).
    """
    visits = F_visits(manifold, trajectory, tf)
    out = []
    for phase in ("reaching", "sliding"):
        vs = [v for v in visits if v["phase"] == phase]
        if not vs:
            continue
        deep = max(vs, key=lambda v: v["max_depth"])
        out.append({"phase": phase, "visits": len(vs), "first": vs[0]["t_start"], "last": vs[-1]["t_end"],
                    "total_time": float(sum(v["duration"] for v in vs)), "max_depth": deep["max_depth"],
                    "x_at_max": deep["x_at_max"], "min_margin": float(min(v["min_margin"] for v in vs))})
    return out


def beta_runs(example, x0, betas, alpha=None, q=None):
    """Robust runs over the reaching phase with ``phi = alpha + alpha cos t + beta sin t``.

    ``alpha`` defaults to ``sigma(x0)/2`` (so P.2 holds).  Each run lasts ``t_f + 1``.  Returns
    ``[(beta, trajectory, margin_on_[0, t_f])]``.  The scan over ``beta`` itself is
    :func:`ssmc.design.auto_transient` (its ``scanned`` array).
    """
    from ..control import RobustController
    from ..simulate import simulate
    from ..transient import TrigTransient

    s0 = float(example.manifold.sigma_at(x0)[0])
    alpha = s0 / 2 if alpha is None else float(alpha)
    q = example.q if q is None else q
    unsafe = example.energy.cbf.unsafe
    out = []
    for beta in np.asarray(betas, dtype=float):
        phi = TrigTransient.paper_family(alpha, float(beta))
        tr = simulate(example.manifold, RobustController(phi, q), x0, phi.tf + 1.0, check_phi=False)
        reach = tr.t <= phi.tf
        out.append((float(beta), tr, float(metrics.min_margin(unsafe, tr.x[reach])[0])))
    return out


def paper_family_tf(alpha, beta):
    """Closed form of the first zero of ``alpha + alpha cos t + beta sin t``.

    ``phi = 2 cos(t/2) (alpha cos(t/2) + beta sin(t/2))``: zeros at ``t = pi`` and where
    ``tan(t/2) = -alpha/beta``; the latter is in ``(0, pi)`` iff ``alpha/beta < 0``.
    """
    if beta != 0 and alpha / beta < 0:
        return 2 * math.atan(-alpha / beta)
    return math.pi


def unknown_initial_condition(example, x0, phi, trajectory):
    """The remark on ``phi(0) != sigma(0)``: the reaching time bound ``T`` and what happened.

    ``T_paper = ||sigma(0) - phi(0)|| / (q sqrt(2) sqrt(lambda_min(g0 g0^T)))`` as printed,
    ``T_comparison = ||sigma(0) - phi(0)|| / (q sqrt(lambda_min))`` from the comparison lemma on
    ``dV/dt <= -q sqrt(2 lambda_min) sqrt(V)``, ``V = ||sigma - phi||^2 / 2``; ``g0`` at ``x0``.
    The observed time is the trajectory's ``reach_time``.
    """
    s0 = example.manifold.sigma_at(x0)
    p0 = phi(0.0)
    e0 = float(np.linalg.norm(s0 - p0))
    g0 = np.atleast_2d(example.manifold.numeric("g0")(np.asarray(x0, dtype=float)).reshape(
        example.system.m, example.system.m))
    lmin = float(np.linalg.eigvalsh(g0 @ g0.T).min())
    q = example.q
    return {"sigma0": s0.tolist(), "phi0": p0.tolist(), "mismatch": e0, "g0": g0.tolist(), "lambda_min": lmin,
            "T_paper": e0 / (q * math.sqrt(2) * math.sqrt(lmin)), "T_comparison": e0 / (q * math.sqrt(lmin)),
            "reach_time": trajectory.summary.reach_time, "tf": phi.tf,
            "entered_unsafe": trajectory.summary.entered_unsafe,
            "min_margin": trajectory.summary.min_barrier_margin}


def band_ratio(manifold: SafeManifold, trajectory, after=None, band_factor=4.0):
    """Largest ``||sigma - phi|| / band`` over the recorded samples from ``after`` on.

    ``after`` defaults to the run's ``reach_time``; a value ``<= 1`` means the tracking error
    never left the Euler band (:func:`ssmc.metrics.euler_band`) once reached.
    """
    after = trajectory.summary.reach_time if after is None else after
    if after is None:
        return None
    sel = np.asarray(trajectory.t) >= after
    band = metrics.euler_band(manifold, trajectory, band_factor)
    return float(np.max(metrics.tracking_error(trajectory)[sel] / band[sel]))


def phi_rows(example, transients=None):
    """One dict per ``(x0, phi)``: ``sigma(x0)``, the coefficients, ``t_f`` and properties P.1-P.3.

    ``transients`` defaults to the example's paper transients.  For the paper's scalar family
    ``alpha + alpha cos t + beta sin t`` the closed-form first zero (:func:`paper_family_tf`) is
    reported next to the computed ``t_f``, with the ``t_f`` the paper prints (if any).
    """
    items = list(example.transients.items()) if transients is None else list(transients)
    paper_tf = example.notes.get("paper_tf", {})
    rows = []
    for x0, phi in items:
        x0 = tuple(float(v) for v in x0)
        chk = phi.check(example.manifold, x0, warn=False)
        scalar = phi.m == 1 and phi.a[0] == phi.b[0]
        rows.append({"x0": x0, "sigma0": chk["sigma0"], "phi0": chk["phi0"],
                     "alpha": float(phi.a[0]) if scalar else None, "beta": float(phi.c[0]) if scalar else None,
                     "tf": phi.tf, "tf_closed": paper_family_tf(float(phi.a[0]), float(phi.c[0])) if scalar else None,
                     "tf_paper": next((float(v) for k, v in paper_tf.items() if np.allclose(k, x0)), None),
                     "P1": chk["P1"], "P2": chk["P2"], "P3": chk["P3"], "mismatch": chk["mismatch"]})
    return rows


def W0_monotone_after(trajectory, t0, tol=0.0):
    """Largest increase of ``W0`` between consecutive recorded samples from ``t0`` on."""
    t = np.asarray(trajectory.t)
    W = np.asarray(trajectory.W0)
    sel = t >= t0
    if sel.sum() < 2:
        return None
    return float(np.max(np.diff(W[sel])))

