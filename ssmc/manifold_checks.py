"""The checks of a safe manifold on samples: Assumption 2 and the non-singularity of ``g0``.

Every function takes the :class:`~ssmc.manifold.SafeManifold` it checks:

* Assumption 2, ``S_sf = {x not in F : sigma(x) = 0}`` connected and holding the origin: for a
  2-D single-input system from the traced curve (:func:`ssmc.zero_set.zero_set_arcs`),
  otherwise on grid cells (:func:`connectivity`); :func:`components` picks one, and
  :func:`spurious_pieces` describes the grid's components without the origin;
* :func:`g0_singularity`: where ``g0 = (d sigma/dx) g`` is singular (relative degree one).
"""
from __future__ import annotations

import numpy as np

from . import digits, sampling
from .digits import rounded
from .symbolic import SplitFunction
from .errors import check_number
from .zero_set import checked_grid, on_manifold, zero_set_arcs


def connectivity(manifold, bounds=None, k=None, budget=None):
    """Assumption 2 on a grid: is ``S_sf = {x not in F : sigma = 0}`` connected, with the origin?

    Cells of a ``k^n`` grid where every component of ``sigma`` changes sign, and whose
    centre is outside ``F``, are labelled into connected components (faces, edges and
    corners count as adjacent).  The default grid is 801 per axis for n = 2 and 121 otherwise;
    beyond the point budget (:mod:`ssmc.sampling`) the finest grid within it is used, and its
    cells are then too coarse to decide either way: the verdict is ``"inconclusive"`` (never
    ``"holds"``) and ``connected`` is ``None``.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold.
    bounds : array_like, optional
        The (n, 2) box of the grid (default ``manifold.default_bounds()``).
    k : int, optional
        The grid points per axis.
    budget : int, optional
        The point budget (:mod:`ssmc.sampling`).

    Returns
    -------
    dict
        The number of ``components``, whether the origin's cell is among them
        (``contains_origin``, ``origin_component``), each component's cell count (``sizes``) and
        cell centres (``points``), ``connected``, ``verdict`` (``"holds"``, ``"fails"`` or
        ``"inconclusive"``) and the grid used.

    Raises
    ------
    SSMCError
        For ``manifold`` not a :class:`~ssmc.manifold.SafeManifold`, ``bounds`` not ``n``
        increasing pairs, ``k`` below 2 or a bad ``budget``.
    """
    bounds, k = checked_grid(manifold, bounds, k, "connectivity")
    n = len(manifold.states)
    wanted = k or (801 if n == 2 else 121)
    k = sampling.grid_side(wanted, n, budget)
    coarse = k < wanted
    grid, axes = sampling.grid(bounds, k)
    S = manifold.numeric("sigma")(grid).reshape((k,) * n + (-1,))
    del grid
    crossing = np.ones(tuple(len(a) - 1 for a in axes), dtype=bool)
    for c in range(S.shape[-1]):
        lo, hi = _cell_range(S[..., c], n)
        crossing &= (lo <= 0) & (hi >= 0)
    centres = np.stack(np.meshgrid(*[(a[:-1] + a[1:]) / 2 for a in axes], indexing="ij"), axis=-1)
    inF = manifold.F_contains(centres.reshape(-1, n)).reshape(crossing.shape)
    cells = crossing & ~inF
    from scipy import ndimage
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


def spurious_pieces(manifold, **grid):
    """The components of ``S_sf`` that do not hold the origin (:func:`connectivity`), projected
    onto ``{sigma = 0}``.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold.
    **grid
        ``bounds``, ``k``, ``budget`` of :func:`connectivity`.

    Returns
    -------
    list of dict
        For each piece: the ``points``, ``W0`` there, ``a = grad W0 . f`` there (on ``S_sf`` the
        nominal control vanishes, so ``dW0/dt = a`` -- Section IV claims it is negative) and its
        number of ``cells``.
    """
    con = connectivity(manifold, **grid)
    energy = manifold.energy
    W = energy.numeric("W0")
    a_f = SplitFunction(energy.grad.map(lambda G: G * manifold.system.f), manifold.states, manifold.region)
    out = []
    for lab, pts in enumerate(con["points"], start=1):
        if lab == con["origin_component"]:
            continue
        on = on_manifold(manifold, pts)
        on = on[~manifold.F_contains(on)] if len(on) else on
        if len(on) == 0:
            continue
        out.append({"points": on, "W0": W(on), "a": a_f(on).reshape(len(on)), "cells": len(pts)})
    return out


def components(manifold, budget=None):
    """Assumption 2's count of the components of ``S_sf``: traced (:func:`zero_set_arcs`) for a
    2-D single-input system, grid cells (:func:`connectivity`) otherwise.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold.
    budget : int, optional
        The point budget of the grid-cell test (:mod:`ssmc.sampling`).

    Returns
    -------
    dict
        ``components``, ``contains_origin``, ``verdict`` (``"holds"``, ``"fails"``,
        ``"inconclusive"``), ``method`` and a one-line ``evidence``; ``where`` holds a point of
        each other component.

    Raises
    ------
    SSMCError
        For ``manifold`` not a :class:`~ssmc.manifold.SafeManifold` or a bad ``budget``.
    """
    checked_grid(manifold, None, None, "components")
    n = len(manifold.states)
    if n == 2 and manifold.system.m == 1:
        arcs = zero_set_arcs(manifold)
        origin = any(a["contains_origin"] for a in arcs)
        ok = len(arcs) == 1 and origin
        others = [a["points"][len(a["points"]) // 2] for a in arcs if not a["contains_origin"]]
        cells = connectivity(manifold, budget=budget)
        return {"components": len(arcs), "contains_origin": origin, "verdict": "holds" if ok else "fails",
                "method": "traced", "where": others,
                "evidence": f"{len(arcs)} component(s) of the traced curve sigma = 0 outside F in "
                            f"{rounded(manifold.default_bounds(), 3)}; origin "
                            f"{'in' if origin else 'not in'} S_sf (the grid-cell test finds "
                            f"{cells['components']} component(s) on a {cells['grid']}^{n} grid: its cells "
                            "can split a thin arc)"}
    con = connectivity(manifold, budget=budget)
    ev = (f"{con['components']} component(s) on a {con['grid']}^{n} grid ({con['points_used']} points); "
          f"origin {'in' if con['contains_origin'] else 'not in'} S_sf")
    if con["verdict"] == "inconclusive":
        ev += f"; cells too coarse to decide (the check wants a {con['grid_wanted']}-grid)"
    others = [p.mean(axis=0) for lab, p in enumerate(con["points"], 1) if lab != con["origin_component"]]
    return {"components": con["components"], "contains_origin": con["contains_origin"], "verdict": con["verdict"],
            "method": "grid", "where": others, "evidence": ev}


def g0_singularity(manifold, bounds=None, k=None, outside_F=True, budget=None, rel_tol=1e-8):
    """Where ``g0 = (d sigma/dx) g`` is singular (the relative-degree-one requirement).

    ``det g0`` is evaluated on a grid (401 per axis for n = 2, 61 otherwise; quasi-random
    points beyond the point budget).  Zeros of any multiplicity are looked for: a sign
    change between neighbouring samples marks one, and so does a local minimum of
    ``|det g0|``, refined by a local minimiser (Nelder-Mead) from the lowest samples; a
    point is singular when ``|det g0|`` falls below ``rel_tol`` times the median of
    ``|det g0|`` over the sample (scale-aware).

    Parameters
    ----------
    manifold : SafeManifold
        The manifold.
    bounds : array_like, optional
        The (n, 2) sample box (default ``manifold.default_bounds()``).
    k : int, optional
        The grid points per axis.
    outside_F : bool, optional
        Look outside ``F`` only (default).
    budget : int, optional
        The point budget (:mod:`ssmc.sampling`).
    rel_tol : float, optional
        The singular level, relative to the median ``|det g0|``.

    Returns
    -------
    dict
        The smallest ``|det g0|`` over the sample (``min_abs_det``), the centres of the
        sign-change cells (``singular_points``) and their ``count``, the zeros the minimiser
        found (``refined_zeros``), ``holds`` (neither kind found) and the sample used.

    Raises
    ------
    SSMCError
        For ``manifold`` not a :class:`~ssmc.manifold.SafeManifold`, ``bounds`` not ``n``
        increasing pairs, ``k`` below 2, ``rel_tol`` not a positive number or a bad ``budget``.
    """
    from scipy import optimize

    bounds, k = checked_grid(manifold, bounds, k, "g0_singularity")
    rel_tol = check_number("g0_singularity: rel_tol", rel_tol, positive=True)
    n, m = len(manifold.states), manifold.system.m
    k = k or (401 if n == 2 else 61)
    pts, info = sampling.points(bounds, k, budget)
    G = manifold.numeric("g0")

    def det(p):
        return np.linalg.det(G(p).reshape(len(p), m, m))
    d = det(pts)
    finite = np.isfinite(d)
    scale = float(np.median(np.abs(d[finite]))) if np.any(finite) else 1.0
    tol = rel_tol * max(scale, 1e-300)
    keep = ~manifold.F_contains(pts) if outside_F else np.ones(len(pts), bool)
    sing = []
    if info["kind"] == "grid":
        shape = (k,) * n
        lo, hi = _cell_range(d.reshape(shape), n)
        change = ((lo <= 0) & (hi >= 0)).reshape(-1)
        axes = sampling.axes(bounds, k)
        centres = np.stack(np.meshgrid(*[(a[:-1] + a[1:]) / 2 for a in axes], indexing="ij"), axis=-1).reshape(-1, n)
        mask = change & (~manifold.F_contains(centres) if outside_F else True)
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
        if inside and res.fun <= tol and (not outside_F or not manifold.F_contains(x)):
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
