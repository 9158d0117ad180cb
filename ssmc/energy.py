"""From a CLF ``V`` and a CBF ``B`` to the Lyapunov-like energy ``W0 = V + lambda B + kappa``.

This is the construction of Section IV (after Romdlony and Jayawardhana's Proposition 3):

* ``B`` equals ``B_in`` on an open set ``X`` and the constant ``-eps_B`` outside it;
* ``c1 ||x||^2 <= V(x) <= c2 ||x||^2``;
* ``c3 = max over dX of ||x||^2`` and ``c4 = min over dD of ||x||^2``;
* ``lambda > (c2 c3 - c1 c4) / eps_B`` and ``kappa = -c1 c4``.

It also checks each item of Assumption 1 numerically, and finds the critical points of ``W0``.
The unsafe set ``D`` and the barrier ``B`` (with the CBF conditions) are :mod:`ssmc.barrier`;
:class:`UnsafeSet` and :class:`ControlBarrierFunction` are reachable here too.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from . import digits, sampling
from .barrier import ControlBarrierFunction
from .smoothness import classical, require as require_smooth
from .projection import project_to_zero_set
from .symbolic import Split, SplitFunction, lambdify
from .systems import UncertainSystem
from .errors import SSMCError, as_real, check_symbols

__all__ = ["EnergyConstants", "EnergyFunction", "quadratic_form_bounds"]


def quadratic_form_bounds(V, states):
    """Tight ``c1, c2`` with ``c1 ||x||^2 <= V <= c2 ||x||^2`` for a quadratic form ``V = x^T P x``.

    Parameters
    ----------
    V : sympy expression
        The CLF, a quadratic form in ``states``.
    states : sequence of sympy.Symbol
        The state symbols.

    Returns
    -------
    c1, c2 : float
        The smallest and largest eigenvalues of ``P``.
    P : sympy.Matrix
        ``P = hessian(V) / 2``.

    Raises
    ------
    SSMCError
        When ``V`` is not a quadratic form ``x^T P x`` (then pass ``c1`` and ``c2`` yourself).
    """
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
    """The constants of the Section IV construction, with where each extreme is attained.

    Attributes
    ----------
    c1, c2 : float
        The bounds ``c1 ||x||^2 <= V <= c2 ||x||^2``.
    c3 : float
        ``max over dX of ||x||^2``, reached at ``c3_argmax`` (a vertex of ``X``).
    c4 : float
        ``min over dD of ||x||^2``, reached at ``c4_argmin``.
    c3_argmax, c4_argmin : numpy.ndarray
        Where ``c3`` and ``c4`` are reached.
    c4_certificate : dict
        The KKT certificate of ``c4`` (:meth:`ssmc.barrier.UnsafeSet.min_norm_sq`).
    eps : float
        The barrier's ``eps``.
    lam_bound : float
        ``(c2 c3 - c1 c4) / eps``: ``lambda`` must exceed it.
    kappa : float
        ``-c1 c4``.
    P : sympy.Matrix or None
        The matrix of a quadratic ``V`` whose ``c1, c2`` were computed, else None.
    notes : dict
        Remarks on the constants.
    """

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


def _min_norm_sq(unsafe):
    """:meth:`ssmc.barrier.UnsafeSet.min_norm_sq` as plain numbers (what :mod:`ssmc.memo` stores)."""
    c4, x, cert = unsafe.min_norm_sq()
    return float(c4), [float(v) for v in x], cert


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
        the states, a barrier on other states than the system's, or a ``V`` that is not
        positive definite (``c1 <= 0``: not a CLF).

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

    def canonical_inputs(self):
        """The inputs this energy function was built from, for :func:`ssmc.memo.canonical` (results computed
        from it are kept on disk under their exact text).

        Returns
        -------
        tuple
        """
        return self.system, self.V, self.cbf, self.lam, self.kappa, self._c12

    @property
    def region(self):
        return self.cbf.region

    @property
    def expr(self):
        return self.split.piecewise(self.region)

    def numeric(self, which="W0"):
        """A numpy function of points (..., n): ``"W0"`` or ``"grad"`` (built once, then cached).

        Parameters
        ----------
        which : {"W0", "grad"}, optional
            ``W0`` or its gradient (default ``"W0"``).

        Returns
        -------
        SplitFunction
            The function of points (..., n), each branch of ``W0`` where it applies.
        """
        split = {"W0": self.split, "grad": self.grad}[which]
        cache = self.__dict__.setdefault("_numeric", {})
        if which not in cache:
            cache[which] = SplitFunction(split, self.states, self.region)
        return cache[which]

    def constants(self):
        """c1..c4, the lambda bound and kappa (see module docstring).

        Computed once, then cached.  ``c1, c2`` are the ones given, else the tight bounds of a
        quadratic form (:func:`quadratic_form_bounds`); ``c3`` is the largest ``||x||^2`` over the
        vertices of ``X``; ``c4`` and its certificate come from :meth:`UnsafeSet.min_norm_sq`.

        Returns
        -------
        EnergyConstants
            ``c1, c2, c3, c4`` (with ``c3_argmax``, ``c4_argmin``, ``c4_certificate``), ``eps``,
            ``lam_bound = (c2 c3 - c1 c4) / eps`` and ``kappa = -c1 c4``, and ``P`` for a quadratic
            ``V`` whose bounds were computed here (else None).

        Raises
        ------
        SSMCError
            When ``V`` is not a CLF (not ``0 < c1 <= c2``), ``c1, c2`` are not given for a ``V`` that is
            not a quadratic form, ``X`` is not a box, or ``D`` is not star-shaped about its center.
        RuntimeError
            When the optimisation of ``c4`` finds no point of ``dD`` (:meth:`UnsafeSet.min_norm_sq`).

        Notes
        -----
        The bounds of Section IV of the paper: ``c1 ||x||^2 <= V <= c2 ||x||^2``,
        ``c3 = max over dX of ||x||^2``, ``c4 = min over dD of ||x||^2``,
        ``lambda > (c2 c3 - c1 c4) / eps`` and ``kappa = -c1 c4``.
        """
        if self._constants is None:
            c1, c2 = self._c12
            P = None
            if c1 is None or c2 is None:
                c1, c2, P = quadratic_form_bounds(self.V, self.states)
            if not (c1 > 0 and c2 >= c1):       # (NaN fails too)
                raise SSMCError(f"V: not a CLF: c1 = {c1:.6g}, c2 = {c2:.6g}, but the construction needs "
                                f"0 < c1 <= c2 with c1 ||x||^2 <= V <= c2 ||x||^2 (Section IV); use a positive "
                                f"definite V{'' if P is not None else ', or pass the right c1 and c2'}")
            reg = self.cbf.region
            reg.require_box("c3 = max ||x||^2 over dX (the lambda bound of Section IV)")
            verts = reg.vertices()
            sq = np.sum(verts ** 2, axis=1)
            c3, c3_arg = float(sq.max()), verts[int(np.argmax(sq))]
            # an optimisation of the barrier alone, kept on disk per barrier and code (ssmc.memo)
            from . import memo

            c4, x4, cert = memo.cached("energy.c4", lambda: _min_norm_sq(self.cbf.unsafe),
                                       memo.canonical(self.cbf.unsafe))
            x4 = np.array(x4, dtype=float)
            eps = float(self.cbf.eps)
            self._constants = EnergyConstants(c1=c1, c2=c2, c3=c3, c4=c4, c3_argmax=c3_arg, c4_argmin=x4,
                                              c4_certificate=cert, eps=eps,
                                              lam_bound=(c2 * c3 - c1 * c4) / eps, kappa=-c1 * c4, P=P)
        return self._constants

    def max_on_boundary_of_X(self, k=201, budget=None):
        """``max W0`` over ``dX`` (outer branch, since ``X`` is open), from dense face grids and
        vertices (each face's grid within its share of the point budget).

        Parameters
        ----------
        k : int, optional
            Points per side of a face's grid for n = 2 (default 201; 61 for n > 2), reduced to fit
            the budget.
        budget : int, optional
            The point budget (:func:`ssmc.sampling.resolve_budget`), shared by the ``2 n`` faces.

        Returns
        -------
        max_W0 : float
            The largest ``W0`` on the faces' grids.
        argmax : numpy.ndarray
            Where it is reached.

        Raises
        ------
        SSMCError
            When ``X`` is not a box, or the budget is refused.
        """
        b = self.region.require_box("max W0 on dX (item 3 of Assumption 1)")
        n = len(b)
        W = self.numeric("W0")
        best, arg = -np.inf, None
        side_k = sampling.grid_side(k if n == 2 else 61, n - 1, sampling.resolve_budget(budget) // (2 * n))
        for i in range(n):
            for side in (0, 1):
                pts = sampling.face_grid(b, i, side, side_k)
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
        Points in ``D0`` or within ``exclude_radius`` of the origin are left out.  The rows are
        taken :data:`ssmc.metrics.CHUNK` at a time (consecutive chunks share one row, so every pair
        of samples is seen once).

        Parameters
        ----------
        trajectory : array_like
            The states of a run, shape (k, n).
        gamma : float, optional
            The ``gamma`` of ``u_nom`` (default 2).
        exclude_radius : float, optional
            Points closer to the origin are left out (default ``1e-3``).

        Returns
        -------
        dict
            ``max_W0dot_along_trajectory`` (``None`` if no point is left), ``holds`` (True when that
            maximum is negative or there is none) and, when ``b`` changes sign,
            ``crossings_of_b_zero`` and ``max_a_at_b_crossings``.

        Notes
        -----
        Item 4 of Assumption 1 as the paper states it, along the trajectory ``x(t, x0)`` (after Braun
        and Kellett), with ``u_nom`` of eq. (12).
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

        Parameters
        ----------
        budget : int, optional
            The point budget (:func:`ssmc.sampling.resolve_budget`), at most 65536 points used.
        seeds : int, optional
            How many sample points start a local solve (default 200).
        rel_tol : float, optional
            The convergence tolerance, relative to the median ``||grad W0||`` (default ``1e-9``).

        Returns
        -------
        dict
            ``points`` (each with ``x``, ``kind``, ``W0`` and ``hessian_eigenvalues``), the number of
            ``minima`` (degenerate points included) and ``saddles``, ``holds``, and the numbers of
            ``samples`` and ``seeds`` used.

        Raises
        ------
        SSMCError
            When ``X`` is not a box, or the budget is refused.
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
        there), ``W0 = V + lambda B + kappa >= c1 ||x||^2 + kappa >= c1 c4 + kappa``.

        Parameters
        ----------
        boundary : array_like, optional
            Samples of ``dD``, shape (k, n), at which ``B`` must not be negative.

        Returns
        -------
        dict or None
            ``{"value": c1 c4 + kappa, "exact": ..., "B_at_c4_argmin": ..., "argmin": ...}``:
            ``exact`` when ``V = c1 ||x||^2`` (``c1 = c2`` for a quadratic form) and ``B = 0`` at the
            certified minimiser of ``c4``, so the bound is attained there; otherwise ``value`` is a
            lower bound only.  ``None`` when the KKT certificate of ``c4`` fails, or ``B`` is negative
            at the minimiser or at a point of ``boundary``, where the bound does not hold.

        Raises
        ------
        SSMCError
            When the constants are refused (:meth:`constants`).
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

        Parameters
        ----------
        boundary : array_like
            Samples of ``dD``, shape (k, n).
        W_boundary : array_like
            ``W0`` at those samples.
        min_inside : float
            The smallest ``W0`` at points inside ``D``; item 1 needs it positive.

        Returns
        -------
        dict
            The statement, ``min_W0_on_dD`` and its source, the sampled and closed-form minima,
            ``closed_form_exact``, ``min_W0_inside_D``, ``zero_margin`` (an exact minimum of 0) and
            ``holds``.

        Raises
        ------
        SSMCError
            When a sample of ``dD`` lies below the closed-form bound ``c1 c4 + kappa``.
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
        r"""Check each item of Assumption 1 with ``D0 = {x in X : W0 > 0}``.

        1. ``W0 > 0`` on ``D0`` holds by definition; what must be checked is ``D subset D0``,
           i.e. ``W0 > 0`` on ``D``, whose infimum is attained on ``dD``.
        2. ``U = {W0 <= 0}`` is not empty: ``W0(0) <= 0``.
        3. ``[R^n \ (D0 u U)] n [D0] = {}``.  Since ``D0`` is defined inside the open ``X``,
           this holds exactly when ``W0 < 0`` on ``dX``.
        4. ``grad W0 . (f + g u_nom) < 0`` off ``D0 u {0}``.  With the Sontag-like ``u_nom``
           this is ``-sqrt(a^2 + gamma |b|^4) < 0`` wherever ``b != 0``; so it reduces to
           ``a < 0`` where ``b = 0``.  Checked at the zeros of ``b`` on a grid and, if given,
           along ``trajectory`` (rows of states).

        Parameters
        ----------
        trajectory : array_like, optional
            The states of a run, shape (k, n): item 4 then holds or fails along it
            (:meth:`item4_along`), the paper's reading; without it, on the sample.
        grid : array_like, optional
            The points whose zeros of ``b`` item 4 uses (default: a sample of a box 1.5 times ``X``).
        exclude_radius : float, optional
            Points of item 4 closer to the origin are left out (default ``1e-3``).
        gamma : float, optional
            The ``gamma`` of ``u_nom`` along ``trajectory`` (default 2).
        budget : int, optional
            The point budget of item 4's sample (:func:`ssmc.sampling.resolve_budget`).

        Returns
        -------
        dict
            ``"1"`` to ``"4"``: each item's statement, evidence and ``holds``.

        Raises
        ------
        SSMCError
            When ``X`` is not a box, the budget is refused, ``D`` is not star-shaped about its center,
            or a sample of ``dD`` lies below the closed-form bound (:meth:`item1_min_on_dD`).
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
