"""The studies behind the chapters on the construction (chapters 2-5).

What the chapters on the problem, ``W0``, the safe manifold and the transient need beyond the
library's public API and their own visible cells, and the layout of their tables:

* chapter 2: :func:`linearization` and :func:`linear_sliding_manifold`, a *classical* linear
  sliding manifold placed by python-control on the regular form and wrapped as a
  :class:`~ssmc.manifold.SafeManifold` (Figure 1a); :func:`figure1_runs` and :func:`figure1_study`;
* chapter 3: :func:`constants_numbers` and the tables of the checks, the CBF conditions,
  Assumption 1 and item 4;
* chapter 4: :func:`manifold_branches` (the curves of ``{sigma = 0}`` in ``X``),
  :func:`eta_window`, :func:`unsafe_branch_outside_F`, :func:`F_visits_by_phase` and tables;
* chapter 5: :func:`phi_rows`, :func:`band_ratio` and the tables of ``phi``, Lemma 1 and ``beta``.

Nothing here draws; :mod:`ssmc.book.plots.construction_figures` draws what these return.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .. import manifold_checks, metrics, tables
from ..tables import fmt_point
from ..energy import EnergyFunction
from ..manifold import SafeManifold
from ..systems import UncertainSystem
from . import Table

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
    """A linear sliding manifold ``sigma = c . x = 0``, ``c = (K, 1)``, where ``K`` places the
    eigenvalues of the reduced dynamics ``x1' = (A11 - A12 K) x1`` at ``poles``."""

    poles: np.ndarray
    K: np.ndarray
    c: np.ndarray
    A: np.ndarray
    B: np.ndarray
    reduced_eigenvalues: np.ndarray
    V: sp.Expr
    manifold: SafeManifold
    chord: dict = field(default_factory=dict)


def _line_chord(unsafe, c, samples=20001):
    """The segment of ``{c . x = 0}`` (2-D) inside ``D``: entry, exit and length."""
    b = unsafe.region.bounds_float()
    x1 = np.linspace(b[0, 0], b[0, 1], samples)
    pts = np.column_stack([x1, -c[0] * x1 / c[1]])
    lev = unsafe.level_value(pts)
    inside = np.flatnonzero(lev < 0)
    if len(inside) == 0:
        return {"pierces": False, "length": 0.0, "entry": None, "exit": None}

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
    return {"pierces": True, "length": float(np.linalg.norm(exit_ - entry)), "entry": entry, "exit": exit_}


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
    if method not in ("place", "acker"):
        raise ValueError(f"method: expected 'place' or 'acker', got {method!r}")
    import control

    A11, A12 = A[:-1, :-1], A[:-1, -1:]
    K = np.atleast_2d(getattr(control, method)(A11, A12, poles))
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


def figure1_runs(ex, pole=-0.25, x0_classical=(3.5, 1.5), x0_safe=(2.0, 1.0), horizon=15.0, record_every=10):
    """The three simulations of Figure 1: (a) unit SMC on the classical linear manifold placed at
    ``pole`` from ``x0_classical``; (b) SMC without ``phi`` and the robust controller with the
    example's ``phi``, on the safe manifold from ``x0_safe``."""
    from ..control import RobustController, UnitSMC
    from ..simulation import simulate

    kw = {"record_every": record_every, "step_check": False}
    design = linear_sliding_manifold(ex, [pole])
    phi = ex.default_transient(x0_safe)
    return {"design": design, "phi": phi, "pole": pole, "horizon": horizon,
            "classical": simulate(design.manifold, UnitSMC(ex.q, gamma=ex.gamma), x0_classical, horizon, **kw),
            "smc": simulate(ex.manifold, UnitSMC(ex.q, gamma=ex.gamma), x0_safe, horizon, **kw),
            "robust": simulate(ex.manifold, RobustController(phi, ex.q, gamma=ex.gamma), x0_safe, horizon, **kw)}


@dataclass
class Branch:
    """One curve of ``{sigma = 0}`` inside ``X`` (2-D, scalar ``sigma``), sampled as a polyline.

    ``kind`` is ``"safe"`` for the curve that meets ``dX`` at the crossings of
    :meth:`~ssmc.manifold.SafeManifold.eta_from_crossings` (it continues the outer line through
    the origin) and ``"unsafe"`` for the others (they never leave ``X``).  ``manifold`` is the
    :class:`~ssmc.manifold.SafeManifold` it was traced on (for a minimisation along the branch,
    :func:`ssmc.zero_set.minimise_on_arc`).
    """

    points: np.ndarray
    kind: str
    closed: bool
    W0: np.ndarray
    in_D: np.ndarray
    in_F: np.ndarray
    g0: np.ndarray
    manifold: object = field(default=None, repr=False, compare=False)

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
                          in_F=manifold.F_contains(pts), g0=G(pts).reshape(len(pts)), manifold=manifold))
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
        # SLSQP's success flag is not the test: it can report "Iteration limit reached" at a
        # converged point (seen with another OpenBLAS kernel).  The point is used when it is on
        # {sigma = 0} and a KKT point: grad W0 parallel to grad sigma, to 1e-6 relative.
        x = np.asarray(res.x, dtype=float)
        gW = np.asarray(manifold.energy.numeric("grad")(x), dtype=float).reshape(-1)
        gS = np.asarray(manifold.numeric("jacobian")(x), dtype=float).reshape(-1)
        mu = float(gW @ gS) / max(float(gS @ gS), 1e-300)
        kkt = np.linalg.norm(gW - mu * gS) <= 1e-6 * max(1.0, float(np.linalg.norm(gW)))
        if abs(float(S(x).reshape(-1)[0])) < 1e-9 and kkt:
            lower, j_min = -float(res.fun), x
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


def F_visits(manifold: SafeManifold, trajectory, tf=None):
    """The visits of a recorded trajectory to ``F``: start, end, duration, the largest ``W0 + eta``
    (how deep; ``eta = 0`` for ``F = D0``) and the state there, the phase (``"reaching"`` if
    it starts before ``tf``, else ``"sliding"``) and the smallest signed distance to ``dD``."""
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


def F_visits_by_phase(manifold: SafeManifold, trajectory, tf=None):
    """:func:`F_visits` per phase that has visits: their number, ``first`` and ``last`` times,
    ``total_time``, the deepest (``max_depth`` at ``x_at_max``) and ``min_margin``."""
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


def paper_family_tf(alpha, beta):
    """Closed form of the first zero of ``alpha + alpha cos t + beta sin t``.

    ``phi = 2 cos(t/2) (alpha cos(t/2) + beta sin(t/2))``: zeros at ``t = pi`` and where
    ``tan(t/2) = -alpha/beta``; the latter is in ``(0, pi)`` iff ``alpha/beta < 0``.
    """
    if beta != 0 and alpha / beta < 0:
        return 2 * math.atan(-alpha / beta)
    return math.pi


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
    paper_tf = example.notes.get("paper_tf_text", {})   # as the paper prints it: "2.5", "π"
    rows = []
    for x0, phi in items:
        x0 = tuple(float(v) for v in x0)
        chk = phi.check(example.manifold, x0, warn=False)
        scalar = phi.m == 1 and phi.a[0] == phi.b[0]
        rows.append({"x0": x0, "sigma0": chk["sigma0"], "phi0": chk["phi0"],
                     "alpha": float(phi.a[0]) if scalar else None, "beta": float(phi.c[0]) if scalar else None,
                     "tf": phi.tf, "tf_closed": paper_family_tf(float(phi.a[0]), float(phi.c[0])) if scalar else None,
                     "tf_paper": next((v for k, v in paper_tf.items() if np.allclose(k, x0)), None),
                     "P1": chk["P1"], "P2": chk["P2"], "P3": chk["P3"], "mismatch": chk["mismatch"]})
    return rows


# --------------------------------------------------------------------------- the chapters' studies
@dataclass
class Study:
    """What a section computes: ``glued`` (name -> value, for :func:`ssmc.book.glue_all`), the
    tables it displays (``shown``) and what later cells reuse (``data``)."""

    glued: dict = field(default_factory=dict)
    shown: tuple = ()
    data: dict = field(default_factory=dict)


def yes_no(v):
    """``"yes"`` / ``"no"``: the table format of a truth value."""
    return "yes" if v else "no"


def fixed4(x):
    """A table cell for a point: four decimals per coordinate (:func:`ssmc.tables.fmt_point`)."""
    return fmt_point(x, ".4f")


# ---- chapter 2: problem and preliminaries
def figure1_study(runs, unsafe):
    """The three runs of Figure 1 (:func:`figure1_runs`) with respect to ``D``.

    ``shown``: the table of :func:`run_rows` (a) unit SMC on the linear manifold, (b) SMC without
    ``phi`` and robust with ``phi`` on the safe manifold.  Glued: the chord of the linear
    manifold through ``D`` (``chord_len``, ``chord_in1``, ``chord_out1``), when and how deep
    runs (a) and (b) enter ``D`` (``a_*``, ``b_*``; depths are minus the minimum margin), where
    (b) ends, the robust run's margin and final norm (``c_*``) and the ``horizon``.
    """
    rows = run_rows([("(a) unit SMC, linear manifold", runs["classical"]),
                     ("(b) SMC without phi, safe manifold", runs["smc"]),
                     ("(b) robust with phi, safe manifold", runs["robust"])], unsafe)
    a, b, c = rows
    ch = runs["design"].chord
    glued = {"chord_len": ch["length"], "chord_in1": ch["entry"][0], "chord_out1": ch["exit"][0],
             "a_reach": a["reach_time"], "a_enter": a["first_unsafe_time"], "a_time": a["time_in_D"],
             "a_depth": -a["min_margin"], "b_enter": b["first_unsafe_time"], "b_depth": -b["min_margin"],
             "b_end1": b["final_state"][0], "b_end2": b["final_state"][1],
             "b_entered": "yes" if b["entered"] else "no",
             "c_margin": c["min_margin"], "c_final": c["final_norm"]}
    glued["horizon"] = runs["horizon"]
    table = Table(rows, [("label", "run"), ("x0", "$x_0$"), ("entered", "enters $\\mathcal{D}$"),
                         ("first_unsafe_time", "first time in $\\mathcal{D}$ [s]"),
                         ("time_in_D", "time in $\\mathcal{D}$ [s]"), ("min_margin", "min. margin"),
                         ("reach_time", "reaching time [s]"), ("final_norm", "$\\lVert x(t_{end}) \\rVert$")],
                  {"entered": yes_no, "x0": tables.fmt_x0}, key="shown_figure1_runs")
    return Study(glued=glued, shown=(table,), data={"rows": rows})


# ---- chapter 3: from a CLF and a CBF to W0
#: The rows of the reproduction table (:func:`ssmc.paper.check_rows`) on the construction of W0.
ENERGY_CHECK_IDS = ["ex2.c1", "ex2.c2", "ex2.c3", "ex2.c4", "ex2.kappa", "ex2.lambda",
                    "ex3.c1", "ex3.c2", "ex3.c3", "ex3.c4", "ex3.c4_origin", "ex3.kappa",
                    "ex3.lambda_printed_formula", "ex3.lambda_origin", "ex3.lambda_sec4_paper_consts", "ex3.lambda",
                    "ex3.D_in_D0", "ex3.corrected_pair"]


def constants_numbers(ex2, ex3, checks):
    """The constants of the construction of ``W0`` (the paper's Section IV), recomputed.

    Glued, for Example 2 (``k2_``) and Example 3 (``k3_``): ``c1``-``c4``, the bound on
    ``lambda`` (``lam_bound``) and ``kappa = -c1 c4`` (:meth:`EnergyFunction.constants`);
    ``k2_c4_x1`` (where ``c4`` is attained) and ``k2_c4_closed = (2 - sqrt(2/3))^2``; the
    paper's ``lambda``, ``kappa`` of Example 3 (``k3_lam``, ``k3_kappa_paper``), the minimum of
    ``W0`` on ``dD`` with them and the corrected ``lambda`` (rows ``ex3.D_in_D0`` and
    ``ex3.corrected_pair`` of ``checks``, a mapping id -> row).  ``k3_lam_bound`` is the
    ``computed`` of row ``ex3.lambda`` (to 10 significant digits), the value chapter 7 quotes.
    """
    glued = {}
    k2, k3 = ex2.energy.constants(), ex3.energy.constants()
    for name, k, cs in (("k2", k2, ("c1", "c2", "c3", "c4")), ("k3", k3, ("c1", "c4"))):
        for c in cs + ("lam_bound", "kappa"):
            glued[f"{name}_{c}"] = getattr(k, c)
    i1 = ex3.energy.assumption1()["1"]
    eps = k3.eps
    glued.update({"k2_c4_x1": k2.c4_argmin[0], "k2_c4_closed": (2 - np.sqrt(2 / 3)) ** 2,
                  "k3_lam": float(ex3.energy.lam), "k3_kappa_paper": float(ex3.energy.kappa),
                  "k3_minW0_dD": checks["ex3.D_in_D0"].computed,
                  "k3_minW0_dD_sampled": i1["min_W0_on_dD_sampled"],
                  "k3_dD_samples": int(i1["boundary_samples"]),
                  "k3_lam_sec4": checks["ex3.lambda_sec4_paper_consts"].computed,
                  # the single source chapter 7 uses too: the check row, 10 significant digits
                  "k3_lam_bound": checks["ex3.lambda"].computed,
                  "k3_lam_sec4_874": (2.0 * 24.6 - 1.0 * 8.74) / eps,
                  "k3_fix_lam": checks["ex3.corrected_pair"].computed[0]})
    return glued


def check_verdicts(checks, ids, key="shown_check_verdicts"):
    """The check rows ``ids`` (``checks``: id -> row): the paper's value as printed, the computed
    one and the verdict in words (:func:`ssmc.paper_row.verdict`; the negative word in bold)."""
    from .. import paper_row

    def computed(v):
        if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
            return v
        return tables.format_value(v, 7)

    rows = [{"id": f"`{i}`", "paper": paper_row.paper_shown(checks[i], 10, "not printed"),
             "computed": computed(checks[i].computed),
             "verdict": paper_row.verdict(checks[i]) if checks[i].agrees else f"**{paper_row.verdict(checks[i])}**"}
            for i in ids]
    return Table(rows, [("id", "row"), ("paper", "paper"), ("computed", "computed"), ("verdict", "verdict")], key=key)


def cbf_conditions_table(conditions, key="shown_cbf_conditions"):
    """The three conditions of a CBF, one row per ``name ->`` result of
    :meth:`ControlBarrierFunction.check_conditions`."""
    rows = []
    for name, r in conditions.items():
        i, ii, iii = r["i_B_positive_on_D"], r["ii_LgB_zero_implies_LfB_nonpositive"], r["iii_sublevel_nonempty"]
        rows.append({"example": name, "i": i["holds"], "min_B": i["min_B_on_D"], "ii": ii["holds"],
                     "zeros": ii["zero_points"], "lf": ii["max_LfB_over_norm_gradB"],
                     "iii": iii["holds"], "B0": iii["B_at_origin"]})
    return Table(rows, [
        ("example", ""), ("i", "(i) holds"), ("min_B", "min $\\mathcal{B}$ on $\\mathcal{D}$ (grid)"),
        ("ii", "(ii) holds"), ("zeros", "zeros of $\\nabla\\mathcal{B}\\cdot g$ tested"),
        ("lf", "max $\\nabla\\mathcal{B}\\cdot f/\\|\\nabla\\mathcal{B}\\|$ there"),
        ("iii", "(iii) holds"), ("B0", "$\\mathcal{B}(0)$")],
        {"i": yes_no, "ii": yes_no, "iii": yes_no}, key=key)


def assumption1_table(items, key="shown_assumption1"):
    """Assumption 1 item by item, one row per item and ``name ->`` result of
    :meth:`EnergyFunction.assumption1`, with the evidence (item 4 *everywhere*: the largest
    ``a = grad W0 . f`` on ``{b = 0}`` off ``D0``, and a counterexample where it is positive)."""
    rows = []
    for name, a1 in items.items():
        item4 = a1["4"]
        where = f" at {tuple(round(v, 4) for v in item4['counterexample'])}" if "counterexample" in item4 else ""
        i1 = a1["1"]
        src = (f" (closed form c1 c4 + kappa; samples {i1['min_W0_on_dD_sampled']:.4f})"
               if i1["min_W0_on_dD_source"] == "closed form" else
               f" (samples; closed-form bound {i1['min_W0_on_dD_closed_form']:.4g})"
               if i1["min_W0_on_dD_closed_form"] is not None else " (samples)")
        evidence = [("1", i1["holds"], f"min W0 on dD = {i1['min_W0_on_dD']:.4f}" + src),
                    ("2", a1["2"]["holds"], f"W0(0) = {a1['2']['W0_at_origin']:.4f}"),
                    ("3", a1["3"]["holds"], f"max W0 on dX = {a1['3']['max_W0_on_dX']:.4f}"),
                    ("4 (everywhere)", item4["holds_everywhere"],
                     f"max a on b = 0, off D0: {item4['max_a_on_b_zero']:.4g}" + where)]
        rows += [{"example": name, "item": i, "holds": h, "evidence": e} for i, h, e in evidence]
    return Table(rows, [("example", ""), ("item", "item"), ("holds", "holds"), ("evidence", "evidence")],
                 {"holds": yes_no}, key=key)


def item4_table(rows):
    """Item 4 along the nominal runs (chapter 3): one row per ``x0`` with the package's check, the
    largest one-step rise of ``W0`` off ``D0``, where, and ``a = grad W0 . f`` there."""
    return Table(rows, [("x0", "$x_0$"), ("formula_holds", "item 4 (package check)"),
                        ("observed_max_rise", "largest one-step rise of $W_0$"), ("observed_x", "at $x$"),
                        ("a_there", "$a$ there")],
                 {"formula_holds": yes_no, "observed_x": fixed4, "x0": tables.fmt_x0}, key="shown_item4_along")


# ---- chapter 4: the safe sliding manifold
def F_visits_table(rows):
    """The visits to ``F`` and to ``X`` by phase (chapter 4), rows of :func:`F_visits_by_phase`
    with ``x0`` and ``set``; for ``X`` ``max_depth`` means nothing and is left empty."""
    return Table(rows, [
        ("x0", "$x_0$"), ("set", "set"), ("phase", "phase"), ("visits", "visits"), ("first", "first entry [s]"),
        ("total_time", "time inside [s]"), ("max_depth", "max $W_0 + \\eta$ in $\\mathcal{F}$"),
        ("x_at_max", "at"), ("min_margin", "min. margin meanwhile")],
        {"x0": tables.fmt_x0, "x_at_max": fixed4}, key="shown_F_visits")


def connectivity_table(choices, key="shown_connectivity"):
    """Assumption 2 for several choices of ``F``, one row per ``(name, manifold)``: the components
    of the traced curve and of the grid test (whose cells can split a thin arc), the grid
    components' sizes and whether one holds the origin."""
    rows = []
    for name, mm in choices:
        c = manifold_checks.connectivity(mm)
        rows.append({"F": name, "traced": manifold_checks.components(mm)["components"], "components": c["components"],
                     "sizes": c["sizes"], "origin": c["contains_origin"]})
    return Table(rows, [("F", "choice of $\\mathcal{F}$"), ("traced", "components (traced)"),
                        ("components", "components (grid cells)"), ("sizes", "cells per grid component"),
                        ("origin", "contains the origin")], {"origin": yes_no}, key=key)


# ---- chapter 5: the robust controller and the transient phi
def phi_table(rows, labels):
    """The rows of :func:`phi_rows` (chapter 5) as a table, each labelled with its ``phi``."""
    for r, lab in zip(rows, labels):
        r["which"] = lab
        r["P"] = " / ".join("yes" if r[k] else "no" for k in ("P1", "P2", "P3"))
    columns = [("x0", "$x_0$"), ("which", "$\\phi$"), ("sigma0", "$\\sigma(x_0)$"), ("alpha", "$\\alpha$"),
               ("beta", "$\\beta$"), ("tf", "$t_f$ computed"), ("tf_closed", "closed form"),
               ("tf_paper", "paper"), ("P", "P.1 / P.2 / P.3")]
    return Table(rows, columns, {"x0": tables.fmt_x0, "sigma0": lambda v: f"{v[0]:g}"}, key="shown_phi_design")


def lemma1_tables(rows, horizon):
    """The tables for Lemma 1 (``t_f``, reaching time, largest tracking error over the Euler band
    after it, ``k(0)``, max ``k``) and for Theorem 1 (largest one-step change of ``W0`` after
    ``t_f``, entry into ``D``, margin, final norm) of the robust runs of chapter 5."""
    lemma_cols = [("x0", "$x_0$"), ("tf", "$t_f$ [s]"), ("reach", "reaching time [s]"),
                  ("ratio", "max error / band after it"), ("k0", "$k(0)$"), ("kmax", "max $k$")]
    theorem_cols = [("x0", "$x_0$"), ("rise", "max one-step change of $W_0$ after $t_f$"),
                    ("entered", "robust enters $\\mathcal{D}$"), ("margin", "min. margin"),
                    ("final", f"$\\lVert x({horizon:g}) \\rVert$")]
    formats = {"x0": tables.fmt_x0, "entered": yes_no}
    return (Table(rows, lemma_cols, formats, key="shown_lemma1_runs"),
            Table(rows, theorem_cols, formats, key="shown_theorem1_runs"))


def beta_table(rows):
    """The scans over ``beta`` of chapter 5, one row per ``x0``: worst and best margin and their
    ``beta``, the distance of ``x0`` to ``dD``, the paper's ``beta`` and margin."""
    return Table(rows, [
        ("x0", "$x_0$"), ("worst", "smallest margin over the scan"), ("worst_beta", "at $\\beta$"),
        ("best", "largest margin"), ("best_beta", "at $\\beta$ (auto design)"),
        ("dist0", "distance of $x_0$ to $\\partial\\mathcal{D}$"),
        ("paper_beta", "paper's $\\beta$"), ("paper_margin", "margin with the paper's $\\phi$")],
        {"x0": tables.fmt_x0}, key="shown_beta_scan")
