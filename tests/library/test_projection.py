"""The one Newton projection onto a zero set (ssmc.projection.project_to_zero_set).

Its options reproduce, bit for bit, the three projections it replaced (each re-implemented
here as it was written): the Gauss-Newton of the crossings, the seeds and the zeros of the
checks (``step="pinv"``), the traced vertices of ``{sigma = 0}`` (``step="gradient"``) and the
single points of an arc (``step="gradient-point"``), on points of both examples.
"""
from __future__ import annotations

import numpy as np
import pytest

from ssmc import examples
from ssmc.errors import SSMCError
from ssmc.projection import project_to_zero_set

SEEDS = {"example2": np.array([[1.1, 0.7], [2.0, -1.0], [-1.0, 0.5], [0.3, 3.0], [3.5, 1.5], [1.09, 0.6]]),
         "example3": np.array([[1.0, 2.0, 0.5], [-1.0, 0.5, 2.0], [2.0, 2.5, 3.14], [0.5, -1.0, 1.0]])}


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _former_fd_jacobian(fun, x, h=1e-7):
    """``ssmc.symbolic._fd_jacobian`` as it was."""
    F0 = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
    J = np.empty((len(x), F0.shape[1], x.shape[1]))
    for j in range(x.shape[1]):
        xp = x.copy()
        step = h * np.maximum(1.0, np.abs(x[:, j]))
        xp[:, j] += step
        J[:, :, j] = (np.asarray(fun(xp), dtype=float).reshape(len(x), -1) - F0) / step[:, None]
    return J


def _former_gauss_newton(fun, jac, seeds, tol=1e-10, iters=30):
    """``ssmc.symbolic.project_to_zero_set`` as it was."""
    if jac is None:
        def jac(p):
            return _former_fd_jacobian(fun, p)
    x = np.array(seeds, dtype=float, copy=True)
    for _ in range(iters):
        F = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
        J = np.asarray(jac(x), dtype=float).reshape(len(x), F.shape[1], x.shape[1])
        ok = np.all(np.isfinite(F), axis=1) & np.all(np.isfinite(J), axis=(1, 2))
        x, F, J = x[ok], F[ok], J[ok]
        if len(x) == 0:
            return x
        step = np.einsum("kij,kj->ki", np.linalg.pinv(J), F)
        x = x - step
    F = np.asarray(fun(x), dtype=float).reshape(len(x), -1)
    return x[np.all(np.isfinite(F), axis=1) & (np.linalg.norm(F, axis=1) < tol)]


def _former_vertices(S, J, P, iters=30):
    """``SafeManifold._project_vertices`` as it was (``S``: (k,) values, ``J``: (k, n) gradients)."""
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


def _former_point(S, J, x, tol=1e-13, maxiter=50):
    """``SafeManifold.project_along_gradient`` as it was."""
    x = np.array(x, dtype=float)
    for _ in range(maxiter):
        s = float(S(x).reshape(-1)[0])
        g = J(x).reshape(-1)
        if abs(s) <= tol * max(1.0, float(np.linalg.norm(g))):
            return x
        x = x - s * g / float(g @ g)
    raise SSMCError("no convergence")


def _scalar(name):
    """A scalar function of the example and its gradient: ``sigma`` (Example 2), its first
    component (Example 3, two inputs)."""
    m = examples.get(name).manifold
    S, J = m.numeric("sigma"), m.numeric("jacobian")
    n = len(m.states)
    return (lambda p: S(p).reshape(len(np.atleast_2d(p)), -1)[:, 0],
            lambda p: J(p).reshape(len(np.atleast_2d(p)), -1, n)[:, 0, :])


@pytest.mark.parametrize("name", ["example2", "example3"])
def test_pinv_is_the_former_gauss_newton(name):
    m = examples.get(name).manifold
    S, J = m.numeric("sigma"), m.numeric("jacobian")

    def fun(p):
        return S(p).reshape(len(p), -1)
    for jac in (lambda p: J(p), None):
        new = project_to_zero_set(fun, jac, SEEDS[name])
        assert len(new) > 0 and _same(new, _former_gauss_newton(fun, jac, SEEDS[name]))
    new = project_to_zero_set(fun, None, SEEDS[name], tol=1e-9, iters=7)
    assert _same(new, _former_gauss_newton(fun, None, SEEDS[name], tol=1e-9, iters=7))


@pytest.mark.parametrize("name", ["example2", "example3"])
def test_gradient_is_the_former_vertex_projection(name):
    S, J = _scalar(name)
    P = SEEDS[name]
    h = float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=1)))
    for iters in (30, 3):
        new = project_to_zero_set(S, J, P, tol=1e-13, iters=iters, step="gradient", stop="after", failed="restore",
                                  max_move=max(h, 1e-12))
        assert _same(new, _former_vertices(S, J, P, iters=iters))
    # a vertex the step would carry too far keeps its place
    short = project_to_zero_set(S, J, P, tol=1e-13, step="gradient", stop="after", failed="restore", max_move=1e-3)
    assert np.any(np.all(short == P, axis=1))


@pytest.mark.parametrize("name", ["example2", "example3"])
def test_gradient_point_is_the_former_point_projection(name):
    S, J = _scalar(name)
    for x in SEEDS[name]:
        try:
            old = _former_point(S, J, x)
        except SSMCError:
            with pytest.raises(SSMCError, match="no convergence"):
                project_to_zero_set(S, J, x[None, :], tol=1e-13, iters=50, step="gradient-point", stop="before",
                                    failed="raise")
            continue
        new = project_to_zero_set(S, J, x[None, :], tol=1e-13, iters=50, step="gradient-point", stop="before",
                                  failed="raise")[0]
        assert _same(new, old)


def test_raise_without_a_zero():
    def fun(p):  # x^2 + 1 has no real zero
        return (p[:, 0] ** 2 + 1.0)[:, None]

    def jac(p):
        return np.stack([2 * p[:, 0], 0 * p[:, 1]], axis=1)[:, None, :]
    with pytest.raises(SSMCError, match="no convergence"):
        project_to_zero_set(fun, jac, np.array([[0.3, 0.0]]), step="gradient-point", stop="before", failed="raise")
    with pytest.raises(SSMCError, match="step in"):
        project_to_zero_set(fun, jac, np.array([[0.3, 0.0]]), step="newton")


def test_project_to_zero_set_lands_on_circle():
    def fun(p):
        return (np.sum(p ** 2, axis=1) - 4.0)[:, None]

    def jac(p):
        return 2 * p[:, None, :]
    seeds = np.array([[1.0, 1.0], [3.0, 0.5], [-0.5, -2.5]])
    for j in (jac, None):
        out = project_to_zero_set(fun, j, seeds)
        assert len(out) == 3
        np.testing.assert_allclose(np.linalg.norm(out, axis=1), 2.0, rtol=0, atol=1e-9)


def test_project_to_zero_set_drops_unreachable_seeds():
    def fun(p):  # x^2 + 1 has no real zero
        return (p[:, 0] ** 2 + 1.0)[:, None]
    out = project_to_zero_set(fun, None, np.array([[0.3, 0.0], [2.0, 1.0]]), iters=10)
    assert len(out) == 0
