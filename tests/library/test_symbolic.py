"""The symbolic core and its numeric bridge (ssmc.symbolic, ssmc.systems.Region).

* the paper's closed-form sliding variable of Example 1 equals the one sympy derives;
* every numeric SplitFunction equals a direct sympy evaluation, inside and outside X;
* W0 (and what is built from it) is continuous across dX, as Assumption 1 (C^2) needs.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from ssmc.symbolic import Split, SplitFunction, lambdify_points
from ssmc.systems import Region

E4 = math.exp(-4.0)


def _paper_sigma_example1(ex2):
    """The paper's Example 1 formula for grad W0 . e2, typed from the LaTeX source."""
    x1, x2 = ex2.states
    lam = 1000
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    inner = x1 + 2 * x2 - 2 * lam * x2 * sp.exp(-h) / (x2 ** 2 - 1) ** 2
    outer = x1 + 2 * x2
    return inner, outer


def _sympy_eval(expr, states, point):
    """Evaluate a scalar or matrix sympy expression at ``point`` with 30-digit arithmetic."""
    subs = {s: sp.Float(repr(float(v)), 30) for s, v in zip(states, point)}
    if isinstance(expr, sp.MatrixBase):
        return np.array(expr.subs(subs).evalf(30).tolist(), dtype=float)
    return float(sp.sympify(expr).subs(subs).evalf(30))


# ----------------------------------------------------------------------------- Example 1 sigma
def test_paper_sigma_inner_equals_derived_symbolically(ex2):
    inner, _ = _paper_sigma_example1(ex2)
    derived = ex2.manifold.sigma.inner
    assert derived.shape == (1, 1)
    assert sp.simplify(derived[0, 0] - inner) == 0


def test_paper_sigma_outer_is_x1_plus_2x2(ex2):
    _, outer = _paper_sigma_example1(ex2)
    assert sp.simplify(ex2.manifold.sigma.outer[0, 0] - outer) == 0


def test_paper_sigma_matches_numeric_inside_X(ex2, rng_points):
    inner, _ = _paper_sigma_example1(ex2)
    f = sp.lambdify([ex2.states], inner, "numpy")
    pts = rng_points([[1, 3], [-1, 1]], 500, seed=1)
    pts = pts[ex2.energy.region.contains(pts)]
    assert len(pts) == 500
    ours = ex2.manifold.numeric("sigma")(pts).reshape(-1)
    paper = f(tuple(pts.T))
    np.testing.assert_allclose(ours, paper, rtol=1e-12, atol=1e-12)


def test_paper_sigma_matches_numeric_outside_X(ex2, rng_points):
    pts = rng_points([[-5, 5], [-5, 5]], 2000, seed=2)
    pts = pts[~ex2.energy.region.contains(pts)]
    ours = ex2.manifold.numeric("sigma")(pts).reshape(-1)
    np.testing.assert_allclose(ours, pts[:, 0] + 2 * pts[:, 1], rtol=0, atol=1e-12)


def test_sigma_is_directional_derivative_along_e2(ex2):
    """For g = e2 the sliding variable is dW0/dx2 on both branches."""
    x2 = ex2.states[1]
    for branch in ("inner", "outer"):
        W = getattr(ex2.energy.split, branch)
        s = getattr(ex2.manifold.sigma, branch)[0, 0]
        assert sp.simplify(sp.diff(W, x2) - s) == 0


# ----------------------------------------------------------------------------- SplitFunction vs sympy
def _check_split_against_sympy(split, states, region, pts, rtol=1e-10, atol=1e-10):
    fn = SplitFunction(split, states, region)
    vals = fn(pts)
    inside = region.contains(pts)
    for p, v, ins in zip(pts, vals, inside):
        expr = split.inner if ins else split.outer
        ref = _sympy_eval(expr, states, p)
        np.testing.assert_allclose(np.asarray(v, dtype=float).reshape(np.shape(ref)), ref, rtol=rtol, atol=atol)
    return inside


@pytest.mark.parametrize("which", ["W0", "grad", "sigma", "jacobian", "g0"])
def test_splitfunction_equals_sympy_example2(ex2, rng_points, which):
    split = ex2.energy.split if which == "W0" else ex2.energy.grad if which == "grad" \
        else getattr(ex2.manifold, which)
    inner_pts = rng_points([[1, 3], [-1, 1]], 12, seed=3)
    outer_pts = rng_points([[-4, 4], [-4, 4]], 40, seed=4)
    outer_pts = outer_pts[~ex2.energy.region.contains(outer_pts)][:12]
    pts = np.vstack([inner_pts, outer_pts])
    inside = _check_split_against_sympy(split, ex2.states, ex2.energy.region, pts)
    assert inside.sum() == 12 and (~inside).sum() == 12


@pytest.mark.parametrize("which", ["W0", "sigma", "g0"])
def test_splitfunction_equals_sympy_example3(ex3, rng_points, which):
    split = ex3.energy.split if which == "W0" else getattr(ex3.manifold, which)
    b = ex3.energy.region.bounds_float()
    inner_pts = rng_points(b, 6, seed=5)
    outer_pts = rng_points([[-4, 4]] * 3, 30, seed=6)
    outer_pts = outer_pts[~ex3.energy.region.contains(outer_pts)][:6]
    pts = np.vstack([inner_pts, outer_pts])
    inside = _check_split_against_sympy(split, ex3.states, ex3.energy.region, pts)
    assert inside.sum() == 6 and (~inside).sum() == 6


def test_splitfunction_shapes(ex2, ex3):
    W = ex2.energy.numeric("W0")
    assert W(np.zeros(2)).shape == ()
    assert W(np.zeros((5, 2))).shape == (5,)
    assert W(np.zeros((3, 4, 2))).shape == (3, 4)
    G = ex3.manifold.numeric("g0")
    assert G(np.zeros((7, 3))).shape == (7, 2, 2)
    assert ex3.manifold.numeric("jacobian")(np.zeros(3)).shape == (2, 3)


def test_splitfunction_outer_branch_on_closed_boundary(ex2):
    """X is open: a point of dX (e.g. the paper's x0 = (2, 1)) takes the outer branch."""
    W = ex2.energy.numeric("W0")
    for p in [(2.0, 1.0), (1.0, -0.5), (3.0, 0.0), (2.0, -1.0)]:
        x1, x2 = p
        assert W(np.array(p)) == pytest.approx(x1 ** 2 + x1 * x2 + x2 ** 2 - 1000 * E4 - 0.7, abs=1e-12)


def test_piecewise_expr_agrees_with_split(ex2):
    expr = ex2.energy.expr
    assert isinstance(expr, sp.Piecewise)
    x1, x2 = ex2.states
    for p in [(2.0, 0.5), (0.0, 0.0), (2.0, 1.0), (4.0, -2.0)]:
        val = float(expr.subs({x1: p[0], x2: p[1]}).evalf())
        assert val == pytest.approx(float(ex2.energy.numeric("W0")(np.array(p))), rel=1e-12, abs=1e-12)


def test_split_map_and_simplify():
    x = sp.Symbol("x", real=True)
    s = Split(sp.sin(x) ** 2 + sp.cos(x) ** 2, x * (x + 1) - x ** 2)
    simp = s.simplify()
    assert simp.inner == 1 and sp.simplify(simp.outer - x) == 0
    d = s.map(lambda e: sp.diff(e, x))
    assert sp.simplify(d.outer - 1) == 0


# ----------------------------------------------------------------------------- continuity across dX
def _boundary_probes_example2():
    """(point on dX, inward unit normal)."""
    return [((1.0, 0.3), (1.0, 0.0)), ((3.0, -0.4), (-1.0, 0.0)), ((2.2, 1.0), (0.0, -1.0)),
            ((2.0, -1.0), (0.0, 1.0)), ((1.0, -0.5), (1.0, 0.0)), ((1.5, -1.0), (0.0, 1.0))]


@pytest.mark.parametrize("which", ["W0", "grad", "sigma", "g0"])
def test_inner_branch_tends_to_outer_branch_at_dX(ex2, which):
    """inner(x) - outer(x) -> 0 as x -> dX from inside, faster than any power (exp(-1/(2s)))."""
    split = ex2.energy.split if which == "W0" else ex2.energy.grad if which == "grad" \
        else getattr(ex2.manifold, which)
    fin = lambdify_points(split.inner, ex2.states)
    fout = lambdify_points(split.outer, ex2.states)
    for xb, nrm in _boundary_probes_example2():
        xb, nrm = np.array(xb), np.array(nrm)
        gaps = []
        for s in (0.1, 0.05, 0.02, 0.01, 0.005):
            p = (xb + s * nrm)[None, :]
            gaps.append(float(np.max(np.abs(fin(p) - fout(p)))))
        assert all(a > b for a, b in zip(gaps, gaps[1:])) or gaps[-1] == 0.0, (xb, gaps)
        assert gaps[-1] < 1e-12, (which, xb, gaps)


def test_W0_continuous_across_dX(ex2):
    """The numeric W0 just inside and just outside dX approaches W0(x_b) (outer branch)."""
    W = ex2.energy.numeric("W0")
    for xb, nrm in _boundary_probes_example2():
        xb, nrm = np.array(xb), np.array(nrm)
        wb = float(W(xb))
        jumps_in, jumps_out = [], []
        for s in (1e-2, 1e-3, 1e-4, 1e-6):
            jumps_in.append(abs(float(W(xb + s * nrm)) - wb))
            jumps_out.append(abs(float(W(xb - s * nrm)) - wb))
        # V is smooth (|grad V| < 8 on these probes) and lambda (B + eps) ~ exp(-1/(2s)) is far
        # smaller, so the change is O(s) on both sides
        for s, ji, jo in zip((1e-2, 1e-3, 1e-4, 1e-6), jumps_in, jumps_out):
            assert ji <= 8 * s and jo <= 8 * s, (xb, s, ji, jo)
        assert all(a > b for a, b in zip(jumps_in, jumps_in[1:]))


def test_W0_continuous_across_dX_example3(ex3):
    fin = lambdify_points(ex3.energy.split.inner, ex3.states)
    fout = lambdify_points(ex3.energy.split.outer, ex3.states)
    xb = np.array([1.0, 2.0, math.pi / 2])
    for s, bound in ((0.05, 1.0), (0.01, 1e-12)):
        p = (xb + np.array([s, 0.0, 0.0]))[None, :]
        assert abs(float(fin(p)[0] - fout(p)[0])) < bound


def test_near_boundary_points_are_finite(ex2):
    """Points inside X within a few ulps of dX: no nan/inf leaks out of the numeric functions."""
    pts = np.array([[2.0, np.nextafter(1.0, 0.0)], [np.nextafter(1.0, 2.0), 0.0],
                    [np.nextafter(3.0, 0.0), np.nextafter(-1.0, 0.0)], [2.0, 1 - 1e-9]])
    assert np.all(ex2.energy.region.contains(pts))
    for which in ("sigma", "jacobian", "g0"):
        v = ex2.manifold.numeric(which)(pts)
        assert np.all(np.isfinite(v)), which
    sig = ex2.manifold.numeric("sigma")(pts).reshape(-1)
    np.testing.assert_allclose(sig, pts[:, 0] + 2 * pts[:, 1], rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- Region and helpers
def test_region_box_is_open():
    x, y = sp.symbols("x y", real=True)
    R = Region.box((x, y), [(1, 3), (-1, 1)])
    pts = np.array([[2, 0], [1, 0], [3, 0], [2, 1], [2, -1], [0.999, 0], [2, 0.999999]])
    np.testing.assert_array_equal(R.contains(pts), [True, False, False, False, False, False, True])
    assert R.is_box
    np.testing.assert_array_equal(R.bounds_float(), [[1, 3], [-1, 1]])
    assert sorted(map(tuple, R.vertices().tolist())) == [(1, -1), (1, 1), (3, -1), (3, 1)]


def test_region_non_box_has_no_bounds():
    x, y = sp.symbols("x y", real=True)
    R = Region((x, y), [x ** 2 + y ** 2 - 1])
    assert not R.is_box
    np.testing.assert_array_equal(R.contains(np.array([[0, 0], [1, 0], [0.5, 0.5]])), [True, False, True])
    with pytest.raises(ValueError, match="needs X to be a box"):
        R.bounds_float()


def test_lambdify_points_shapes():
    x, y = sp.symbols("x y")
    f = lambdify_points(sp.Matrix([[x, y, 1]]), (x, y))
    out = f(np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert out.shape == (2, 1, 3)
    np.testing.assert_array_equal(out[:, 0, 2], [1.0, 1.0])
    g = lambdify_points(x * y, (x, y))
    np.testing.assert_array_equal(g(np.array([[2.0, 3.0]])), [6.0])
