"""From a CLF ``V`` and a CBF ``B`` to the Lyapunov-like energy ``W0 = V + lambda B + kappa``.

This is the construction of Section IV (after Romdlony and Jayawardhana's Proposition 3):

* ``B`` equals ``B_in`` on an open set ``X`` and the constant ``-eps_B`` outside it;
* ``c1 ||x||^2 <= V(x) <= c2 ||x||^2``;
* ``c3 = max over dX of ||x||^2`` and ``c4 = min over dD of ||x||^2``;
* ``lambda > (c2 c3 - c1 c4) / eps_B`` and ``kappa = -c1 c4``.

It also checks the CBF conditions and each item of Assumption 1 numerically.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from scipy import optimize

from . import digits, sampling
from .smoothness import classical, require as require_smooth
from .projection import project_to_zero_set
from .symbolic import Split, SplitFunction, lambdify
from .systems import Region, UncertainSystem
from .errors import SSMCError, as_real, check_symbols, real_states
from .digits import rounded



def _fibonacci_directions(n, count):
    """Quasi-uniform unit vectors in R^n (n = 2 or 3; random-free, so deterministic)."""
    if n == 1:
        return np.array([[-1.0], [1.0]])
    if n == 2:
        ang = 2 * np.pi * (np.arange(count) + 0.5) / count
        return np.column_stack([np.cos(ang), np.sin(ang)])
    if n == 3:
        i = np.arange(count) + 0.5
        phi = np.arccos(1 - 2 * i / count)
        th = np.pi * (1 + 5 ** 0.5) * i
        return np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    rng = np.random.default_rng(12345)
    v = rng.normal(size=(count, n))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


class UnsafeSet:
    """The open unsafe set ``D = {x in X : d(x) < 0}``.

    ``d`` is the level function the paper writes as ``h(x) - 4`` (Example 1) or ``z(x) - 4``
    (Example 3).  ``D`` is assumed star-shaped about its deepest point, which
    :meth:`boundary_points` checks ray by ray.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state symbols.
    level : sympy expression
        ``d``; ``D`` is where it is negative, inside ``region``.
    region : Region
        ``X``.
    name : str, optional
        The name in messages (default ``"D"``).
    """

    def __init__(self, states, level, region: Region, name="D"):
        self.states, sub = real_states(states)
        self.level = as_real(sp.sympify(level), sub)
        self.region = region
        self.name = name
        #: ``d`` and its gradient as numeric functions of the state's columns, without the
        #: ``+inf`` outside ``X`` of :meth:`level_value` (for the distance searches of :mod:`ssmc.metrics`).
        self.level_raw = lambdify([self.states], self.level, "numpy")
        self.level_grad = lambdify([self.states], [sp.diff(self.level, s) for s in self.states], "numpy")
        self._cache = {}

    def level_value(self, points):
        """``d`` at points (..., n); ``+inf`` outside ``X`` (where ``d`` has no meaning)."""
        pts = np.asarray(points, dtype=float)
        inside = self.region.contains(pts)
        with np.errstate(all="ignore"):
            val = np.asarray(self.level_raw(np.moveaxis(pts, -1, 0)), dtype=float)
        val = np.broadcast_to(val, inside.shape).copy()
        val[~inside] = np.inf
        return val

    def contains(self, points):
        return self.level_value(points) < 0

    @property
    def center(self):
        """The deepest point of ``D``: the minimiser of ``d`` in ``X``."""
        if "center" not in self._cache:
            b = self.region.bounds_float() if self.region.is_box else None
            x0 = b.mean(axis=1) if b is not None else np.zeros(len(self.states))
            res = optimize.minimize(lambda x: float(self.level_value(x)), digits.perturbed(x0), method="Nelder-Mead",
                                    options={"xatol": 1e-12, "fatol": 1e-14, "maxiter": 20000})
            if not res.fun < 0:
                raise SSMCError(f"{self.name}: the unsafe set is empty (min of d over X is {res.fun})")
            self._cache["center"] = res.x
        return self._cache["center"]

    def _exit_radii(self, c, U):
        """Distance from ``c`` along each row ``u`` of ``U`` to the boundary of the box ``X``."""
        b = self.region.bounds_float()
        with np.errstate(divide="ignore", invalid="ignore"):
            r_hi = np.where(U > 0, (b[None, :, 1] - c[None, :]) / U, np.inf)
            r_lo = np.where(U < 0, (b[None, :, 0] - c[None, :]) / U, np.inf)
        return np.min(np.minimum(r_hi, r_lo), axis=1)

    def boundary_points(self, count=2000):
        """Points of ``dD`` by ray casting from :attr:`center` (bisection on ``d``).

        Raises ``ValueError`` if some ray crosses ``dD`` more than once (``D`` not star-shaped
        about its center), since the samples would then miss part of the boundary.
        """
        key = ("boundary", count)
        if key in self._cache:
            return self._cache[key]
        n = len(self.states)
        c = self.center
        U = _fibonacci_directions(n, count)
        rmax = (self._exit_radii(c, U) if self.region.is_box else np.full(len(U), 10.0)) * (1 - 1e-12)
        k = 200
        frac = np.linspace(0, 1, k)
        R = rmax[:, None] * frac[None, :]                       # (count, k) radii
        P = c[None, None, :] + R[..., None] * U[:, None, :]      # (count, k, n) points
        vals = self.level_value(P)
        vals = np.where(np.isfinite(vals), vals, 1.0)
        neg = vals < 0
        changes = np.diff(neg.astype(int), axis=1) != 0
        nchange = changes.sum(axis=1)
        if np.any(nchange > 1):
            bad = int(np.flatnonzero(nchange > 1)[0])
            raise SSMCError(f"{self.name}: not star-shaped about {c.tolist()}; ray {U[bad].tolist()} crosses dD {int(nchange[bad])} times")
        first = np.argmax(changes, axis=1)
        lo = R[np.arange(count), first]
        hi = R[np.arange(count), first + 1]
        reaches = nchange == 0                                   # D extends to dX along this ray
        for _ in range(60):                                      # vectorised bisection on d(c + r u)
            mid = 0.5 * (lo + hi)
            vm = self.level_value(c[None, :] + mid[:, None] * U)
            inside = np.isfinite(vm) & (vm < 0)
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
        r = np.where(reaches, rmax, 0.5 * (lo + hi))
        pts = c[None, :] + r[:, None] * U
        out = np.array(pts)
        self._cache[key] = out
        return out

    def min_norm_sq(self, count=400):
        """``c4 = min over dD of ||x||^2``, by SLSQP from the best boundary samples.

        Returns ``(c4, x_star, certificate)``.  The certificate holds the constraint residual
        ``|d(x*)|``, the Lagrange multiplier ``nu`` of ``2 x* = nu grad d(x*)``, the stationarity
        residual, and the smallest ``||x||^2`` over all boundary samples, which must not fall
        below ``c4``.
        """
        samples = self.boundary_points(count)
        sq = np.sum(samples ** 2, axis=1)
        starts = samples[np.argsort(sq)[:5]]
        best = None
        for s in starts:
            res = optimize.minimize(lambda x: float(x @ x), digits.perturbed(s), jac=lambda x: 2 * x, method="SLSQP",
                                    constraints=[{"type": "eq", "fun": lambda x: float(self.level_raw(x)),
                                                  "jac": lambda x: np.asarray(self.level_grad(x), dtype=float)}],
                                    options={"ftol": 1e-15, "maxiter": 500})
            # SLSQP may stop on its iteration limit at the minimum (ftol is at rounding level);
            # the KKT certificate below, not the optimiser's flag, decides
            feasible = np.isfinite(res.fun) and abs(float(self.level_raw(res.x))) < 1e-9 and self.region.contains(res.x)
            if feasible and (best is None or res.fun < best.fun):
                best = res
        if best is None:
            raise RuntimeError(f"{self.name}: the c4 optimisation did not converge")
        x = best.x
        gd = np.asarray(self.level_grad(x), dtype=float)
        nu = float(2 * x @ gd / (gd @ gd))
        cert = {
            "constraint_residual": abs(float(self.level_raw(x))),
            "multiplier": nu,
            "stationarity_residual": float(np.linalg.norm(2 * x - nu * gd)),
            "inside_X": bool(self.region.contains(x)),
            "min_over_samples": float(sq.min()),
            "samples": int(len(samples)),
        }
        # the conditions of the certificate, each with what it means when it fails
        cert["failed"] = [why for ok, why in (
            (cert["constraint_residual"] < 1e-9, "the point is not on dD to 1e-9"),
            (cert["stationarity_residual"] < 1e-6, "2x is not a multiple of grad d there (stationarity "
                                                    "residual above 1e-6: a corner or kink of dD?)"),
            (cert["min_over_samples"] >= float(best.fun) - 1e-9, "a sample of dD lies closer to the origin"),
            (cert["inside_X"], "the point is not inside X")) if not ok]
        cert["holds"] = not cert["failed"]
        return float(best.fun), x, cert


class ControlBarrierFunction:
    """``B(x) = B_in(x)`` on ``X`` and ``-eps_B`` elsewhere, with unsafe set ``D = {x in X: d < 0}``.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state symbols (real).
    inner : sympy expression
        ``B_in``, the barrier inside ``X``: ``C^2`` there, and meeting ``-eps`` with zero first
        and second derivatives on ``dX``, so that ``W0`` is ``C^2``.
    region : Region
        ``X``, a box whose closure excludes the origin.
    eps : number
        ``eps_B > 0``, the barrier's constant value ``-eps`` outside ``X``.
    unsafe_level : sympy expression
        The level ``d`` of ``D = {x in X : d(x) < 0}`` (the paper's ``h - 4``); ``D`` must lie
        inside ``X``.

    Raises
    ------
    SSMCError
        When the construction cannot take it, naming the fault: ``X`` not a box or its closure
        containing the origin, ``D`` reaching ``dX``, ``B_in`` not ``C^2`` or not meeting ``-eps``
        smoothly, ``eps`` not a positive constant, or symbols other than the states.
    """

    def __init__(self, states, inner, region: Region, eps, unsafe_level):
        self.states, sub = real_states(states)
        self.inner = as_real(sp.sympify(inner), sub)
        unsafe_level = as_real(unsafe_level, sub)
        self.region = region
        self.eps = sp.sympify(eps)
        if self.eps.free_symbols or not self.eps.is_real or not float(self.eps) > 0:
            raise SSMCError(f"eps: the CBF must equal a negative constant -eps outside X, got eps = {eps}")
        if tuple(region.states) != self.states:
            raise SSMCError(f"region: {region.name} is defined on {list(region.states)}, the CBF on "
                            f"{list(self.states)}; use the same state symbols")
        check_symbols("CBF", self.inner, self.states)
        check_symbols("unsafe_level", unsafe_level, self.states)
        check_symbols(region.name, sp.Matrix(list(region.constraints)), self.states)
        digits.protect(self.inner, self.eps, unsafe_level)   # the geometry stays exact (ssmc.digits)
        self.unsafe = UnsafeSet(states, unsafe_level, region)
        self.split = Split(self.inner, -self.eps)
        self._check_construction()

    def _check_construction(self, budget=None):
        """The refusals of the construction (Section IV): ``X`` a box whose closure excludes the
        origin, ``D`` inside ``X``, ``B_in`` C^2 in ``X`` and meeting ``-eps`` with its first two
        derivatives on ``dX``.  Each failure is an :class:`SSMCError` naming the fault."""
        reg = self.region
        b = reg.require_box("the construction of W0 (c3 and the join of B at dX)")
        n = len(b)
        if np.all((b[:, 0] <= 0) & (b[:, 1] >= 0)):
            raise SSMCError(f"{reg.name}: its closure {reg!r} contains the origin; the construction needs the "
                            "origin outside [X] (B is constant outside X, so grad W0(0) = 0 only then). "
                            "Choose X around D and away from the origin")
        # sample every face of X, moved inside by a small and a tiny inset
        width = b[:, 1] - b[:, 0]
        side = sampling.grid_side(41, n - 1, sampling.resolve_budget(budget) // (4 * n)) if n > 1 else 1
        faces = []
        for i in range(n):
            for s_ in (0, 1):
                axes = [np.linspace(b[j, 0], b[j, 1], side + 2)[1:-1] for j in range(n) if j != i]
                mesh = np.meshgrid(*axes, indexing="ij") if axes else []
                P = np.zeros((mesh[0].size if axes else 1, n))
                others = [j for j in range(n) if j != i]
                for j, mm in zip(others, mesh):
                    P[:, j] = mm.ravel()
                P[:, i] = b[i, s_]
                inward = np.zeros(n)
                inward[i] = 1.0 if s_ == 0 else -1.0
                faces.append((P, inward * width[i]))
        fd = lambdify([self.states], self.unsafe.level, "numpy")

        def at(fun, inset):
            vals = []
            for P, direction in faces:
                Q = P + inset * direction
                with np.errstate(all="ignore"):
                    v = np.asarray(fun(Q.T), dtype=float)
                vals.append((np.broadcast_to(v, (len(Q),) + v.shape[1:]) if v.ndim <= 1 else v.T, Q))
            return vals
        def not_inside(value, q, how):
            raise SSMCError(f"D: not inside {reg.name}: its level d = {value:.4g} <= 0 at x = {rounded(q, 6)}, "
                            f"next to d{reg.name} ({how}); the part of D outside {reg.name} would count as safe. "
                            f"Shrink D or enlarge {reg.name} so that d > 0 as d{reg.name} is approached")
        for inset in (1e-3, 1e-6):
            for v, Q in at(fd, inset):
                bad = np.isfinite(v) & (v <= 0)
                if np.any(bad):
                    not_inside(float(v[bad][0]), Q[int(np.argmax(bad))], f"sampled: {len(Q)} points of the face")
        # a sample can pass beside a thin D that pokes out of X: minimise d over each face (just
        # inside it), from the 4 lowest samples of the face (multistart)
        from scipy import optimize

        for (v, Q), (P, direction) in zip(at(fd, 1e-6), faces):
            i = int(np.flatnonzero(direction)[0])
            free = [j for j in range(n) if j != i]
            if not free:
                continue
            vv = np.where(np.isfinite(v), v, np.inf)

            def d_on_face(y, Q0=Q[0], free=free):
                z = np.array(Q0, dtype=float)
                z[free] = y
                with np.errstate(all="ignore"):
                    val = float(fd(z))
                return val if np.isfinite(val) else 1e300
            for s0 in Q[np.argsort(vv)[:4]]:
                res = optimize.minimize(d_on_face, s0[free], method="L-BFGS-B",
                                        bounds=[(b[j, 0], b[j, 1]) for j in free], options={"maxiter": 200})
                if res.fun <= 0:
                    z = np.array(Q[0], dtype=float)
                    z[free] = res.x
                    not_inside(float(res.fun), z, f"optimised: the minimum of d over the face {self.states[i]} = "
                               f"{b[i, 0 if direction[i] > 0 else 1]:g}, from its 4 lowest samples")
        # B_in must be C^2 inside X ...
        require_smooth(self.inner, self.states, b, refused=f"CBF: B_in is not C^2 in {reg.name} (W0 must be two "
                       "times continuously differentiable, Assumption 1)",
                       undecided="CBF: could not decide whether B_in is C^2", fix="use a smooth expression",
                       stacklevel=3)
        # ... and meet B = -eps with zero first and second derivatives on dX (the join is C^2)
        grad = [classical(sp.diff(self.inner, x)) for x in self.states]
        hess = [classical(sp.diff(g, x)) for g in grad for x in self.states]
        eps = float(self.eps)
        funs = [("value B_in + eps", lambdify([self.states], self.inner + self.eps, "numpy")),
                ("gradient", lambdify([self.states], grad, "numpy")),
                ("Hessian", lambdify([self.states], hess, "numpy"))]
        self.join = {}
        for label, fun in funs:
            worst = []
            for inset in (1e-4, 1e-6):
                vals = [np.abs(np.atleast_2d(v.T if v.ndim > 1 else v[:, None])) for v, _ in at(fun, inset)]
                allv = np.concatenate([np.nan_to_num(np.max(v, axis=1), nan=0.0) for v in vals])
                pts = np.concatenate([Q for _, Q in at(fun, inset)])
                worst.append((float(allv.max()), pts[int(np.argmax(allv))]))
            (big, _), (small, q) = worst
            self.join[label] = small
            scale = 1e-9 * max(1.0, eps)
            if small > scale and small > 0.2 * big:
                raise SSMCError(f"CBF: B_in does not join B = -eps = {-eps:.6g} smoothly on d{reg.name}: its "
                                f"{label} is {small:.4g} (not vanishing) at x = {rounded(q, 6)}, just "
                                f"inside d{reg.name}; W0 must be C^2 across d{reg.name}. Use a barrier that tends "
                                f"to -eps with its first two derivatives, e.g. exp(-h) - exp(-c) with h -> oo on "
                                f"d{reg.name}")

    @property
    def expr(self):
        return self.split.piecewise(self.region)

    def check_conditions(self, system: UncertainSystem, grid=None, tol=1e-9, budget=None):
        """The three CBF conditions of Romdlony and Jayawardhana, on a grid over ``X``.

        (i) ``B > 0`` on ``D``; (ii) ``grad B . g = 0  =>  grad B . f <= 0`` off ``D``;
        (iii) ``{B <= 0}`` is not empty.  (ii) is tested at grid points where
        ``||grad B . g||`` is below ``1e-6 * max ||grad B . g||`` and at the exact zeros the
        caller passes in ``grid``.  Without ``grid`` the points are a grid over ``X`` (201 per
        axis for n = 2, 41 for n = 3) or, beyond the point budget (:mod:`ssmc.sampling`),
        quasi-random points; each result says how many points it used.
        """
        if grid is None:
            k = 41 if len(self.states) == 3 else 201
            pts, info = sampling.points(self.region.require_box("the CBF conditions' sample of X"), k - 2, budget,
                                        interior=True)
        else:
            pts, info = np.asarray(grid), {"kind": "given", "points": len(grid)}
        Bf = SplitFunction(self.split, self.states, self.region)
        gradB = Split(sp.Matrix([self.inner]).jacobian(self.states), sp.zeros(1, len(self.states)))
        LgB = SplitFunction(gradB.map(lambda M: M * system.g), self.states, self.region)
        LfB = SplitFunction(gradB.map(lambda M: M * system.f), self.states, self.region)
        # (i) on points of D away from dD by more than rounding (B = 0 exactly on dD)
        inD = self.unsafe.level_value(pts) < -1e-9
        Bv = Bf(pts)
        i_holds = bool(np.all(Bv[inD] > 0)) if np.any(inD) else True
        gB = SplitFunction(gradB, self.states, self.region)
        inX = self.region.contains(pts)

        def scale(p):
            # grad B is flat near dX (exp(-h)); normalising by ||grad B|| keeps the test meaningful there
            return np.maximum(np.linalg.norm(gB(p).reshape(len(p), -1), axis=1), 1e-300)

        def lg_hat(p):
            return LgB(p).reshape(len(p), -1) / scale(p)[:, None]
        cand = pts[inX & ~inD]
        vals = np.linalg.norm(lg_hat(cand), axis=1)
        seeds = cand[np.argsort(vals)[: max(100, len(cand) // 50)]]
        zeros = project_to_zero_set(lg_hat, None, seeds, tol=1e-9)
        # where ||grad B|| underflows (exp(-h) below ~1e-280) B is numerically constant: skip
        zeros = zeros[self.region.contains(zeros) & ~self.unsafe.contains(zeros) & (scale(zeros) > 1e-280)]
        lf = LfB(zeros).reshape(len(zeros)) / scale(zeros) if len(zeros) else np.array([])
        worst = float(lf.max()) if len(lf) else None
        ii_holds = worst is None or worst <= tol
        B0 = float(Bf(np.zeros(len(self.states))))
        return {
            "i_B_positive_on_D": {"holds": i_holds, "min_B_on_D": float(Bv[inD].min()) if np.any(inD) else None,
                                  "points": int(np.sum(inD)), "sample": info},
            "ii_LgB_zero_implies_LfB_nonpositive": {"holds": bool(ii_holds), "zero_points": int(len(zeros)),
                                                    "max_LfB_over_norm_gradB": worst, "sample": info},
            "iii_sublevel_nonempty": {"holds": B0 <= 0, "B_at_origin": B0},
        }


def quadratic_form_bounds(V, states):
    """Tight ``c1, c2`` with ``c1 ||x||^2 <= V <= c2 ||x||^2`` for a quadratic form ``V = x^T P x``."""
    states = list(states)
    P = sp.hessian(V, states) / 2
    if any(sp.simplify(e) for e in sp.Matrix([V]).jacobian(states).subs({s: 0 for s in states})) \
            or sp.simplify(V.subs({s: 0 for s in states})) != 0 \
            or sp.simplify(sp.expand(V - (sp.Matrix(states).T * P * sp.Matrix(states))[0])) != 0:
        raise SSMCError("V: c1 and c2 are computed for quadratic forms x^T P x only; pass c1, c2 explicitly")
    eig = np.linalg.eigvalsh(np.array(P.evalf(), dtype=float))
    return float(eig.min()), float(eig.max()), P


@dataclass
class EnergyConstants:
    """The constants of the Section IV construction, with where each extreme is attained."""

    c1: float
    c2: float
    c3: float
    c4: float
    c3_argmax: np.ndarray
    c4_argmin: np.ndarray
    c4_certificate: dict
    eps: float
    lam_bound: float
    kappa: float
    P: object = None
    notes: dict = field(default_factory=dict)


class EnergyFunction:
    """``W0 = V + lambda B + kappa`` (Section IV; Assumption 1's function).

    Parameters
    ----------
    system : UncertainSystem
        The plant.
    V : sympy expression
        A control Lyapunov function in the system's states; ``C^2`` (decided from its
        derivatives, :mod:`ssmc.smoothness`).
    cbf : ControlBarrierFunction
        The barrier, on the same states.
    lam, kappa : float, optional
        The construction's ``lambda`` and ``kappa``.  By default ``kappa = -c1 c4`` and ``lam``
        is ``lam_margin`` times the lower bound; passing them reproduces a paper's printed
        values.
    c1, c2 : float, optional
        The quadratic bounds of ``V`` (``c1 ||x||^2 <= V <= c2 ||x||^2``), computed when not
        given.
    lam_margin : float, optional
        ``lam`` over its lower bound when ``lam`` is not given (default 1.25).

    Raises
    ------
    SSMCError
        For a ``V`` that is not ``C^2`` (naming where its derivative jumps), symbols other than
        the states, or a barrier on other states than the system's.

    See Also
    --------
    constants : ``c1`` to ``c4``, the bound on ``lambda`` and ``kappa``.
    assumption1 : the four items of Assumption 1, each with its evidence.
    """

    def __init__(self, system: UncertainSystem, V, cbf: ControlBarrierFunction, lam=None, kappa=None,
                 *, c1=None, c2=None, lam_margin=1.25):
        self.system = system
        self.states = system.states
        # V written with states not declared real: the system's real symbols of the same names
        self.V = as_real(sp.sympify(V), {sp.Symbol(s.name): s for s in self.states})
        self.cbf = cbf
        if tuple(cbf.states) != tuple(system.states):
            raise SSMCError(f"cbf: defined on {list(cbf.states)}, the system on {list(system.states)}; "
                            "build both with the same state symbols")
        check_symbols("V", self.V, self.states)
        box = np.array([[-1.0, 1.0]] * len(self.states)) * 1.6 * max(1.0, float(np.abs(cbf.region.bounds_float()).max()))
        require_smooth(self.V, self.states, box, refused="V: not C^2 (W0 must be two times continuously "
                       "differentiable, Assumption 1)", undecided="V: could not decide whether V is C^2",
                       fix="use a smooth CLF")
        self._c12 = (c1, c2)
        self._constants = None
        if lam is None or kappa is None:
            k = self.constants()
            lam = k.lam_bound * lam_margin if lam is None else lam
            kappa = k.kappa if kappa is None else kappa
        self.lam = sp.sympify(lam)
        self.kappa = sp.sympify(kappa)
        if not float(self.lam) > 0:
            raise SSMCError(f"lam: must be positive, got {lam}")
        self.split = Split(self.V + self.lam * cbf.inner + self.kappa, self.V - self.lam * cbf.eps + self.kappa)
        self.grad = self.split.map(lambda e: sp.Matrix([e]).jacobian(self.states))

    @property
    def region(self):
        return self.cbf.region

    @property
    def expr(self):
        return self.split.piecewise(self.region)

    def numeric(self, which="W0"):
        """A numpy function of points (..., n): ``"W0"`` or ``"grad"`` (built once, then cached)."""
        split = {"W0": self.split, "grad": self.grad}[which]
        cache = self.__dict__.setdefault("_numeric", {})
        if which not in cache:
            cache[which] = SplitFunction(split, self.states, self.region)
        return cache[which]

    def constants(self):
        """c1..c4, the lambda bound and kappa (see module docstring)."""
        if self._constants is None:
            c1, c2 = self._c12
            P = None
            if c1 is None or c2 is None:
                c1, c2, P = quadratic_form_bounds(self.V, self.states)
            reg = self.cbf.region
            reg.require_box("c3 = max ||x||^2 over dX (the lambda bound of Section IV)")
            verts = reg.vertices()
            sq = np.sum(verts ** 2, axis=1)
            c3, c3_arg = float(sq.max()), verts[int(np.argmax(sq))]
            c4, x4, cert = self.cbf.unsafe.min_norm_sq()
            eps = float(self.cbf.eps)
            self._constants = EnergyConstants(c1=c1, c2=c2, c3=c3, c4=c4, c3_argmax=c3_arg, c4_argmin=x4,
                                              c4_certificate=cert, eps=eps,
                                              lam_bound=(c2 * c3 - c1 * c4) / eps, kappa=-c1 * c4, P=P)
        return self._constants

    def max_on_boundary_of_X(self, k=201, budget=None):
        """``max W0`` over ``dX`` (outer branch, since ``X`` is open), from dense face grids and
        vertices (each face's grid within its share of the point budget)."""
        b = self.region.require_box("max W0 on dX (item 3 of Assumption 1)")
        n = len(b)
        W = self.numeric("W0")
        best, arg = -np.inf, None
        side_k = sampling.grid_side(k if n == 2 else 61, n - 1, sampling.resolve_budget(budget) // (2 * n))
        for i in range(n):
            for side in (0, 1):
                axes = [np.linspace(lo, hi, side_k) for lo, hi in b]
                axes[i] = np.array([b[i, side]])
                mesh = np.meshgrid(*axes, indexing="ij")
                pts = np.stack([m.ravel() for m in mesh], axis=1)
                vals = W(pts)
                j = int(np.argmax(vals))
                if vals[j] > best:
                    best, arg = float(vals[j]), pts[j]
        return best, arg

    def item4_along(self, trajectory, gamma=2.0, exclude_radius=1e-3):
        """Assumption 1, item 4, along a trajectory (rows of states), the paper's reading.

        With the Sontag-like ``u_nom``, ``dW0/dt = -sqrt(a^2 + gamma |b|^4)`` wherever
        ``b != 0``; where ``b`` changes sign between consecutive samples (a motion sliding on
        ``{b = 0}``) the law gives ``dW0/dt = a``, taken at the interpolated zero of ``b``.
        Points in ``D0`` or within ``exclude_radius`` of the origin are left out.  Returns
        ``max_W0dot_along_trajectory`` (``None`` if no point is left), the crossings of
        ``b = 0`` and ``holds``.  The rows are taken :data:`ssmc.metrics.CHUNK` at a time
        (consecutive chunks share one row, so every pair of samples is seen once).
        """
        from .metrics import CHUNK

        traj = np.asarray(trajectory, dtype=float)
        a_f = SplitFunction(self.grad.map(lambda G: G * self.system.f), self.states, self.region)
        b_f = SplitFunction(self.grad.map(lambda G: G * self.system.g), self.states, self.region)
        W = self.numeric("W0")
        out = {}
        traj_max, crossings, a_cross_max = None, 0, -np.inf
        for lo in range(0, max(1, len(traj) - 1), CHUNK):
            tm, nc, ac = self._item4_chunk(traj[lo:lo + CHUNK + 1], a_f, b_f, W, gamma, exclude_radius)
            if tm is not None:
                traj_max = tm if traj_max is None else max(traj_max, tm)
            crossings += nc
            a_cross_max = max(a_cross_max, ac)
        if crossings:
            out["crossings_of_b_zero"] = crossings
            out["max_a_at_b_crossings"] = float(a_cross_max)
            traj_max = max(traj_max if traj_max is not None else -np.inf, float(a_cross_max))
        out["max_W0dot_along_trajectory"] = traj_max
        out["holds"] = bool(traj_max < 0) if traj_max is not None else True
        return out

    def _item4_chunk(self, traj, a_f, b_f, W, gamma, exclude_radius):
        """(max dW0/dt off D0 and the origin, crossings of b = 0, max a at them) on rows ``traj``."""
        tb = b_f(traj).reshape(len(traj), -1)
        ta = a_f(traj).reshape(len(traj))
        bb = np.sum(tb ** 2, axis=1)
        wdot = np.where(bb > 0, -np.sqrt(ta ** 2 + gamma * bb ** 2), ta)
        tw = W(traj)
        off = ~(self.region.contains(traj) & (tw > 0)) & (np.linalg.norm(traj, axis=1) > exclude_radius)
        traj_max = float(wdot[off].max()) if np.any(off) else None
        # A sampled trajectory rarely hits b = 0 exactly, but a discretised (or Filippov) motion
        # that slides along {b = 0} crosses it every step: there the law gives dW0/dt = a.
        # So a is also evaluated where b changes sign between consecutive samples (m = 1).
        if tb.shape[1] == 1 and len(traj) > 1:
            cross = (np.sign(tb[:-1, 0]) * np.sign(tb[1:, 0]) < 0) & off[:-1] & off[1:]
            if np.any(cross):
                b0, b1 = tb[:-1, 0][cross], tb[1:, 0][cross]
                a0, a1 = ta[:-1][cross], ta[1:][cross]
                a_cross = a0 + (a1 - a0) * b0 / (b0 - b1)   # a at the interpolated zero of b
                return traj_max, int(cross.sum()), float(a_cross.max())
        return traj_max, 0, -np.inf

    def critical_points(self, budget=None, seeds=200, rel_tol=1e-9):
        """The critical points of ``W0`` (``grad W0 = 0``) in ``X`` outside ``[D]``, other than the
        origin, each classified by its Hessian.

        Quasi-random points of ``X`` outside ``[D]`` (at most the point budget, see
        :mod:`ssmc.sampling`; 65536 by default) seed local solves of ``grad W0 = 0``
        (``scipy.optimize.root`` with the Hessian as Jacobian) from the ``seeds`` points where
        ``||grad W0||`` is smallest.  A converged point (``||grad W0||`` below ``rel_tol`` times the
        median over the sample) is a ``"minimum"``, ``"maximum"``, ``"saddle"`` or, with a zero
        Hessian eigenvalue, ``"degenerate"``.  A spurious local minimum is exactly where the
        robust and SMC laws can stall (``sigma = grad W0 . g`` vanishes there and ``W0`` cannot
        decrease), so ``holds`` is False when one exists; saddles are listed but do not fail the
        check (a bump of ``W0`` over ``D`` forces one).
        """
        from scipy import optimize
        from scipy.stats import qmc

        b = self.region.require_box("the search for critical points of W0 in X")
        n = len(self.states)
        count = min(sampling.resolve_budget(budget), 65536)
        P = qmc.scale(qmc.Sobol(n, scramble=True, seed=11).random(count), b[:, 0], b[:, 1])
        P = P[self.region.contains(P) & (self.cbf.unsafe.level_value(P) > 0)]
        gin = lambdify([self.states], list(self.grad.inner), "numpy")
        hin = lambdify([self.states], [classical(e) for e in sp.hessian(self.split.inner, self.states)], "numpy")

        def grad(x):
            return np.asarray(gin(x), dtype=float).reshape(n)

        def hess(x):
            return np.asarray(hin(x), dtype=float).reshape(n, n)
        G = self.numeric("grad")(P).reshape(len(P), n)
        norms = np.linalg.norm(G, axis=1)
        scale = float(np.median(norms[np.isfinite(norms)])) if len(P) else 1.0
        tol = rel_tol * max(1.0, scale)
        found = []
        with np.errstate(all="ignore"):
            for i in np.argsort(np.where(np.isfinite(norms), norms, np.inf))[:seeds]:
                res = optimize.root(grad, digits.perturbed(P[i]), jac=hess, method="hybr", options={"xtol": 1e-13})
                x = res.x
                if not (np.all(np.isfinite(x)) and self.region.contains(x) and self.cbf.unsafe.level_value(x) > 0):
                    continue
                if np.linalg.norm(grad(x)) <= tol and np.linalg.norm(x) > 1e-6 * max(1.0, float(np.abs(b).max())):
                    found.append(x)
        pts = np.unique(np.round(np.array(found), 7), axis=0) if found else np.zeros((0, n))
        out = []
        for x in pts:
            ev = np.linalg.eigvalsh(0.5 * (hess(x) + hess(x).T))
            lim = 1e-9 * max(1.0, float(np.abs(ev).max()))
            kind = ("degenerate" if np.any(np.abs(ev) <= lim) else "minimum" if np.all(ev > 0)
                    else "maximum" if np.all(ev < 0) else "saddle")
            out.append({"x": x.tolist(), "kind": kind, "W0": float(self.numeric("W0")(x)),
                        "hessian_eigenvalues": ev.tolist()})
        minima = [c for c in out if c["kind"] in ("minimum", "degenerate")]
        return {"points": out, "minima": len(minima), "saddles": sum(c["kind"] == "saddle" for c in out),
                "holds": not minima, "samples": int(len(P)), "seeds": int(min(seeds, len(P)))}

    def min_W0_on_dD_closed_form(self, boundary=None):
        """The closed form of ``min W0`` over ``dD`` from the certified constants, or ``None``.

        Where the barrier is not negative on ``dD`` (``B >= 0``; the paper's barriers vanish
        there), ``W0 = V + lambda B + kappa >= c1 ||x||^2 + kappa >= c1 c4 + kappa``.  Returns
        ``{"value": c1 c4 + kappa, "exact": ...}``: ``exact`` when ``V = c1 ||x||^2`` (``c1 = c2``
        for a quadratic form) and ``B = 0`` at the certified minimiser of ``c4``, so the bound is
        attained there; otherwise ``value`` is a lower bound only.  ``None`` when the KKT
        certificate of ``c4`` fails, or ``B`` is negative at the minimiser or at a point of
        ``boundary`` (samples of ``dD``), where the bound does not hold.
        """
        k = self.constants()
        if not k.c4_certificate.get("holds"):
            return None
        B = SplitFunction(self.cbf.split, self.states, self.region)
        tol = 1e-9 * max(1.0, float(self.cbf.eps))
        B_star = float(B(k.c4_argmin))
        if not abs(B_star) <= tol:
            return None
        if boundary is not None and len(boundary) and not float(np.min(B(np.asarray(boundary, dtype=float)))) >= -tol:
            return None
        n = len(self.states)
        exact = k.P is not None and bool(np.allclose(np.array(k.P.evalf(), dtype=float), k.c1 * np.eye(n),
                                                     rtol=0, atol=1e-14))
        return {"value": float(k.c1 * k.c4 + float(self.kappa)), "exact": exact, "B_at_c4_argmin": B_star,
                "argmin": k.c4_argmin.tolist()}

    def item1_min_on_dD(self, boundary, W_boundary, min_inside):
        """Item 1 of Assumption 1 from the boundary samples ``boundary`` (their ``W0`` values
        ``W_boundary``) and the closed form :meth:`min_W0_on_dD_closed_form`.

        ``min_W0_on_dD`` is the closed form when it is exact (``min_W0_on_dD_source`` says
        ``"closed form"``), else the sampled minimum (``"samples"``); both are reported
        (``min_W0_on_dD_closed_form``, ``min_W0_on_dD_sampled``) with their gap.  A sample below
        the closed form (beyond rounding) means the construction is wrong: refused.  With only a
        lower bound, a positive bound certifies item 1 by itself.  Where ``B < 0`` at a sample
        of ``dD`` the bound does not hold and only the samples count.
        """
        sampled = float(np.min(W_boundary))
        cf = self.min_W0_on_dD_closed_form(boundary)
        out = {"statement": "D is inside D0 = {x in X: W0 > 0} (W0 > 0 on D)",
               "min_W0_on_dD_sampled": sampled, "boundary_samples": int(len(boundary)),
               "min_W0_on_dD_closed_form": None if cf is None else cf["value"],
               "closed_form_exact": bool(cf is not None and cf["exact"])}
        used, source = sampled, "samples"
        if cf is not None:
            tol = 1e-9 * max(1.0, abs(cf["value"]))
            if sampled < cf["value"] - tol:
                raise SSMCError(f"Assumption 1.1: a sample of dD has W0 = {sampled:.12g}, below the closed-form "
                                f"bound c1 c4 + kappa = {cf['value']:.12g}; c4 or the samples of dD are wrong")
            out["sample_minus_closed_form"] = sampled - cf["value"]
            if cf["exact"]:
                used, source = cf["value"], "closed form"
        out["min_W0_on_dD"] = used
        out["min_W0_on_dD_source"] = source
        out["min_W0_inside_D"] = min_inside
        certified = cf is not None and cf["value"] > 0
        out["holds"] = bool((used >= -1e-9 or certified) and min_inside > 0)
        out["zero_margin"] = bool(cf is not None and cf["exact"] and cf["value"] == 0.0)
        return out

    def assumption1(self, trajectory=None, grid=None, exclude_radius=1e-3, gamma=2.0, budget=None):
        """Check each item of Assumption 1 with ``D0 = {x in X : W0 > 0}``.

        1. ``W0 > 0`` on ``D0`` holds by definition; what must be checked is ``D subset D0``,
           i.e. ``W0 > 0`` on ``D``, whose infimum is attained on ``dD``.
        2. ``U = {W0 <= 0}`` is not empty: ``W0(0) <= 0``.
        3. ``[R^n \\ (D0 u U)] n [D0] = {}``.  Since ``D0`` is defined inside the open ``X``,
           this holds exactly when ``W0 < 0`` on ``dX``.
        4. ``grad W0 . (f + g u_nom) < 0`` off ``D0 u {0}``.  With the Sontag-like ``u_nom``
           this is ``-sqrt(a^2 + gamma |b|^4) < 0`` wherever ``b != 0``; so it reduces to
           ``a < 0`` where ``b = 0``.  Checked at the zeros of ``b`` on a grid and, if given,
           along ``trajectory`` (rows of states).
        """
        W = self.numeric("W0")
        n = len(self.states)
        items = {}
        bd = self.cbf.unsafe.boundary_points(2000 if n == 2 else 3000)
        wb = W(bd)
        inner = self.cbf.unsafe.center + 0.5 * (bd - self.cbf.unsafe.center)
        wi = W(inner)
        items["1"] = self.item1_min_on_dD(bd, wb, float(wi.min()))
        items["1"]["inside_points"] = int(len(inner))
        w0 = float(W(np.zeros(n)))
        items["2"] = {"statement": "U = {W0 <= 0} is not empty", "W0_at_origin": w0, "holds": w0 <= 0}
        mb, arg = self.max_on_boundary_of_X()
        b_ = self.region.require_box("max W0 on dX (item 3 of Assumption 1)")
        side_k = sampling.grid_side(201 if n == 2 else 61, n - 1, sampling.resolve_budget(None) // (2 * n))
        items["3"] = {"statement": "W0 < 0 on dX, so [R^n minus (D0 u U)] and [D0] are disjoint",
                      "max_W0_on_dX": mb, "argmax": arg.tolist(), "holds": mb < 0,
                      "points": 2 * len(b_) * side_k ** (n - 1)}
        a_f = SplitFunction(self.grad.map(lambda G: G * self.system.f), self.states, self.region)
        b_f = SplitFunction(self.grad.map(lambda G: G * self.system.g), self.states, self.region)
        pts = grid
        if pts is None:
            lim = np.abs(self.region.require_box("the sample of item 4 of Assumption 1")).max() * 1.5
            pts, info = sampling.points(np.array([[-lim, lim]] * n), 401 if n == 2 else 61, budget)
        else:
            info = {"kind": "given", "points": len(pts)}
        bv = b_f(pts).reshape(len(pts), -1)
        seeds = pts[np.argsort(np.linalg.norm(bv, axis=1))[: max(200, len(pts) // 50)]]
        jb = SplitFunction(self.grad.map(lambda G: (G * self.system.g).T.jacobian(self.states)),
                           self.states, self.region)
        zeros = project_to_zero_set(lambda p: b_f(p), lambda p: jb(p), seeds)
        Wz = W(zeros)
        inD0 = self.region.contains(zeros) & (Wz > 0)
        keep = ~inD0 & (np.linalg.norm(zeros, axis=1) > exclude_radius)
        av = a_f(zeros).reshape(len(zeros))
        worst = float(av[keep].max()) if np.any(keep) else None
        item4 = {"statement": "grad W0 . (f + g u_nom) < 0 off D0 u {0}; reduces to a < 0 where b = 0",
                 "max_a_on_b_zero": worst, "zero_points": int(keep.sum()), "sample": info}
        traj_max = None
        if trajectory is not None:
            along = self.item4_along(trajectory, gamma=gamma, exclude_radius=exclude_radius)
            traj_max = along["max_W0dot_along_trajectory"]
            item4.update({k: v for k, v in along.items() if k != "holds"})
        item4["holds_everywhere"] = bool(worst is None or worst < 0)
        if worst is not None and worst >= 0:
            item4["counterexample"] = zeros[keep][int(np.argmax(av[keep]))].tolist()
        # the paper states item 4 along the trajectory x(t, x0) only (after Braun and Kellett)
        item4["holds"] = bool(traj_max < 0) if traj_max is not None else item4["holds_everywhere"]
        items["4"] = item4
        return items
