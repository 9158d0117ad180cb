"""The unsafe set ``D`` and the control barrier function ``B`` of the construction (Section IV).

* :class:`UnsafeSet`: ``D = {x in X : d(x) < 0}``, its deepest point, its boundary by ray casting
  and ``c4 = min over dD of ||x||^2`` with a KKT certificate;
* :class:`ControlBarrierFunction`: ``B = B_in`` on the open box ``X`` and ``-eps_B`` outside it,
  the refusals of the construction (``X`` away from the origin, ``D`` inside ``X``, the join of
  ``B_in`` and ``-eps`` C^2 on ``dX``) and the three CBF conditions of Romdlony and Jayawardhana.

The energy ``W0`` built on them is :mod:`ssmc.energy` (which also exports both names).
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from . import digits, sampling
from .digits import rounded
from .errors import SSMCError, as_real, check_symbols, real_states
from .projection import project_to_zero_set
from .smoothness import classical, require as require_smooth
from .symbolic import Split, SplitFunction, lambdify
from .systems import Region, UncertainSystem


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

    #: Samples of ``d`` along each ray of :meth:`boundary_points` (the scan that brackets its
    #: crossing of ``dD`` and checks that there is only one).
    RAY_SAMPLES = 200

    #: Bytes of ray points :meth:`boundary_points` holds at a time (its working memory is a
    #: small multiple of this, whatever the number of rays and the dimension).
    RAY_BYTES = 2 ** 23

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

    def canonical_inputs(self):
        """The inputs this set was built from, for :func:`ssmc.memo.canonical` (results computed
        from it are kept on disk under their exact text).

        Returns
        -------
        tuple
        """
        return tuple(self.states), self.level, self.region, self.name

    def level_value(self, points):
        """``d`` at points (..., n); ``+inf`` outside ``X`` (where ``d`` has no meaning).

        Parameters
        ----------
        points : array_like
            Shape (..., n).

        Returns
        -------
        numpy.ndarray
            Shape (...): ``d`` at the points inside ``X``, ``+inf`` at the others.
        """
        pts = np.asarray(points, dtype=float)
        inside = self.region.contains(pts)
        with np.errstate(all="ignore"):
            val = np.asarray(self.level_raw(np.moveaxis(pts, -1, 0)), dtype=float)
        val = np.broadcast_to(val, inside.shape).copy()
        val[~inside] = np.inf
        return val

    def contains(self, points):
        """Which points lie in ``D``: ``d < 0`` (never outside ``X``, where :meth:`level_value` is ``+inf``).

        Parameters
        ----------
        points : array_like
            Shape (..., n).

        Returns
        -------
        numpy.ndarray of bool
            Shape (...).
        """
        return self.level_value(points) < 0

    @property
    def center(self):
        """The deepest point of ``D``: the minimiser of ``d`` in ``X``."""
        if "center" not in self._cache:
            b = self.region.bounds_float() if self.region.is_box else None
            x0 = b.mean(axis=1) if b is not None else np.zeros(len(self.states))
            from scipy import optimize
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

        Parameters
        ----------
        count : int, optional
            The number of rays (quasi-uniform directions), one point each (default 2000).

        Returns
        -------
        numpy.ndarray
            Shape (count, n), cached per ``count``.  A ray that does not leave ``D`` before ``dX`` gives
            its exit point from ``X`` (the box's, or radius 10 when ``X`` is not a box).

        Raises
        ------
        SSMCError
            A ``ValueError``: when some ray crosses ``dD`` more than once (``D`` not star-shaped about
            its center), since the samples would then miss part of the boundary.
        """
        key = ("boundary", count)
        if key in self._cache:
            return self._cache[key]
        if count >= 1000:
            # the rays of a large sample are cast once per set, count and code, then read from
            # disk (ssmc.memo; floats are kept exactly)
            from . import memo

            pts = memo.cached("barrier.boundary_points", lambda: self._cast_rays(count).tolist(),
                              memo.canonical(self), f"count {int(count)}", f"ray samples {self.RAY_SAMPLES}")
            out = np.array(pts, dtype=float).reshape(int(count), len(self.states))
        else:
            out = self._cast_rays(count)
        self._cache[key] = out
        return out

    def _cast_rays(self, count):
        """:meth:`boundary_points` computed: ``count`` rays from the center, scanned, then bisected."""
        n = len(self.states)
        c = self.center
        U = _fibonacci_directions(n, count)
        rmax = (self._exit_radii(c, U) if self.region.is_box else np.full(len(U), 10.0)) * (1 - 1e-12)
        k = self.RAY_SAMPLES
        frac = np.linspace(0, 1, k)
        lo, hi = np.empty(count), np.empty(count)
        reaches = np.empty(count, dtype=bool)                    # D extends to dX along this ray
        # the scan of d along the rays, a bounded number of rays at a time (each ray on its own:
        # the same numbers whatever the chunk)
        step = max(1, self.RAY_BYTES // (8 * k * max(n, 1)))
        for a in range(0, count, step):
            b = min(count, a + step)
            R = rmax[a:b, None] * frac[None, :]                  # (rays, k) radii
            P = c[None, None, :] + R[..., None] * U[a:b, None, :]    # (rays, k, n) points
            vals = self.level_value(P)
            del P
            vals = np.where(np.isfinite(vals), vals, 1.0)
            changes = np.diff((vals < 0).astype(int), axis=1) != 0
            del vals
            nchange = changes.sum(axis=1)
            if np.any(nchange > 1):
                bad = a + int(np.flatnonzero(nchange > 1)[0])
                raise SSMCError(f"{self.name}: not star-shaped about {c.tolist()}; ray {U[bad].tolist()} crosses dD "
                                f"{int(nchange[bad - a])} times")
            first = np.argmax(changes, axis=1)
            lo[a:b] = R[np.arange(b - a), first]
            hi[a:b] = R[np.arange(b - a), first + 1]
            reaches[a:b] = nchange == 0
        for _ in range(60):                                      # vectorised bisection on d(c + r u)
            mid = 0.5 * (lo + hi)
            vm = self.level_value(c[None, :] + mid[:, None] * U)
            inside = np.isfinite(vm) & (vm < 0)
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
        r = np.where(reaches, rmax, 0.5 * (lo + hi))
        pts = c[None, :] + r[:, None] * U
        return np.array(pts)

    def min_norm_sq(self, count=400):
        """``c4 = min over dD of ||x||^2``, by SLSQP from the best boundary samples.

        Parameters
        ----------
        count : int, optional
            The number of boundary samples (:meth:`boundary_points`) to start from (default 400); the
            optimiser starts from the five closest to the origin.

        Returns
        -------
        c4 : float
            The minimum of ``||x||^2`` found on ``dD``.
        x_star : numpy.ndarray
            Where it is reached.
        certificate : dict
            The constraint residual ``|d(x*)|``, the Lagrange multiplier ``nu`` of
            ``2 x* = nu grad d(x*)``, the stationarity residual, whether ``x*`` is inside ``X``, and the
            smallest ``||x||^2`` over all boundary samples, which must not fall below ``c4``;
            ``failed`` lists the conditions that fail, ``holds`` is True when none does.

        Raises
        ------
        RuntimeError
            When no start gives a point on ``dD`` inside ``X``.
        SSMCError
            When ``D`` is not star-shaped about its center (:meth:`boundary_points`).
        """
        samples = self.boundary_points(count)
        sq = np.sum(samples ** 2, axis=1)
        starts = samples[np.argsort(sq)[:5]]
        best = None
        from scipy import optimize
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

    Attributes
    ----------
    join : dict
        The worst ``|B_in + eps|``, entry of ``|grad B_in|`` and entry of ``|Hessian of B_in|`` at the
        join's sample of ``dX`` moved inside by ``1e-6`` of the box's width (all 0 for a barrier
        that joins ``-eps`` smoothly, e.g. ``exp(-h) - exp(-c)``).
    join_sample : dict
        How many points of ``dX`` the join was checked at: ``kind`` (``"grid"``, a 41-per-axis grid
        of each face, or ``"sobol"``, quasi-random points of each face beyond the point budget),
        ``points`` (over all faces, each at both insets ``1e-4`` and ``1e-6``) and ``per_face``.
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
        # the construction's refusals depend on the barrier's inputs alone: decided once per
        # barrier and code, then read from disk (ssmc.memo), refusals included
        from . import memo

        outcome = memo.cached("barrier.construction", self._construction_outcome, memo.canonical(self),
                              f"point budget {sampling.POINT_BUDGET}")      # its samples follow the budget
        if outcome["refused"] is not None:
            raise SSMCError(outcome["refused"])
        self.join = outcome["join"]
        self.join_sample = outcome["join_sample"]

    def _construction_outcome(self):
        """:meth:`_check_construction` as plain data: its refusal's message, or the worst join values
        and the join's sample."""
        try:
            self._check_construction()
        except SSMCError as exc:
            return {"refused": str(exc), "join": None, "join_sample": None}
        return {"refused": None, "join": dict(self.join), "join_sample": dict(self.join_sample)}

    def _check_construction(self, budget=None):
        """The refusals of the construction (Section IV): ``X`` a box whose closure excludes the
        origin, ``D`` inside ``X``, ``B_in`` C^2 in ``X`` and meeting ``-eps`` with its first two
        derivatives on ``dX``.  Each failure is an :class:`SSMCError` naming the fault."""
        reg = self.region
        b = reg.require_box("the construction of W0 (c3 and the join of B at dX)")
        if np.all((b[:, 0] <= 0) & (b[:, 1] >= 0)):
            raise SSMCError(f"{reg.name}: its closure {reg!r} contains the origin; the construction needs the "
                            "origin outside [X] (B is constant outside X, so grad W0(0) = 0 only then). "
                            "Choose X around D and away from the origin")
        faces, _ = _face_samples(b, budget)
        fd = lambdify([self.states], self.unsafe.level, "numpy")
        near = _at_faces(faces, fd, 1e-6)
        self._check_D_sampled(faces, fd, near)
        self._check_D_optimised(faces, fd, b, near)
        self._check_join(b, budget)

    def _not_inside(self, value, q, how):
        """Refuse a ``D`` that reaches ``dX``: its level ``d = value <= 0`` at ``q``, found ``how``."""
        reg = self.region
        raise SSMCError(f"D: not inside {reg.name}: its level d = {value:.4g} <= 0 at x = {rounded(q, 6)}, "
                        f"next to d{reg.name} ({how}); the part of D outside {reg.name} would count as safe. "
                        f"Shrink D or enlarge {reg.name} so that d > 0 as d{reg.name} is approached")

    def _check_D_sampled(self, faces, fd, near):
        """``D`` inside ``X``, sampled: ``d > 0`` on every face of ``X`` moved inside by a small and
        a tiny inset (``near``: :func:`_at_faces` at the tiny one)."""
        for inset in (1e-3, 1e-6):
            for v, Q in (_at_faces(faces, fd, inset) if inset != 1e-6 else near):
                bad = np.isfinite(v) & (v <= 0)
                if np.any(bad):
                    self._not_inside(float(v[bad][0]), Q[int(np.argmax(bad))], f"sampled: {len(Q)} points of the face")

    def _check_D_optimised(self, faces, fd, b, near):
        """``D`` inside ``X``, optimised: a sample can pass beside a thin ``D`` that pokes out of
        ``X``, so ``d`` is minimised over each face (just inside it), from the 4 lowest samples of
        the face (multistart; ``near``: the samples' values, :func:`_at_faces` at ``1e-6``)."""
        from scipy import optimize

        n = len(b)
        for (v, Q), (P, direction) in zip(near, faces):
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
                    self._not_inside(float(res.fun), z, f"optimised: the minimum of d over the face {self.states[i]} = "
                                     f"{b[i, 0 if direction[i] > 0 else 1]:g}, from its 4 lowest samples")

    def _check_join(self, b, budget=None):
        """``B_in`` C^2 inside ``X``, meeting ``B = -eps`` with zero first and second derivatives on
        ``dX`` (the join is C^2): the worst value of each at the join's sample of the faces
        (:func:`_face_samples`, sized so that every number evaluated counts against the point
        budget) is :attr:`join`, the sample :attr:`join_sample`."""
        reg = self.region
        # B_in must be C^2 inside X ...
        require_smooth(self.inner, self.states, b, refused=f"CBF: B_in is not C^2 in {reg.name} (W0 must be two "
                       "times continuously differentiable, Assumption 1)",
                       undecided="CBF: could not decide whether B_in is C^2", fix="use a smooth expression")
        # ... and meet B = -eps with zero first and second derivatives on dX (the join is C^2):
        # the value, the gradient and the Hessian's upper triangle (it is symmetric: B_in is C^2),
        # one function of all their entries, evaluated once per inset on all faces at once
        n = len(self.states)
        grad = [classical(sp.diff(self.inner, x)) for x in self.states]
        hess = [classical(sp.diff(grad[i], self.states[j])) for i in range(n) for j in range(i, n)]
        parts = [("value B_in + eps", 1), ("gradient", n), ("Hessian", len(hess))]
        entries = [self.inner + self.eps] + grad + hess
        fun = lambdify([self.states], entries, "numpy", cse=True)
        faces, self.join_sample = _face_samples(b, budget, values=2 * len(entries))
        P = np.concatenate([P for P, _ in faces])
        inward = np.concatenate([np.broadcast_to(direction, P.shape) for P, direction in faces])
        worst = {label: [] for label, _ in parts}
        for inset in (1e-4, 1e-6):
            Q = P + inset * inward
            with np.errstate(all="ignore"):
                vals = fun(Q.T)
            start = 0
            for label, size in parts:
                # per point the largest |entry| (nan if any entry is nan, then counted as 0)
                v = np.max([np.abs(np.broadcast_to(np.asarray(e, dtype=float), (len(Q),)))
                            for e in vals[start:start + size]], axis=0)
                v = np.nan_to_num(v, nan=0.0)
                start += size
                k = int(np.argmax(v))
                worst[label].append((float(v[k]), Q[k]))
        eps = float(self.eps)
        js = self.join_sample
        seen = (f"{'a grid of ' if js['kind'] == 'grid' else ''}{js['per_face']}"
                f"{' quasi-random' if js['kind'] != 'grid' else ''} points on each of its {len(faces)} faces, "
                "moved inside by 1e-4 and 1e-6 of the width")
        self.join = {}
        for label, _ in parts:
            (big, _), (small, q) = worst[label]
            self.join[label] = small
            scale = 1e-9 * max(1.0, eps)
            if small > scale and small > 0.2 * big:
                raise SSMCError(f"CBF: B_in does not join B = -eps = {-eps:.6g} smoothly on d{reg.name}: its "
                                f"{label} is {small:.4g} (not vanishing) at x = {rounded(q, 6)}, just "
                                f"inside d{reg.name} (the worst of {seen}); W0 must be C^2 across d{reg.name}. Use a barrier that tends "
                                f"to -eps with its first two derivatives, e.g. exp(-h) - exp(-c) with h -> oo on "
                                f"d{reg.name}")

    def canonical_inputs(self):
        """The inputs this barrier was built from, for :func:`ssmc.memo.canonical` (results computed
        from it are kept on disk under their exact text).

        Returns
        -------
        tuple
        """
        return tuple(self.states), self.inner, self.region, self.eps, self.unsafe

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
        quasi-random points; each result says how many points it used, and ``where`` the point
        at which (i) or (ii) is worst (the smallest ``B`` on ``D``, the largest ``grad B . f``).

        Parameters
        ----------
        system : UncertainSystem
            The plant whose ``f`` and ``g`` enter (ii).
        grid : array_like, optional
            The points to test, shape (k, n) (default: a sample of ``X``, as above).
        tol : float, optional
            (ii) holds when the largest ``grad B . f / ||grad B||`` at the zeros is ``<= tol``
            (default ``1e-9``).
        budget : int, optional
            The point budget of the sample of ``X`` (:func:`ssmc.sampling.resolve_budget`).

        Returns
        -------
        dict
            ``"i_B_positive_on_D"``, ``"ii_LgB_zero_implies_LfB_nonpositive"`` and
            ``"iii_sublevel_nonempty"``, each with ``holds`` (bool) and its evidence (the smallest ``B``
            on ``D``, the number of zero points and the largest normalised ``grad B . f``, ``B`` at the
            origin), the sample used and, for (i) and (ii), ``where``.

        Raises
        ------
        SSMCError
            Without ``grid``, when ``X`` is not a box (the sample of ``X`` needs one) or the budget is
            refused.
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
        # where each condition is worst: the point a failing row names
        i_where = pts[inD][int(np.argmin(Bv[inD]))] if np.any(inD) else None
        ii_where = zeros[int(np.argmax(lf))] if len(lf) else None
        return {
            "i_B_positive_on_D": {"holds": i_holds, "min_B_on_D": float(Bv[inD].min()) if np.any(inD) else None,
                                  "points": int(np.sum(inD)), "sample": info, "where": i_where},
            "ii_LgB_zero_implies_LfB_nonpositive": {"holds": bool(ii_holds), "zero_points": int(len(zeros)),
                                                    "max_LfB_over_norm_gradB": worst, "sample": info,
                                                    "where": ii_where},
            "iii_sublevel_nonempty": {"holds": B0 <= 0, "B_at_origin": B0},
        }


def _face_samples(b, budget=None, values=None):
    """Samples of every face of the box ``b`` (n, 2): ``(points, inward)`` per face, ``inward`` the
    face's inward normal times the box's width across it, and how many they are.

    Without ``values``, the finest grid of each face within the point budget (41 interior values
    per axis at most; the faces share half the budget, for the two insets of the ``D`` checks).
    With ``values``, the number of values evaluated at each point (over both insets), the faces
    share ``budget // values``: each face gets its 41-per-axis grid if it fits, else quasi-random
    points (:func:`ssmc.sampling.face_points`).  Returns ``(faces, info)``, ``info`` as for
    :func:`ssmc.sampling.points` with ``points`` counted over all faces and ``per_face``."""
    n = len(b)
    width = b[:, 1] - b[:, 0]
    budget = sampling.resolve_budget(budget)
    if values is None:
        side = sampling.grid_side(41, n - 1, budget // (4 * n)) if n > 1 else 1
    faces, kinds = [], set()
    for i in range(n):
        for s_ in (0, 1):
            if values is None:
                P = sampling.face_grid(b, i, s_, side, interior=True)
                kinds.add("grid")
            else:
                P, info = sampling.face_points(b, i, s_, 41, max(1000, budget // (2 * n * values)))
                kinds.add(info["kind"])
            inward = np.zeros(n)
            inward[i] = 1.0 if s_ == 0 else -1.0
            faces.append((P, inward * width[i]))
    per_face = len(faces[0][0])
    return faces, {"kind": kinds.pop() if len(kinds) == 1 else "mixed", "points": per_face * len(faces),
                   "per_face": per_face}


def _at_faces(faces, fun, inset):
    """``(values, points)`` of ``fun`` (of the state's columns) at each face's samples moved inside
    by ``inset`` times its width."""
    vals = []
    for P, direction in faces:
        Q = P + inset * direction
        with np.errstate(all="ignore"):
            v = np.asarray(fun(Q.T), dtype=float)
        vals.append((np.broadcast_to(v, (len(Q),) + v.shape[1:]) if v.ndim <= 1 else v.T, Q))
    return vals
