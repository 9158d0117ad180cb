"""Batch simulation (same loop, in parallel) and the automatic phi design."""
import math
import warnings

import numpy as np
import pytest

from ssmc import batch, loop_codes, examples
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.design import DesignError, auto_transient
from ssmc.simulation import simulate
from ssmc.errors import SSMCWarning


@pytest.fixture(scope="module")
def ex2():
    return examples.get("example2")


@pytest.fixture(scope="module")
def ex3():
    return examples.get("example3")


def _quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return fn(*a, **k)


def test_batch_equals_single_runs_bit_for_bit(ex2):
    X0 = np.array(ex2.initial_conditions)
    phis = [ex2.default_transient(x) for x in X0]
    ctrl = RobustController(phis[0], q=ex2.q)
    res = batch.simulate_batch(ex2.manifold, ctrl, X0, 3.0, phis=phis, stop_on_unsafe=False, conv_tol=0.0)
    for i, (x, p) in enumerate(zip(X0, phis)):
        tr = _quiet(simulate, ex2.manifold, RobustController(p, q=ex2.q), x, 3.0)
        assert np.array_equal(res.final_x[i], tr.x[-1])
        assert res.final_norm[i] == tr.summary.final_norm
        assert res.steps[i] == tr.summary.steps == 30000
        assert res.entered_unsafe[i] == tr.summary.entered_unsafe
        assert res.reach_time[i] == pytest.approx(tr.summary.reach_time, abs=0)


@pytest.mark.slow
@pytest.mark.parametrize("ctrl", [NominalController(), UnitSMC(q=0.5)])
def test_batch_other_controllers_match(ex2, ctrl):
    X0 = np.array([[2.0, 1.0], [3.5, 1.5], [-2.0, 1.0]])
    res = batch.simulate_batch(ex2.manifold, ctrl, X0, 2.0, stop_on_unsafe=False, conv_tol=0.0)
    for i, x in enumerate(X0):
        s = simulate(ex2.manifold, ctrl, x, 2.0).summary
        assert res.entered_unsafe[i] == s.entered_unsafe
        assert res.final_norm[i] == s.final_norm
    # the nominal controller from (2, 1), on dX, enters D
    if isinstance(ctrl, NominalController):
        assert res.entered_unsafe[0]


@pytest.mark.slow
def test_batch_early_stop_and_verdicts(ex3):
    x0 = np.array([ex3.initial_conditions[0]])
    res = batch.simulate_batch(ex3.manifold, UnitSMC(q=ex3.q), x0, 5.0, stop_on_unsafe=True)
    assert res.entered_unsafe[0] and res.status[0] == loop_codes.STATUS_UNSAFE_STOP
    assert res.first_unsafe_time[0] == pytest.approx(0.0304, abs=2e-3)
    assert res.steps[0] < 1000 and res.verdict()[0] == 1
    phi = ex3.default_transient(x0[0])
    res = batch.simulate_batch(ex3.manifold, RobustController(phi, q=ex3.q), x0, 10.0, conv_tol=0.05)
    assert not res.entered_unsafe[0] and res.status[0] == loop_codes.STATUS_CONVERGED
    assert res.final_norm[0] < 0.05 and res.verdict()[0] == 0


def test_batch_is_deterministic(ex2):
    pts, _ = batch.grid([(-1, 5), (-2.5, 2.5)], 7)
    pts = pts[ex2.energy.cbf.unsafe.level_value(pts) > 0]
    phis = batch.default_transients(ex2, pts)
    ctrl = RobustController(next(p for p in phis if p is not None), q=ex2.q)
    a = batch.simulate_batch(ex2.manifold, ctrl, pts, 1.0, phis=phis)
    b = batch.simulate_batch(ex2.manifold, ctrl, pts, 1.0, phis=phis)
    for f in ("entered_unsafe", "final_x", "steps", "status", "min_level"):
        assert np.array_equal(getattr(a, f), getattr(b, f))


def _result_arrays(res):
    return {k: v for k, v in vars(res).items() if isinstance(v, np.ndarray)}


def test_batch_does_not_depend_on_the_thread_count_and_early_stops_are_simulate_s(ex2):
    # runs of unequal lengths (early stops on entering D and at ||x|| < 0.5), dealt to the threads in
    # turn: on one thread every array of the result is the same bit for bit, and each row is the run
    # simulate() makes with the same stops
    import numba

    pts, _ = batch.grid([(-1, 5), (-2.5, 2.5)], 7)
    pts = pts[ex2.energy.cbf.unsafe.level_value(pts) > 0]
    phis = batch.default_transients(ex2, pts)
    ctrl = RobustController(next(p for p in phis if p is not None), q=ex2.q)
    kw = dict(phis=phis, stop_on_unsafe=True, conv_tol=0.5)
    many = _quiet(batch.simulate_batch, ex2.manifold, ctrl, pts, 2.0, **kw)
    assert len(set(many.steps.tolist())) > 5 and np.any(many.entered_unsafe)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = _quiet(batch.simulate_batch, ex2.manifold, ctrl, pts, 2.0, **kw)
    finally:
        numba.set_num_threads(threads)
    a, b = _result_arrays(many), _result_arrays(one)
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=a[name].dtype.kind == "f"), name
    planned = np.array([p is not None for p in phis])
    steps = np.where(planned, many.steps, -1)
    rows = {int(np.argmax(steps)), int(np.argmin(np.where(planned, many.steps, 10 ** 9))),
            int(np.flatnonzero(many.entered_unsafe & planned)[0]), int(np.flatnonzero(planned)[len(pts) // 2])}
    for i in rows:
        tr = _quiet(simulate, ex2.manifold, RobustController(phis[i], q=ex2.q), pts[i], 2.0, stop_on_unsafe=True,
                    conv_tol=0.5)
        assert np.array_equal(many.final_x[i], tr.x[-1])
        assert many.steps[i] == tr.summary.steps
        assert many.final_norm[i] == tr.summary.final_norm
        assert many.entered_unsafe[i] == tr.summary.entered_unsafe
        assert batch.VERDICTS[many.verdict()[i]] == tr.summary.verdict


@pytest.mark.parametrize("kw,fragment", [
    (dict(X0=np.zeros((2, 3))), "X0: expected shape"),
    (dict(X0=np.array([[2.0, 0.0]])), "X0: row 0"),
    (dict(X0=np.array([[np.nan, 1.0]])), "X0[0]"),
    (dict(X0=np.array([[3.0, 1.0]]), dt=0.0), "dt: must be > 0"),
    (dict(X0=np.array([[3.0, 1.0]]), phis=[]), "phis: expected 1"),
])
def test_batch_bad_input(ex2, kw, fragment):
    phi = ex2.default_transient((2.0, 1.0))
    args = dict(manifold=ex2.manifold, controller=RobustController(phi, q=0.5), horizon=1.0)
    args.update(kw)
    with pytest.raises(ValueError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        batch.simulate_batch(**args)


@pytest.fixture(scope="module")
def auto2(ex2):
    """``auto2(x0)``: ``auto_transient(ex2, x0, scan=11)``, computed once per start."""
    cache = {}

    def design(x0):
        key = tuple(float(v) for v in x0)
        if key not in cache:
            cache[key] = auto_transient(ex2, x0, scan=11)
        return cache[key]

    return design


@pytest.mark.slow
@pytest.mark.parametrize("x0", [(3.5, 1.5), (2.0, 1.0), (2.5, 1.25)])
def test_auto_phi_is_safe_in_its_reaching_phase(ex2, auto2, x0):
    d = auto2(x0)
    assert d.margin > 0
    # P.2 holds by construction, t_f is the exact first zero, and the simulated reaching phase avoids D
    assert d.phi(0.0)[0] == pytest.approx(ex2.manifold.sigma_at(x0)[0], abs=1e-12)
    tr = _quiet(simulate, ex2.manifold, RobustController(d.phi, q=ex2.q), x0, d.tf)
    assert not tr.summary.entered_unsafe
    assert tr.summary.min_barrier_margin == pytest.approx(d.margin, abs=1e-9)


@pytest.mark.slow
def test_auto_phi_beats_or_matches_the_paper(ex2, auto2):
    for x0 in ex2.initial_conditions:
        d = auto2(x0)
        assert d.paper_margin is not None and d.margin >= d.paper_margin - 1e-9


@pytest.mark.slow
def test_auto_phi_refuses_when_no_beta_is_safe(ex2):
    # outside X below D, heading up: a family squeezed to beta in [9, 10] cannot keep the reaching
    # phase out of D, or gives no safe, converged run; either way nothing unsafe is returned
    with pytest.raises(DesignError, match="no transient of the family"):
        auto_transient(ex2, (2.0, -1.2), beta_range=(9.0, 10.0), scan=3, horizon=2.0)


@pytest.mark.slow
def test_auto_phi_vector_family(ex3):
    # grid=3: the detour candidates r_j in {0, 2, 4} (default 9 x 9); the design returned is the
    # same as with the default grid (beta = (-1.074, 1.687), margin 0.9007), at a third of the cost
    d = auto_transient(ex3, ex3.initial_conditions[0], beta_range=(-4, 4), scan=5, grid=3)
    assert d.margin > 0 and len(d.beta) == 2
    assert d.tf == pytest.approx(math.pi) or d.tf < math.pi
