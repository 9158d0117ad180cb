"""Independent recomputations of the paper's key constants, checked against ``ssmc.paper.check_rows()``.

Everything here is recomputed from the paper's formulas with plain numpy / scipy / sympy -- no
:mod:`ssmc` function that produces the rows is called to get an expected value.  Each test then
compares with the computed value of the corresponding row and, where it is meaningful, with the
package's own API.  (These replace the standalone script ``dev/paper_recompute.py``.)

Example 2 (the 2-D system of Examples 1-2): ``V = x1^2 + x1 x2 + x2^2``,
``h = 1/(1-(x1-2)^2) + 1/(1-x2^2)`` on ``X = (1,3) x (-1,1)``, ``D = {h < 4}``,
``W0 = V + lambda (e^-h - e^-4) + kappa`` in ``X`` and ``V - lambda e^-4 + kappa`` outside,
``lambda = 1000``, ``kappa = -0.7``, ``sigma = grad W0 . e2``.

Example 3 (the unicycle): ``V = ||x||^2 / 2``, ``z = sum 1/(1-(x_i-c_i)^2)`` with
``c = (2, 2, pi/2)`` on ``X = c + (-1,1)^3``, ``D = {z < 4}``, ``lambda = 487.5263``,
``kappa = -8.7462``, ``sigma = grad V . g = (x1 cos x3 + x2 sin x3, x3)``.
"""
import math
import re

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize

from ssmc import examples, manifold_checks, paper

EPS = math.exp(-4.0)          # -B outside X


@pytest.fixture(scope="module")
def rows():
    return {r.id: r for r in paper.check_rows()}


def kkt(grad_f, grad_g, hess_f, hess_g, x):
    """Equality-constrained KKT at ``x``: the multiplier, the stationarity residual and the
    eigenvalues of the Lagrangian's Hessian on the tangent space of the constraint."""
    gf, gg = grad_f(x), grad_g(x)
    nu = float(gf @ gg / (gg @ gg))
    HL = hess_f(x) - nu * hess_g(x)
    Z = np.linalg.svd(gg.reshape(1, -1))[2][1:].T
    return nu, float(np.linalg.norm(gf - nu * gg)), np.linalg.eigvalsh(Z.T @ HL @ Z)


def _d2_inv(w):
    """d^2/dw^2 of 1/(1 - w^2)."""
    return (2 * (1 - w ** 2) + 8 * w ** 2) / (1 - w ** 2) ** 3


# =============================================================================================
# Example 2
# =============================================================================================

@pytest.fixture(scope="module")
def e2():
    x1, x2 = sp.symbols("x1 x2", real=True)
    lam, kap = 1000, sp.Rational(-7, 10)
    V = x1 ** 2 + x1 * x2 + x2 ** 2
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    W_in = V + lam * (sp.exp(-h) - sp.exp(-4)) + kap
    W_out = V - lam * sp.exp(-4) + kap
    sig_in = x1 + 2 * x2 - 2 * lam * x2 * sp.exp(-h) / (x2 ** 2 - 1) ** 2     # the paper's closed form
    f = [x2, -((sp.Rational(4, 5) + sp.Rational(1, 5) * sp.exp(-100 * sp.Abs(x2))) * sp.tanh(10 * x2) + x2) - x1]
    a_in = sp.diff(W_in, x1) * f[0] + sp.diff(W_in, x2) * f[1]                   # grad W0 . f in X
    num = lambda e: sp.lambdify((x1, x2), e, "numpy")
    c4 = 14 / 3 - 4 * math.sqrt(2 / 3)                                          # at (2 - sqrt(2/3), 0)
    c1, c2, c3 = 0.5, 1.5, 10.0
    eta = -float(W_out.subs({x1: 2, x2: -1}))
    return dict(x1=x1, x2=x2, V=V, h=h, W_in=W_in, W_out=W_out, sig_in=sig_in, sig=num(sig_in), W=num(W_in),
                Wout=num(W_out), a=num(a_in), c1=c1, c2=c2, c3=c3, c4=c4, eta=eta)


def test_ex2_c1_c2_are_the_eigenvalues_of_V(rows):
    c1, c2 = np.linalg.eigvalsh(np.array([[1.0, 0.5], [0.5, 1.0]]))
    assert rows["ex2.c1"].computed == pytest.approx(c1, abs=1e-12) and c1 == pytest.approx(0.5)
    assert rows["ex2.c2"].computed == pytest.approx(c2, abs=1e-12) and c2 == pytest.approx(1.5)


def test_ex2_c3_is_the_max_of_the_norm_on_dX(rows):
    t = np.linspace(0, 1, 20001)
    edges = np.vstack([np.c_[1 + 2 * t, -np.ones_like(t)], np.c_[1 + 2 * t, np.ones_like(t)],
                       np.c_[np.ones_like(t), -1 + 2 * t], np.c_[3 * np.ones_like(t), -1 + 2 * t]])
    n2 = np.sum(edges ** 2, axis=1)
    assert n2.max() == pytest.approx(10.0, abs=1e-12)
    assert abs(edges[np.argmax(n2), 0]) == 3 and abs(edges[np.argmax(n2), 1]) == 1
    assert rows["ex2.c3"].computed == pytest.approx(n2.max(), abs=1e-12)


def test_ex2_c4_closed_form_grid_slsqp_and_kkt(rows, e2):
    c4 = e2["c4"]
    # dD = {h = 4}: for |x2| < sqrt(2/3), x1 - 2 = +-sqrt(1 - 1/(4 - 1/(1 - x2^2))); nearest branch is -
    v = np.linspace(-math.sqrt(2 / 3) + 1e-9, math.sqrt(2 / 3) - 1e-9, 200001)
    u = -np.sqrt(1 - 1 / (4 - 1 / (1 - v ** 2)))
    assert np.min((2 + u) ** 2 + v ** 2) == pytest.approx(c4, abs=1e-9)
    hnum = lambda x: 1 / (1 - (x[0] - 2) ** 2) + 1 / (1 - x[1] ** 2)
    best = None
    for s0 in [(1.2, 0.0), (1.3, -0.4), (1.3, 0.4), (1.5, -0.6), (1.5, 0.6)]:
        r = minimize(lambda x: x @ x, np.array(s0), method="SLSQP",
                     constraints=[{"type": "eq", "fun": lambda x: hnum(x) - 4}],
                     bounds=[(1.0001, 2.0), (-0.9999, 0.9999)], options={"ftol": 1e-15, "maxiter": 1000})
        if abs(hnum(r.x) - 4) < 1e-10 and (best is None or r.fun < best.fun):
            best = r
    assert best.fun == pytest.approx(c4, abs=1e-9)
    xs = np.array([2 - math.sqrt(2 / 3), 0.0])
    _, resid, eig = kkt(lambda x: 2 * x,
                        lambda x: np.array([2 * (x[0] - 2) / (1 - (x[0] - 2) ** 2) ** 2, 2 * x[1] / (1 - x[1] ** 2) ** 2]),
                        lambda x: 2 * np.eye(2), lambda x: np.diag([_d2_inv(x[0] - 2), _d2_inv(x[1])]), xs)
    assert resid < 1e-10 and np.all(eig > 0)
    assert rows["ex2.c4"].computed == pytest.approx(c4, rel=1e-10)
    assert rows["ex2.c4"].agrees                     # the package's own certificate
    k = examples.get("example2").energy.constants()
    assert np.allclose(k.c4_argmin, xs, atol=1e-6)


def test_ex2_kappa_and_lambda_bound(rows, e2):
    kappa = -e2["c1"] * e2["c4"]
    bound = (e2["c2"] * e2["c3"] - e2["c1"] * e2["c4"]) / EPS
    assert rows["ex2.kappa"].computed == pytest.approx(kappa, rel=1e-10)
    assert round(kappa, 1) == -0.7                   # the printed -0.7 rounds -c1 c4
    assert rows["ex2.lambda"].computed == pytest.approx(bound, rel=1e-10)
    assert 1000 > bound == pytest.approx(780.735, abs=1e-3)


def test_ex2_W0_on_dD_and_dX_with_the_paper_constants(e2):
    # Assumption 1 items 1 and 3: W0 > 0 on dD (the lambda term vanishes there) and W0 < 0 on dX
    v = np.linspace(-math.sqrt(2 / 3) + 1e-9, math.sqrt(2 / 3) - 1e-9, 20001)
    u = np.sqrt(1 - 1 / (4 - 1 / (1 - v ** 2)))
    bd = np.r_[np.c_[2 - u, v], np.c_[2 + u, v]]
    V = lambda p: p[:, 0] ** 2 + p[:, 0] * p[:, 1] + p[:, 1] ** 2
    min_W_dD = float(V(bd).min()) - 0.7
    t = np.linspace(0, 1, 20001)
    dX = np.vstack([np.c_[1 + 2 * t, -np.ones_like(t)], np.c_[1 + 2 * t, np.ones_like(t)],
                    np.c_[np.ones_like(t), -1 + 2 * t], np.c_[3 * np.ones_like(t), -1 + 2 * t]])
    max_W_dX = float(V(dX).max()) - 1000 * EPS - 0.7   # outside X, W0 = V - lambda e^-4 + kappa
    assert max_W_dX == pytest.approx(13 - 1000 * EPS - 0.7, abs=1e-12)   # at the corner (3, 1)
    assert min_W_dD == pytest.approx(0.406746, abs=1e-6) and max_W_dX < 0
    ex = examples.get("example2")
    W = ex.energy.numeric("W0")
    pkg = W(ex.energy.cbf.unsafe.boundary_points(2000))
    assert pkg.min() >= min_W_dD - 1e-9 and pkg.min() == pytest.approx(min_W_dD, abs=1e-3)
    assert ex.energy.max_on_boundary_of_X()[0] == pytest.approx(max_W_dX, abs=1e-9)
    # Remark 3 (editorial row): D is inside D0 = {W0 > 0}, not the other way round -- just outside
    # dD, in X but not in D, W0 is still positive
    p = np.array([[2 - u[len(u) // 2] - 1e-3, 0.0]])
    assert 1 / (1 - (p[0, 0] - 2) ** 2) + 1 / (1 - p[0, 1] ** 2) > 4 and e2["W"](p[0, 0], p[0, 1]) > 0


def test_ex2_grad_W0_e2_closed_form(rows, e2):
    x1, x2 = e2["x1"], e2["x2"]
    assert sp.simplify(sp.diff(e2["W_in"], x2) - e2["sig_in"]) == 0
    assert sp.diff(e2["W_out"], x2) == x1 + 2 * x2
    assert rows["ex1.grad_e2"].computed == "difference 0, outside X 0"
    ex = examples.get("example2")
    inner = ex.manifold.sigma.inner[0].subs(ex.energy.lam, 1000)
    assert sp.simplify(inner - e2["sig_in"]) == 0 and sp.simplify(ex.manifold.sigma.outer[0] - (x1 + 2 * x2)) == 0


def test_ex2_crossings_W0_and_eta(rows, e2):
    # {x1 + 2 x2 = 0} on the four edges of X
    pts = []
    for x2v in (-1.0, 1.0):
        if 1 <= -2 * x2v <= 3:
            pts.append((-2 * x2v, x2v))
    for x1v in (1.0, 3.0):
        if -1 <= -x1v / 2 <= 1:
            pts.append((x1v, -x1v / 2))
    assert sorted(pts) == sorted(rows["ex2.crossings"].computed) == [(1.0, -0.5), (2.0, -1.0)]
    W = {p: float(e2["Wout"](*p)) for p in pts}
    assert W[(2.0, -1.0)] == pytest.approx(3 - 1000 * EPS - 0.7, abs=1e-12)
    assert rows["ex2.W0_2m1"].computed == pytest.approx(W[(2.0, -1.0)], abs=1e-10)
    assert rows["ex2.W0_1m05"].computed == pytest.approx(W[(1.0, -0.5)], abs=1e-10)
    assert rows["ex2.eta"].computed == pytest.approx(-max(W.values()), abs=1e-10) == pytest.approx(e2["eta"])
    assert round(e2["eta"], 4) == 16.0156


def _first_zero(a, b):
    """First positive zero of a + a cos t + b sin t = 2 cos(t/2) (a cos(t/2) + b sin(t/2))."""
    th = math.atan(-a / b) if b != 0 else math.pi / 2
    if th <= 0:
        th += math.pi
    return min(math.pi, 2 * th)


@pytest.mark.parametrize("x0,a,b", [((3.5, 1.5), 3.0, -1.0), ((2.0, 1.0), 2.0, 2.0), ((2.5, 1.25), 2.5, 0.75)])
def test_ex2_alpha_and_tf(rows, x0, a, b):
    from ssmc.transient import TrigTransient

    tag = f"{x0[0]:g},{x0[1]:g}"
    assert not (1 < x0[0] < 3 and -1 < x0[1] < 1)          # outside X, so sigma = x1 + 2 x2
    assert rows[f"ex2.alpha[{tag}]"].computed == pytest.approx((x0[0] + 2 * x0[1]) / 2, abs=1e-12)
    tf = _first_zero(a, b)
    # confirm the closed form: the first sign change of phi on a fine grid, refined
    t = np.linspace(1e-9, 2 * math.pi, 200001)
    phi = lambda s: a + a * np.cos(s) + b * np.sin(s)
    k = np.nonzero(np.sign(phi(t[:-1])) != np.sign(phi(t[1:])))[0]
    tf_num = brentq(phi, t[k[0]], t[k[0] + 1], xtol=1e-15) if len(k) else math.pi   # (2,2): touches 0 at pi
    assert tf == pytest.approx(tf_num, abs=1e-9)
    assert rows[f"ex2.tf[{tag}]"].computed == pytest.approx(tf, abs=1e-9)
    assert TrigTransient.paper_family(a, b)(tf - 1e-7)[0] == pytest.approx(0.0, abs=1e-6)


def test_ex2_first_ic_is_inconsistent_and_the_caption_typo(rows):
    # alpha = sigma(0)/2 for x0 = (3.5, 1.5) is 3.25, so (alpha, beta) = (3.25, -1) has t_f ~ 2.5446
    assert _first_zero(3.25, -1) == pytest.approx(2.5445948, abs=1e-7)
    assert rows["ex2.alpha[3.5,1.5]"].computed == 3.25 != 3
    # Fig. 4's caption x0 = (3.5, -2.5) gives sigma(0) = -1.5, not 2 alpha = 6 (editorial row)
    ex = examples.get("example2")
    assert float(ex.manifold.sigma_at((3.5, -2.5))[0]) == pytest.approx(3.5 + 2 * -2.5) == -1.5
    assert float(ex.manifold.sigma_at((3.5, 1.5))[0]) == pytest.approx(6.5)
    # x0 = (2, 1) is on dX (editorial row): outside the open X, but h is infinite there
    assert not ex.energy.region.contains(np.array([2.0, 1.0]))
    assert ex.energy.region.contains(np.array([2.0, 1.0 - 1e-9]))


def test_ex2_spurious_arc_of_S_sf(rows, e2):
    """The closed sigma = 0 curve in x2 > 0 has exactly one arc with W0 <= -eta (outside F), and
    grad W0 . f > 0 on it: Assumption 2 and Sec. IV's dW0/dt < 0 both fail."""
    sig, W, a, eta = e2["sig"], e2["W"], e2["a"], e2["eta"]
    # 1. where on the loop W0 <= -eta: sign changes of sigma along 1000 vertical lines
    X1 = np.linspace(1.0001, 2.9999, 1000)[:, None]
    X2 = np.linspace(1e-6, 0.999999, 4001)[None, :]
    S = sig(X1, X2)
    i, j = np.nonzero(np.sign(S[:, :-1]) != np.sign(S[:, 1:]))
    loop = np.array([(X1[ii, 0], brentq(lambda s: sig(X1[ii, 0], s), X2[0, jj], X2[0, jj + 1], xtol=1e-14))
                     for ii, jj in zip(i, j)])
    Wl = W(loop[:, 0], loop[:, 1])
    out = loop[Wl <= -eta]
    assert len(out) and out[:, 0].max() < 1.11 and 0.55 < out[:, 1].min() and out[:, 1].max() < 0.9
    # on the loop b = grad W0 . g = sigma = 0, so u_nom = 0 and dW0/dt = a: where W0 <= 0 (off D0)
    # and a > 0, Assumption 1 item 4 fails -- the mechanism of the row ex2.assumption1_item4
    assert np.any((Wl <= 0) & (a(loop[:, 0], loop[:, 1]) > 0))
    # 2. near there the curve is a graph x1 = r(x2); {W0 <= -eta} on it is a single interval of x2
    xs = np.linspace(1.0001, 1.25, 3000)
    vs = np.linspace(0.45, 0.93, 4801)
    r = []
    for v in vs:
        sv = sig(xs, v)
        k = np.nonzero(np.sign(sv[:-1]) != np.sign(sv[1:]))[0]
        assert len(k) == 1
        r.append(brentq(lambda s: sig(s, v), xs[k[0]], xs[k[0] + 1], xtol=1e-14))
    r = np.array(r)
    Wr = W(r, vs)
    idx = np.nonzero(Wr <= -eta)[0]
    assert len(idx) == idx[-1] - idx[0] + 1                      # one arc
    lo, hi = vs[idx[0]], vs[idx[-1]]
    assert lo == pytest.approx(0.597, abs=2e-3) and hi == pytest.approx(0.8566, abs=2e-3)
    ar = a(r[idx], vs[idx])
    assert ar.min() > 7 and ar.max() < 29                        # positive all along the arc
    # 3. the rows: S_sf is not connected, dW0/dt on the arc is positive
    n = int(re.fullmatch(r"(\d+) components", rows["ex2.assumption2"].computed)[1])
    assert n == 2                          # the origin's component and this arc
    ends = re.search(r"from \((\S+), (\S+)\) to \((\S+), (\S+)\)", rows["ex2.assumption2"].note)
    assert float(ends[2]) == pytest.approx(lo, abs=2e-4) and float(ends[4]) == pytest.approx(hi, abs=2e-4)
    # the row maximises along the arc: not below any sample of it, and close to the best one
    assert ar.max() - 1e-9 <= rows["ex2.dW0_on_Ssf"].computed <= ar.max() + 0.05
    note_min = float(re.search(r"min W0 = (\S+)\)", rows["ex2.assumption2"].note)[1])
    assert Wr.min() - 1e-4 <= note_min <= Wr.min() + 2e-3
    # 4. every point of the package's spurious pieces lies on this arc
    ex = examples.get("example2")
    for piece in manifold_checks.spurious_pieces(ex.manifold):
        P = piece["points"]
        assert np.all((P[:, 1] >= lo - 1e-3) & (P[:, 1] <= hi + 1e-3))
        assert np.allclose(P[:, 0], np.interp(P[:, 1], vs, r), atol=1e-6)
        assert np.all(piece["a"] > 0)


def test_ex2_corner_branch_lies_outside_F_and_eta_is_the_largest_choice(e2):
    # the branch of {sigma = 0} in the corner x1 < -2 x2 of X must lie in X minus F (W0 <= -eta);
    # W0 rises to -eta at (2, -1), so eta = 16.0156 is the largest admissible value
    sig, W, eta = e2["sig"], e2["W"], e2["eta"]
    br = []
    for v in np.linspace(-0.99999, -0.50001, 2001):
        lo, hi = 1 + 1e-12, -2 * v - 1e-12
        if sig(lo, v) < 0 < sig(hi, v):
            br.append((brentq(lambda s: sig(s, v), lo, hi, xtol=1e-14), v))
    br = np.array(br)
    assert len(br) > 1000
    Wb = W(br[:, 0], br[:, 1])
    assert Wb.max() <= -eta and Wb.max() == pytest.approx(-16.088, abs=1e-3)
    assert not examples.get("example2").manifold.F_contains(br).any()


def test_ex2_fig4_start_is_outside_U_and_its_sublevel_set_meets_D(rows, e2):
    # x0 = (3.5, 1.5) is outside X: W0 = V - lambda e^-4 + kappa = 19.75 - 18.3156 - 0.7 > 0
    w0 = float(e2["Wout"](3.5, 1.5))
    assert w0 == pytest.approx(19.75 - 1000 * EPS - 0.7, abs=1e-12) and w0 > 0
    assert rows["ex2.W0_x0"].computed == pytest.approx(w0, abs=1e-12)
    # on dD the barrier term vanishes: W0 = V + kappa; its minimum over dD, on the closed form of dD
    v = np.linspace(-math.sqrt(2 / 3) + 1e-9, math.sqrt(2 / 3) - 1e-9, 200001)
    u = np.sqrt(1 - 1 / (4 - 1 / (1 - v ** 2)))
    bd = np.r_[np.c_[2 - u, v], np.c_[2 + u, v]]
    Wd = bd[:, 0] ** 2 + bd[:, 0] * bd[:, 1] + bd[:, 1] ** 2 - 0.7
    i = int(np.argmin(Wd))
    assert Wd[i] == pytest.approx(0.406746, abs=1e-6) and Wd[i] < w0
    # a point of the open D just inside the minimiser, with W0 still below W0(x0): {W0 <= W0(x0)} meets D
    p = bd[i] + 1e-4 * (np.array([2.0, 0.0]) - bd[i])
    assert 1 / (1 - (p[0] - 2) ** 2) + 1 / (1 - p[1] ** 2) < 4 and float(e2["W"](*p)) < w0
    # the row's sampled minimum is an upper bound of the true one, below W0(x0) as well
    assert f"{Wd[i]:.4f}" in rows["ex2.W0_x0"].note
    # item 3: W0 < 0 on dX (max at the corner (3, 1)), which separates R^n \ (D0 u U) from [D0]
    assert 13 - 1000 * EPS - 0.7 < 0 and rows["ex2.W0_x0"].agrees


def test_ex2_P1_says_nothing_about_D(rows, e2):
    # sigma takes on D every value the paper's phi take (0 .. 6), so sigma = phi does not keep x out of D
    g1, g2 = np.meshgrid(np.linspace(1.0005, 2.9995, 1201), np.linspace(-0.9995, 0.9995, 1201))
    inD = 1 / (1 - (g1 - 2) ** 2) + 1 / (1 - g2 ** 2) < 4
    sD = e2["sig"](g1[inD], g2[inD])
    assert sD.min() < 0 and sD.max() > 6.5
    lo, hi = map(float, re.fullmatch(r"sigma spans \[(\S+), (\S+)\] on D", rows["lemma1.P1_vacuous"].computed).groups())
    assert lo == pytest.approx(sD.min(), rel=0.01) and hi == pytest.approx(sD.max(), rel=0.01)


# =============================================================================================
# Example 3
# =============================================================================================

AC = np.array([2.0, 2.0, math.pi / 2])                      # the centre of X and D


def _z(x):
    return np.sum(1 / (1 - (np.asarray(x) - AC) ** 2), axis=-1)


@pytest.fixture(scope="module")
def e3():
    """c1..c4 of Example 3 from the paper's definitions."""
    y = sp.symbols("x1 x2 x3", real=True)
    V = (y[0] ** 2 + y[1] ** 2 + y[2] ** 2) / 2
    P = np.array(sp.hessian(V, y), dtype=float) / 2           # V = x^T P x
    c1, c2 = np.linalg.eigvalsh(P)[[0, -1]]
    corners = AC + np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    c3 = float(np.max(np.sum(corners ** 2, axis=1)))           # ||x||^2 is convex: max on a vertex
    # c4 = min over dD of ||x||^2: SLSQP from 27 starts, then Newton on the KKT system
    best = None
    for s in np.array(np.meshgrid(*[np.linspace(-0.8, 0.8, 3)] * 3)).reshape(3, -1).T:
        res = minimize(lambda x: x @ x, AC + s, method="SLSQP", constraints=[{"type": "eq", "fun": lambda x: _z(x) - 4}],
                       bounds=[(c - 0.9999, c + 0.9999) for c in AC], options={"ftol": 1e-15, "maxiter": 1000})
        if abs(_z(res.x) - 4) < 1e-10 and (best is None or res.fun < best.fun):
            best = res
    grad_z = lambda x: 2 * (x - AC) / (1 - (x - AC) ** 2) ** 2
    hess_z = lambda x: np.diag(_d2_inv(x - AC))
    w = np.r_[best.x, (2 * best.x) @ grad_z(best.x) / (grad_z(best.x) @ grad_z(best.x))]
    for _ in range(20):
        F = np.r_[2 * w[:3] - w[3] * grad_z(w[:3]), _z(w[:3]) - 4]
        if np.linalg.norm(F) < 1e-15:
            break
        J = np.zeros((4, 4))
        J[:3, :3] = 2 * np.eye(3) - w[3] * hess_z(w[:3])
        J[:3, 3] = -grad_z(w[:3])
        J[3, :3] = grad_z(w[:3])
        w = w - np.linalg.solve(J, F)
    xs = w[:3]
    return dict(y=y, V=V, c1=float(c1), c2=float(c2), c3=c3, c4=float(xs @ xs), x4=xs,
                kkt=kkt(lambda x: 2 * x, grad_z, lambda x: 2 * np.eye(3), hess_z, xs))


def _rays_on_dD(count):
    """Points of dD on ``count`` Fibonacci rays from the centre (D is star-shaped about it)."""
    k = np.arange(count) + 0.5
    th = np.arccos(1 - 2 * k / count)
    ph = 2 * math.pi * k / ((1 + 5 ** 0.5) / 2)
    d = np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]
    lo, hi = np.zeros(count), 1 / np.max(np.abs(d), axis=1) - 1e-12
    for _ in range(60):
        mid = (lo + hi) / 2
        inside = np.sum(1 / (1 - (mid[:, None] * d) ** 2), axis=1) < 4
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return AC + ((lo + hi) / 2)[:, None] * d


def test_ex3_c1_c2_c3(rows, e3):
    assert e3["c1"] == e3["c2"] == pytest.approx(0.5)
    assert rows["ex3.c1"].computed == pytest.approx(e3["c1"], abs=1e-12)
    assert rows["ex3.c2"].computed == pytest.approx(e3["c2"], abs=1e-12)
    assert e3["c3"] == pytest.approx(18 + (math.pi / 2 + 1) ** 2, abs=1e-12)
    assert rows["ex3.c3"].computed == pytest.approx(e3["c3"], abs=1e-9)
    assert round(e3["c3"], 1) == 24.6


def test_ex3_c4_is_a_global_minimum(rows, e3):
    nu, resid, eig = e3["kkt"]
    assert resid < 1e-8 and np.all(eig > 0)
    assert abs(_z(e3["x4"]) - 4) < 1e-12 and e3["x4"][0] == pytest.approx(e3["x4"][1], abs=1e-9)
    n2 = np.sum(_rays_on_dD(50000) ** 2, axis=1)
    assert n2.min() >= e3["c4"] - 1e-9 and n2.min() == pytest.approx(e3["c4"], abs=1e-3)
    assert e3["c4"] == pytest.approx(5.62926336, abs=1e-8)
    assert rows["ex3.c4"].computed == pytest.approx(e3["c4"], rel=1e-9)
    k = examples.get("example3").energy.constants()
    assert np.allclose(k.c4_argmin, e3["x4"], atol=1e-6)


def test_ex3_kappa_and_the_lambda_bounds(rows, e3):
    c1, c2, c3, c4 = e3["c1"], e3["c2"], e3["c3"], e3["c4"]
    assert rows["ex3.kappa"].computed == pytest.approx(-c1 * c4, rel=1e-9)
    assert rows["ex3.lambda"].computed == pytest.approx((c2 * c3 - c1 * c4) / EPS, rel=1e-9)
    # with the paper's c1 = 1, c2 = 2, c3 = 24.6 and c4 = 8.7462 (the value its kappa uses)
    assert rows["ex3.lambda_printed_formula"].computed == pytest.approx((2 * 8.7462 - 8.7462) / EPS, rel=1e-12)
    assert rows["ex3.lambda_sec4_paper_consts"].computed == pytest.approx((2 * 24.6 - 8.7462) / EPS, rel=1e-12)
    # 487.5263 is the printed formula's bound plus 10, to the 4 printed decimals
    assert rows["ex3.lambda_origin"].computed == pytest.approx(8.7462 / EPS + 10, rel=1e-12)
    assert round(8.7462 / EPS + 10, 4) == 487.5263
    lam = 487.5263
    assert lam > (2 * 8.7462 - 8.7462) / EPS and lam < (2 * 24.6 - 8.7462) / EPS and lam < (c2 * c3 - c1 * c4) / EPS


def test_ex3_where_8_74_comes_from(rows, e3):
    p = np.array([2.0, 2.0, math.pi / 2 - 1 / math.sqrt(2)])   # straight below D's centre
    assert _z(p) == pytest.approx(4.0, abs=1e-12)
    assert rows["ex3.c4_origin"].computed == pytest.approx(p @ p, abs=1e-12)
    assert math.floor(100 * (p @ p)) / 100 == 8.74 and p @ p > e3["c4"] + 3


def test_ex3_D_is_not_inside_D0_with_the_paper_constants(rows, e3):
    lam, kap = 487.5263, -8.7462
    # on dD the barrier term vanishes, so min W0 over dD = c4/2 + kappa exactly
    exact = e3["c4"] / 2 + kap
    assert exact == pytest.approx(-5.9315683, abs=1e-6)
    got = rows["ex3.D_in_D0"].computed                       # a sampled minimum: not below the exact one
    assert exact - 1e-9 <= got <= exact + 1e-2
    # and a good part of D itself has W0 <= 0
    g = np.linspace(-0.995, 0.995, 61)
    U = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    inD = np.sum(1 / (1 - U ** 2), axis=1) < 4
    X = U[inD] + AC
    W = 0.5 * np.sum(X ** 2, axis=1) + lam * (np.exp(-_z(X)) - EPS) + kap
    assert 0.2 < np.mean(W <= 0) < 0.4


def test_ex3_corrected_pair(rows, e3):
    lam = (e3["c2"] * e3["c3"] - e3["c1"] * e3["c4"]) / EPS + 10
    kap = -e3["c1"] * e3["c4"]
    assert rows["ex3.corrected_pair"].computed == pytest.approx([lam, kap], rel=1e-9)
    assert 0.5 * e3["c3"] - lam * EPS + kap < 0            # W0 < 0 on dX (max at the far vertex)
    assert e3["c4"] / 2 + kap == pytest.approx(0.0, abs=1e-12)   # W0 >= 0 on dD, = 0 at the c4 point
    g = np.linspace(-0.995, 0.995, 41)
    X = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    X = X[np.sum(1 / (1 - X ** 2), axis=1) < 4] + AC
    assert np.min(0.5 * np.sum(X ** 2, axis=1) + lam * (np.exp(-_z(X)) - EPS) + kap) > 0
    assert rows["ex3.corrected_pair"].agrees


def test_ex3_sigma0_and_tf(rows):
    x = (2.0, 2.5, math.pi)
    assert not (1 < x[0] < 3 and 1 < x[1] < 3 and abs(x[2] - math.pi / 2) < 1)
    s0 = [x[0] * math.cos(x[2]) + x[1] * math.sin(x[2]), x[2]]
    assert np.allclose(s0, [-2.0, math.pi], atol=1e-12)
    assert np.allclose(rows["ex3.sigma0"].computed, s0, atol=1e-12)
    assert rows["ex3.tf"].computed == pytest.approx(math.acos(0.0), abs=1e-12)   # first zero of cos t


def test_ex3_gradients_of_B_and_V(rows, e3):
    y1, y2, y3 = y = e3["y"]
    z = sum(1 / (1 - (v - c) ** 2) for v, c in zip(y, (2, 2, sp.pi / 2)))
    B = sp.exp(-z) - sp.exp(-4)
    g = sp.Matrix([[sp.cos(y3), 0], [sp.sin(y3), 0], [0, 1]])
    gB = sp.Matrix([B]).jacobian(y) * g
    zx = [sp.diff(z, v) for v in y]
    # first entry as printed; second entry is -dz/dx3 e^-z, not the printed +dz/dx3 e^-z
    assert sp.expand(gB[0] - (-zx[0] * sp.exp(-z) * sp.cos(y3) - zx[1] * sp.exp(-z) * sp.sin(y3))) == 0
    assert sp.expand(gB[1] + zx[2] * sp.exp(-z)) == 0
    assert (gB[1] - zx[2] * sp.exp(-z)).subs({y1: 2.2, y2: 1.9, y3: 1.3}).evalf() != 0
    assert rows["ex3.gradB_g_sign"].computed == "-dz/dx3 e^-z"
    # {grad B . g = 0} in X: dz/dx3 = 0 gives x3 = pi/2, then the first entry is -dz/dx2 e^-z,
    # which vanishes only at x2 = 2
    assert sp.solve(zx[2], y3) == [sp.pi / 2]
    assert sp.expand(gB[0].subs(y3, sp.pi / 2) + (zx[1] * sp.exp(-z)).subs(y3, sp.pi / 2)) == 0
    assert sp.solve(sp.numer(sp.together(zx[1])), y2) == [2]
    assert rows["ex3.gradB_g_zero"].computed == "{x2 = 2, x3 = pi/2}"
    # grad V . g as printed; its zero set is the x2-axis, which misses D (x1 > 1 there)
    V = e3["V"]
    gV = sp.Matrix([V]).jacobian(y) * g
    got = sp.sympify(rows["ex3.gradV_g"].computed, locals={"x1": y1, "x2": y2, "x3": y3})
    assert all(sp.simplify(a - b) == 0 for a, b in zip(got, gV))
    assert sp.simplify(gV[0] - (y1 * sp.cos(y3) + y2 * sp.sin(y3))) == 0 and gV[1] == y3
    assert sp.solve([gV[0], gV[1]], [y1, y3], dict=True) == [{y1: 0, y3: 0}]


def test_ex3_mu_eps_and_the_disturbance(rows):
    th = np.linspace(-math.pi, math.pi, 20001)
    # Delta_g = [[0.5 cos x3, 0], [0, 0]]: sym part has eigenvalues 0.5 cos x3 and 0
    lam_min = np.minimum(0.5 * np.cos(th), 0.0)
    norm = 0.5 * np.abs(np.cos(th))
    assert lam_min.min() == pytest.approx(-0.5, abs=1e-12) and norm.max() == pytest.approx(0.5, abs=1e-12)
    assert rows["ex3.mu"].computed == pytest.approx(lam_min.min(), abs=1e-9)
    assert rows["ex3.eps"].computed == pytest.approx(norm.max(), abs=1e-9)
    x3 = sp.Symbol("x3")
    Dg = examples.get("example3").system.Delta_g
    assert sp.simplify(Dg - sp.Matrix([[sp.cos(x3) / 2, 0], [0, 0]]).subs(x3, Dg.free_symbols.pop())) == sp.zeros(2, 2)
    # delta = -5 sin 10t in both channels has norm 5 sqrt(2) |sin 10t| > rho = 5 (editorial row)
    t = np.linspace(0, 2 * math.pi / 10, 10001)
    both = np.max(math.sqrt(2) * 5 * np.abs(np.sin(10 * t)))
    assert both == pytest.approx(5 * math.sqrt(2), rel=1e-6) and both > 5
    assert "5 sqrt(2)" in rows["ex3.delta_channel"].note


def test_ex3_the_ideal_reaching_phase_clips_X(rows):
    """sigma(x(t)) = phi(t) = (-2 cos t, pi cos t) exactly: the state enters X = F near t = 0.612,
    far from D, before t_f = pi/2 -- as the robust simulation of the row does."""
    def rhs(t, y):
        X1, X2 = y
        x3, w = math.pi * math.cos(t), -math.pi * math.sin(t)
        c, s = math.cos(x3), math.sin(x3)
        v = 2 * math.sin(t) + X2 * s - (X2 * c - X1 * s) * w       # from d/dt sigma1 = 2 sin t
        return [c * v, -X2 + s * v]

    sol = solve_ivp(rhs, (0, math.pi / 2), [2.0, 2.5], rtol=1e-11, atol=1e-13, dense_output=True)
    t = np.linspace(0, math.pi / 2, 20001)
    X = np.vstack([sol.sol(t), math.pi * np.cos(t)]).T
    assert np.max(np.abs(X[:, 0] * np.cos(X[:, 2]) + X[:, 1] * np.sin(X[:, 2]) + 2 * np.cos(t))) < 1e-8
    inX = np.all(np.abs(X - AC) < 1, axis=1)
    assert inX.any() and np.all(_z(X[inX]) >= 4)                  # enters F = X, avoids D
    t_in = t[inX].min()
    assert t_in == pytest.approx(0.6124, abs=1e-3)
    got = float(re.fullmatch(r"enters X at t = (\S+) s", rows["ex3.reaching_in_F"].computed)[1])
    assert got == pytest.approx(t_in, abs=0.01) and got < math.pi / 2


# =============================================================================================
# Sections II-III: the general formulas
# =============================================================================================

def test_lemma1_norm_inequality_goes_the_other_way(rows):
    # ||e^T g0|| >= sqrt(lambda_min(g0 g0^T)) ||e|| always; '<=' (as printed) fails often
    rng = np.random.default_rng(0)
    le = ge = 0
    for m in (1, 2, 3):
        G = rng.normal(size=(2000, m, m))
        e = rng.normal(size=(2000, 1, m))
        lhs = np.linalg.norm((e @ G)[:, 0], axis=1)
        lmin = np.linalg.eigvalsh(G @ np.swapaxes(G, 1, 2))[:, 0]
        rhs = np.sqrt(np.maximum(lmin, 0)) * np.linalg.norm(e[:, 0], axis=1)
        le += int(np.sum(lhs > rhs + 1e-12))
        ge += int(np.sum(lhs < rhs - 1e-12))
    assert ge == 0 and le > 1000
    assert rows["lemma1.norm_ineq"].computed == ">="


def test_remark2_reaching_time(rows):
    t, c, V0 = sp.symbols("t c V0", positive=True)
    Vt = (sp.sqrt(V0) - c * t / 2) ** 2                       # solves V' = -c sqrt(V) while sqrt(V0) >= c t / 2
    assert sp.simplify(sp.diff(Vt, t) + c * (sp.sqrt(V0) - c * t / 2)) == 0
    T = sp.solve(sp.sqrt(V0) - c * t / 2, t)[0]
    e0, q, lmin = (sp.Symbol(n, positive=True) for n in ("e0", "q", "lambda_min"))
    T = sp.simplify(T.subs({V0: e0 ** 2 / 2, c: q * sp.sqrt(2 * lmin)}))
    loc = {"e0": e0, "q": q, "lambda_min": lmin}
    assert sp.simplify(sp.sympify(rows["remark2.T"].computed, locals=loc) - T) == 0
    assert sp.simplify(sp.sympify(rows["remark2.T"].paper, locals=loc) / T) == sp.sqrt(2) / 2


def test_lemma1_sigma_dot_bracket_and_theorem1_decomposition(rows):
    D, ur, un, dl, g0 = sp.symbols("Delta u_rob u_nom delta g0")
    # the printed bracket g0((1 + D u_rob + D u_nom + delta)) is not g0((1 + D) u_rob + D u_nom + delta)
    assert sp.expand(g0 * (1 + D * ur + D * un + dl) - g0 * ((1 + D) * ur + D * un + dl)) == g0 - g0 * ur
    # xdot = (I - g g0^-1 sigma_x)(f + g u_nom) + g g0^-1 sigma_dot: the last term is the one
    # Theorem 1's proof drops (nonzero before t_f)
    rng = np.random.default_rng(1)
    Jf, g, f = rng.normal(size=(2, 3)), rng.normal(size=(3, 2)), rng.normal(size=3)
    unv, urv, Dg, dv = rng.normal(size=2), rng.normal(size=2), 0.3 * rng.normal(size=(2, 2)), rng.normal(size=2)
    xdot = f + g @ ((np.eye(2) + Dg) @ (unv + urv) + dv)
    sdot = Jf @ xdot
    g0m = Jf @ g
    dropped = g @ np.linalg.solve(g0m, sdot)
    assert np.linalg.norm(xdot - (np.eye(3) - g @ np.linalg.solve(g0m, Jf)) @ (f + g @ unv) - dropped) < 1e-12
    assert np.linalg.norm(dropped) > 0.1
    assert rows["thm1.missing_term"].computed == "three terms"


def test_eq14_plus_sign_diverges(rows):
    # scalar sigma' = g0 u + d with u = s k sign(sigma g0): only s = -1 drives sigma to 0
    def run(sign, k=2.0, g0=2.0, dt=1e-4, steps=20000):
        s = 1.0
        for i in range(steps):
            s += dt * (g0 * sign * k * np.sign(s * g0) + 0.5 * math.sin(10 * i * dt))
        return s
    assert run(+1) > 8 and abs(run(-1)) < 1e-3
    assert rows["eq14.sign"].computed.startswith("u_nom - k")
