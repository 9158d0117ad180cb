"""S_sf of Example 2 traced as curves: its components, the isolated arc's ends, and the
maximum of grad W0 . f along that arc (rows ex2.assumption2 and ex2.dW0_on_Ssf)."""
import numpy as np
import pytest
from scipy import optimize

from ssmc import examples, manifold_checks, zero_set
from ssmc.symbolic import SplitFunction
from ssmc.errors import SSMCError


@pytest.fixture(scope="module")
def ex():
    return examples.get("example2")


def _ends_by_newton(ex, guess):
    """An end of the isolated arc solved independently: sigma = 0 and W0 = -eta (fsolve)."""
    S, W = ex.manifold.numeric("sigma"), ex.energy.numeric("W0")
    eta = ex.manifold.eta
    return optimize.fsolve(lambda x: [S(x).reshape(-1)[0], W(x).reshape(-1)[0] + eta], guess, xtol=1e-13)


@pytest.mark.parametrize("k", [401, 801, 1601])
def test_two_components_whatever_the_grid(ex, k):
    arcs = zero_set.zero_set_arcs(ex.manifold, k=k)
    assert len(arcs) == 2
    origin, iso = arcs
    assert origin["contains_origin"] and origin["ends"] == ["box", "box"]
    assert not iso["contains_origin"] and iso["ends"] == ["dF", "dF"] and iso["in_X"]
    # the isolated arc lies outside F, on sigma = 0
    S = ex.manifold.numeric("sigma")
    assert np.max(np.abs(S(iso["points"]))) < 1e-9
    assert not ex.manifold.F_contains(iso["points"]).any()         # its ends on dF belong to S_sf (F open)


def test_isolated_arc_ends(ex):
    iso = zero_set.zero_set_arcs(ex.manifold)[1]
    lo, hi = sorted([iso["start"], iso["end"]], key=lambda p: p[1])
    np.testing.assert_allclose(lo, [1.0939, 0.5969], atol=1e-4)
    np.testing.assert_allclose(hi, [1.0992, 0.8566], atol=1e-4)
    np.testing.assert_allclose(lo, _ends_by_newton(ex, [1.094, 0.6]), atol=1e-9)
    np.testing.assert_allclose(hi, _ends_by_newton(ex, [1.099, 0.85]), atol=1e-9)
    # refining the grid moves neither end
    fine = zero_set.zero_set_arcs(ex.manifold, k=1601)[1]
    np.testing.assert_allclose(sorted([fine["start"], fine["end"]], key=lambda p: p[1]), [lo, hi], atol=1e-9)


def test_cells_split_what_the_trace_joins(ex):
    # the grid-cell test counts the thin arc as two pieces; the trace counts it once
    assert manifold_checks.connectivity(ex.manifold)["components"] == 3
    assert len(zero_set.spurious_arcs(ex.manifold)) == 1


def test_max_of_grad_W0_f_on_the_arc(ex):
    iso = zero_set.spurious_arcs(ex.manifold)[0]
    best = iso["a_max"]
    assert best["value"] == pytest.approx(28.4506, abs=1e-4)
    a_f = SplitFunction(ex.energy.grad.map(lambda G: G * ex.system.f), ex.states, ex.energy.region)
    # not below any sample along the arc: 20001 points by arc length, projected onto sigma = 0
    P = iso["points"]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    t = np.linspace(0, s[-1], 20001)
    Q = np.column_stack([np.interp(t, s, P[:, 0]), np.interp(t, s, P[:, 1])])
    Q = np.array([zero_set.project_along_gradient(ex.manifold, q) for q in Q[::50]])
    a = a_f(Q).reshape(-1)
    assert np.all(a <= best["value"] + 1e-9) and a.max() > best["value"] - 0.05
    assert best["value"] >= best["max_sampled"] and np.all(iso["a"] > 0)
    # it is attained at the lower end, where the arc meets dF
    np.testing.assert_allclose(best["point"], min([iso["start"], iso["end"]], key=lambda p: p[1]), atol=1e-6)


def test_project_along_gradient(ex):
    x = zero_set.project_along_gradient(ex.manifold, [1.1, 0.7])
    assert abs(float(ex.manifold.sigma_at(x)[0])) < 1e-10


def test_zero_set_arcs_refuses_other_dimensions():
    with pytest.raises(SSMCError, match="2-D single-input"):
        zero_set.zero_set_arcs(examples.get("example3").manifold)


@pytest.mark.slow
def test_components_counts_the_traced_curve(ex):
    c = manifold_checks.components(ex.manifold)
    assert (c["components"], c["method"], c["verdict"], c["contains_origin"]) == (2, "traced", "fails", True)
    assert "2 component(s) of the traced curve" in c["evidence"] and "3 component(s) on a 801^2 grid" in c["evidence"]
    (w,) = c["where"]
    assert 1.09 < w[0] < 1.1 and 0.59 < w[1] < 0.86             # a point of the isolated arc
    row = next(r for r in ex.check() if r.name.startswith("Assumption 2"))
    assert row.holds is False and row.evidence == c["evidence"]
