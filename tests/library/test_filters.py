"""The safety filters (ssmc.filters) against QP and conic solvers, in the one compiled loop, and as verdicts.

* the closed form equals quadprog and daqp (through qpsolvers) to 1e-12 at 1,000 random states per
  filter and example, half of them with the constraint active; the robust CBF under Example 3's
  input-gain bound (a second-order cone) is feasible, no farther from u0 than clarabel's point,
  and a KKT point;
* the generated loop filters as the closed form does (the same u from the loop's own nominal
  input), and that nominal input is the CLF-only Sontag law on V;
* an active constraint with ||L_g psi|| at most the tolerance is the verdict "filter infeasible",
  with the paper's hypotheses not applicable and "relative degree one" failing;
* a filter's run is the same bit for bit from simulate and from simulate_batch;
* bad parameters are refused by name.
"""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from ssmc import codegen, filters, simulate
from ssmc.batch import simulate_batch
from ssmc.errors import SSMCError

qpsolvers = pytest.importorskip("qpsolvers")
clarabel = pytest.importorskip("clarabel")

KINDS = tuple(filters.FILTERS)
#: Each filter's own parameters, away from their defaults.
OWN = {"cbf-qp": {}, "robust-cbf": {}, "issf": {"issf_eps": 0.5}, "tissf": {"tissf_eps0": 0.5, "tissf_rate": 3.0}}


_NUMERIC = {}


def _numeric(ex):
    """psi = -B, grad psi, f, g and grad V of ``ex`` as numpy functions of a state (inside X),
    built once per example."""
    if ex.name in _NUMERIC:
        return _NUMERIC[ex.name]
    man = ex.manifold
    xs = list(man.energy.states)
    B = man.energy.cbf.inner
    grad = [sp.diff(-B, s) for s in xs]
    sysm = man.system
    mods = ["numpy"]
    from ssmc import t as time_symbol
    psi = sp.lambdify([xs], -B, mods)
    dpsi = sp.lambdify([xs], grad, mods)
    f = sp.lambdify([time_symbol, xs], list(sysm.f), mods)
    g = sp.lambdify([time_symbol, xs], sysm.g.tolist(), mods)
    gv = sp.lambdify([xs], [sp.diff(man.energy.V, s) for s in xs], mods)
    _NUMERIC[ex.name] = psi, dpsi, f, g, gv
    return _NUMERIC[ex.name]


def _states(ex, rng, count):
    """``count`` states of X where ||L_g psi|| > 1e-4: the filters act there, and the QP is scaled
    well enough for the solvers' own tolerances (daqp misses the constraint where ||a|| ~ 1e-6)."""
    psi, dpsi, f, g, _ = _numeric(ex)
    lo, hi = np.array(ex.manifold.region.bounds_float()).T
    out = []
    while len(out) < count:
        x = rng.uniform(lo, hi)
        if not ex.manifold.region.contains(x):
            continue
        a = np.asarray(dpsi(x), dtype=float) @ np.asarray(g(0.0, x), dtype=float)
        if np.linalg.norm(a) > 1e-4:
            out.append(x)
    return np.array(out)


def _terms(ex, x, t=0.0):
    psi, dpsi, f, g, _ = _numeric(ex)
    d = np.asarray(dpsi(x), dtype=float)
    a = d @ np.asarray(g(t, x), dtype=float)
    lf = float(d @ np.asarray(f(t, x), dtype=float))
    return float(psi(x)), a, lf


def _clarabel_cone(u0, a, beta, c0):
    """min ||u - u0||^2 / 2 subject to ||u|| <= (a u + c0) / beta, by clarabel."""
    from scipy import sparse

    m = len(u0)
    P = sparse.csc_matrix(np.eye(m))
    A = sparse.csc_matrix(np.vstack([-a[None, :] / beta, -np.eye(m)]))
    b = np.concatenate([[c0 / beta], np.zeros(m)])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-13
    s.tol_ktratio = 1e-12
    sol = clarabel.DefaultSolver(P, -np.asarray(u0, dtype=float), A, b, [clarabel.SecondOrderConeT(m + 1)], s).solve()
    return np.array(sol.x)


@pytest.mark.parametrize("name", ["example2", "example3"])
@pytest.mark.parametrize("kind", KINDS)
def test_the_closed_form_is_the_qp_solution(name, kind, request):
    ex = request.getfixturevalue("ex2" if name == "example2" else "ex3")
    flt = filters.SafetyFilter(kind, cbf_alpha=2.0, **OWN[kind])
    rng = np.random.default_rng(7)
    X = _states(ex, rng, 1000)
    rho, eps = float(ex.system.rho), float(ex.system.eps)
    cone = kind == "robust-cbf" and eps > 0
    active, worst = 0, 0.0
    for i, x in enumerate(X):
        psi, a, lf = _terms(ex, x)
        na = float(np.linalg.norm(a))
        u0 = rng.normal(scale=3.0 * (abs(lf) + rho * na + 1.0) / na, size=len(a))
        r = float(flt.r(na, psi, rho))
        c = lf + a @ u0 - r + flt.cbf_alpha * psi
        if i % 2 == 0 and c >= 0:           # every other state on the active side (c < 0): reflected
            u0 = u0 - 2 * c * a / (a @ a)
        if cone:
            c0 = lf - r + flt.cbf_alpha * psi
            got = filters.project_cone(u0, a, eps * na, c0)
            is_active = a @ u0 - eps * na * np.linalg.norm(u0) + c0 < 0
            want = _clarabel_cone(u0, a, eps * na, c0) if is_active else u0
            # feasible, no farther from u0 than the conic solver's point, and a KKT point: u - u0 is a
            # nonnegative multiple of the constraint's gradient a - beta u/||u||.  (The argmin itself is
            # ill-conditioned where the boundary is flat: clarabel's agrees to about 1e-4 at equal distance.)
            assert a @ got - eps * na * np.linalg.norm(got) + c0 >= -1e-12 * max(1.0, np.abs(got).max())
            d_got, d_want = np.linalg.norm(got - u0), np.linalg.norm(want - u0)
            assert d_got <= d_want * (1 + 1e-9) + 1e-12, (d_got, d_want)
            if is_active:
                grad = a - eps * na * got / np.linalg.norm(got)
                step = got - u0
                assert step @ grad >= (1 - 1e-9) * np.linalg.norm(step) * np.linalg.norm(grad)
            active += bool(is_active)
            continue
        else:
            got, is_active = filters.filter_input(u0, a, lf, psi, flt.cbf_alpha, r)
            h = np.array([lf - r + flt.cbf_alpha * psi])
            want = qpsolvers.solve_qp(np.eye(len(a)), -u0, -a[None, :], h, solver="quadprog")
            also = qpsolvers.solve_qp(np.eye(len(a)), -u0, -a[None, :], h, solver="daqp")
            assert np.allclose(also, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))
            tol = 1e-12
        active += bool(is_active)
        scale = max(1.0, float(np.abs(want).max()))
        worst = max(worst, float(np.abs(got - want).max()) / scale)
        assert np.abs(got - want).max() <= tol * scale, (x, u0, got, want)
    assert active >= 500, active
    assert worst <= 1e-12


def _loop_outputs(ex, flt, x, t=0.3):
    mod = codegen.load(ex.manifold, "numba")
    la = flt.loop_args(ex.system.m)
    n, m = ex.system.n, ex.system.m
    xdot, u, un, sg, ph, aux = np.zeros(n), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(2)
    rc = mod.closed_loop(t, np.array(x, dtype=float), la.mode, la.pa, la.pb, la.pc, la.tf, la.q, la.gamma,
                         float(ex.system.eps), float(ex.system.mu), 0.0, la.boundary_layer,
                         np.asarray(la.filter_params, dtype=float), xdot, u, un, sg, ph, aux)
    return rc, u, un


@pytest.mark.parametrize("name", ["example2", "example3"])
@pytest.mark.parametrize("kind", KINDS)
def test_the_loop_filters_its_clf_law_as_the_closed_form_does(name, kind, request):
    ex = request.getfixturevalue("ex2" if name == "example2" else "ex3")
    flt = filters.SafetyFilter(kind, cbf_alpha=2.0, gamma=2.0, **OWN[kind])
    _, _, f, g, gv = _numeric(ex)
    rho, eps = float(ex.system.rho), float(ex.system.eps)
    rng = np.random.default_rng(11)
    active = 0
    for x in _states(ex, rng, 60):
        t = 0.3
        rc, u, un = _loop_outputs(ex, flt, x, t)
        assert rc == 0
        # the nominal input: Sontag's law on V alone
        av = float(np.asarray(gv(x), dtype=float) @ np.asarray(f(t, x), dtype=float))
        bv = np.asarray(gv(x), dtype=float) @ np.asarray(g(t, x), dtype=float)
        bb = float(bv @ bv)
        want_un = -(av + np.sqrt(av ** 2 + 2.0 * bb ** 2)) / bb * bv
        np.testing.assert_allclose(un, want_un, rtol=1e-10, atol=1e-12)
        psi, a, lf = _terms(ex, x, t)
        na = float(np.linalg.norm(a))
        r = float(flt.r(na, psi, rho))
        if kind == "robust-cbf" and eps > 0:
            want = filters.project_cone(un, a, eps * na, lf - r + flt.cbf_alpha * psi)
            hit = not np.array_equal(want, un)
        else:
            want, hit = filters.filter_input(un, a, lf, psi, flt.cbf_alpha, r)
        active += hit
        np.testing.assert_allclose(u, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()))
    assert active > 0


def test_an_active_constraint_without_authority_is_the_verdict_filter_infeasible(ex2):
    # a tolerance above every ||L_g psi|| of the run: the first active step is infeasible
    flt = filters.SafetyFilter("cbf-qp", a_tol=1e3)
    tr = simulate(ex2.manifold, flt, (2.0, 1.0), 2.0)
    s = tr.summary
    assert s.verdict == "filter infeasible" and s.status == "filter infeasible"
    assert "safety filter became infeasible at t = " in s.reason and "tolerance 1000" in s.reason
    assert s.safety_filter["active_steps"] == 1 and s.safety_filter["a_tol"] == 1e3
    assert s.final_time < 2.0 and s.step_check is not None
    hyp = {h["name"]: h for h in s.hypotheses}
    assert hyp["the paper's hypotheses"]["holds"] == "not applicable"
    assert hyp["relative degree one"]["holds"] is False
    # the same filter with the default tolerance runs to the horizon: the verdict is the tolerance's
    ok = simulate(ex2.manifold, filters.SafetyFilter("cbf-qp"), (2.0, 1.0), 2.0).summary
    assert ok.status == "horizon reached" and ok.safety_filter["active_steps"] > 0
    assert {h["name"]: h for h in ok.hypotheses}["relative degree one"]["holds"] is True


@pytest.mark.parametrize("kind,robust_term", [("robust-cbf", False), ("issf", True)])
def test_a_filter_run_is_the_same_from_simulate_and_from_the_batch(ex3, kind, robust_term):
    flt = filters.SafetyFilter(kind, robust_term=robust_term, q=ex3.q)
    x0 = (2.5, -1.0, 0.5)
    tr = simulate(ex3.manifold, flt, x0, 3.0, record_every=10, step_check=False)
    res = simulate_batch(ex3.manifold, flt, np.array([x0]), 3.0, stop_on_unsafe=False, conv_tol=0.0)
    s = tr.summary
    assert res.steps[0] == s.steps and np.array_equal(res.final_x[0], np.array(s.final_state))
    assert bool(res.entered_unsafe[0]) == s.entered_unsafe
    assert res.verdict()[0] == ["safe and converged", "entered D", "safe, not converged", "numerical failure",
                                "diverged", "filter infeasible"].index(s.verdict)
    # tier B has a reaching time (its unit term slides on sigma = 0), tier A none
    assert (np.isfinite(res.reach_time[0])) == (s.reach_time is not None) == robust_term


def test_bad_filter_parameters_are_refused_by_name():
    for kw, name in (({"cbf_alpha": 0.0}, "cbf_alpha"), ({"issf_eps": -1.0}, "issf_eps"),
                     ({"tissf_eps0": float("nan")}, "tissf_eps0"), ({"a_tol": -1.0}, "a_tol"),
                     ({"robust_term": "yes"}, "robust_term")):
        with pytest.raises(SSMCError, match=name):
            filters.SafetyFilter("issf", **kw)
    with pytest.raises(SSMCError, match="kind: expected one of cbf-qp, robust-cbf, issf, tissf"):
        filters.SafetyFilter("cbf")
    with pytest.raises(SSMCError, match="kind: expected one of"):
        filters.SafetyFilter(["cbf-qp"])
    # a parameter of another filter is refused, not ignored
    with pytest.raises(SSMCError, match="issf_eps: a parameter of the issf filter, not of cbf-qp"):
        filters.SafetyFilter("cbf-qp", issf_eps=0.1)
    with pytest.raises(SSMCError, match="tissf_rate: a parameter of the tissf filter, not of issf"):
        filters.SafetyFilter("issf", tissf_rate=3.0)


def test_a_tunable_issf_rate_beyond_exps_range_gives_the_same_run_on_both_backends(ex2):
    # eps(psi) = eps0 exp(rate psi) overflows: r = 0, the interpreted loop as the compiled one
    flt = filters.SafetyFilter("tissf", tissf_rate=1e300)
    a = simulate(ex2.manifold, flt, (2.0, 1.0), 0.05, step_check=False)
    b = simulate(ex2.manifold, flt, (2.0, 1.0), 0.05, step_check=False, backend="python")
    c = simulate(ex2.manifold, filters.SafetyFilter("cbf-qp"), (2.0, 1.0), 0.05, step_check=False)
    assert np.array_equal(a.x, b.x) and a.summary.verdict == b.summary.verdict
    # the constraint of a filter with r = 0 is CBF-QP's: the same run as CBF-QP where psi > 0
    assert a.summary.safety_filter["active_steps"] == c.summary.safety_filter["active_steps"]


def test_the_continuous_field_refuses_where_the_filter_is_infeasible(ex2):
    import warnings

    import ssmc

    tight = filters.SafetyFilter("cbf-qp", a_tol=1e3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = simulate(ex2.manifold, tight, (2.0, 1.0), 0.1, step_check=False).summary
    t, x = s.final_time, np.array(s.final_state)          # where the loop stopped as infeasible
    assert s.verdict == "filter infeasible"
    with pytest.raises(SSMCError, match=r"safety filter is infeasible at t = "):
        ssmc.closed_loop_rhs(ex2.manifold, tight)(t, x)
    ok = ssmc.closed_loop_rhs(ex2.manifold, filters.SafetyFilter("cbf-qp"))
    assert np.all(np.isfinite(ok(t, x)))
