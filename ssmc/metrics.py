"""Safety metrics: how close a trajectory comes to the unsafe set ``D``.

The *barrier margin* of a state is its signed Euclidean distance to ``dD``: positive outside
the closure of ``D``, negative (minus the depth) inside.  It is in state units, so it means the
same thing for both examples and for any CBF scaling.  ``dD`` is sampled by ray casting
(:meth:`ssmc.energy.UnsafeSet.boundary_points`); the closest sample is then refined by a
constrained least-distance problem, so the value does not depend on the sampling.
"""
from __future__ import annotations

import numpy as np
from scipy import optimize
from scipy.spatial import cKDTree


def _samples(unsafe):
    n = len(unsafe.states)
    return unsafe.boundary_points(4000 if n == 2 else 20000)


def _tree(unsafe):
    key = "kdtree"
    if key not in unsafe._cache:
        unsafe._cache[key] = cKDTree(_samples(unsafe))
    return unsafe._cache[key]


def project_to_boundary(unsafe, point, start):
    """The point of ``dD`` nearest ``point``, from the sample ``start`` (SLSQP)."""
    p = np.asarray(point, dtype=float)
    res = optimize.minimize(lambda y: float((y - p) @ (y - p)), start, jac=lambda y: 2 * (y - p),
                            method="SLSQP",
                            constraints=[{"type": "eq", "fun": lambda y: float(unsafe._fd(y)),
                                          "jac": lambda y: np.asarray(unsafe._grad(y), dtype=float)}],
                            options={"ftol": 1e-14, "maxiter": 200})
    y = res.x
    if res.success and abs(float(unsafe._fd(y))) < 1e-9 and unsafe.region.contains(y):
        return y
    return np.asarray(start, dtype=float)


def signed_distances(unsafe, points):
    """Signed distance of each row of ``points`` to ``dD`` (sample-based, not refined), taken
    :data:`CHUNK` rows at a time so that the working memory does not grow with the rows."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    out = np.empty(len(pts))
    for lo in range(0, len(pts), CHUNK):
        part = pts[lo:lo + CHUNK]
        dist, _ = _tree(unsafe).query(part)
        out[lo:lo + CHUNK] = np.where(unsafe.contains(part), -dist, dist)
    return out


#: Rows per chunk where a summary evaluates functions over a whole time series, so that its
#: working memory is bounded by a constant, not proportional to the run (see
#: :func:`ssmc.simulate.plan_records`).
CHUNK = 65536


def min_margin(unsafe, points):
    """The smallest barrier margin over ``points`` and the index where it occurs (refined).

    The rows are taken :data:`CHUNK` at a time, so the working memory does not grow with the
    number of rows."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    best, i = np.inf, 0
    for lo in range(0, len(pts), CHUNK):
        d = signed_distances(unsafe, pts[lo:lo + CHUNK])
        j = int(np.argmin(d))
        if d[j] < best or lo == 0:
            best, i = float(d[j]), lo + j
    samples = _samples(unsafe)
    _, j = _tree(unsafe).query(pts[i])
    if not np.isfinite(best) or j >= len(samples):   # so far away that the distance overflows
        return best, i
    y = project_to_boundary(unsafe, pts[i], samples[j])
    dist = float(np.linalg.norm(pts[i] - y))
    dist = min(dist, abs(best))
    return (-dist if unsafe.contains(pts[i]) else dist), i


def true_runs(mask):
    """Index pairs ``[(k, j), ...]`` of the maximal runs of ``True`` in ``mask`` (inclusive)."""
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
    """Intervals ``[(t_enter, t_exit), ...]`` during which the trajectory is inside ``D``."""
    inside = unsafe.contains(np.asarray(points, dtype=float))
    t = np.asarray(t, dtype=float)
    return [(float(t[k]), float(t[j])) for k, j in true_runs(inside)]


def tracking_error(trajectory):
    """``||sigma(t) - phi(t)||`` at each recorded sample of a trajectory."""
    return np.linalg.norm(np.asarray(trajectory.sigma) - np.asarray(trajectory.phi), axis=1)


def euler_band(manifold, trajectory, band_factor=4.0):
    """The band one Euler step can cross, ``band_factor * dt * ||g0(x)||_F * k(t)``, at each
    recorded sample.

    This is the band the loop itself uses for ``reach_time`` (:class:`ssmc.simulate.Summary`):
    with a fixed step the discontinuous control keeps ``||sigma - phi||`` of this order, not at
    0, and the sliding mode is lost where :func:`tracking_error` exceeds it.  ``||g0||_F`` is
    the Frobenius norm, as in the loop.
    """
    x = np.asarray(trajectory.x)
    g0 = manifold.numeric("g0")(x).reshape(len(x), -1)
    return band_factor * trajectory.summary.dt * np.linalg.norm(g0, axis=1) * np.asarray(trajectory.gain)



def sample_gap(unsafe):
    """The largest distance from a boundary sample to its nearest neighbour among the samples:
    a sampled distance to ``dD`` exceeds the refined one by about this much at most (dense
    samples of a smooth boundary), the slack :func:`ssmc.simulate.simulate` allows when it
    rules out stretches of a run by their sampled distances."""
    key = "sample_gap"
    if key not in unsafe._cache:
        d, _ = _tree(unsafe).query(_samples(unsafe), k=2)
        unsafe._cache[key] = float(d[:, 1].max())
    return unsafe._cache[key]
