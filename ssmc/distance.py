"""The exact signed distance of a point to ``dD``: boundary samples, refined by Newton on the KKT system.

``dD`` is sampled by ray casting (:meth:`ssmc.barrier.UnsafeSet.boundary_points`, kept here with
its KD-tree, :func:`boundary_samples` and :func:`sample_tree`); the distance to the nearest
samples is then refined to the exact distance by Newton's method on the optimality (KKT)
conditions of the nearest point of ``dD`` (:func:`boundary_distance`), so the value depends
neither on the sampling nor on which sample started the refinement.  The barrier margins of
runs built on it are :mod:`ssmc.metrics`.
"""
from __future__ import annotations

import contextlib
import contextvars
import weakref
from typing import NamedTuple

import numpy as np
import sympy as sp

from .symbolic import lambdify

#: Acceptance tolerances of a refined foot point ``y`` of ``p`` on ``dD = {d = 0}`` (see
#: :func:`boundary_distance`): the level residual ``|d(y)| <= LEVEL_TOL ||grad d(y)|| max(1, ||y||)``
#: (``y`` within ``LEVEL_TOL max(1, ||y||)`` of ``dD`` to first order, in state units) and the
#: tangential part of ``y - p`` (its component orthogonal to ``grad d(y)``) at most
#: ``TANGENT_TOL ||y - p|| + LEVEL_TOL max(1, ||p||)``.
LEVEL_TOL = 1e-12
TANGENT_TOL = 1e-9

#: Newton starts per point: the nearest boundary samples.
STARTS = 5

#: Newton iterations per start, at most (it converges in about five from a sample).
MAX_NEWTON = 40


class BoundaryDistance(NamedTuple):
    """The signed distance of a point to ``dD`` and how it was obtained.

    Attributes
    ----------
    value : float
        The signed distance (negative inside ``D``).
    foot : numpy.ndarray
        The point of ``dD`` it is measured to.
    method : {"refined", "approximate", "sampled"}
        ``"refined"`` when ``foot`` is a KKT point of the least-distance problem within
        :data:`LEVEL_TOL` and :data:`TANGENT_TOL` (the exact distance up to rounding),
        ``"approximate"`` when only the SLSQP fallback gave a point of ``dD`` (constraint residual
        below ``1e-9``) closer than the samples, and ``"sampled"`` when the value is the distance
        to the nearest boundary sample (an upper bound of the exact distance, by at most about
        :func:`ssmc.metrics.sample_gap`).
    sampled : float
        The distance to the nearest sample, whatever the method.
    """

    value: float
    foot: np.ndarray
    method: str
    sampled: float


#: What the distance searches derive once per unsafe set (KD-trees of its boundary samples,
#: distance functions, the sample gap of :func:`ssmc.metrics.sample_gap`), kept here, not in the
#: set: an entry goes with its set.
_DERIVED = weakref.WeakKeyDictionary()


def derived(unsafe):
    """The dictionary of results derived from ``unsafe`` by the distance searches (this module
    and :mod:`ssmc.metrics`), kept as long as ``unsafe`` lives.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.

    Returns
    -------
    dict
        The same dictionary on every call for the same ``unsafe`` (empty at first).
    """
    return _DERIVED.setdefault(unsafe, {})


def boundary_samples(unsafe):
    """The ray-cast samples of ``dD`` the distances start from: 4000 for ``n = 2``, else 20000.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.

    Returns
    -------
    numpy.ndarray
        Shape (count, n) (:meth:`UnsafeSet.boundary_points`).

    Raises
    ------
    SSMCError
        When ``D`` is not star-shaped about its center.
    """
    n = len(unsafe.states)
    return unsafe.boundary_points(4000 if n == 2 else 20000)


def sample_tree(unsafe):
    """The KD-tree of :func:`boundary_samples`, built once per unsafe set.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.

    Returns
    -------
    scipy.spatial.cKDTree
    """
    key = "kdtree"
    if key not in derived(unsafe):
        from scipy.spatial import cKDTree
        derived(unsafe)[key] = cKDTree(boundary_samples(unsafe))
    return derived(unsafe)[key]


def _hessian(unsafe):
    """The Hessian of the level function ``d`` (row-major entries, as a lambdified function of
    the coordinate rows), cached.  Where ``d`` has no lambdified Hessian (a nonsmooth level
    function), central differences of ``grad d``: Newton's Jacobian only sets the rate, the
    KKT residual it drives to zero uses the exact gradient."""
    key = "level_hessian"
    if key not in derived(unsafe):
        n = len(unsafe.states)
        try:
            fun = lambdify([unsafe.states], list(sp.hessian(unsafe.level, unsafe.states)), "numpy")
            with np.errstate(all="ignore"):
                fun(np.ascontiguousarray(np.asarray(unsafe.boundary_points(16), dtype=float).T))
        except Exception:      # noqa: BLE001 - any failure of the symbolic route: differences
            def fun(cols):
                cols = np.asarray(cols, dtype=float)
                h = 1e-6 * np.maximum(1.0, np.abs(cols))
                out = []
                for j in range(n):
                    e = np.zeros_like(cols)
                    e[j] = h[j]
                    gp = _columns(unsafe.level_grad(cols + e), cols.shape[1])
                    gm = _columns(unsafe.level_grad(cols - e), cols.shape[1])
                    out.append((gp - gm) / (2 * h[j])[:, None])
                return [out[j][:, i] for i in range(n) for j in range(n)]
        derived(unsafe)[key] = fun
    return derived(unsafe)[key]


def _columns(values, rows):
    """Lambdified entries (arrays or constants) as an array (rows, len(values))."""
    out = np.empty((rows, len(values)))
    for c, v in enumerate(values):
        out[:, c] = v
    return out


def _level_parts(unsafe, Y):
    """``d``, ``grad d``, the Hessian of ``d`` at the rows of ``Y`` and whether each row is in ``X``."""
    N, n = Y.shape
    cols = np.ascontiguousarray(Y.T)      # each coordinate contiguous, whatever the batch
    with np.errstate(all="ignore"):
        d = np.broadcast_to(np.asarray(unsafe.level_raw(cols), dtype=float), (N,)).copy()
        G = _columns(unsafe.level_grad(cols), N)
        H = _columns(_hessian(unsafe)(cols), N).reshape(N, n, n)
    return d, G, H, np.asarray(unsafe.region.contains(Y), dtype=bool).reshape(N)


def _residual(P, Y, mu, d, G):
    """The KKT residual ``(y - p + mu grad d(y), d(y))`` of each row."""
    return np.concatenate([Y - P + mu[:, None] * G, d[:, None]], axis=1)


def _merit(F, inside):
    with np.errstate(all="ignore"):
        m = np.linalg.norm(F, axis=1)
    return np.where(inside & np.isfinite(m), m, np.inf)


def _solve(J, rhs):
    """Solve the bordered systems ``J s = rhs`` (NaN rows where a system is singular)."""
    try:
        return np.linalg.solve(J, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(rhs.shape, np.nan)
        for k in range(len(J)):
            try:
                out[k] = np.linalg.solve(J[k], rhs[k])
            except np.linalg.LinAlgError:
                pass
        return out


def _kkt_ok(P, Y, d, G, inside):
    """Rows where ``y`` is a KKT point of ``min ||y - p|| s.t. d(y) = 0`` within :data:`LEVEL_TOL`
    and :data:`TANGENT_TOL` (and in ``X``)."""
    with np.errstate(all="ignore"):
        gn = np.linalg.norm(G, axis=1)
        r = Y - P
        nh = G / gn[:, None]
        tang = np.linalg.norm(r - np.einsum("ij,ij->i", r, nh)[:, None] * nh, axis=1)
        level_ok = np.abs(d) <= LEVEL_TOL * gn * np.maximum(1.0, np.linalg.norm(Y, axis=1))
        tang_ok = tang <= (TANGENT_TOL * np.linalg.norm(r, axis=1)
                           + LEVEL_TOL * np.maximum(1.0, np.linalg.norm(P, axis=1)))
    return inside & np.isfinite(d) & (gn > 0) & level_ok & tang_ok


def _newton(unsafe, P, Y):
    """Newton's method on ``y - p + mu grad d(y) = 0, d(y) = 0`` for each row pair of ``P``, ``Y``
    (start points), with ``mu`` started at its least-squares value.  A step is halved until it
    lowers the residual norm (at most 30 times) and stays in ``X``; a row stops when no step
    lowers it (the rounding floor, or a failure), when its step is at rounding level, or after
    :data:`MAX_NEWTON` iterations.  Returns the last iterates (checked by :func:`_kkt_ok`)."""
    P = np.asarray(P, dtype=float)
    Y = np.array(Y, dtype=float)
    N, n = Y.shape
    d, G, H, inside = _level_parts(unsafe, Y)
    with np.errstate(all="ignore"):
        mu = -np.einsum("ij,ij->i", Y - P, G) / np.einsum("ij,ij->i", G, G)
    F = _residual(P, Y, mu, d, G)
    merit = _merit(F, inside & np.isfinite(mu))
    active = np.isfinite(merit)
    eye = np.eye(n)
    eps = np.finfo(float).eps
    for _ in range(MAX_NEWTON):
        a = np.flatnonzero(active)
        if not len(a):
            break
        J = np.zeros((len(a), n + 1, n + 1))
        J[:, :n, :n] = eye + mu[a, None, None] * H[a]
        J[:, :n, n] = G[a]
        J[:, n, :n] = G[a]
        step = _solve(J, -F[a])
        alpha = np.ones(len(a))
        pending = np.all(np.isfinite(step), axis=1)
        moved = np.zeros(len(a), dtype=bool)
        for half in range(31):
            k = np.flatnonzero(pending)
            if not len(k):
                break
            rows = a[k]
            Yt = Y[rows] + alpha[k, None] * step[k, :n]
            mt = mu[rows] + alpha[k] * step[k, n]
            dt, Gt, Ht, it = _level_parts(unsafe, Yt)
            Ft = _residual(P[rows], Yt, mt, dt, Gt)
            Mt = _merit(Ft, it)
            good = Mt < merit[rows]
            g = rows[good]
            Y[g], mu[g], d[g], G[g], H[g], inside[g], F[g], merit[g] = (
                Yt[good], mt[good], dt[good], Gt[good], Ht[good], it[good], Ft[good], Mt[good])
            moved[k[good]] = True
            pending[k[good]] = False
            if half == 0:   # a full step that does not help a point already within tolerance: done
                pending[k[~good & _kkt_ok(P[rows], Y[rows], d[rows], G[rows], inside[rows])]] = False
            alpha[k[~good]] *= 0.5
        size = np.linalg.norm(alpha[:, None] * step[:, :n], axis=1)
        tiny = size <= 4 * eps * np.maximum(1.0, np.linalg.norm(Y[a], axis=1))
        active[a[~moved | tiny]] = False
    return Y


def _slsqp(unsafe, p, start):
    """The least-distance problem by SLSQP (the fallback): its point if it lies on ``dD`` to
    ``1e-9`` and in ``X``, whatever SLSQP's ``success`` flag says (it often stops on its
    iteration limit at a converged point), else ``None``."""
    from scipy import optimize
    res = optimize.minimize(lambda y: float((y - p) @ (y - p)), start, jac=lambda y: 2 * (y - p),
                            method="SLSQP",
                            constraints=[{"type": "eq", "fun": lambda y: float(unsafe.level_raw(y)),
                                          "jac": lambda y: np.asarray(unsafe.level_grad(y), dtype=float)}],
                            options={"ftol": 1e-14, "maxiter": 200})
    y = np.asarray(res.x, dtype=float)
    with np.errstate(all="ignore"):
        ok = np.all(np.isfinite(y)) and abs(float(unsafe.level_raw(y))) < 1e-9 and bool(unsafe.region.contains(y))
    return y if ok else None


#: At most this many rows whose refined distance :func:`refine` keeps within one
#: :func:`remembering` scope (then it starts afresh): a run's margin search measures the same
#: states more than once (a state is a row of one level and an end of a segment of the next).
MEMO_ROWS = 2 ** 16

def memo_row_bytes(n):
    """An upper bound of the bytes :func:`refine` keeps per remembered row in ``n`` dimensions
    (measured with ``tracemalloc``: about 255 for n = 2 and 270 for n = 3).

    Parameters
    ----------
    n : int
        The dimension of the state.

    Returns
    -------
    int
    """
    return 400 + 16 * n


_MEMO = contextvars.ContextVar("ssmc_refine_memo", default=None)


@contextlib.contextmanager
def remembering(unsafe, max_bytes):
    """A scope in which :func:`refine` remembers the rows it refined for ``unsafe``, within
    ``max_bytes`` (at most :data:`MEMO_ROWS` rows); what it kept is released on leaving it.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set whose rows are remembered (others are not).
    max_bytes : int
        The memory the kept rows may take (:func:`memo_row_bytes` each); below one row's, no row
        is kept.

    Returns
    -------
    contextlib.AbstractContextManager
        The scope (``with distance.remembering(unsafe, max_bytes): ...``).

    Notes
    -----
    The scope belongs to the thread (and the context) that entered it.  Each row is refined on
    its own, so a kept row gives the same numbers, byte for byte, as refining it again.
    """
    rows = min(MEMO_ROWS, max(0, int(max_bytes)) // memo_row_bytes(len(unsafe.states)))
    token = _MEMO.set((unsafe, rows, {}))
    try:
        yield
    finally:
        _MEMO.reset(token)


_METHODS = ("refined", "approximate", "sampled")


def refine(unsafe, P):
    """The fields of :class:`BoundaryDistance` for each row of ``P``, as four arrays or lists.

    Parameters
    ----------
    unsafe : ssmc.barrier.UnsafeSet
        The unsafe set.
    P : array_like, shape (rows, n)
        States (a row that is not finite keeps its sampled distance).

    Returns
    -------
    values, feet, methods, sampled
        The signed distances, the feet on ``dD``, the methods and the sampled distances (see
        :func:`boundary_distance`).

    Notes
    -----
    Each row is refined on its own (its numbers do not depend on the other rows), so within a
    :func:`remembering` scope for ``unsafe`` the distinct rows refined are kept and looked up,
    byte for byte; outside one, nothing is kept.
    """
    P = np.atleast_2d(np.asarray(P, dtype=float))
    m, n = P.shape
    scope = _MEMO.get()
    if scope is not None and scope[0] is unsafe:
        _, capacity, memo = scope
    else:
        capacity, memo = 0, {}
    slots = {}                      # row bytes -> the rows of P with them, for the rows not kept
    got = [None] * m
    for r in range(m):
        key = P[r].tobytes()
        got[r] = memo.get(key)
        if got[r] is None:
            slots.setdefault(key, []).append(r)
    if slots:
        first = [rows[0] for rows in slots.values()]
        v, f, meth, smp = _refine(unsafe, P[first])
        if len(memo) + len(first) > capacity:
            memo.clear()
        for q, key in enumerate(slots):
            entry = (float(v[q]), f[q].copy(), _METHODS.index(meth[q]), float(smp[q]))
            if len(first) <= capacity:
                memo[key] = entry
            for r in slots[key]:
                got[r] = entry
    values = np.array([e[0] for e in got])
    feet = np.array([e[1] for e in got]).reshape(m, n)
    return values, feet, [_METHODS[e[2]] for e in got], np.array([e[3] for e in got])


def _refine(unsafe, P):
    """:func:`refine` of the rows of ``P``, computed."""
    m, n = P.shape
    samples = boundary_samples(unsafe)
    k = min(STARTS, len(samples))
    ds, J = sample_tree(unsafe).query(P, k=k)
    ds, J = ds.reshape(m, k), J.reshape(m, k)
    sampled = ds[:, 0]
    values = sampled.copy()
    feet = np.full((m, n), np.nan)
    methods = ["sampled"] * m
    good = np.flatnonzero(np.isfinite(sampled) & (J[:, 0] < len(samples)))
    feet[good] = samples[J[good, 0]]
    if len(good):
        Jg = np.where(J[good] < len(samples), J[good], J[good, :1])
        Pr = np.repeat(P[good], k, axis=0)
        Y = _newton(unsafe, Pr, samples[Jg.reshape(-1)])
        d, G, _, inside = _level_parts(unsafe, Y)
        with np.errstate(all="ignore"):
            dist = np.linalg.norm(Y - Pr, axis=1)
        dist = np.where(_kkt_ok(Pr, Y, d, G, inside), dist, np.inf).reshape(len(good), k)
        j = np.argmin(dist, axis=1)
        best = dist[np.arange(len(good)), j]
        Yb = Y.reshape(len(good), k, n)[np.arange(len(good)), j]
        # a KKT point farther than the nearest sample is not the nearest point of dD
        limit = sampled[good] + LEVEL_TOL * np.maximum(1.0, sampled[good])
        for q, i in enumerate(good):
            if best[q] <= limit[q]:
                values[i], feet[i], methods[i] = best[q], Yb[q], "refined"
                continue
            y = _slsqp(unsafe, P[i], samples[J[i, 0]])
            if y is None:
                continue
            y2 = _newton(unsafe, P[i:i + 1], y[None, :])
            d2, G2, _, in2 = _level_parts(unsafe, y2)
            r2 = float(np.linalg.norm(y2[0] - P[i]))
            if _kkt_ok(P[i:i + 1], y2, d2, G2, in2)[0] and r2 <= limit[q]:
                values[i], feet[i], methods[i] = r2, y2[0], "refined"
            elif float(np.linalg.norm(y - P[i])) < sampled[i]:
                values[i], feet[i], methods[i] = float(np.linalg.norm(y - P[i])), y, "approximate"
    values = np.where(unsafe.contains(P), -values, values)
    return values, feet, methods, sampled


def boundary_distance(unsafe, point):
    """The signed distance of ``point`` to ``dD``, exact up to rounding, and how it was obtained.

    Parameters
    ----------
    unsafe : ssmc.barrier.UnsafeSet
        The unsafe set ``D = {x in X : d(x) < 0}``.
    point : array_like, shape (n,)
        A finite state.

    Returns
    -------
    BoundaryDistance
        ``(value, foot, method, sampled)``: the signed distance (negative inside ``D``), the
        point of ``dD`` it is measured to, ``"refined"``, ``"approximate"`` or ``"sampled"``
        (see :class:`BoundaryDistance`) and the distance to the nearest boundary sample.

    Notes
    -----
    The nearest point ``y`` of ``dD = {d = 0}`` to ``p`` satisfies the KKT system
    ``y - p + mu grad d(y) = 0``, ``d(y) = 0``.  It is solved by Newton's method (with the
    Hessian of ``d``, steps halved until the residual decreases and the iterate stays in ``X``)
    from each of the :data:`STARTS` boundary samples nearest ``p``.  A final iterate is a KKT
    point when

    * ``|d(y)| <= LEVEL_TOL ||grad d(y)|| max(1, ||y||)`` (:data:`LEVEL_TOL` ``= 1e-12``), and
    * the tangential part of ``y - p`` (orthogonal to ``grad d(y)``) is at most
      ``TANGENT_TOL ||y - p|| + LEVEL_TOL max(1, ||p||)`` (:data:`TANGENT_TOL` ``= 1e-9``),

    and ``y`` is in ``X``.  The value is the distance to the nearest such point, taken only if
    it is not larger than the distance to the nearest sample by more than rounding
    (``LEVEL_TOL max(1, sampled)``; a farther KKT point is not the nearest point of ``dD``).
    Newton is run to the rounding floor, so the value does not depend on which sample started
    it (within ``1e-12`` relative, ``tests/library/test_margin_exact.py``).  Only when no start gives
    such a point, SLSQP from the nearest sample is tried (its ``success`` flag is not used: it
    often stops on its iteration limit at a converged point; the KKT check decides, after a
    Newton polish), and failing that the sampled distance is returned; ``method`` says which.
    """
    p = np.asarray(point, dtype=float).reshape(-1)
    v, feet, methods, sampled = refine(unsafe, p[None, :])
    return BoundaryDistance(float(v[0]), feet[0], methods[0], float(sampled[0]))


def project_to_boundary(unsafe, point, start):
    """The point of ``dD`` nearest ``point``, by Newton's method on the KKT system from the
    sample ``start`` (see :func:`boundary_distance` for the tolerances); SLSQP if Newton does
    not reach a KKT point, and ``start`` itself if neither does.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    point : array_like
        The point, n numbers.
    start : array_like
        A sample of ``dD`` to start from.

    Returns
    -------
    numpy.ndarray
        The foot, shape (n,).
    """
    p = np.asarray(point, dtype=float).reshape(1, -1)
    s = np.asarray(start, dtype=float).reshape(1, -1)
    y = _newton(unsafe, p, s)
    d, G, _, inside = _level_parts(unsafe, y)
    if _kkt_ok(p, y, d, G, inside)[0]:
        return y[0]
    y = _slsqp(unsafe, p[0], s[0])
    return s[0].copy() if y is None else y
