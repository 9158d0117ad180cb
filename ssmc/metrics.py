"""Safety metrics: how close a trajectory comes to the unsafe set ``D``.

The *barrier margin* of a state is its signed Euclidean distance to ``dD``: positive outside
the closure of ``D``, negative (minus the depth) inside.  It is in state units, so it means the
same thing for both examples and for any CBF scaling.  A sampled distance (the nearest boundary
sample, :func:`signed_distances`) bounds it within :func:`sample_gap`; the exact one is
:func:`ssmc.distance.boundary_distance`.  This module holds the margins of a run built on them:
the smallest over its steps (:func:`min_margin`) and over the Euler polygon between them
(:func:`polygon_minimum`, :func:`polygon_entry`), and the book's per-run measures (time inside
``D``, tracking error, the Euler band).
"""
from __future__ import annotations

import numpy as np

from .distance import boundary_distance, boundary_samples, derived, refine, sample_tree
from .errors import SSMCError

#: Points refined together (the Newton batch holds ``STARTS`` times as many systems).
BATCH = 128

#: Rows :func:`min_margin` refines in its first round (then twice as many each round, up to
#: :data:`BATCH`): a few refined rows spread over a stretch of a run rule out most of it.
FIRST_BATCH = 16


def signed_distances(unsafe, points):
    """Signed distance of each row of ``points`` to ``dD`` (sample-based, not refined), taken
    :data:`CHUNK` rows at a time so that the working memory does not grow with the rows.

    A sampled distance is never below the exact one (the samples lie on ``dD``) and exceeds it
    by about :func:`sample_gap` at most.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    points : array_like
        Shape (k, n) (one point is taken as one row).

    Returns
    -------
    numpy.ndarray
        Shape (k,): the distance to the nearest boundary sample, negative inside ``D``.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    out = np.empty(len(pts))
    for lo in range(0, len(pts), CHUNK):
        part = pts[lo:lo + CHUNK]
        dist, _ = sample_tree(unsafe).query(part)
        out[lo:lo + CHUNK] = np.where(unsafe.contains(part), -dist, dist)
    return out


#: Rows per chunk where a summary evaluates functions over a whole time series, so that its
#: working memory is bounded by a constant, not proportional to the run (see
#: :func:`ssmc.records.plan_records`).
CHUNK = 65536


def min_margin(unsafe, points):
    """The smallest barrier margin over the rows of ``points`` and the row where it occurs.

    Parameters
    ----------
    unsafe : ssmc.barrier.UnsafeSet
        The unsafe set.
    points : array_like, shape (rows, n)
        Finite states.

    Returns
    -------
    value : float
        The smallest signed distance to ``dD`` (negative inside ``D``), exact up to rounding
        where :func:`ssmc.distance.boundary_distance` refines it: ``boundary_distance(unsafe, points[index])``
        returns the same value and says how it was obtained (its ``method``).
    index : int
        The first row where it occurs.

    Notes
    -----
    Not only the row nearest the samples is refined: a row's exact signed distance lies within
    :func:`sample_gap` of its sampled one (:func:`margin_bounds`), so only the rows whose lower
    bound is not above the smallest upper bound, and then not above the smallest refined value
    found so far, can hold the minimum.  They are refined in rounds of :data:`FIRST_BATCH`,
    then twice as many up to :data:`BATCH` rows: the most promising (the smallest sampled
    distance) and the others spread evenly over the rows, in order.  The exact signed distance is 1-Lipschitz, so a refined value ``v`` at ``p`` bounds
    it below by ``v - ||q - p||`` at every other row ``q``: a row that this bound (from the
    nearest refined rows of each batch) puts above the smallest value found is not refined.
    Along a run the rows far from its closest approach are ruled out by a few refined rows
    near them, so the refinements gather where the minimum can be (the search is sized by the
    need, not by the rows within the sample gap).  The rows are taken :data:`CHUNK` at a time,
    so the working memory does not grow with the number of rows.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    best, i = np.inf, None          # the smallest refined value so far and its row
    s_best, s_i = np.inf, 0         # the smallest sampled value (for rows too far to refine)
    for lo in range(0, len(pts), CHUNK):
        part = pts[lo:lo + CHUNK]
        sd = signed_distances(unsafe, part)
        j = int(np.argmin(sd))
        if sd[j] < s_best or lo == 0:
            s_best, s_i = float(sd[j]), lo + j
        if not np.isfinite(sd[j]):
            continue
        # the exact margin is at most the upper bound at the smallest sampled value (the bounds
        # grow with it); only the rows whose lower bound is not above that are refined
        bound = min(best, float(margin_bounds(unsafe, sd[j:j + 1])[1][0]))
        _, best, i = _search(unsafe, part, sd, bound, lo, best, i)
    if i is None:                    # no row close enough to refine (the distance overflows)
        return s_best, s_i
    return boundary_distance(unsafe, pts[i]).value, i


def lower_bounds(unsafe, points, sampled, target):
    """Lower bounds of the exact signed distances to ``dD`` of the rows of ``points``, refined
    where they could be below ``target`` and below the smallest distance of the rows.

    The search of :func:`min_margin` below ``target``: every row whose bound (from its sampled
    distance, :func:`margin_bounds`, or from the refined values of the rows near it, the exact
    signed distance being 1-Lipschitz) is not above ``target`` nor above the smallest exact
    value found among the rows is refined, and its bound is then its exact value.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    points : array_like
        Shape (k, n).
    sampled : array_like
        Their sampled signed distances (:func:`signed_distances`), shape (k,).
    target : float
        Rows whose bound is above it are not refined (``-inf``: none is, and the bounds are
        those of :func:`margin_bounds`).

    Returns
    -------
    numpy.ndarray
        Shape (k,): a lower bound of each row's exact signed distance; the exact value (as
        :func:`ssmc.distance.boundary_distance` gives it, method ``"refined"``) at the rows
        refined, and above ``min(target, smallest exact value of the rows)`` at the others
        (or their sampled lower bound, where they were not refined to ``"refined"``).

    Raises
    ------
    SSMCError
        When ``sampled`` does not have one value per row of ``points``.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    sd = np.asarray(sampled, dtype=float).reshape(-1)
    if len(sd) != len(pts):
        raise SSMCError(f"lower_bounds: {len(pts)} points but {len(sd)} sampled distances")
    out = np.empty(len(pts))
    best, i = np.inf, None
    for lo in range(0, len(pts), CHUNK):
        out[lo:lo + CHUNK], best, i = _search(unsafe, pts[lo:lo + CHUNK], sd[lo:lo + CHUNK], min(float(target), best),
                                              lo, best, i)
    return out


def _search(unsafe, part, sd, bound, lo, best, i):
    """Refine the rows of ``part`` (sampled distances ``sd``, numbered from ``lo``) whose lower
    bound is not above ``bound`` nor above the smallest value found (see :func:`min_margin`).
    Returns the lower bounds of all rows (the exact values where refined), and the smallest
    value with its first row, starting from ``best``, ``i``."""
    low_all = np.array(margin_bounds(unsafe, sd)[0], dtype=float)
    bound = min(bound, best)
    cand = np.flatnonzero(low_all <= bound)                      # in row order
    low = low_all[cand]
    size = FIRST_BATCH
    while True:
        keep = low <= bound
        cand, low = cand[keep], low[keep]
        if not len(cand):
            break
        # the most promising row and rows spread evenly over the others, more at every round
        take = np.unique(np.append(np.linspace(0, len(cand) - 1, min(size - 1, len(cand))).round().astype(int),
                                   np.argmin(sd[cand])))
        size = min(BATCH, 2 * size)
        batch = cand[take]
        v, _, methods, _ = refine(unsafe, part[batch])
        for r, val in zip(batch, v):
            if val < best or (val == best and lo + int(r) < i):
                best, i = float(val), lo + int(r)
        bound = min(bound, best)
        exact = np.array([m == "refined" for m in methods], dtype=bool)
        low_all[batch[exact]] = v[exact]
        rest = np.ones(len(cand), dtype=bool)
        rest[take] = False
        cand, low = cand[rest], low[rest]
        low = np.maximum(low, _lipschitz_bounds(part[batch], v, methods, part[cand], bound))
        low_all[cand] = low
    return low_all, best, i


def _lipschitz_bounds(anchors, values, methods, rows, bound):
    """Lower bounds ``v - ||q - p||`` of the exact signed distances at ``rows`` from the refined
    values ``v`` at ``anchors`` (its four nearest within reach of ``bound``; ``-inf`` where none)."""
    ok = np.array([m == "refined" for m in methods], dtype=bool) & np.isfinite(values)
    out = np.full(len(rows), -np.inf)
    if not len(rows) or not ok.any():
        return out
    A, va = anchors[ok], np.asarray(values, dtype=float)[ok]
    reach = float(va.max()) - bound          # an anchor farther than this bounds nothing above ``bound``
    if not reach > 0:
        return out
    from scipy.spatial import cKDTree
    k = min(4, len(A))
    dist, J = cKDTree(A).query(rows, k=k, distance_upper_bound=reach)
    dist, J = dist.reshape(len(rows), k), J.reshape(len(rows), k)
    found = J < len(A)
    return np.max(np.where(found, va[np.where(found, J, 0)] - dist, -np.inf), axis=1)


def margin_bounds(unsafe, sampled):
    """Bounds ``(lower, upper)`` of the exact signed distances to ``dD`` of points whose sampled
    ones (:func:`signed_distances`) are ``sampled``.

    The samples lie on ``dD``, so a sampled distance is never below the exact one, and it
    exceeds it by :func:`sample_gap` at most: outside ``D`` the exact value is in
    ``[sampled - gap, sampled]``, inside in ``[sampled, min(sampled + gap, 0)]``.  A point whose
    lower bound is above a known margin cannot hold a smaller one (:func:`min_margin` refines
    only the others).

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    sampled : array_like
        The sampled signed distances.

    Returns
    -------
    lower, upper : numpy.ndarray
        The bounds, one per point.
    """
    sd = np.asarray(sampled, dtype=float)
    gap = sample_gap(unsafe)
    return np.where(sd > 0, sd - gap, sd), np.where(sd > 0, sd, np.minimum(sd + gap, 0.0))


def true_runs(mask):
    """Index pairs ``[(k, j), ...]`` of the maximal runs of ``True`` in ``mask`` (inclusive).

    Parameters
    ----------
    mask : array_like of bool
        One dimension.

    Returns
    -------
    list of tuple of int
    """
    m = np.asarray(mask, dtype=bool)
    out = []
    k = 0
    while k < len(m):
        if m[k]:
            j = k
            while j + 1 < len(m) and m[j + 1]:
                j += 1
            out.append((k, j))
            k = j + 1
        else:
            k += 1
    return out


def time_inside(unsafe, t, points):
    """Intervals ``[(t_enter, t_exit), ...]`` during which the trajectory is inside ``D``.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    t : array_like
        The recorded times.
    points : array_like
        The recorded states, one row per time.

    Returns
    -------
    list of tuple of float
        The first and last recorded times of each stretch of samples inside ``D``.
    """
    inside = unsafe.contains(np.asarray(points, dtype=float))
    t = np.asarray(t, dtype=float)
    return [(float(t[k]), float(t[j])) for k, j in true_runs(inside)]


def tracking_error(trajectory):
    """``||sigma(t) - phi(t)||`` at each recorded sample of a trajectory.

    Parameters
    ----------
    trajectory : Trajectory
        The run.

    Returns
    -------
    numpy.ndarray
        One value per recorded sample.
    """
    return np.linalg.norm(np.asarray(trajectory.sigma) - np.asarray(trajectory.phi), axis=1)


def euler_band(manifold, trajectory, band_factor=4.0):
    """The band one Euler step can cross, ``band_factor * dt * ||g0(x)||_F * k(t)``, at each
    recorded sample.

    This is the band the loop itself uses for ``reach_time`` (:class:`ssmc.trajectory.Summary`):
    with a fixed step the discontinuous control keeps ``||sigma - phi||`` of this order, not at
    0, and the sliding mode is lost where :func:`tracking_error` exceeds it.  ``||g0||_F`` is
    the Frobenius norm, as in the loop.

    Parameters
    ----------
    manifold : SafeManifold
        The design (its ``g0``).
    trajectory : Trajectory
        The run (its states, gain ``k(t)`` and ``dt``).
    band_factor : float, optional
        The width in units of one step's reach (default 4, the loop's).

    Returns
    -------
    numpy.ndarray
        One value per recorded sample.
    """
    x = np.asarray(trajectory.x)
    g0 = manifold.numeric("g0")(x).reshape(len(x), -1)
    return band_factor * trajectory.summary.dt * np.linalg.norm(g0, axis=1) * np.asarray(trajectory.gain)



def sample_gap(unsafe):
    """How far a point of ``dD`` can be from its nearest boundary sample, about: the longest edge
    between a sample and its neighbours *in direction* from the center of the ray casting (the
    two adjacent rays in the plane, the ``2n`` nearest directions in ``n`` dimensions).  A
    sampled distance to ``dD`` exceeds the refined one by about this much at most, the slack
    :func:`min_margin` and :func:`ssmc.simulation.simulate` allow when they rule out points by
    their sampled distances.

    The neighbours are taken in direction, not in space: across a thin wall the nearest sample
    is on the other face, a few wall widths away, while the samples along the face, near its
    tip, are far apart (the rays meet the tip at grazing angles).

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.

    Returns
    -------
    float
        Computed once per unsafe set; never below the distance of a sample to its nearest other
        sample.
    """
    key = "sample_gap"
    if key not in derived(unsafe):
        S = boundary_samples(unsafe)
        n = S.shape[1]
        U = S - np.asarray(unsafe.center, dtype=float)[None, :]
        with np.errstate(all="ignore"):
            U = U / np.linalg.norm(U, axis=1, keepdims=True)
        U = np.where(np.isfinite(U), U, 0.0)
        k = min(len(S), 3 if n <= 2 else 2 * n + 1)
        from scipy.spatial import cKDTree
        _, J = cKDTree(U).query(U, k=k)
        edges = np.linalg.norm(S[:, None, :] - S[np.asarray(J)[:, 1:]], axis=2)
        d, _ = sample_tree(unsafe).query(S, k=2)
        derived(unsafe)[key] = float(max(np.max(edges), np.max(d[:, 1])))
    return derived(unsafe)[key]


# --- the Euler polygon between its vertices ------------------------------------------------
#
# The Euler solution is the polygon through the steps, so a run's margin is the minimum of the
# signed distance sd over its segments, not over its vertices, and a segment whose two ends
# lie outside D can still cross it (a wall thinner than one step).  Two bounds of sd on a
# piece [p0, p1] of a segment, from the exact values v0, v1 and feet y0, y1 at its ends
# (w = |p1 - p0|, p(t) = p0 + t (p1 - p0)):
#
# * Lipschitz: sd is 1-Lipschitz, so sd >= (v0 + v1 - w) / 2 on the piece;
# * concavity: for any set S, dist(p, S)^2 - |p|^2 = min_{y in S} (|y|^2 - 2 p.y) is concave
#   in p, so along the piece  dist^2 >= (1 - t) v0^2 + t v1^2 - t (1 - t) w^2 =: q(t).  With
#   both ends outside D and min q > 0 the piece never meets the closure of D, and
#   sd >= sqrt(min q): short of the true minimum by about w^2 / (8 sd), second order;
# * the feet: |sd(p)| <= min(|p - y0|, |p - y1|) (both feet lie on dD), so where the piece may
#   be inside D, sd >= -max_t min(|p(t) - y0|, |p(t) - y1|), also second order.
#
# A branch and bound splits every piece whose lower bound is below the target at its midpoint,
# where sd is evaluated exactly (:func:`ssmc.distance.boundary_distance`'s refinement).


def exact_signed(unsafe, points):
    """The exact signed distances to ``dD`` of the rows of ``points`` and their feet (the points
    of ``dD`` they are measured to), :data:`BATCH` rows at a time.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    points : array_like
        Shape (k, n) (one point is taken as one row).

    Returns
    -------
    values : numpy.ndarray
        Shape (k,), negative inside ``D``.
    feet : numpy.ndarray
        Shape (k, n).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    values = np.empty(len(pts))
    feet = np.empty_like(pts)
    for lo in range(0, len(pts), BATCH):
        v, f, _, _ = refine(unsafe, pts[lo:lo + BATCH])
        values[lo:lo + BATCH], feet[lo:lo + BATCH] = v, f
    return values, feet


def piece_bounds(p0, p1, v0, v1, y0=None, y1=None):
    """Lower bounds of the signed distance on the pieces ``[p0, p1]`` (rows) from the exact
    values ``v0``, ``v1`` and feet ``y0``, ``y1`` at their ends, and whether each piece is
    proved to stay outside the closure of ``D`` (see the comment above).

    Without feet, ``v0`` and ``v1`` may be lower bounds of the values (both bounds only grow
    with them): the bounds of sampled distances (:func:`margin_bounds`), before any refinement.

    Parameters
    ----------
    p0, p1 : numpy.ndarray
        The pieces' ends, shape (k, n).
    v0, v1 : numpy.ndarray
        The signed distances at the ends (or lower bounds of them, without feet), shape (k,).
    y0, y1 : numpy.ndarray, optional
        The feet at the ends, shape (k, n).

    Returns
    -------
    lower : numpy.ndarray
        A lower bound of the signed distance on each piece.
    clear : numpy.ndarray of bool
        The pieces proved to stay outside the closure of ``D``.
    """
    d = p1 - p0
    w2 = np.einsum("ij,ij->i", d, d)
    w = np.sqrt(w2)
    with np.errstate(all="ignore"):
        lip = (v0 + v1 - w) / 2
        a0, a1 = v0 * v0, v1 * v1
        t = np.clip(np.where(w2 > 0, (w2 + a0 - a1) / (2 * w2), 0.0), 0.0, 1.0)
        q = (1 - t) * a0 + t * a1 - t * (1 - t) * w2
        clear = (v0 > 0) & (v1 > 0) & (q > 0)
        if y0 is None:
            ub = np.full(len(w), np.inf)
        else:
            # the feet: the largest of min(|p(t) - y0|, |p(t) - y1|) over t is at an end or where
            # the two distances are equal (|p - y0|^2 - |p - y1|^2 is affine in t)
            dy = y1 - y0
            c0 = 2 * np.einsum("ij,ij->i", p0, dy) + np.einsum("ij,ij->i", y0, y0) - np.einsum("ij,ij->i", y1, y1)
            c1 = 2 * np.einsum("ij,ij->i", d, dy)
            te = np.where(c1 != 0, -c0 / c1, -1.0)
            pe = p0 + np.clip(te, 0.0, 1.0)[:, None] * d
            at_eq = np.where((te > 0) & (te < 1), np.linalg.norm(pe - y0, axis=1), -np.inf)
            ub = np.maximum.reduce([np.minimum(np.abs(v0), np.linalg.norm(p0 - y1, axis=1)),
                                    np.minimum(np.abs(v1), np.linalg.norm(p1 - y0, axis=1)), at_eq])
            ub = np.where(np.isfinite(ub), ub, np.inf)
        lb = np.where(clear, np.sqrt(np.where(clear, q, 0.0)), -ub)
        lb = np.maximum(lb, np.where(np.isfinite(lip), lip, -np.inf))
    return lb, clear


#: Levels of bisection of a segment at most (its pieces are then 2**-60 of it).
MAX_LEVELS = 60

#: Pieces split per level at most, the most promising (lowest bound) first: a polygon that runs
#: along ``dD`` within rounding (a flat boundary, a state sliding on it) would otherwise double
#: its pieces at every level.  Beyond this many, the rest are left: they lie within their bound,
#: about ``1e-12``, of ``dD`` (the search has then split the rest 2**12 times).
MAX_PIECES = 4096


def _split(unsafe, pieces, keep):
    """Split the pieces ``keep`` at their midpoints: the exact distance and foot there, and the
    two halves (the arrays of ``pieces``: seg, s0, s1, p0, p1, v0, v1, y0, y1)."""
    seg, s0, s1, p0, p1, v0, v1, y0, y1 = (a[keep] for a in pieces)
    sm = (s0 + s1) / 2
    pm = (p0 + p1) / 2
    vm, ym = exact_signed(unsafe, pm)
    halves = tuple(np.concatenate(pair) for pair in
                   ((seg, seg), (s0, sm), (sm, s1), (p0, pm), (pm, p1), (v0, vm), (vm, v1), (y0, ym), (ym, y1)))
    return (seg, sm, pm, vm), halves


def _most_promising(keep, lb):
    """``keep`` limited to its :data:`MAX_PIECES` pieces of lowest bound ``lb``."""
    idx = np.flatnonzero(keep)
    if len(idx) <= MAX_PIECES:
        return keep
    out = np.zeros_like(keep)
    out[idx[np.argsort(lb[idx], kind="stable")[:MAX_PIECES]]] = True
    return out


def polygon_minimum(unsafe, A, B, vA, vB, fA, fB, best):
    """The smallest signed distance to ``dD`` over the segments ``[A[j], B[j]]``, if below
    ``best``: ``(value, j, s)`` with the point ``A[j] + s (B[j] - A[j])``, or ``None``.

    ``vA``, ``vB``, ``fA``, ``fB``: the exact signed distances and feet at the ends
    (:func:`exact_signed`).  A branch and bound on the bounds of :func:`piece_bounds`: a piece is
    split while its lower bound is below the best value found less ``1e-13 max(1, |best|)``;
    the value is then the minimum over the segments to that tolerance.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    A, B : array_like
        The segments' ends, shape (k, n).
    vA, vB, fA, fB : array_like
        As above.
    best : float
        The best (smallest) value known; only smaller ones are searched for.

    Returns
    -------
    tuple or None
        ``(value, j, s)``, or ``None`` when no point below ``best`` is found.
    """
    A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(B, dtype=float))
    S = len(A)
    pieces = (np.arange(S), np.zeros(S), np.ones(S), A, B, np.asarray(vA, dtype=float),
              np.asarray(vB, dtype=float), np.asarray(fA, dtype=float), np.asarray(fB, dtype=float))
    found = None
    for _ in range(MAX_LEVELS):
        if not len(pieces[0]):
            break
        lb, _ = piece_bounds(*pieces[3:])
        tol = 1e-13 * max(1.0, abs(best)) if np.isfinite(best) else 0.0
        w = np.linalg.norm(pieces[4] - pieces[3], axis=1)
        keep = (lb < best - tol) & (w > 1e-15 * np.maximum(1.0, np.linalg.norm(pieces[3], axis=1)))
        if not keep.any():
            break
        keep = _most_promising(keep, lb)
        (seg, sm, pm, vm), pieces = _split(unsafe, pieces, keep)
        i = int(np.argmin(vm))
        if vm[i] < best:
            best, found = float(vm[i]), (float(vm[i]), int(seg[i]), float(sm[i]))
    return found


def polygon_entry(unsafe, A, B, vA, vB, fA, fB):
    """The first point where the segments ``[A[j], B[j]]`` (in time order, both ends outside
    ``D``) cross into ``D``: ``(j, s)`` with the crossing ``A[j] + s (B[j] - A[j])``, or ``None``
    (no segment meets ``D``; one that only touches ``dD`` does not enter it).

    A branch and bound on :func:`piece_bounds`: every piece not proved outside the closure of
    ``D`` is split at its midpoint (where membership is tested) until it is ``1e-13`` of the
    segment; once a point inside ``D`` is found, only the pieces before it are kept.  The
    crossing is then the leftmost point found inside, within ``1e-13`` of the segment after the
    last point of the polygon proved outside (a piece that only touches ``dD`` ends at that
    width without a point inside).

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    A, B : array_like
        The segments' ends, shape (k, n), in time order.
    vA, vB, fA, fB : array_like
        The exact signed distances and feet at the ends (:func:`exact_signed`).

    Returns
    -------
    tuple or None
        ``(j, s)``, or ``None``.
    """
    A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(B, dtype=float))
    S = len(A)
    if not S:
        return None
    pieces = (np.arange(S), np.zeros(S), np.ones(S), A, B, np.asarray(vA, dtype=float),
              np.asarray(vB, dtype=float), np.asarray(fA, dtype=float), np.asarray(fB, dtype=float))
    first = None          # (j, s): the leftmost point found inside D, in the first such segment
    for _ in range(MAX_LEVELS):
        if not len(pieces[0]):
            break
        seg, s0, s1 = pieces[:3]
        _, clear = piece_bounds(*pieces[3:])
        keep = ~clear & (s1 - s0 > 1e-13)
        if first is not None:     # only what could come before the first point inside
            keep &= (seg < first[0]) | ((seg == first[0]) & (s0 < first[1]))
        if not keep.any():
            break
        keep = _most_promising(keep, piece_bounds(*pieces[3:])[0])
        (segm, sm, pm, vm), pieces = _split(unsafe, pieces, keep)
        for i in np.flatnonzero(np.asarray(unsafe.contains(pm), dtype=bool).reshape(-1)):
            cand = (int(segm[i]), float(sm[i]))
            if first is None or cand < first:
                first = cand
    return first


def input_measures(trajectory, tail=2.0):
    """What a run's input costs and how it chatters, and where its state ends up.

    The input ``u_k`` recorded at ``t_k`` is the one applied over ``[t_k, t_{k+1})`` (forward
    Euler), so the integral is the rectangle rule over the recorded steps; it is Euler's exact
    sum for a run recorded at every step (``record_every=1``), and an approximation otherwise.

    Parameters
    ----------
    trajectory : Trajectory
        A run of :func:`ssmc.simulate` (or any object with ``t`` (k,), ``x`` (k, n) and ``u``
        (k, m) or (k,) arrays, ``k >= 2``).
    tail : float, optional
        The ultimate bound is the largest ``||x||`` over the last ``tail`` seconds (default 2).

    Returns
    -------
    dict
        ``effort``: the integral of ``||u||^2 dt``, ``sum_k ||u_k||^2 (t_{k+1} - t_k)``;
        ``max_u``: the largest ``||u_k||``; ``total_variation``: ``sum_k ||u_{k+1} - u_k||``;
        ``sign_switches``: the number of sign changes of the components of ``u`` between
        consecutive recorded samples, zeros skipped, summed over the components;
        ``ultimate_bound``: the largest ``||x_k||`` with ``t_k >= t_end - tail``.

    Raises
    ------
    SSMCError
        For fewer than two samples, times that do not increase, arrays of other lengths or
        non-finite values, or a ``tail`` that is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> run = SimpleNamespace(t=np.array([0.0, 0.5, 1.0]), x=np.array([[2.0], [1.0], [0.5]]),
    ...                       u=np.array([1.0, -1.0, 3.0]))
    >>> m = input_measures(run, tail=0.5)
    >>> m["effort"], m["total_variation"], m["sign_switches"], m["ultimate_bound"]
    (1.0, 6.0, 2, 1.0)
    """
    t = np.asarray(trajectory.t, dtype=float).reshape(-1)
    k = len(t)
    u = np.asarray(trajectory.u, dtype=float).reshape(k, -1) if k else np.zeros((0, 1))
    x = np.asarray(trajectory.x, dtype=float).reshape(k, -1) if k else np.zeros((0, 1))
    if k < 2:
        raise SSMCError(f"trajectory: needs at least two samples, got {k}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise SSMCError("trajectory: the times must be finite and increasing")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(x))):
        raise SSMCError("trajectory: u and x must be finite")
    tail = float(tail)
    if not (np.isfinite(tail) and tail > 0):
        raise SSMCError(f"tail: expected a positive number of seconds, got {tail!r}")
    norm_u = np.sqrt(np.sum(u * u, axis=1))
    switches = 0
    for j in range(u.shape[1]):
        s = np.sign(u[:, j])
        s = s[s != 0]
        switches += int(np.count_nonzero(s[1:] != s[:-1]))
    du = np.diff(u, axis=0)
    last = t >= t[-1] - tail
    return {"effort": float(np.sum(norm_u[:-1] ** 2 * np.diff(t))),
            "max_u": float(norm_u.max()),
            "total_variation": float(np.sum(np.sqrt(np.sum(du * du, axis=1)))),
            "sign_switches": switches,
            "ultimate_bound": float(np.sqrt(np.sum(x[last] ** 2, axis=1)).max())}
