"""Analyses behind the book's first chapters (problem set-up, ``W0``, the safe manifold, the transient).

Everything the notebooks of chapters 1-5 compute beyond one call of the core API lives here,
so the chapters stay thin:

* :func:`linear_sliding_manifold` -- a *classical* linear sliding manifold ``c1 x1 + x2 = 0``
  designed by eigenvalue placement (python-control) on the regular form of the linearisation,
  wrapped as a :class:`~ssmc.manifold.SafeManifold` so that :func:`ssmc.simulate.simulate` runs
  the unit control on it (Figure 1a);
* :func:`manifold_branches` and :func:`eta_window` -- the pieces of ``{sigma = 0}`` inside ``X``
  and the range of ``eta`` for which ``F = {W0 > -eta}`` would separate them;
* :func:`connectivity_cells` -- the grid test of Assumption 2 with the cells of every component,
  so they can be drawn;
* :func:`F_visits` -- when, where and how deep a trajectory enters ``F``;
* :func:`beta_runs` -- robust reaching phases for a few ``beta`` of the paper's ``phi`` family;
* :func:`unknown_initial_condition` -- the numbers of the remark on ``phi(0) != sigma(0)``;
* :func:`markdown_table` -- a plain Markdown table for notebook output.

Nothing here draws; :mod:`ssmc.plotting.theory` draws what these functions return.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from . import metrics
from .energy import EnergyFunction
from .manifold import SafeManifold
from .systems import UncertainSystem

#: The weight of the barrier in the "classical" energy of Figure 1a.  The classical design knows
#: nothing about ``D``; ``EnergyFunction`` needs a positive ``lambda``, so the barrier is kept
#: at a weight whose effect on ``u_nom`` is below rounding.
CLASSICAL_BARRIER_WEIGHT = 1e-12


# --------------------------------------------------------------------------- linear design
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


# --------------------------------------------------------------------------- branches of {sigma = 0}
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


# --------------------------------------------------------------------------- Assumption 2, with cells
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


# --------------------------------------------------------------------------- trajectories and F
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


# --------------------------------------------------------------------------- the transient phi
def beta_runs(example, x0, betas, alpha=None, q=None):
    """Robust runs over the reaching phase with ``phi = alpha + alpha cos t + beta sin t``.

    ``alpha`` defaults to ``sigma(x0)/2`` (so P.2 holds).  Each run lasts ``t_f + 1``.  Returns
    ``[(beta, trajectory, margin_on_[0, t_f])]``.  The scan over ``beta`` itself is
    :func:`ssmc.design.auto_transient` (its ``scanned`` array).
    """
    from .control import RobustController
    from .simulate import simulate
    from .transient import TrigTransient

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


def tracking_error(trajectory):
    """``||sigma(t) - phi(t)||`` along a recorded trajectory."""
    return np.linalg.norm(np.asarray(trajectory.sigma) - np.asarray(trajectory.phi), axis=1)


def euler_band(manifold: SafeManifold, trajectory, band_factor=4.0):
    """The width of the band one Euler step can cross, ``band_factor * dt * ||g0(x)|| * k(t)``.

    This is the band :func:`ssmc.simulate.simulate` uses to define ``reach_time``: with a fixed
    step the discontinuous control keeps ``||sigma - phi||`` of this order, not at 0.
    """
    x = np.asarray(trajectory.x)
    m = manifold.system.m
    G = manifold.numeric("g0")(x).reshape(len(x), m, m)
    gnorm = np.linalg.norm(G, ord=2, axis=(1, 2))
    return band_factor * trajectory.summary.dt * gnorm * np.asarray(trajectory.gain)


def W0_monotone_after(trajectory, t0, tol=0.0):
    """Largest increase of ``W0`` between consecutive recorded samples from ``t0`` on."""
    t = np.asarray(trajectory.t)
    W = np.asarray(trajectory.W0)
    sel = t >= t0
    if sel.sum() < 2:
        return None
    return float(np.max(np.diff(W[sel])))


# --------------------------------------------------------------------------- output helpers
def markdown_table(rows, columns, formats=None):
    """A Markdown table from ``rows`` (dicts or objects) for ``columns`` [(key, header), ...].

    ``formats`` maps a key to a callable or a format spec applied to its values.  ``|`` in
    cells is escaped.
    """
    formats = formats or {}

    def get(r, key):
        return r[key] if isinstance(r, dict) else getattr(r, key)

    def fmt(key, v):
        f = formats.get(key)
        if callable(f):
            s = f(v)
        elif f is not None and v is not None:
            s = format(v, f)
        else:
            s = "" if v is None else str(v)
        return s.replace("|", "\\|").replace("\n", " ")
    head = "| " + " | ".join(h for _, h in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    body = ["| " + " | ".join(fmt(k, get(r, k)) for k, _ in columns) + " |" for r in rows]
    return "\n".join([head, sep] + body)
