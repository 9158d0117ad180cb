"""The zero set ``{sigma = 0}`` of a safe manifold: projected onto, traced as arcs, walked along.

Every function takes the :class:`~ssmc.manifold.SafeManifold` (``sigma``, its Jacobian and
``F``) whose zero set it studies:

* projections onto ``{sigma = 0}``: :func:`on_manifold` (Gauss-Newton, many seeds) and
  :func:`project_along_gradient` (Newton along ``grad sigma``, one point), both by
  :func:`ssmc.projection.project_to_zero_set`;
* ``S_sf = {x not in F : sigma(x) = 0}`` of a 2-D single-input system traced as curves
  (:func:`zero_set_arcs`, one polyline per component), walked with :func:`maximise_on_arc` and
  :func:`minimise_on_arc`, and its components without the origin (:func:`spurious_arcs`).

The checks built on it (Assumption 2 and ``g0``) are :mod:`ssmc.manifold_checks`.
"""
from __future__ import annotations

import weakref

import numpy as np

from . import digits
from .errors import SSMCError, check_box, check_count
from .projection import project_to_zero_set
from .symbolic import SplitFunction

#: ``{manifold: {(bounds, k): arcs}}``: :func:`spurious_arcs`, computed once per manifold and grid.
_SPURIOUS = weakref.WeakKeyDictionary()


# ---------------------------------------------------------------------- projections
def on_manifold(manifold, seeds):
    """Project ``seeds`` onto ``{sigma = 0}`` (Gauss-Newton).

    Parameters
    ----------
    manifold : SafeManifold
        The manifold.
    seeds : array_like
        The (k, n) starting points.

    Returns
    -------
    numpy.ndarray
        The converged points (``||sigma|| < 1e-10`` after 30 steps); the others are dropped.
    """
    sig = manifold.numeric("sigma")
    jac = manifold.numeric("jacobian")
    return project_to_zero_set(lambda p: sig(p).reshape(len(p), -1), lambda p: jac(p), seeds)


def project_along_gradient(manifold, x, tol=1e-13, maxiter=50):
    """Newton along ``grad sigma`` from ``x`` onto ``{sigma = 0}`` (one input):
    ``x <- x - sigma grad sigma / ||grad sigma||^2``.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold (one input).
    x : array_like
        The starting point (n,).
    tol : float, optional
        Converged when ``|sigma| <= tol max(1, ||grad sigma||)``.
    maxiter : int, optional
        The most Newton steps.

    Returns
    -------
    numpy.ndarray
        The point (n,) on ``{sigma = 0}``.

    Raises
    ------
    SSMCError
        When the steps do not converge.
    """
    S, J = manifold.numeric("sigma"), manifold.numeric("jacobian")
    x = np.array(x, dtype=float)
    return project_to_zero_set(S, J, x[None, :], tol=tol, iters=maxiter, step="gradient-point", stop="before",
                               failed="raise")[0]


def _project_vertices(manifold, P, iters=30):
    """Every vertex of a traced polyline moved onto ``{sigma = 0}`` by Newton along
    ``grad sigma`` (vectorised; a vertex whose step does not converge keeps its place)."""
    S, J = manifold.numeric("sigma"), manifold.numeric("jacobian")
    h = float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=1))) if len(P) > 1 else 0.0
    return project_to_zero_set(S, J, P, tol=1e-13, iters=iters, step="gradient", stop="after", failed="restore",
                               max_move=max(h, 1e-12))


# ---------------------------------------------------------------------- S_sf traced
def _trace_zero_set(manifold, bounds, k):
    """The polylines of ``{sigma = 0}`` (2-D, one input) on a ``k x k`` grid over ``bounds``."""
    import contourpy

    if len(manifold.states) != 2 or manifold.system.m != 1:
        raise SSMCError("zero_set_arcs: the zero set is traced for 2-D single-input systems only")
    xs = np.linspace(bounds[0, 0], bounds[0, 1], k)
    ys = np.linspace(bounds[1, 0], bounds[1, 1], k)
    XX, YY = np.meshgrid(xs, ys)
    S = manifold.numeric("sigma")(np.stack([XX, YY], -1)).reshape(XX.shape)
    S = np.ma.masked_invalid(S)
    lines = contourpy.contour_generator(XX, YY, S).lines(0.0)
    return [np.asarray(L, dtype=float) for L in lines if len(L) >= 2], (xs[1] - xs[0], ys[1] - ys[0])


def _F_level_end(manifold, x_out, x_in):
    """The point of ``{sigma = 0}`` on ``dF`` between a traced vertex outside ``F`` and one in
    it (``F`` a level set of ``W0`` in ``X``): a root in the segment parameter ``t`` of
    ``W0(p(t)) - level`` (Brent), ``p(t)`` the point of the segment projected onto
    ``{sigma = 0}`` by :func:`project_along_gradient`.  ``x_out`` itself (projected) when ``F``
    is ``X`` or there is no sign change."""
    from scipy import optimize

    if manifold.F_kind == "X":
        return x_out
    level = 0.0 if manifold.F_kind == "D0" else -manifold.eta
    W = manifold.energy.numeric("W0")

    def p(t):
        return project_along_gradient(manifold, x_out + t * (x_in - x_out))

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


def _pieces_outside_F(manifold, L, tol):
    """The runs of one traced contour line ``L`` outside ``F``, its vertices projected onto
    ``{sigma = 0}`` and each cut end refined onto ``dF`` (:func:`_F_level_end`)."""
    closed = bool(np.allclose(L[0], L[-1], rtol=0, atol=tol))
    L = _project_vertices(manifold, L)
    out = ~manifold.F_contains(L)
    if out.all():
        return [{"points": L, "closed": closed, "cut": [False, False]}]
    idx = np.flatnonzero(out)
    if len(idx) == 0:
        return []
    pieces = []
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        i, j = int(run[0]), int(run[-1])
        pts = [L[i:j + 1]]
        cut = [i > 0, j < len(L) - 1]
        if cut[0]:
            pts.insert(0, _F_level_end(manifold, L[i], L[i - 1])[None, :])
        if cut[1]:
            pts.append(_F_level_end(manifold, L[j], L[j + 1])[None, :])
        pieces.append({"points": np.concatenate(pts), "closed": False, "cut": cut})
    return pieces


def _join_pieces(pieces, tol):
    """``pieces`` with those whose ends coincide joined (e.g. the two runs of a cut closed contour)."""
    pieces = list(pieces)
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
    return pieces


def _arc(manifold, piece, bounds, tol, h):
    """The arc of :func:`zero_set_arcs` for one joined piece (``h`` the grid's spacing)."""
    P = piece["points"]
    closed = piece["closed"] or bool(np.allclose(P[0], P[-1], rtol=0, atol=tol) and len(P) > 2)
    ends = []
    for e, cut in zip((P[0], P[-1]), piece["cut"]):
        on_box = bool(np.any(np.abs(e[:, None] - bounds) <= 0.5 * h))
        ends.append("dF" if cut else "box" if on_box else "free")
    return {"points": P, "start": P[0].copy(), "end": P[-1].copy(), "closed": closed,
            "ends": [] if closed else ends,
            "length": float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))),
            "in_X": bool(manifold.region.contains(P).any()),
            "contains_origin": bool(_polyline_distance(P, np.zeros(2)) <= h)}


def checked_grid(manifold, bounds, k, what):
    """The checks' common arguments, validated for ``what`` (the function's name): ``manifold``
    a :class:`~ssmc.manifold.SafeManifold`, ``bounds`` (``None``: its default box) an (n, 2) box
    of increasing pairs, ``k`` (``None`` kept) at least 2 points per axis.  Returns
    ``(bounds, k)``; refuses with an :class:`SSMCError` naming the argument.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    bounds : array_like or None
        The box, shape (n, 2) (``None``: :meth:`SafeManifold.default_bounds`).
    k : int or None
        Points per axis, at least 2 (``None`` is kept).
    what : str
        The calling function's name, in the errors.

    Returns
    -------
    bounds : numpy.ndarray
        Shape (n, 2).
    k : int or None

    Raises
    ------
    SSMCError
        When ``manifold`` is not a :class:`~ssmc.manifold.SafeManifold`, ``bounds`` is not n
        finite increasing pairs (or, with ``None``, ``X`` is not a box), or ``k`` is not a whole
        number ``>= 2``.
    """
    from .manifold import SafeManifold

    if not isinstance(manifold, SafeManifold):
        raise SSMCError(f"{what}: expected a SafeManifold, got {type(manifold).__name__} "
                        "(build one with ssmc.SafeManifold(energy))")
    n = len(manifold.states)
    bounds = manifold.default_bounds() if bounds is None else check_box(f"{what}: bounds", bounds, n)
    return bounds, (None if k is None else check_count(f"{what}: k", k, low=2))


def zero_set_arcs(manifold, bounds=None, k=801):
    """``S_sf = {x not in F : sigma = 0}`` traced as polylines (2-D, one input), one per component.

    ``{sigma = 0}`` is contoured (contourpy) on a ``k x k`` grid over ``bounds``; each contour
    line is cut where it enters ``F`` (the cut ends refined onto ``dF`` by Newton on ``(sigma,
    W0 - level)``), and pieces are joined where their ends coincide (a closed contour cut by
    ``F`` wraps round its first vertex).  The count of the result is the number of components of
    ``S_sf`` met inside ``bounds``; it does not depend on the grid once the grid resolves the
    curve (unlike grid cells).

    Parameters
    ----------
    manifold : SafeManifold
        The manifold (2 states, one input).
    bounds : array_like, optional
        The (2, 2) box (default ``manifold.default_bounds()``).
    k : int, optional
        The grid points per axis.

    Returns
    -------
    list of dict
        ``points`` (N x 2, in order along the arc), ``start``/``end``, ``closed``, ``length``,
        ``in_X`` (some point in ``X``), ``contains_origin``, and ``ends`` -- for each end
        ``"dF"`` (cut by ``F``), ``"box"`` (leaves ``bounds``: the component continues outside)
        or ``"free"``; sorted with the origin's component first, then by length.

    Raises
    ------
    SSMCError
        For a system with other than two states and one input, for ``manifold`` not a
        :class:`~ssmc.manifold.SafeManifold`, for ``bounds`` not two increasing pairs and for
        ``k`` below 2.
    """
    bounds, k = checked_grid(manifold, bounds, k, "zero_set_arcs")
    lines, (hx, hy) = _trace_zero_set(manifold, bounds, k)
    tol = 1e-9 * float(np.abs(bounds).max())
    h = max(hx, hy)
    pieces = [pc for L in lines for pc in _pieces_outside_F(manifold, L, tol)]
    out = [_arc(manifold, pc, bounds, tol, h) for pc in _join_pieces(pieces, tol)]
    out.sort(key=lambda a: (not a["contains_origin"], -a["length"]))
    return out


def spurious_arcs(manifold, bounds=None, k=801):
    """The components of ``S_sf`` that do not hold the origin, from :func:`zero_set_arcs`,
    computed once per manifold and ``(bounds, k)``.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold (2 states, one input).
    bounds, k : optional
        As for :func:`zero_set_arcs`.

    Returns
    -------
    list of dict
        Each arc of :func:`zero_set_arcs` without the origin, with ``W0`` and ``a = grad W0 . f``
        at its vertices (on ``S_sf`` with ``b = 0`` the nominal control vanishes and ``dW0/dt =
        a``; Section IV claims it is negative), ``a_max`` and ``a_min``, the maximum and minimum
        of ``a`` along the arc by :func:`maximise_on_arc`, and ``extent``, ``[(x1 min, x1 max),
        (x2 min, x2 max)]`` along it (the same maximiser).
    """
    checked_grid(manifold, bounds, k, "spurious_arcs")
    key = (None if bounds is None else tuple(map(tuple, np.asarray(bounds, float))), k)
    cache = _SPURIOUS.setdefault(manifold, {})
    if key not in cache:
        W = manifold.energy.numeric("W0")
        a_f = SplitFunction(manifold.energy.grad.map(lambda G: G * manifold.system.f), manifold.states,
                            manifold.region)

        def a(P):
            return a_f(np.asarray(P, dtype=float)).reshape(len(P))
        out = []
        for arc in zero_set_arcs(manifold, bounds=bounds, k=k):
            if arc["contains_origin"]:
                continue
            arc = dict(arc, W0=W(arc["points"]), a=a(arc["points"]))
            arc["a_max"] = maximise_on_arc(manifold, arc, a)
            lo = maximise_on_arc(manifold, arc, lambda P: -a(P))
            arc["a_min"] = dict(lo, value=-lo["value"], max_sampled=-lo["max_sampled"])
            ext = []
            for j in range(2):
                hi_j = maximise_on_arc(manifold, arc, lambda P, j=j: np.asarray(P)[:, j])["value"]
                lo_j = -maximise_on_arc(manifold, arc, lambda P, j=j: -np.asarray(P)[:, j])["value"]
                ext.append((lo_j, hi_j))
            arc["extent"] = ext
            out.append(arc)
        cache[key] = out
    return cache[key]


def maximise_on_arc(manifold, arc, fun):
    """The maximum of ``fun`` along a traced ``arc`` of :func:`zero_set_arcs`.

    The arc is parametrised by arc length along its polyline; ``fun`` is sampled at every
    vertex, and a bounded scalar maximiser (``scipy.optimize.minimize_scalar``, bounded) runs
    on the two polyline segments either side of the best vertex, each candidate projected back
    onto ``{sigma = 0}`` by :func:`project_along_gradient`.  An end of the arc on ``dF`` is a
    point of ``S_sf`` (``F`` is open), so the maximum may sit there.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold (2 states, one input).
    arc : dict or array_like
        An arc of :func:`zero_set_arcs`, or an (N, 2) polyline on ``{sigma = 0}``.
    fun : callable
        A numpy function of points (N, 2) -> (N,).

    Returns
    -------
    dict
        ``value``, ``point``, ``max_sampled`` (the best vertex value; ``value >= max_sampled``)
        and ``argmax_sampled``.
    """
    from scipy import optimize

    P = np.asarray(arc["points"] if isinstance(arc, dict) else arc, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    vals = np.asarray(fun(P), dtype=float).reshape(len(P))
    i = int(np.nanargmax(vals))

    def at(t):
        return project_along_gradient(manifold, np.array([np.interp(t, s, P[:, 0]), np.interp(t, s, P[:, 1])]))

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


def minimise_on_arc(manifold, arc, fun):
    """The minimum of ``fun`` along a traced ``arc``: :func:`maximise_on_arc` on ``-fun``, so the
    same bounded scalar minimiser on the arc-length parameter either side of the best vertex,
    each candidate projected back onto ``{sigma = 0}``.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold (2 states, one input).
    arc : dict or array_like
        An arc of :func:`zero_set_arcs`, or an (N, 2) polyline on ``{sigma = 0}`` (e.g. the
        points of a branch).
    fun : callable
        A numpy function of points (N, 2) -> (N,).

    Returns
    -------
    dict
        ``value``, ``point``, ``min_sampled`` (the best vertex value; ``value <= min_sampled``)
        and ``argmin_sampled``.
    """
    hi = maximise_on_arc(manifold, arc, lambda P: -np.asarray(fun(P), dtype=float))
    return {"value": -hi["value"], "point": hi["point"], "min_sampled": -hi["max_sampled"],
            "argmin_sampled": hi["argmax_sampled"]}


def _polyline_distance(P, x):
    """Distance from the point ``x`` to the polyline ``P`` (N x n)."""
    a, b = P[:-1], P[1:]
    d = b - a
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-300)
    t = np.clip(np.sum((x - a) * d, axis=1) / L2, 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * d - x, axis=1))) if len(P) > 1 else float(np.linalg.norm(P[0] - x))
