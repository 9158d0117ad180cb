"""The safe sliding manifold (Section III-A).

* the sliding variable ``sigma = (grad W0 . g)^T`` (an m-vector; the paper writes it as a row),
* its Jacobian ``d sigma / dx`` and ``g0 = (d sigma / dx) g`` with a non-singularity check,
* the set ``F`` that must hold the unsafe part of ``{sigma = 0}``: ``F = X`` (Example 3),
  ``F = D0`` or ``F = {x in X : W0 > -eta}`` with ``eta`` from the points where ``{sigma = 0}``
  meets ``dX`` (Example 2),
* the check of Assumption 2: ``S_sf = {x not in F : sigma(x) = 0}`` is connected and holds the
  origin -- for a 2-D single-input system by tracing the curve (:meth:`SafeManifold.zero_set_arcs`,
  one polyline per component, with :meth:`SafeManifold.maximise_on_arc` and
  :meth:`SafeManifold.minimise_on_arc` to walk an arc), otherwise
  on grid cells (:meth:`SafeManifold.connectivity`); :meth:`SafeManifold.components` picks one.
"""
from __future__ import annotations

import numpy as np
import sympy as sp
from scipy import ndimage

from . import digits, sampling
from .smoothness import classical
from .energy import EnergyFunction
from .projection import project_to_zero_set
from .symbolic import Split, SplitFunction, lambdify_points
from .errors import check_finite_vector, SSMCError
from .digits import rounded


class SafeManifold:
    """``sigma``, its Jacobian, ``g0`` and the set ``F`` for an :class:`~ssmc.energy.EnergyFunction`.

    Parameters
    ----------
    energy : the energy function ``W0``.
    F : ``"X"`` (``F = X``), ``"D0"`` (``F = {x in X : W0 > 0}``), ``"eta"`` (``F = {x in X :
        W0 > -eta}`` with ``eta`` computed by :meth:`eta_from_crossings`) or a number ``eta``.
    sigma_from : ``"W0"`` -- ``sigma = grad W0 . g`` (Section III-A), or ``"V"`` --
        ``sigma = grad V . g`` everywhere (Remark 1: when ``{grad V . g = 0}`` avoids ``D`` the
        SSM is built from the CLF alone).  Outside ``X`` the two coincide, since ``B`` is
        constant there; they differ only inside ``F = X``, where the paper leaves ``sigma``
        undefined.  Example 3 uses ``"V"``: the paper writes its sliding variable as
        ``grad V . g``.  The nominal control always uses ``grad W0``.
    """

    def __init__(self, energy: EnergyFunction, F="eta", sigma_from="W0"):
        self.energy = energy
        self.system = energy.system
        self.states = energy.states
        self.region = energy.region
        g = self.system.g
        if sigma_from not in ("W0", "V"):
            raise SSMCError(f"sigma_from: expected 'W0' or 'V', got {sigma_from!r}")
        self.sigma_from = sigma_from
        if sigma_from == "W0":
            self.sigma = energy.grad.map(lambda G: (G * g).T)
        else:
            sV = (sp.Matrix([energy.V]).jacobian(self.states) * g).T
            self.sigma = Split(sV, sV)
        # classical derivatives: off its kink sets a C^2 W0 has no DiracDelta terms (|x|^3 -> 6|x|)
        self.jacobian = self.sigma.map(lambda s: s.jacobian(self.states).applyfunc(classical))
        self.g0 = self.jacobian.map(lambda J: J * g)
        self._num = {}
        self._eta_info = None
        if isinstance(F, str):
            if F not in ("X", "D0", "eta"):
                raise SSMCError(f"F: expected 'X', 'D0', 'eta' or a number, got {F!r}")
            self.F_kind = F
            self.eta = None if F != "eta" else self.eta_from_crossings()["eta"]
        else:
            self.F_kind = "eta"
            self.eta = float(F)
            if not np.isfinite(self.eta):
                raise SSMCError(f"F: eta must be finite, got {F}")

    # ------------------------------------------------------------------ numeric versions
    def numeric(self, which):
        """numpy function of points (..., n) for ``"sigma"``, ``"jacobian"`` or ``"g0"``."""
        if which not in self._num:
            self._num[which] = SplitFunction(getattr(self, which), self.states, self.region)
        return self._num[which]

    def sigma_at(self, x):
        x = check_finite_vector(x, len(self.states), "x0")
        return self.numeric("sigma")(x).reshape(-1)

    # ------------------------------------------------------------------ the set F
    def F_contains(self, points):
        """Boolean mask of ``points`` (..., n) in ``F``."""
        pts = np.asarray(points, dtype=float)
        inX = self.region.contains(pts)
        if self.F_kind == "X":
            return inX
        W = self.energy.numeric("W0")(pts)
        level = 0.0 if self.F_kind == "D0" else -self.eta
        return inX & (W > level)

    def eta_from_crossings(self):
        """The paper's construction of ``eta`` (Example 2).

        Find the points of ``dX`` where the outer sliding variable vanishes, evaluate ``W0``
        there and take ``eta = -max W0``: every crossing then has ``W0 <= -eta`` and lies on the
        closure of ``X \\ F``.  Returns a dict with ``eta``, the ``points`` and their ``W0``.
        """
        if self._eta_info is not None:
            return self._eta_info
        reg = self.region
        b = reg.require_box("F = 'eta' (eta from the crossings of {sigma = 0} with dX)")
        n = len(b)
        sig_out = lambdify_points(self.sigma.outer, self.states)
        jac_out = lambdify_points(self.jacobian.outer, self.states)
        found = []
        for i in range(n):
            for side in (0, 1):
                free = [j for j in range(n) if j != i]
                k = sampling.grid_side(2001 if n == 2 else 81, n - 1, sampling.POINT_BUDGET // (2 * n))
                axes = [np.linspace(b[j, 0], b[j, 1], k) for j in free]
                mesh = np.meshgrid(*axes, indexing="ij")
                seeds = np.zeros((mesh[0].size, n))
                for j, mm in zip(free, mesh):
                    seeds[:, j] = mm.ravel()
                seeds[:, i] = b[i, side]

                def fun(p):
                    return sig_out(p).reshape(len(p), -1)

                def jac(p, i=i):
                    J = jac_out(p).copy()
                    J[:, :, i] = 0.0  # stay on the face
                    return J
                vals = fun(seeds)
                near = np.argsort(np.linalg.norm(vals, axis=1))[:50]
                pts = project_to_zero_set(fun, jac, seeds[near])
                pts = pts[np.all((pts >= b[:, 0] - 1e-12) & (pts <= b[:, 1] + 1e-12), axis=1)]
                found.extend(pts.tolist())
        if not found:
            raise SSMCError("F: {sigma = 0} does not meet dX; take F = 'X' instead")
        pts = np.unique(np.round(np.array(found), 10), axis=0)
        W = self.energy.numeric("W0")(pts)
        order = np.argsort(-W)
        pts, W = pts[order], W[order]
        self._eta_info = {"eta": float(-W[0]), "points": pts, "W0": W}
        return self._eta_info

    # ------------------------------------------------------------------ checks
    def _grid(self, bounds, k):
        axes = [np.linspace(lo, hi, k) for lo, hi in bounds]
        mesh = np.meshgrid(*axes, indexing="ij")
        return axes, np.stack(mesh, axis=-1)

    def default_bounds(self, scale=1.6):
        """A box holding ``X`` and the origin, ``scale`` times as large."""
        b = self.region.require_box("the default sample box of the checks")
        lim = np.abs(b).max() * scale
        return np.array([[-lim, lim]] * len(b))

    def connectivity(self, bounds=None, k=None, budget=None):
        """Assumption 2 on a grid: is ``S_sf = {x not in F : sigma = 0}`` connected, with the origin?

        Cells of a ``k^n`` grid where every component of ``sigma`` changes sign, and whose
        centre is outside ``F``, are labelled into connected components (faces, edges and
        corners count as adjacent).  Returns the number of components, whether the origin's
        cell is among them, each component's cell count, and ``verdict``: ``"holds"``,
        ``"fails"`` or ``"inconclusive"``.

        The default grid is 801 per axis for n = 2 and 121 otherwise; beyond the point budget
        (:mod:`ssmc.sampling`) the finest grid within it is used, and its cells are then too
        coarse to decide either way: the verdict is ``"inconclusive"`` (never ``"holds"``) and
        ``connected`` is ``None``.
        """
        n = len(self.states)
        bounds = self.default_bounds() if bounds is None else np.asarray(bounds, dtype=float)
        wanted = k or (801 if n == 2 else 121)
        k = sampling.grid_side(wanted, n, budget)
        coarse = k < wanted
        axes, grid = self._grid(bounds, k)
        S = self.numeric("sigma")(grid.reshape(-1, n)).reshape(grid.shape[:-1] + (-1,))
        del grid
        crossing = np.ones(tuple(len(a) - 1 for a in axes), dtype=bool)
        for c in range(S.shape[-1]):
            lo, hi = _cell_range(S[..., c], n)
            crossing &= (lo <= 0) & (hi >= 0)
        centres = np.stack(np.meshgrid(*[(a[:-1] + a[1:]) / 2 for a in axes], indexing="ij"), axis=-1)
        inF = self.F_contains(centres.reshape(-1, n)).reshape(crossing.shape)
        cells = crossing & ~inF
        labels, count = ndimage.label(cells, structure=np.ones((3,) * n))
        idx = tuple(int(np.clip(np.searchsorted(a, 0.0) - 1, 0, len(a) - 2)) for a in axes)
        origin_label = int(labels[idx])
        sizes = ndimage.sum(cells, labels, index=np.arange(1, count + 1)).astype(int).tolist() if count else []
        flat_c = centres.reshape(-1, n)
        flat_l = labels.reshape(-1)
        points = [flat_c[flat_l == lab] for lab in range(1, count + 1)]
        connected = count == 1 and origin_label > 0
        verdict = "inconclusive" if coarse else ("holds" if connected else "fails")
        return {"components": int(count), "contains_origin": origin_label > 0, "origin_component": origin_label,
                "sizes": sizes, "connected": None if coarse else connected, "verdict": verdict, "grid": k,
                "grid_wanted": wanted, "points_used": int(k ** n), "bounds": bounds.tolist(), "points": points}

    def on_manifold(self, seeds):
        """Project ``seeds`` onto ``{sigma = 0}`` (Gauss-Newton); returns the converged points."""
        sig = self.numeric("sigma")
        jac = self.numeric("jacobian")
        return project_to_zero_set(lambda p: sig(p).reshape(len(p), -1), lambda p: jac(p), seeds)

    def spurious_pieces(self, **grid):
        """The components of ``S_sf`` that do not hold the origin, projected onto ``{sigma = 0}``.

        For each: the points, ``W0`` there and ``a = grad W0 . f`` there (on ``S_sf`` the
        nominal control vanishes, so ``dW0/dt = a`` -- Section IV claims it is negative).
        """
        con = self.connectivity(**grid)
        W = self.energy.numeric("W0")
        a_f = SplitFunction(self.energy.grad.map(lambda G: G * self.system.f), self.states, self.region)
        out = []
        for lab, pts in enumerate(con["points"], start=1):
            if lab == con["origin_component"]:
                continue
            on = self.on_manifold(pts)
            on = on[~self.F_contains(on)] if len(on) else on
            if len(on) == 0:
                continue
            out.append({"points": on, "W0": W(on), "a": a_f(on).reshape(len(on)), "cells": len(pts)})
        return out

    def _trace_zero_set(self, bounds, k):
        """The polylines of ``{sigma = 0}`` (2-D, one input) on a ``k x k`` grid over ``bounds``."""
        import contourpy

        if len(self.states) != 2 or self.system.m != 1:
            raise SSMCError("zero_set_arcs: the zero set is traced for 2-D single-input systems only")
        xs = np.linspace(bounds[0, 0], bounds[0, 1], k)
        ys = np.linspace(bounds[1, 0], bounds[1, 1], k)
        XX, YY = np.meshgrid(xs, ys)
        S = self.numeric("sigma")(np.stack([XX, YY], -1)).reshape(XX.shape)
        S = np.ma.masked_invalid(S)
        lines = contourpy.contour_generator(XX, YY, S).lines(0.0)
        return [np.asarray(L, dtype=float) for L in lines if len(L) >= 2], (xs[1] - xs[0], ys[1] - ys[0])

    def _F_level_end(self, x_out, x_in):
        """The point of ``{sigma = 0}`` on ``dF`` between a traced vertex outside ``F`` and one in
        it (``F`` a level set of ``W0`` in ``X``): a root in the segment parameter ``t`` of
        ``W0(p(t)) - level`` (Brent), ``p(t)`` the point of the segment projected onto
        ``{sigma = 0}`` by :meth:`project_along_gradient`.  ``x_out`` itself (projected) when ``F``
        is ``X`` or there is no sign change."""
        from scipy import optimize

        if self.F_kind == "X":
            return x_out
        level = 0.0 if self.F_kind == "D0" else -self.eta
        W = self.energy.numeric("W0")

        def p(t):
            return self.project_along_gradient(x_out + t * (x_in - x_out))

        def g(t):
            return float(np.asarray(W(p(t))).reshape(-1)[0]) - level
        try:
            g0, g1 = g(0.0), g(1.0)
            if g0 <= 0 < g1:
                t = optimize.brentq(g, 0.0, 1.0, xtol=1e-15, rtol=1e-15, maxiter=200)
                # the end must belong to S_sf (F is open): step back off dF if rounding put it inside
                for _ in range(64):
                    if g(t) < 0:
                        break
                    t = max(0.0, t - 1e-13)
                return p(t)
            return p(0.0)
        except SSMCError:
            return x_out

    def zero_set_arcs(self, bounds=None, k=801):
        """``S_sf = {x not in F : sigma = 0}`` traced as polylines (2-D, one input), one per component.

        ``{sigma = 0}`` is contoured (contourpy) on a ``k x k`` grid over ``bounds`` (default
        :meth:`default_bounds`); each contour line is cut where it enters ``F`` (the cut ends
        refined onto ``dF`` by Newton on ``(sigma, W0 - level)``), and pieces are joined where
        their ends coincide (a closed contour cut by ``F`` wraps round its first vertex).  The
        count of the result is the number of components of ``S_sf`` met inside ``bounds``; it
        does not depend on the grid once the grid resolves the curve (unlike grid cells).

        Returns a list of dicts: ``points`` (N x 2, in order along the arc), ``start``/``end``,
        ``closed``, ``length``, ``in_X`` (some point in ``X``), ``contains_origin``, and
        ``ends`` -- for each end ``"dF"`` (cut by ``F``), ``"box"`` (leaves ``bounds``: the
        component continues outside) or ``"free"``; sorted with the origin's component first,
        then by length.
        """
        bounds = self.default_bounds() if bounds is None else np.asarray(bounds, dtype=float)
        lines, (hx, hy) = self._trace_zero_set(bounds, k)
        tol = 1e-9 * float(np.abs(bounds).max())
        h = max(hx, hy)
        pieces = []
        for L in lines:
            closed = bool(np.allclose(L[0], L[-1], rtol=0, atol=tol))
            L = self._project_vertices(L)
            out = ~self.F_contains(L)
            if out.all():
                pieces.append({"points": L, "closed": closed, "cut": [False, False]})
                continue
            idx = np.flatnonzero(out)
            if len(idx) == 0:
                continue
            for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                i, j = int(run[0]), int(run[-1])
                pts = [L[i:j + 1]]
                cut = [i > 0, j < len(L) - 1]
                if cut[0]:
                    pts.insert(0, self._F_level_end(L[i], L[i - 1])[None, :])
                if cut[1]:
                    pts.append(self._F_level_end(L[j], L[j + 1])[None, :])
                pieces.append({"points": np.concatenate(pts), "closed": False, "cut": cut})
        # join pieces whose ends coincide (e.g. the two runs of a cut closed contour)
        merged = True
        while merged:
            merged = False
            for a in range(len(pieces)):
                for b in range(len(pieces)):
                    if a == b or pieces[a]["closed"] or pieces[b]["closed"]:
                        continue
                    P, Q = pieces[a]["points"], pieces[b]["points"]
                    if np.allclose(P[-1], Q[0], rtol=0, atol=tol):
                        pieces[a] = {"points": np.concatenate([P, Q[1:]]), "closed": False,
                                     "cut": [pieces[a]["cut"][0], pieces[b]["cut"][1]]}
                    elif np.allclose(P[-1], Q[-1], rtol=0, atol=tol):
                        pieces[a] = {"points": np.concatenate([P, Q[::-1][1:]]), "closed": False,
                                     "cut": [pieces[a]["cut"][0], pieces[b]["cut"][0]]}
                    else:
                        continue
                    del pieces[b]
                    merged = True
                    break
                if merged:
                    break
        out = []
        for pc in pieces:
            P = pc["points"]
            if not pc["closed"] and np.allclose(P[0], P[-1], rtol=0, atol=tol) and len(P) > 2:
                pc["closed"] = True
            ends = []
            for e, cut in zip((P[0], P[-1]), pc["cut"]):
                on_box = bool(np.any(np.abs(e[:, None] - bounds) <= 0.5 * h))
                ends.append("dF" if cut else "box" if on_box else "free")
            out.append({"points": P, "start": P[0].copy(), "end": P[-1].copy(), "closed": pc["closed"],
                        "ends": [] if pc["closed"] else ends,
                        "length": float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))),
                        "in_X": bool(self.region.contains(P).any()),
                        "contains_origin": bool(_polyline_distance(P, np.zeros(2)) <= h)})
        out.sort(key=lambda a: (not a["contains_origin"], -a["length"]))
        return out

    def _project_vertices(self, P, iters=30):
        """Every vertex of a traced polyline moved onto ``{sigma = 0}`` by Newton along
        ``grad sigma`` (vectorised; a vertex whose step does not converge keeps its place)."""
        S, J = self.numeric("sigma"), self.numeric("jacobian")
        x = np.array(P, dtype=float)
        for _ in range(iters):
            s_ = S(x).reshape(len(x))
            g = J(x).reshape(len(x), -1)
            gg = np.sum(g * g, axis=1)
            ok = np.isfinite(s_) & (gg > 0)
            step = np.where(ok[:, None], (s_ / np.where(ok, gg, 1.0))[:, None] * g, 0.0)
            x = x - step
            if np.all(np.abs(s_[ok]) <= 1e-13 * np.maximum(1.0, np.sqrt(gg[ok]))):
                break
        moved = np.linalg.norm(x - P, axis=1)
        h = float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=1))) if len(P) > 1 else 0.0
        bad = ~np.all(np.isfinite(x), axis=1) | (moved > max(h, 1e-12))
        x[bad] = P[bad]
        return x

    def components(self, budget=None):
        """Assumption 2's count of the components of ``S_sf``: traced (:meth:`zero_set_arcs`) for a
        2-D single-input system, grid cells (:meth:`connectivity`) otherwise.  Returns
        ``components``, ``contains_origin``, ``verdict`` (``"holds"``, ``"fails"``, ``"inconclusive"``),
        ``method`` and a one-line ``evidence``; ``where`` holds a point of each other component."""
        n = len(self.states)
        if n == 2 and self.system.m == 1:
            arcs = self.zero_set_arcs()
            origin = any(a["contains_origin"] for a in arcs)
            ok = len(arcs) == 1 and origin
            others = [a["points"][len(a["points"]) // 2] for a in arcs if not a["contains_origin"]]
            cells = self.connectivity(budget=budget)
            return {"components": len(arcs), "contains_origin": origin, "verdict": "holds" if ok else "fails",
                    "method": "traced", "where": others,
                    "evidence": f"{len(arcs)} component(s) of the traced curve sigma = 0 outside F in "
                                f"{rounded(self.default_bounds(), 3)}; origin "
                                f"{'in' if origin else 'not in'} S_sf (the grid-cell test finds "
                                f"{cells['components']} component(s) on a {cells['grid']}^{n} grid: its cells "
                                "can split a thin arc)"}
        con = self.connectivity(budget=budget)
        ev = (f"{con['components']} component(s) on a {con['grid']}^{n} grid ({con['points_used']} points); "
              f"origin {'in' if con['contains_origin'] else 'not in'} S_sf")
        if con["verdict"] == "inconclusive":
            ev += f"; cells too coarse to decide (the check wants a {con['grid_wanted']}-grid)"
        others = [p.mean(axis=0) for lab, p in enumerate(con["points"], 1) if lab != con["origin_component"]]
        return {"components": con["components"], "contains_origin": con["contains_origin"], "verdict": con["verdict"],
                "method": "grid", "where": others, "evidence": ev}

    def spurious_arcs(self, bounds=None, k=801):
        """The components of ``S_sf`` that do not hold the origin, from :meth:`zero_set_arcs`,
        computed once per ``(bounds, k)``.

        Each arc of :meth:`zero_set_arcs` gains ``W0`` and ``a = grad W0 . f`` at its vertices
        (on ``S_sf`` with ``b = 0`` the nominal control vanishes and ``dW0/dt = a``; Section IV
        claims it is negative), ``a_max`` and ``a_min``, the maximum and minimum of ``a`` along
        the arc by :meth:`maximise_on_arc`, and ``extent``, ``[(x1 min, x1 max), (x2 min, x2 max)]``
        along it (the same maximiser).
        """
        key = ("spurious_arcs", None if bounds is None else tuple(map(tuple, np.asarray(bounds, float))), k)
        if key not in self._num:
            W = self.energy.numeric("W0")
            a_f = SplitFunction(self.energy.grad.map(lambda G: G * self.system.f), self.states, self.region)

            def a(P):
                return a_f(np.asarray(P, dtype=float)).reshape(len(P))
            out = []
            for arc in self.zero_set_arcs(bounds=bounds, k=k):
                if arc["contains_origin"]:
                    continue
                arc = dict(arc, W0=W(arc["points"]), a=a(arc["points"]))
                arc["a_max"] = self.maximise_on_arc(arc, a)
                lo = self.maximise_on_arc(arc, lambda P: -a(P))
                arc["a_min"] = dict(lo, value=-lo["value"], max_sampled=-lo["max_sampled"])
                ext = []
                for j in range(2):
                    hi_j = self.maximise_on_arc(arc, lambda P, j=j: np.asarray(P)[:, j])["value"]
                    lo_j = -self.maximise_on_arc(arc, lambda P, j=j: -np.asarray(P)[:, j])["value"]
                    ext.append((lo_j, hi_j))
                arc["extent"] = ext
                out.append(arc)
            self._num[key] = out
        return self._num[key]

    def project_along_gradient(self, x, tol=1e-13, maxiter=50):
        """Newton along ``grad sigma`` from ``x`` onto ``{sigma = 0}`` (one input):
        ``x <- x - sigma grad sigma / ||grad sigma||^2``.  Raises if it does not converge."""
        S, J = self.numeric("sigma"), self.numeric("jacobian")
        x = np.array(x, dtype=float)
        for _ in range(maxiter):
            s = float(S(x).reshape(-1)[0])
            g = J(x).reshape(-1)
            if abs(s) <= tol * max(1.0, float(np.linalg.norm(g))):
                return x
            x = x - s * g / float(g @ g)
        raise SSMCError(f"project_along_gradient: no convergence from {rounded(x, 6)} (sigma = {s:.3g})")

    def maximise_on_arc(self, arc, fun):
        """The maximum of ``fun`` (numpy function of points (N, 2) -> (N,)) along a traced ``arc``
        of :meth:`zero_set_arcs`.

        The arc is parametrised by arc length along its polyline; ``fun`` is sampled at every
        vertex, and a bounded scalar maximiser (``scipy.optimize.minimize_scalar``, bounded) runs
        on the two polyline segments either side of the best vertex, each candidate projected back
        onto ``{sigma = 0}`` by :meth:`project_along_gradient`.  An end of the arc on ``dF`` is a
        point of ``S_sf`` (``F`` is open), so the maximum may sit there.  Returns ``value``,
        ``point`` and ``max_sampled`` (the best vertex value; ``value >= max_sampled``).
        """
        from scipy import optimize

        P = np.asarray(arc["points"] if isinstance(arc, dict) else arc, dtype=float)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        vals = np.asarray(fun(P), dtype=float).reshape(len(P))
        i = int(np.nanargmax(vals))

        def at(t):
            return self.project_along_gradient(np.array([np.interp(t, s, P[:, 0]), np.interp(t, s, P[:, 1])]))

        def neg(t):
            return -float(np.asarray(fun(at(t)[None, :])).reshape(-1)[0])
        best_v, best_x = float(vals[i]), P[i].copy()
        lo, hi = s[max(i - 1, 0)], s[min(i + 1, len(P) - 1)]
        if hi > lo:
            res = optimize.minimize_scalar(neg, bounds=(digits.perturbed(lo), digits.perturbed(hi)), method="bounded",
                                         options={"xatol": 1e-12})
            if -res.fun > best_v:
                best_v, best_x = float(-res.fun), at(res.x)
        return {"value": best_v, "point": best_x, "max_sampled": float(np.nanmax(vals)),
                "argmax_sampled": P[i].copy()}

    def minimise_on_arc(self, arc, fun):
        """The minimum of ``fun`` (numpy function of points (N, 2) -> (N,)) along a traced ``arc``
        (a dict of :meth:`zero_set_arcs` or an (N, 2) polyline on ``{sigma = 0}``, e.g. the points
        of a branch): :meth:`maximise_on_arc` on ``-fun``, so the same bounded scalar minimiser
        (``scipy.optimize.minimize_scalar``, bounded) on the arc-length parameter either side of
        the best vertex, each candidate projected back onto ``{sigma = 0}``.  Returns ``value``,
        ``point``, ``min_sampled`` (the best vertex value; ``value <= min_sampled``) and
        ``argmin_sampled``.
        """
        hi = self.maximise_on_arc(arc, lambda P: -np.asarray(fun(P), dtype=float))
        return {"value": -hi["value"], "point": hi["point"], "min_sampled": -hi["max_sampled"],
                "argmin_sampled": hi["argmax_sampled"]}

    def g0_singularity(self, bounds=None, k=None, outside_F=True, budget=None, rel_tol=1e-8):
        """Where ``g0 = (d sigma/dx) g`` is singular (the relative-degree-one requirement).

        ``det g0`` is evaluated on a grid (401 per axis for n = 2, 61 otherwise; quasi-random
        points beyond the point budget).  Zeros of any multiplicity are looked for: a sign
        change between neighbouring samples marks one, and so does a local minimum of
        ``|det g0|``, refined by a local minimiser (Nelder-Mead) from the lowest samples; a
        point is singular when ``|det g0|`` falls below ``rel_tol`` times the median of
        ``|det g0|`` over the sample (scale-aware).  Returns the smallest ``|det g0|`` over the
        sample, the centres of the sign-change cells (``singular_points``, outside ``F`` if
        ``outside_F``) and their ``count``, the zeros the minimiser found (``refined_zeros``),
        ``holds`` (neither kind found) and the sample used.
        """
        from scipy import optimize

        n, m = len(self.states), self.system.m
        bounds = self.default_bounds() if bounds is None else np.asarray(bounds, dtype=float)
        k = k or (401 if n == 2 else 61)
        pts, info = sampling.points(bounds, k, budget)
        G = self.numeric("g0")

        def det(p):
            return np.linalg.det(G(p).reshape(len(p), m, m))
        d = det(pts)
        finite = np.isfinite(d)
        scale = float(np.median(np.abs(d[finite]))) if np.any(finite) else 1.0
        tol = rel_tol * max(scale, 1e-300)
        keep = ~self.F_contains(pts) if outside_F else np.ones(len(pts), bool)
        sing = []
        if info["kind"] == "grid":
            shape = (k,) * n
            lo, hi = _cell_range(d.reshape(shape), n)
            change = ((lo <= 0) & (hi >= 0)).reshape(-1)
            axes = [np.linspace(a, b, k) for a, b in bounds]
            centres = np.stack(np.meshgrid(*[(a[:-1] + a[1:]) / 2 for a in axes], indexing="ij"), axis=-1).reshape(-1, n)
            mask = change & (~self.F_contains(centres) if outside_F else True)
            sing += list(centres[mask])
        # zeros without a sign change (even multiplicity): refine the lowest samples
        order = np.argsort(np.where(finite & keep, np.abs(d), np.inf))[:20]
        fd = lambda x: float(abs(det(np.asarray(x)[None, :])[0]))  # noqa: E731
        refined = []
        for i in order:
            if not np.isfinite(d[i]):
                continue
            res = optimize.minimize(fd, digits.perturbed(pts[i]), method="Nelder-Mead",
                                    options={"xatol": 1e-12, "fatol": tol * 1e-3, "maxiter": 4000})
            x = res.x
            inside = np.all((x >= bounds[:, 0]) & (x <= bounds[:, 1]))
            if inside and res.fun <= tol and (not outside_F or not self.F_contains(x)):
                refined.append(x)
        sing = np.array(sing) if sing else np.zeros((0, n))
        refined = np.unique(np.round(np.array(refined), 6), axis=0) if refined else np.zeros((0, n))
        dmin = float(np.min(np.abs(d[finite]))) if np.any(finite) else None
        return {"min_abs_det": dmin, "singular_points": sing, "count": int(len(sing)),
                "refined_zeros": refined, "min_abs_det_refined": min((fd(x) for x in refined), default=None),
                "holds": len(sing) == 0 and len(refined) == 0,
                "grid": k if info["kind"] == "grid" else None, "sample": info, "median_abs_det": scale,
                "bounds": bounds.tolist()}


def _cell_range(values, n):
    """Per-cell minimum and maximum of a grid function over the cell's ``2^n`` corners
    (accumulated corner by corner, so memory stays at two cell arrays)."""
    lo = hi = None
    for offs in np.ndindex(*(2,) * n):
        corner = values[tuple(slice(o, o + sz - 1) for o, sz in zip(offs, values.shape))]
        lo = corner.copy() if lo is None else np.minimum(lo, corner, out=lo)
        hi = corner.copy() if hi is None else np.maximum(hi, corner, out=hi)
    return lo, hi


def _polyline_distance(P, x):
    """Distance from the point ``x`` to the polyline ``P`` (N x n)."""
    a, b = P[:-1], P[1:]
    d = b - a
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-300)
    t = np.clip(np.sum((x - a) * d, axis=1) / L2, 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * d - x, axis=1))) if len(P) > 1 else float(np.linalg.norm(P[0] - x))
