"""W0 = V + lambda B + kappa and its constants (ssmc.energy), against the paper's numbers.

Example 2: c1 = 0.5, c2 = 1.5, c3 = 10 at (3, +-1), c4 = (2 - sqrt(2/3))^2, kappa = -c1 c4,
lambda > (c2 c3 - c1 c4) e^4 = 780.73 (the paper takes 1000 and kappa = -0.7).
Example 3: the paper prints c1 = 1, c2 = 2, c3 = 24.6, c4 = 8.74, kappa = -8.7462,
lambda = 487.5263; the construction gives c1 = c2 = 0.5, c3 = 18 + (pi/2 + 1)^2 = 24.609,
c4 = 5.6293 -- and with the printed lambda, kappa Assumption 1.1 fails (W0 < 0 on part of dD).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from ssmc import examples
from ssmc.barrier import ControlBarrierFunction, UnsafeSet
from ssmc.energy import EnergyFunction, quadratic_form_bounds
from ssmc.systems import Region, UncertainSystem

E4 = math.exp(-4.0)
C4_EX2 = (2 - math.sqrt(2 / 3)) ** 2          # = 1.40068..., attained at (2 - sqrt(2/3), 0)


def _ray_boundary(level, center, dirs, rmax, iters=80):
    """Independent sampling of dD = {level = 0} by bisection along rays from ``center``.

    ``level`` is a plain numpy function of points (k, n), negative inside D.
    """
    lo = np.zeros(len(dirs))
    hi = np.full(len(dirs), rmax)
    with np.errstate(all="ignore"):
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            v = level(center + mid[:, None] * dirs)
            inside = np.isfinite(v) & (v < 0)
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
    return center + (0.5 * (lo + hi))[:, None] * dirs


def _h_ex2(p):
    x1, x2 = p[:, 0], p[:, 1]
    out = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2) - 4
    bad = (np.abs(x1 - 2) >= 1) | (np.abs(x2) >= 1)
    return np.where(bad, np.inf, out)


def _z_ex3(p):
    c = np.array([2.0, 2.0, math.pi / 2])
    d = p - c
    out = np.sum(1 / (1 - d ** 2), axis=1) - 4
    return np.where(np.any(np.abs(d) >= 1, axis=1), np.inf, out)


# ============================================================================= Example 2
def test_example2_c1_c2_are_eigenvalues_of_quadratic_form(ex2):
    k = ex2.energy.constants()
    assert k.c1 == pytest.approx(0.5, abs=1e-14)
    assert k.c2 == pytest.approx(1.5, abs=1e-14)
    P = np.array(k.P.evalf(), dtype=float)
    np.testing.assert_allclose(P, [[1, 0.5], [0.5, 1]], atol=0)


def test_example2_c3_at_corner(ex2):
    k = ex2.energy.constants()
    assert k.c3 == pytest.approx(10.0, abs=1e-14)
    assert tuple(k.c3_argmax) in {(3.0, 1.0), (3.0, -1.0)}


def test_example2_c4_closed_form_and_kkt(ex2):
    k = ex2.energy.constants()
    assert k.c4 == pytest.approx(C4_EX2, rel=1e-9)
    assert k.c4 == pytest.approx(1.40068, abs=5e-6)
    np.testing.assert_allclose(k.c4_argmin, [2 - math.sqrt(2 / 3), 0.0], atol=1e-6)
    cert = k.c4_certificate
    assert cert["holds"] is True
    assert cert["constraint_residual"] < 1e-9
    assert cert["stationarity_residual"] < 1e-6
    assert cert["inside_X"] is True
    # the multiplier of 2 x = nu grad h at x* = (2 - sqrt(2/3), 0), in closed form:
    # grad h = (2 (x1 - 2) / (1 - (x1 - 2)^2)^2, 0) = (-2 sqrt(2/3) * 9, 0)
    x1 = 2 - math.sqrt(2 / 3)
    nu = 2 * x1 / (2 * (x1 - 2) / (1 - (x1 - 2) ** 2) ** 2)
    assert cert["multiplier"] == pytest.approx(nu, rel=1e-6)
    # second-order condition on the tangent e2: d2/dx2^2 (|x|^2 - nu h) = 2 - 2 nu > 0 (strict min)
    assert 2 - 2 * nu > 0


def test_example2_c4_is_global_min_over_independent_samples(ex2):
    ang = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    pts = _ray_boundary(_h_ex2, np.array([2.0, 0.0]), dirs, rmax=1.0 - 1e-12)
    assert np.max(np.abs(_h_ex2(pts))) < 1e-8
    sq = np.sum(pts ** 2, axis=1)
    c4 = ex2.energy.constants().c4
    assert sq.min() >= c4 - 1e-10
    assert sq.min() == pytest.approx(c4, abs=1e-6)


def test_example2_kappa_and_lambda_bound(ex2):
    k = ex2.energy.constants()
    assert k.eps == pytest.approx(E4, rel=1e-15)
    assert k.kappa == pytest.approx(-0.5 * C4_EX2, rel=1e-9)
    assert k.kappa == pytest.approx(-0.7003, abs=1e-4)
    assert k.kappa == pytest.approx(-0.7, abs=1e-3)            # the paper rounds it to -0.7
    assert k.kappa != -0.7
    bound = (1.5 * 10 - 0.5 * C4_EX2) * math.exp(4)
    assert k.lam_bound == pytest.approx(bound, rel=1e-9)
    assert k.lam_bound == pytest.approx(780.73, abs=5e-3)
    assert k.lam_bound < 1000                                   # the paper's lambda satisfies it


def test_example2_uses_paper_lambda_kappa(ex2):
    assert float(ex2.energy.lam) == 1000
    assert float(ex2.energy.kappa) == pytest.approx(-0.7, abs=1e-15)


def test_example2_W0_closed_form_values(ex2):
    W = ex2.energy.numeric("W0")
    assert float(W(np.zeros(2))) == pytest.approx(-1000 * E4 - 0.7, abs=1e-12)     # -19.0156
    assert float(W(np.array([2.0, -1.0]))) == pytest.approx(2.3 - 1000 * E4, abs=1e-12)   # -16.0156
    assert float(W(np.array([1.0, -0.5]))) == pytest.approx(0.05 - 1000 * E4, abs=1e-12)  # -18.2656
    assert float(W(np.array([2.0, -1.0]))) == pytest.approx(-16.0156, abs=5e-5)
    # at the centre of D: V(2, 0) + 1000 (e^-2 - e^-4) - 0.7
    assert float(W(np.array([2.0, 0.0]))) == pytest.approx(4 + 1000 * (math.exp(-2) - E4) - 0.7, rel=1e-12)


def test_example2_W0_gradient_vanishes_at_origin(ex2):
    """Origin outside X: grad W0 = grad V = 0 there (so the origin is on {sigma = 0})."""
    G = ex2.energy.numeric("grad")
    np.testing.assert_array_equal(G(np.zeros(2)).reshape(-1), [0.0, 0.0])


def test_example2_assumption1_items(ex2):
    a = ex2.energy.assumption1()
    # 1: D inside D0 (W0 > 0 on D); on dD B = 0, so W0 = V - 0.7 there
    assert a["1"]["holds"] is True
    ang = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    bd = _ray_boundary(_h_ex2, np.array([2.0, 0.0]), np.column_stack([np.cos(ang), np.sin(ang)]), 1 - 1e-12)
    V = bd[:, 0] ** 2 + bd[:, 0] * bd[:, 1] + bd[:, 1] ** 2
    assert a["1"]["min_W0_on_dD"] == pytest.approx(V.min() - 0.7, abs=1e-5)
    assert a["1"]["min_W0_on_dD"] > 0.4
    # 2: W0(0) <= 0
    assert a["2"]["holds"] is True
    assert a["2"]["W0_at_origin"] == pytest.approx(-1000 * E4 - 0.7, abs=1e-12)
    # 3: W0 < 0 on dX; the max is at the corner (3, 1): V = 13
    assert a["3"]["holds"] is True
    assert a["3"]["max_W0_on_dX"] == pytest.approx(12.3 - 1000 * E4, abs=1e-12)
    assert a["3"]["argmax"] == [3.0, 1.0]


def test_example2_assumption1_item4_fails_globally_but_not_in_D0(ex2):
    """FINDING: where b = grad W0 . g = 0 inside X but outside D0, a = grad W0 . f > 0 somewhere.

    So item 4 cannot hold for every state; the paper states it only along one trajectory
    (after Braun and Kellett), which is what 'holds' reports with a trajectory.
    """
    a = ex2.energy.assumption1()["4"]
    assert a["holds_everywhere"] is False
    assert a["max_a_on_b_zero"] > 1.0
    p = np.array(a["counterexample"])
    # verify the counterexample independently
    b = float(ex2.manifold.numeric("sigma")(p).reshape(-1)[0])
    grad = ex2.energy.numeric("grad")(p).reshape(-1)
    x1, x2 = p
    s = (0.8 + 0.2 * math.exp(-100 * abs(x2))) * math.tanh(10 * x2) + x2
    a_val = grad @ np.array([x2, -s - x1])
    assert abs(b) < 1e-8
    assert a_val == pytest.approx(a["max_a_on_b_zero"], rel=1e-6)
    assert a_val > 0
    assert ex2.energy.region.contains(p) and float(ex2.energy.numeric("W0")(p)) < 0   # not in D0


def test_example2_assumption1_item4_along_nominal_trajectory(ex2, sim):
    tr = sim("example2", "nominal", (3.5, 1.5))
    a = ex2.energy.assumption1(trajectory=tr.x[::50])["4"]
    assert a["holds"] is True
    assert a["max_W0dot_along_trajectory"] < 0


@pytest.mark.slow
@pytest.mark.parametrize("x0", [(2.0, 1.0), (2.5, 1.25)])
def test_example2_assumption1_item4_fails_where_the_nominal_motion_slides_on_b_zero(ex2, x0):
    # the sampled trajectory crosses {b = 0} where a = grad W0 . f > 0 (W0 rises): item 4 fails,
    # with or without the disturbance, against the paper's "holds for the initial states tested"
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    for dist in (True, False):
        tr = simulate(ex2.manifold, NominalController(), x0, 15.0, disturbance=dist)
        a = ex2.energy.assumption1(trajectory=tr.x)["4"]
        assert a["holds"] is False
        assert a["crossings_of_b_zero"] > 0 and a["max_a_at_b_crossings"] > 1.0


def test_example2_cbf_conditions(ex2):
    c = ex2.energy.cbf.check_conditions(ex2.system)
    assert all(v["holds"] for v in c.values()), c
    assert c["i_B_positive_on_D"]["min_B_on_D"] > 0
    assert c["iii_sublevel_nonempty"]["B_at_origin"] == pytest.approx(-E4, rel=1e-15)


def test_example2_unsafe_set_geometry(ex2):
    D = ex2.energy.cbf.unsafe
    np.testing.assert_allclose(D.center, [2.0, 0.0], atol=1e-6)
    assert float(D.level_value(np.array([2.0, 0.0]))) == pytest.approx(-2.0, abs=1e-14)   # h(2,0) = 2
    bd = D.boundary_points(500)
    assert np.max(np.abs(D.level_value(bd))) < 1e-9
    assert np.all(D.contains(D.center + 0.99 * (bd - D.center)))
    assert not np.any(D.contains(D.center + 1.01 * (bd - D.center)))
    # outside X the level is +inf (D lies in X)
    assert D.level_value(np.array([0.0, 0.0])) == np.inf
    assert not D.contains(np.array([[0.0, 0.0], [2.0, 1.0], [3.0, 0.0]])).any()


def test_example2_B_piecewise(ex2):
    cbf = ex2.energy.cbf
    x1, x2 = ex2.states
    assert isinstance(cbf.expr, sp.Piecewise)
    assert float(cbf.expr.subs({x1: 0, x2: 0})) == pytest.approx(-E4, rel=1e-15)
    assert float(cbf.expr.subs({x1: 2, x2: 0})) == pytest.approx(math.exp(-2) - E4, rel=1e-14)


# ============================================================================= Example 3
def test_example3_c1_c2_disagree_with_paper(ex3):
    """V = ||x||^2/2 has c1 = c2 = 1/2; the paper prints c1 = 1, c2 = 2."""
    k = ex3.energy.constants()
    assert k.c1 == pytest.approx(0.5, abs=1e-14)
    assert k.c2 == pytest.approx(0.5, abs=1e-14)
    assert k.c1 != pytest.approx(1.0) and k.c2 != pytest.approx(2.0)


def test_example3_c3(ex3):
    k = ex3.energy.constants()
    assert k.c3 == pytest.approx(18 + (math.pi / 2 + 1) ** 2, rel=1e-14)
    assert k.c3 == pytest.approx(24.609, abs=5e-4)
    assert k.c3 == pytest.approx(24.6, abs=0.01)                       # the paper's 24.6
    np.testing.assert_allclose(k.c3_argmax, [3.0, 3.0, math.pi / 2 + 1], atol=1e-15)


def test_example3_c4_and_disagreement_with_paper(ex3):
    """c4 = min over dD of ||x||^2 = 5.6293 (KKT certified); the paper's 8.74 is not the minimum."""
    k = ex3.energy.constants()
    assert k.c4_certificate["holds"] is True
    assert k.c4 == pytest.approx(5.62926, abs=1e-4)
    x = k.c4_argmin
    assert abs(_z_ex3(x[None, :])[0]) < 1e-9                          # on dD
    assert x[0] == pytest.approx(x[1], abs=1e-6)                      # symmetric in x1, x2
    # KKT: 2 x = nu grad z with the independently typed gradient
    c = np.array([2.0, 2.0, math.pi / 2])
    d = x - c
    gz = 2 * d / (1 - d ** 2) ** 2
    nu = float(2 * x @ gz / (gz @ gz))
    assert np.linalg.norm(2 * x - nu * gz) < 1e-6
    # independent samples of dD never go below c4, and come close to it
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(40000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = _ray_boundary(_z_ex3, c, dirs, rmax=1.0)
    sq = np.sum(pts ** 2, axis=1)
    assert sq.min() >= k.c4 - 1e-9
    assert sq.min() == pytest.approx(k.c4, abs=2e-3)
    # the paper's 8.74 is far above the minimum
    assert sq.min() < 8.74 - 3


def test_example3_lambda_bound_and_paper_values(ex3):
    """The paper's lambda = 487.5263 is below the construction's bound (c2 c3 - c1 c4) e^4 = 518.13."""
    k = ex3.energy.constants()
    assert k.lam_bound == pytest.approx((0.5 * k.c3 - 0.5 * k.c4) * math.exp(4), rel=1e-12)
    assert k.lam_bound == pytest.approx(518.13, abs=0.01)
    assert float(ex3.energy.lam) == pytest.approx(487.5263, abs=1e-12)
    assert float(ex3.energy.lam) < k.lam_bound
    assert k.kappa == pytest.approx(-0.5 * k.c4, rel=1e-12)
    assert float(ex3.energy.kappa) == pytest.approx(-8.7462, abs=1e-12)


def test_example3_assumption1_item1_fails_with_paper_values(ex3):
    """FINDING: with kappa = -8.7462, W0 = V + kappa < 0 on part of dD (B = 0 on dD).

    The minimum of W0 on dD is c1 c4 + kappa = 0.5 * 5.6293 - 8.7462 = -5.93, so D is not
    inside D0 = {W0 > 0}.
    """
    a = ex3.energy.assumption1()
    k = ex3.energy.constants()
    assert a["1"]["holds"] is False
    true_min = 0.5 * k.c4 - 8.7462                       # sampled min >= true min, and close
    assert true_min - 1e-9 <= a["1"]["min_W0_on_dD"] <= true_min + 0.01
    assert a["1"]["min_W0_on_dD"] < -5.9
    W = ex3.energy.numeric("W0")
    assert float(W(k.c4_argmin)) == pytest.approx(0.5 * k.c4 - 8.7462, abs=1e-8)
    # items 2-4 hold
    assert a["2"]["holds"] and a["3"]["holds"] and a["4"]["holds"]
    assert a["2"]["W0_at_origin"] == pytest.approx(-487.5263 * E4 - 8.7462, abs=1e-9)


def test_example3_constructed_lambda_kappa_satisfy_assumption1():
    """The construction's own defaults (kappa = -c1 c4, lambda = 1.25 x bound) repair item 1."""
    ex = examples.get("example3", lam=None, kappa=None)
    k = ex.energy.constants()
    assert float(ex.energy.kappa) == pytest.approx(k.kappa, rel=1e-15)
    assert float(ex.energy.lam) == pytest.approx(1.25 * k.lam_bound, rel=1e-15)
    a = ex.energy.assumption1()
    assert a["1"]["holds"] is True
    assert -1e-9 <= a["1"]["min_W0_on_dD"] <= 0.01           # = c1 c4 + kappa = 0 at the argmin
    assert a["3"]["holds"] is True


def test_example3_cbf_conditions(ex3):
    c = ex3.energy.cbf.check_conditions(ex3.system)
    assert all(v["holds"] for v in c.values()), c


def test_example3_unsafe_set_center(ex3):
    D = ex3.energy.cbf.unsafe
    np.testing.assert_allclose(D.center, [2.0, 2.0, math.pi / 2], atol=1e-5)
    assert float(D.level_value(np.array([2.0, 2.0, math.pi / 2]))) == pytest.approx(-1.0, abs=1e-12)


# ============================================================================= generic pieces
def test_quadratic_form_bounds_exact():
    x, y = sp.symbols("x y", real=True)
    c1, c2, P = quadratic_form_bounds(2 * x ** 2 + 2 * x * y + 2 * y ** 2, (x, y))
    assert (c1, c2) == (pytest.approx(1.0, abs=1e-14), pytest.approx(3.0, abs=1e-14))


def test_quadratic_form_bounds_rejects_non_quadratic():
    x, y = sp.symbols("x y", real=True)
    with pytest.raises(ValueError, match="V"):
        quadratic_form_bounds(x ** 4 + y ** 2, (x, y))
    with pytest.raises(ValueError, match="V"):
        quadratic_form_bounds(x ** 2 + y ** 2 + 1, (x, y))


def _toy(lam=None, kappa=None):
    """A 2-D integrator with a disc-shaped D inside X = (1, 3) x (-1, 1), built from scratch."""
    x, y = sp.symbols("x y", real=True)
    sys_ = UncertainSystem((x, y), f=[y, -x], g=[[0], [1]], rho=1)
    X = Region.box((x, y), [(1, 3), (-1, 1)])
    h = 1 / (1 - (x - 2) ** 2) + 1 / (1 - y ** 2)
    cbf = ControlBarrierFunction((x, y), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    return EnergyFunction(sys_, x ** 2 + y ** 2, cbf, lam=lam, kappa=kappa)


def test_energy_defaults_follow_construction():
    e = _toy()
    k = e.constants()
    assert (k.c1, k.c2) == (pytest.approx(1.0), pytest.approx(1.0))
    assert k.c4 == pytest.approx(C4_EX2, rel=1e-9)                      # same D as Example 2
    assert k.lam_bound == pytest.approx((10 - C4_EX2) * math.exp(4), rel=1e-9)
    assert float(e.lam) == pytest.approx(1.25 * k.lam_bound, rel=1e-14)
    assert float(e.kappa) == pytest.approx(-C4_EX2, rel=1e-9)


def test_unsafe_set_empty_is_reported():
    x, y = sp.symbols("x y", real=True)
    X = Region.box((x, y), [(1, 3), (-1, 1)])
    D = UnsafeSet((x, y), x ** 2 + 1, X)
    with pytest.raises(ValueError, match="empty"):
        _ = D.center


def test_min_W0_on_dD_closed_form_against_the_samples(ex2, ex3):
    """Item 1 of Assumption 1: min W0 on dD = c1 c4 + kappa when V = c1 ||x||^2 (Example 3), a
    lower bound otherwise (Example 2); the boundary samples are never below it."""
    k3 = ex3.energy.constants()
    i3 = ex3.energy.assumption1()["1"]
    assert i3["min_W0_on_dD_closed_form"] == 0.5 * k3.c4 + float(ex3.energy.kappa)
    assert i3["closed_form_exact"] and i3["min_W0_on_dD_source"] == "closed form"
    assert i3["min_W0_on_dD"] == i3["min_W0_on_dD_closed_form"]
    assert 0 <= i3["sample_minus_closed_form"] < 0.01
    k2 = ex2.energy.constants()
    i2 = ex2.energy.assumption1()["1"]
    assert i2["min_W0_on_dD_closed_form"] == pytest.approx(k2.c1 * k2.c4 - 0.7, abs=1e-15)
    assert not i2["closed_form_exact"] and i2["min_W0_on_dD_source"] == "samples"
    assert i2["min_W0_on_dD"] == i2["min_W0_on_dD_sampled"] > i2["min_W0_on_dD_closed_form"] > 0


def test_min_W0_on_dD_refuses_a_sample_below_the_closed_form(ex3):
    import numpy as np

    from ssmc.errors import SSMCError

    bd = ex3.energy.cbf.unsafe.boundary_points(3000)
    wb = ex3.energy.numeric("W0")(bd)
    with pytest.raises(SSMCError, match="below the closed-form"):
        ex3.energy.item1_min_on_dD(bd, np.append(wb, wb.min() - 1.0), 1.0)


def test_min_W0_on_dD_closed_form_needs_B_not_negative_on_the_samples(ex3):
    """The bound c1 c4 + kappa rests on B >= 0 on dD; "boundary" points where B < 0 (here points of
    X outside D, where W0 is far below the bound) make it inapplicable, not a refusal."""
    import numpy as np

    X = ex3.energy.region.bounds_float()
    pts = X[:, 0] + (X[:, 1] - X[:, 0]) * np.array([[0.05, 0.05, 0.05], [0.95, 0.1, 0.9]])
    assert (ex3.energy.cbf.unsafe.level_value(pts) > 0).all()        # outside D, so B < 0 there
    w = ex3.energy.numeric("W0")(pts)
    cf = ex3.energy.min_W0_on_dD_closed_form()["value"]
    assert w.min() < cf                                              # below the bound: it does not hold
    assert ex3.energy.min_W0_on_dD_closed_form(pts) is None
    out = ex3.energy.item1_min_on_dD(pts, w, 1.0)
    assert out["min_W0_on_dD_closed_form"] is None and out["min_W0_on_dD_source"] == "samples"
    assert out["min_W0_on_dD"] == w.min()
