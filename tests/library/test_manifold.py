"""The safe sliding manifold (ssmc.manifold): sigma, g0, the set F, eta, Assumption 2.

Example 2: sigma = x1 + 2 x2 outside X, g0 = 2 there; eta = 16.0156 from the crossings
(2, -1) and (1, -0.5) of {sigma = 0} with dX; sigma(x0) for the paper's three x0.
FINDINGS tested here: g0 vanishes at a point of X \\ F (closed form x* = (2 - sqrt(1 - 1/(ln
1000 - 1)), 0)), and {sigma = 0} has a second piece in X \\ F (Assumption 2 fails for the paper's
eta).  Example 3: g0 = [[1, -x1 sin x3 + x2 cos x3], [0, 1]] outside X, det g0 = 1.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

from ssmc import manifold_checks, zero_set
from ssmc.manifold import SafeManifold

E4 = math.exp(-4.0)


# ============================================================================= Example 2
def test_example2_outer_sigma_and_g0(ex2):
    x1, x2 = ex2.states
    assert sp.simplify(ex2.manifold.sigma.outer[0, 0] - (x1 + 2 * x2)) == 0
    assert ex2.manifold.g0.outer == sp.Matrix([[2]])
    assert ex2.manifold.F_kind == "eta"


@pytest.mark.parametrize("x0, sigma0", [((3.5, 1.5), 6.5), ((2.0, 1.0), 4.0), ((2.5, 1.25), 5.0)])
def test_example2_sigma_at_paper_initial_conditions(ex2, x0, sigma0):
    s = ex2.manifold.sigma_at(x0)
    assert s.shape == (1,)
    assert s[0] == pytest.approx(sigma0, abs=1e-14)


def test_example2_paper_alpha_vs_sigma0_over_2(ex2):
    """The paper says alpha = sigma(0)/2 for all three; for (3.5, 1.5) it prints 3, not 3.25."""
    alphas = {(3.5, 1.5): 3.0, (2.0, 1.0): 2.0, (2.5, 1.25): 2.5}
    for x0, alpha in alphas.items():
        half = ex2.manifold.sigma_at(x0)[0] / 2
        phi = ex2.transients[x0]
        assert phi.a[0] == alpha and phi.b[0] == alpha
        if x0 == (3.5, 1.5):
            assert half == pytest.approx(3.25, abs=1e-14)
            assert half != pytest.approx(alpha)
        else:
            assert half == pytest.approx(alpha, abs=1e-14)


def test_example2_eta_from_crossings(ex2):
    info = ex2.manifold.eta_from_crossings()
    assert info["eta"] == pytest.approx(1000 * E4 - 2.3, abs=1e-12)
    assert info["eta"] == pytest.approx(16.0156, abs=5e-5)
    assert ex2.manifold.eta == info["eta"]
    pts = {tuple(np.round(p, 9)) for p in info["points"]}
    assert pts == {(2.0, -1.0), (1.0, -0.5)}
    order = [tuple(np.round(p, 9)) for p in info["points"]]
    assert order[0] == (2.0, -1.0)
    np.testing.assert_allclose(info["W0"], [2.3 - 1000 * E4, 0.05 - 1000 * E4], atol=1e-12)
    np.testing.assert_allclose(info["W0"], [-16.0156, -18.2656], atol=5e-5)
    # the crossings are zeros of the outer sigma, x1 = -2 x2
    for p in info["points"]:
        assert p[0] + 2 * p[1] == pytest.approx(0.0, abs=1e-10)


def test_example2_F_membership(ex2):
    M = ex2.manifold
    D = ex2.energy.cbf.unsafe
    # D subset D0 subset F; the origin and the outside of X are not in F
    bd = D.boundary_points(400)
    inner = D.center + 0.999 * (bd - D.center)
    assert np.all(M.F_contains(inner))
    assert not M.F_contains(np.zeros(2))
    assert not np.any(M.F_contains(np.array([[2.0, 1.0], [3.5, 1.5], [0.5, 0.0], [2.0, -1.0]])))
    # inside X, F is exactly {W0 > -eta}
    rng = np.random.default_rng(11)
    pts = rng.uniform([1, -1], [3, 1], size=(2000, 2))
    W = ex2.energy.numeric("W0")(pts)
    np.testing.assert_array_equal(M.F_contains(pts), W > -M.eta)
    assert 0 < np.mean(M.F_contains(pts)) < 1


def test_example2_F_variants(ex2):
    e = ex2.energy
    M_X = SafeManifold(e, F="X")
    M_D0 = SafeManifold(e, F="D0")
    M_num = SafeManifold(e, F=17.5)
    assert M_X.eta is None and M_D0.eta is None and M_num.eta == 17.5
    p = np.array([[1.05, 0.0], [2.0, 0.0], [2.0, 0.95], [0.0, 0.0]])
    W = e.numeric("W0")(p)
    np.testing.assert_array_equal(M_X.F_contains(p), [True, True, True, False])
    np.testing.assert_array_equal(M_D0.F_contains(p), (W > 0) & [True, True, True, False])
    np.testing.assert_array_equal(M_num.F_contains(p), (W > -17.5) & [True, True, True, False])


def test_example2_jacobian_matches_finite_differences(ex2, rng_points):
    M = ex2.manifold
    pts = np.vstack([rng_points([[1.1, 2.9], [-0.9, 0.9]], 20, seed=12), rng_points([[-4, 0.9], [-4, 4]], 20, seed=13)])
    S, J = M.numeric("sigma"), M.numeric("jacobian")
    h = 1e-6
    for p in pts:
        fd = np.array([(S(p + h * e) - S(p - h * e)).reshape(-1)[0] / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(J(p).reshape(-1), fd, rtol=1e-5, atol=1e-5)


def test_example2_g0_is_singular_in_X_minus_F(ex2):
    """FINDING: the paper assumes g0 non-singular for all x; in Example 2 it vanishes in X \\ F.

    On x2 = 0, g0 = d sigma/dx2 = 2 - 2000 exp(-h(x1, 0)) with h(x1, 0) = 1 + 1/(1 - (x1-2)^2);
    it vanishes where h = ln 1000, i.e. at x* = (2 - sqrt(1 - 1/(ln 1000 - 1)), 0), where
    W0 = -16.83 < -eta, so x* lies in X \\ F.
    """
    M = ex2.manifold
    res = manifold_checks.g0_singularity(M)
    assert res["holds"] is False
    assert res["count"] > 0
    sing = res["singular_points"]
    assert np.all(ex2.energy.region.contains(sing)) and not np.any(M.F_contains(sing))
    assert np.all((sing[:, 0] > 1.05) & (sing[:, 0] < 1.13))      # a thin band near the left edge of X
    # the closed-form zero on x2 = 0
    xs = 2 - math.sqrt(1 - 1 / (math.log(1000) - 1))
    assert xs == pytest.approx(1.08856, abs=1e-5)
    g0 = M.numeric("g0")
    assert abs(float(g0(np.array([xs, 0.0])).reshape(-1)[0])) < 1e-10
    assert float(g0(np.array([xs - 0.01, 0.0])).reshape(-1)[0]) > 0
    assert float(g0(np.array([xs + 0.01, 0.0])).reshape(-1)[0]) < 0     # sign change: a true zero
    W = float(ex2.energy.numeric("W0")(np.array([xs, 0.0])))
    assert W == pytest.approx(xs ** 2 + 1000 * (1e-3 - E4) - 0.7, abs=1e-9)
    assert W < -M.eta
    assert not M.F_contains(np.array([xs, 0.0]))


def test_example2_g0_nonsingular_outside_X(ex2):
    res = manifold_checks.g0_singularity(ex2.manifold, bounds=[[-5, 0.99], [-5, 5]], k=201)
    assert res["holds"] is True
    assert res["min_abs_det"] == pytest.approx(2.0, abs=1e-14)


def _sigma_inner_ex2(x1, x2, lam=1000.0):
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    return x1 + 2 * x2 - 2 * lam * x2 * math.exp(-h) / (x2 ** 2 - 1) ** 2


def test_example2_assumption2_fails_for_paper_eta(ex2):
    """FINDING: {sigma = 0} has a second piece outside F, on the closed curve around D.

    At x1 = 1.095 the upper zero of sigma (x2 = 0.829) has W0 = -16.059 < -eta = -16.0156, so it
    lies in X \\ F, on the part of {sigma = 0} that surrounds D (x2 > 0), not on the branch
    through the origin (which enters X at (2, -1) and (1, -0.5)).  The grid check agrees.
    """
    M = ex2.manifold
    W = ex2.energy.numeric("W0")
    a = 1.095
    x2 = brentq(lambda y: _sigma_inner_ex2(a, y), 0.7, 0.95, xtol=1e-15)
    p = np.array([a, x2])
    assert x2 == pytest.approx(0.8294, abs=1e-3)
    assert abs(float(M.numeric("sigma")(p).reshape(-1)[0])) < 1e-9
    assert float(W(p)) < -M.eta - 0.04
    assert not M.F_contains(p) and ex2.energy.region.contains(p)
    # the same closed curve passes through F on both sides of this arc
    lo = brentq(lambda y: _sigma_inner_ex2(1.12, y), 0.7, 0.99, xtol=1e-15)
    assert M.F_contains(np.array([1.12, lo]))
    c = manifold_checks.connectivity(M)
    assert c["contains_origin"] is True
    assert c["connected"] is False
    assert c["components"] >= 2
    assert max(c["sizes"]) > 50 * sorted(c["sizes"])[-2]     # the extra pieces are small


@pytest.mark.parametrize("eta", [15.5, 16.3, 17.0])
def test_example2_assumption2_fails_for_other_eta_too(ex2, eta):
    """FINDING: no eta repairs it on the grid.  A smaller eta leaves more of the closed curve
    around D outside F; a larger one (eta > 16.0156 = -W0(2, -1)) cuts the origin's branch at
    the crossing (2, -1), separating the ray {x1 = -2 x2, x1 >= 2}."""
    c = manifold_checks.connectivity(SafeManifold(ex2.energy, F=eta))
    assert c["contains_origin"] is True
    assert c["connected"] is False and c["components"] >= 2


def test_example2_assumption2_with_F_equal_X_gives_two_rays(ex2):
    """F = X (the paper's F_r of the remark on dropping Assumption 2): outside X, sigma = x1 + 2 x2,
    so S_sf is the line x1 = -2 x2 minus its open segment in X -- two disjoint rays."""
    c = manifold_checks.connectivity(SafeManifold(ex2.energy, F="X"))
    assert c["components"] == 2 and c["contains_origin"] is True and c["connected"] is False


def test_minimise_on_arc_closed_form(ex2):
    """On the origin's arc of S_sf, outside X the line x1 = -2 x2: the nearest point to
    p = (-1, 3) is its projection (-2, 1), at squared distance 5; the bounded minimiser finds it
    between the vertices, and never above the best vertex."""
    M = ex2.manifold
    arc = next(a for a in zero_set.zero_set_arcs(M) if a["contains_origin"])
    p = np.array([-1.0, 3.0])
    d = np.array([-2.0, 1.0]) / math.sqrt(5)
    assert np.allclose((p @ d) * d, [-2.0, 1.0])                          # the projection
    res = zero_set.minimise_on_arc(M, arc, lambda P: np.sum((np.asarray(P) - p) ** 2, axis=1))
    assert res["value"] == pytest.approx(5.0, abs=1e-10)
    assert np.allclose(res["point"], [-2.0, 1.0], atol=1e-6)
    assert res["value"] <= res["min_sampled"] + 1e-15
    assert abs(float(M.sigma_at(res["point"])[0])) < 1e-12                  # on {sigma = 0}
    # it is the maximum of -fun, and the arc may be given as a bare polyline
    hi = zero_set.maximise_on_arc(M, arc["points"], lambda P: -np.sum((np.asarray(P) - p) ** 2, axis=1))
    assert hi["value"] == pytest.approx(-res["value"], abs=1e-12)


# ============================================================================= Example 3
def test_example3_outer_g0_closed_form(ex3):
    x1, x2, x3 = ex3.states
    expected = sp.Matrix([[1, -x1 * sp.sin(x3) + x2 * sp.cos(x3)], [0, 1]])
    diff = (ex3.manifold.g0.outer - expected).applyfunc(sp.simplify)
    assert diff == sp.zeros(2, 2)
    assert sp.simplify(ex3.manifold.g0.outer.det()) == 1


def test_example3_outer_sigma_is_grad_V_dot_g(ex3):
    x1, x2, x3 = ex3.states
    expected = sp.Matrix([x1 * sp.cos(x3) + x2 * sp.sin(x3), x3])
    assert (ex3.manifold.sigma.outer - expected).applyfunc(sp.simplify) == sp.zeros(2, 1)
    # {grad V . g = 0} = {x1 = x3 = 0} (x2 free): it misses X entirely, so F = X works
    sol = sp.solve(list(expected.subs(x3, 0)) + [x3], [x1, x3], dict=True)
    assert sol == [{x1: 0, x3: 0}]
    assert ex3.manifold.F_kind == "X"


def test_example3_g0_invertible(ex3):
    res = manifold_checks.g0_singularity(ex3.manifold)
    assert res["holds"] is True and res["count"] == 0
    rng = np.random.default_rng(14)
    pts = rng.uniform(-5, 5, size=(3000, 3))
    pts = pts[~ex3.energy.region.contains(pts)]
    det = np.linalg.det(ex3.manifold.numeric("g0")(pts))
    np.testing.assert_allclose(det, 1.0, rtol=0, atol=1e-12)


def test_example3_sigma_at_x0_equals_phi0(ex3):
    x0 = (2.0, 2.5, math.pi)
    s = ex3.manifold.sigma_at(x0)
    np.testing.assert_allclose(s, [-2.0, math.pi], atol=1e-14)
    np.testing.assert_allclose(ex3.transients[x0](0.0), s, atol=1e-14)


def test_example3_assumption2_connected(ex3):
    c = manifold_checks.connectivity(ex3.manifold)
    assert c["connected"] is True and c["contains_origin"] is True and c["components"] == 1


def test_example3_F_is_X(ex3):
    M = ex3.manifold
    rng = np.random.default_rng(15)
    pts = rng.uniform(0, 4, size=(2000, 3))
    np.testing.assert_array_equal(M.F_contains(pts), ex3.energy.region.contains(pts))


def test_default_bounds_hold_X_and_origin(ex2, ex3):
    for ex in (ex2, ex3):
        b = ex.manifold.default_bounds()
        X = ex.energy.region.bounds_float()
        assert np.all(b[:, 0] < 0) and np.all(b[:, 1] > 0)
        assert np.all(b[:, 0] <= X[:, 0]) and np.all(b[:, 1] >= X[:, 1])


def test_example3_sigma_from_V_inside_X(ex3):
    """Example 3 builds sigma from the CLF (Remark 1): inside X it is grad V . g, not grad W0 . g.

    Outside X the two agree (B is constant there); inside X they differ, which is why the
    nominal control must use b = grad W0 . g rather than sigma (see test_simulate).
    """
    M = ex3.manifold
    assert M.sigma_from == "V"
    assert (M.sigma.inner - M.sigma.outer).applyfunc(sp.simplify) == sp.zeros(2, 1)
    x = np.array([1.8, 1.9, 2.3])                          # in X, outside D
    assert ex3.energy.region.contains(x) and not ex3.energy.cbf.unsafe.contains(x)
    gw = ex3.energy.numeric("grad")(x).reshape(-1)
    g = np.array([[math.cos(x[2]), 0], [math.sin(x[2]), 0], [0, 1]])
    b = gw @ g
    s = M.numeric("sigma")(x).reshape(-1)
    np.testing.assert_allclose(s, [x[0] * math.cos(x[2]) + x[1] * math.sin(x[2]), x[2]], rtol=1e-14)
    assert np.linalg.norm(b - s) > 1.0
    # outside X they coincide
    xo = np.array([0.5, -1.0, 0.3])
    np.testing.assert_allclose(ex3.energy.numeric("grad")(xo).reshape(-1) @ np.array(
        [[math.cos(0.3), 0], [math.sin(0.3), 0], [0, 1]]), M.numeric("sigma")(xo).reshape(-1), rtol=1e-14)


def test_example2_sigma_from_W0(ex2):
    assert ex2.manifold.sigma_from == "W0"
