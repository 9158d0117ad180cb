"""The closed loop (ssmc.simulation, generated Euler loop): Lemma 1, Theorem 1, safety, and the
recorded arrays checked against the symbolic core.

All long runs come from the session-cached ``sim`` fixture (see conftest.py).
"""
from __future__ import annotations

import math
import warnings

from ssmc.errors import SSMCWarning

import numpy as np
import pytest
import sympy as sp
from scipy.spatial import cKDTree

from ssmc import metrics
from ssmc.control import RobustController
from ssmc.simulation import simulate
from ssmc.symbolic import SplitFunction
from ssmc.systems import t as t_sym

EX2_X0S = [(3.5, 1.5), (2.0, 1.0), (2.5, 1.25)]
EX3_X0 = (2.0, 2.5, math.pi)
RUNS = [("example2", x0) for x0 in EX2_X0S] + [("example3", EX3_X0)]
RUN_IDS = ["ex2-3.5,1.5", "ex2-2,1", "ex2-2.5,1.25", "ex3"]


@pytest.fixture(scope="module")
def exs(ex2, ex3):
    return {"example2": ex2, "example3": ex3}


def _err(tr):
    return np.linalg.norm(tr.sigma - tr.phi, axis=1)


def _idx(tr, t):
    return int(round(t / tr.summary.dt))


# ============================================================================= Lemma 1
@pytest.mark.slow
@pytest.mark.parametrize("name, x0", RUNS, ids=RUN_IDS)
def test_lemma1_reach_time_short(sim, exs, name, x0):
    tr = sim(name, "robust", x0)
    s = tr.summary
    assert s.reach_time is not None
    assert s.reach_time < 0.5
    phi = exs[name].default_transient(x0)
    e0 = float(np.linalg.norm(exs[name].manifold.sigma_at(x0) - phi(0.0)))
    if e0 == 0.0:   # P.2 holds: sigma starts on phi and never leaves the band
        assert s.reach_time == 0.0
    assert _err(tr)[0] == pytest.approx(e0, abs=1e-14)


def test_lemma1_finite_T_when_phi0_differs(sim, ex2):
    """x0 = (3.5, 1.5): phi(0) = 6 != sigma(0) = 6.5, so sigma meets phi after a time T > 0.

    With g0 = 2 outside X, the comparison lemma of Lemma 1 (dV/dt <= -q sqrt(2 lambda_min(g0 g0^T))
    sqrt(V), V = |sigma - phi|^2 / 2) bounds T by |sigma(0) - phi(0)| / (q * 2) = 0.5 s.
    """
    tr = sim("example2", "robust", (3.5, 1.5))
    s = tr.summary
    err = _err(tr)
    assert err[0] == pytest.approx(0.5, abs=1e-14)
    T_bound = 0.5 / (ex2.q * 2.0)
    assert 0 < s.reach_time < T_bound
    assert s.reach_time == pytest.approx(0.009, abs=0.005)
    i = _idx(tr, s.reach_time)
    assert err[i] < 0.01
    assert np.all(np.diff(err[: max(i - 1, 1)]) < 0)      # strictly shrinking until it reaches phi


@pytest.mark.parametrize("name, x0", RUNS, ids=RUN_IDS)
def test_lemma1_sigma_tracks_phi_after_reach(sim, exs, name, x0):
    """After the reach time |sigma - phi| stays at chattering level.

    Outside X (where g0 is moderate) it stays below 0.05.  Inside X, g0 of Example 2 reaches ~120,
    so one Euler step moves sigma by dt |g0| k ~ 0.07; there the bound is the reaching band
    4 dt |g0| k, with g0 recomputed from the states by the symbolic core.
    """
    ex = exs[name]
    tr = sim(name, "robust", x0)
    s = tr.summary
    i = _idx(tr, s.reach_time)
    err = _err(tr)[i:]
    inX = ex.energy.region.contains(tr.x[i:])
    assert err[~inX].max() < 0.05
    g0 = ex.manifold.numeric("g0")(tr.x[i:]).reshape(len(err), -1)
    band = 4.0 * s.dt * np.linalg.norm(g0, axis=1) * tr.gain[i:]
    assert np.all(err <= band * (1 + 1e-9))
    # and sigma = 0 (phi = 0) from t_f on
    j = _idx(tr, s.tf + 0.01)
    sig = np.linalg.norm(tr.sigma[j:], axis=1)
    assert sig[~ex.energy.region.contains(tr.x[j:])].max() < 0.05
    np.testing.assert_array_equal(tr.phi[j:], 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("name, x0", RUNS, ids=RUN_IDS)
def test_lemma1_tracking_error_shrinks_with_dt(sim, name, x0):
    """The chattering after the reach time is a discretisation effect: halving dt halves it."""
    peaks = []
    for dt in (1e-4, 5e-5):
        tr = sim(name, "robust", x0, dt=dt)
        peaks.append(_err(tr)[_idx(tr, tr.summary.reach_time):].max())
    assert peaks[1] < 0.65 * peaks[0]
    assert peaks[1] < 0.07


def test_lemma1_example3_error_small_everywhere(sim):
    tr = sim("example3", "robust", EX3_X0)
    assert tr.summary.reach_time == 0.0
    assert _err(tr).max() < 0.05


# ============================================================================= Theorem 1
@pytest.mark.parametrize("name, x0, last", [(n, x, 11 if n == "example2" else 6) for n, x in RUNS], ids=RUN_IDS)
def test_theorem1_W0_decreasing_after_tf(sim, name, x0, last):
    tr = sim(name, "robust", x0)
    tf = tr.summary.tf
    W = np.array([tr.W0[_idx(tr, tf + k)] for k in range(0, last + 1)])
    assert np.all(np.diff(W) < 0), np.diff(W)
    # W0(x(t)) < W0(x(t_f)) for t >= t_f (the proof's last inequality), once past the first
    # chattering steps at t_f itself
    k = _idx(tr, tf)
    assert tr.W0[k + 100:].max() < tr.W0[k]


@pytest.mark.parametrize("name, x0", RUNS, ids=RUN_IDS)
def test_theorem1_max_W0_rise_after_tf_is_chattering_level(sim, name, x0):
    rises = []
    for dt in (1e-4, 5e-5):
        tr = sim(name, "robust", x0, dt=dt)
        s = tr.summary
        k = int(math.ceil(s.tf / dt - 1e-9))
        # the summary's value is the largest one-step rise from t_f on: recompute it
        assert s.max_W0_rise_after_tf == pytest.approx(np.diff(tr.W0[k - 1:]).max(), rel=1e-12, abs=1e-15)
        assert s.max_W0_rise_after_tf < 1e-5
        rises.append(s.max_W0_rise_after_tf)
    assert rises[1] < 0.5 * rises[0]          # first-order or better in dt (observed: ~dt^2)


def test_theorem1_W0_at_origin_is_the_limit(sim, ex2):
    tr = sim("example2", "robust", (3.5, 1.5))
    W_origin = float(ex2.energy.numeric("W0")(np.zeros(2)))
    assert W_origin == pytest.approx(-1000 * math.exp(-4) - 0.7, abs=1e-12)
    assert 0 < tr.W0[-1] - W_origin < 1e-2


def test_nominal_without_disturbance_W0_decreases_every_step(sim):
    """Assumption 1.4 along the nominal trajectory: grad W0 . (f + g u_nom) = -sqrt(a^2 + gamma|b|^4) < 0.

    With no disturbance, Euler on the nominal loop must decrease W0 at every step.  (This needs
    u_nom built from b = grad W0 . g; in Example 3 sigma = grad V . g differs from b inside X.)
    """
    for name, x0 in [("example2", (3.5, 1.5)), ("example3", EX3_X0)]:
        tr = sim(name, "nominal", x0, horizon=3.0, disturbance=False)
        assert np.diff(tr.W0).max() < 0, name


# ============================================================================= safety
@pytest.mark.parametrize("name, x0", RUNS, ids=RUN_IDS)
def test_robust_runs_are_safe_and_converge_at_two_steps(sim, exs, name, x0):
    margins = []
    for dt in (1e-4, 5e-5):
        tr = sim(name, "robust", x0, dt=dt)
        s = tr.summary
        assert s.status == "horizon reached"
        assert s.entered_unsafe is False and s.first_unsafe_time is None and s.safe
        assert not np.any(exs[name].energy.cbf.unsafe.contains(tr.x))
        assert s.min_barrier_margin > 0.1
        assert s.final_norm < 0.01
        assert s.final_norm == pytest.approx(float(np.linalg.norm(tr.x[-1])), rel=1e-12)
        assert s.steps == int(round(exs[name].horizon / dt))
        margins.append(s.min_barrier_margin)
    assert margins[0] == pytest.approx(margins[1], abs=5e-3)


def test_robust_margins_values(sim):
    """Regression values (dt = 1e-4): Example 2 keeps ~0.149 from dD, Example 3 ~0.579."""
    for x0 in EX2_X0S:
        assert sim("example2", "robust", x0).summary.min_barrier_margin == pytest.approx(0.149, abs=2e-3)
    assert sim("example3", "robust", EX3_X0).summary.min_barrier_margin == pytest.approx(0.5785, abs=2e-3)


def _ray_boundary_ex2(count=20000):
    ang = np.linspace(0, 2 * np.pi, count, endpoint=False)
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    c = np.array([2.0, 0.0])
    lo, hi = np.zeros(count), np.full(count, 1 - 1e-12)
    with np.errstate(all="ignore"):
        for _ in range(70):
            mid = 0.5 * (lo + hi)
            p = c + mid[:, None] * dirs
            h = 1 / (1 - (p[:, 0] - 2) ** 2) + 1 / (1 - p[:, 1] ** 2) - 4
            lo, hi = np.where(h < 0, mid, lo), np.where(h < 0, hi, mid)
    return c + (0.5 * (lo + hi))[:, None] * dirs


def test_min_barrier_margin_matches_independent_distance(sim):
    tree = cKDTree(_ray_boundary_ex2())
    for x0 in EX2_X0S:
        tr = sim("example2", "robust", x0)
        d, _ = tree.query(tr.x[::5])
        s = tr.summary
        assert d.min() == pytest.approx(s.min_barrier_margin, abs=2e-3)
        assert s.min_barrier_margin <= d.min() + 1e-9        # refined value is not worse than samples
        di, _ = tree.query(tr.x[_idx(tr, s.min_barrier_margin_time)])
        assert di == pytest.approx(s.min_barrier_margin, abs=2e-4)


def test_nominal_from_2_1_enters_D_robust_does_not(sim, ex2):
    """The paper's contrast for x0 = (2, 1): the nominal loop crosses D, the robust one does not."""
    for dt in (1e-4, 5e-5):
        nom = sim("example2", "nominal", (2.0, 1.0), dt=dt)
        s = nom.summary
        assert s.entered_unsafe is True and s.min_barrier_margin < -0.1
        inside = ex2.energy.cbf.unsafe.contains(nom.x)
        assert inside.any()
        assert s.first_unsafe_time == pytest.approx(np.flatnonzero(inside)[0] * dt, abs=1e-12)
        assert s.first_unsafe_time < 0.1
        assert s.reach_time is None and s.tf is None
        assert sim("example2", "robust", (2.0, 1.0), dt=dt).summary.entered_unsafe is False


def test_example3_smc_without_phi_enters_D(sim, ex3):
    """Example 3: unit SMC without the planned transient crosses D before reaching the manifold."""
    for dt in (1e-4, 5e-5):
        tr = sim("example3", "smc", EX3_X0, dt=dt)
        s = tr.summary
        assert s.entered_unsafe is True, (dt, s.min_barrier_margin)
        assert s.min_barrier_margin < 0
        assert ex3.energy.cbf.unsafe.contains(tr.x).any()
        assert s.first_unsafe_time is not None and s.first_unsafe_time < s.reach_time


def test_example3_smc_reaches_sigma_zero_and_converges(sim):
    tr = sim("example3", "smc", EX3_X0)
    s = tr.summary
    assert s.reach_time is not None and s.reach_time < 1.0
    np.testing.assert_array_equal(tr.phi, 0.0)
    assert s.final_norm < 0.01


# ============================================================================= recorded arrays vs symbolic core
def _lambdified(ex):
    sy = ex.system
    st = sy.states
    return (sp.lambdify([st], sy.f, "numpy"), sp.lambdify([st], sy.g, "numpy"),
            sp.lambdify([t_sym, st], sy.delta, "numpy"), sp.lambdify([t_sym, st], sy.Delta_g, "numpy"),
            sp.lambdify([t_sym], sy.rho, "numpy"))


def _rows(tr, ex, count=60, seed=0):
    """Sample row indices, forcing some inside X (where the branches differ) and around t_f."""
    rng = np.random.default_rng(seed)
    n = len(tr.t) - 1
    rows = set(rng.integers(0, n, size=count).tolist())
    inX = np.flatnonzero(ex.energy.region.contains(tr.x[:-1]))
    if len(inX):
        rows |= set(inX[np.linspace(0, len(inX) - 1, 20).astype(int)].tolist())
    if tr.summary.tf:
        k = _idx(tr, tr.summary.tf)
        rows |= {k - 2, k - 1, k, k + 1}
    return sorted(r for r in rows if 0 <= r < n)


@pytest.mark.slow
@pytest.mark.parametrize("name, x0, kind", [("example2", (3.5, 1.5), "robust"), ("example2", (2.0, 1.0), "nominal"),
                                            ("example3", EX3_X0, "robust"), ("example3", EX3_X0, "nominal")],
                         ids=["ex2-robust", "ex2-nominal", "ex3-robust", "ex3-nominal"])
def test_recorded_energy_quantities_match_symbolic(sim, exs, name, x0, kind):
    ex = exs[name]
    tr = sim(name, kind, x0)
    np.testing.assert_allclose(tr.W0, ex.energy.numeric("W0")(tr.x), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(tr.sigma, ex.manifold.numeric("sigma")(tr.x).reshape(tr.sigma.shape),
                               rtol=1e-10, atol=1e-10)
    B = SplitFunction(ex.energy.cbf.split, ex.states, ex.energy.region)(tr.x)
    np.testing.assert_allclose(tr.B, B, rtol=1e-11, atol=1e-14)
    if kind == "robust":
        np.testing.assert_allclose(tr.phi, ex.default_transient(x0)(tr.t), rtol=0, atol=1e-12)
    else:
        np.testing.assert_array_equal(tr.phi, 0.0)
        np.testing.assert_array_equal(tr.u, tr.u_nom)
        np.testing.assert_array_equal(tr.gain, 0.0)


@pytest.mark.parametrize("name, x0, kind", [("example2", (3.5, 1.5), "robust"), ("example2", (2.0, 1.0), "nominal"),
                                            ("example3", EX3_X0, "robust"), ("example3", EX3_X0, "nominal")],
                         ids=["ex2-robust", "ex2-nominal", "ex3-robust", "ex3-nominal"])
def test_recorded_u_nom_is_sontag_formula_of_W0(sim, exs, name, x0, kind):
    """u_nom = -(a + sqrt(a^2 + gamma |b|^4)) / |b|^2 b with a = grad W0 . f, b = grad W0 . g."""
    ex = exs[name]
    tr = sim(name, kind, x0)
    f, g, *_ = _lambdified(ex)
    G = ex.energy.numeric("grad")
    gamma = ex.gamma
    rows = _rows(tr, ex)
    for r in rows:
        x = tr.x[r]
        gw = G(x).reshape(-1)
        a = float(gw @ np.asarray(f(x), dtype=float).reshape(-1))
        b = gw @ np.asarray(g(x), dtype=float).reshape(len(x), -1)
        bb = float(b @ b)
        root = math.sqrt(a * a + gamma * bb * bb)
        num = a + root if a > 0 else gamma * bb * bb / (root - a)
        ref = -num / bb * b
        np.testing.assert_allclose(tr.u_nom[r], ref, rtol=1e-8, atol=1e-10, err_msg=f"row {r}, x = {x}")
        # hence the nominal part alone makes W0 decrease: a + b . u_nom = -sqrt(a^2 + gamma |b|^4)
        assert a + float(b @ tr.u_nom[r]) == pytest.approx(-root, rel=1e-8, abs=1e-10)


@pytest.mark.parametrize("name, x0", [("example2", (3.5, 1.5)), ("example3", EX3_X0)], ids=["ex2", "ex3"])
def test_recorded_gain_and_unit_control_match_lemma1(sim, exs, name, x0):
    """k = (rho_0 + |g0^-1 phi'| + q)/(1 + mu), rho_0 = |g0^-1 J (f + g u_nom)| + eps |u_nom| + rho;
    u = u_nom - k s/|s| with s = g0^T (sigma - phi)."""
    ex = exs[name]
    sy = ex.system
    tr = sim(name, "robust", x0)
    phi = ex.default_transient(x0)
    f, g, _, _, rho = _lambdified(ex)
    Jf = ex.manifold.numeric("jacobian")
    for r in _rows(tr, ex, seed=1):
        x, t = tr.x[r], tr.t[r]
        gm = np.asarray(g(x), dtype=float).reshape(sy.n, sy.m)
        J = Jf(x).reshape(sy.m, sy.n)
        g0 = J @ gm
        un = tr.u_nom[r]
        w = np.linalg.solve(g0, J @ (np.asarray(f(x), dtype=float).reshape(-1) + gm @ un))
        z = np.linalg.solve(g0, phi.derivative(t))
        rho0 = np.linalg.norm(w) + sy.eps * np.linalg.norm(un) + float(rho(t))
        k = (rho0 + np.linalg.norm(z) + ex.q) / (1 + sy.mu)
        assert tr.gain[r] == pytest.approx(k, rel=1e-9), (r, t)
        s = g0.T @ (tr.sigma[r] - tr.phi[r])
        if np.linalg.norm(s) > 0:
            np.testing.assert_allclose(tr.u[r], un - k * s / np.linalg.norm(s), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name, x0, kind", [("example2", (3.5, 1.5), "robust"), ("example3", EX3_X0, "robust"),
                                            ("example3", EX3_X0, "smc")], ids=["ex2", "ex3", "ex3-smc"])
def test_states_follow_forward_euler(sim, exs, name, x0, kind):
    """x[k+1] = x[k] + dt (f + g ((I + Delta_g) u + delta)) at t_k = k dt, with the system's own
    (independently lambdified) f, g, delta, Delta_g."""
    ex = exs[name]
    sy = ex.system
    tr = sim(name, kind, x0)
    f, g, d, Dg, _ = _lambdified(ex)
    dt = tr.summary.dt
    for r in _rows(tr, ex, seed=2):
        x, t, u = tr.x[r], r * dt, tr.u[r]
        gm = np.asarray(g(x), dtype=float).reshape(sy.n, sy.m)
        Dm = np.asarray(Dg(t, x), dtype=float).reshape(sy.m, sy.m)
        dv = np.asarray(d(t, x), dtype=float).reshape(-1)
        xdot = np.asarray(f(x), dtype=float).reshape(-1) + gm @ ((np.eye(sy.m) + Dm) @ u + dv)
        np.testing.assert_allclose(tr.x[r + 1], x + dt * xdot, rtol=1e-12, atol=1e-12, err_msg=f"row {r}")
        assert tr.t[r] == pytest.approx(t, abs=1e-15)


# ============================================================================= determinism, backends, options
def test_runs_are_bit_identical(sim, ex2):
    ref = sim("example2", "robust", (3.5, 1.5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = simulate(ex2.manifold, RobustController(ex2.transients[(3.5, 1.5)], ex2.q), (3.5, 1.5), ex2.horizon)
    for name in ("t", "x", "u", "u_nom", "sigma", "phi", "W0", "B", "gain"):
        assert np.array_equal(getattr(ref, name), getattr(again, name)), name
    assert ref.summary.as_dict() == again.summary.as_dict()


@pytest.mark.slow
def test_runs_are_bit_identical_example3(ex3):
    ctrl = RobustController(ex3.transients[EX3_X0], ex3.q)
    a = simulate(ex3.manifold, ctrl, EX3_X0, 2.0)
    b = simulate(ex3.manifold, ctrl, EX3_X0, 2.0)
    for name in ("x", "u", "sigma", "W0", "gain"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.slow
@pytest.mark.parametrize("name, x0, kind", [("example2", (3.5, 1.5), "robust"), ("example2", (3.5, 1.5), "nominal"),
                                            ("example2", (3.5, 1.5), "smc"), ("example3", EX3_X0, "robust")],
                         ids=["ex2-robust", "ex2-nominal", "ex2-smc", "ex3-robust"])
def test_numba_and_python_backends_agree(sim, name, x0, kind):
    """(Not runs that dive into D, e.g. the nominal one from (2, 1) or Example 3's SMC: the
    barrier is stiff there and the last-ulp differences of the two backends' libm grow to O(1)
    within 0.2 s.)"""
    a = sim(name, kind, x0, horizon=0.2, backend="numba")
    b = sim(name, kind, x0, horizon=0.2, backend="python")
    assert len(a.t) == len(b.t) == 2001
    for attr in ("x", "u", "u_nom", "sigma", "phi", "W0", "B", "gain"):
        np.testing.assert_allclose(getattr(a, attr), getattr(b, attr), rtol=1e-12, atol=1e-12, err_msg=attr)
    sa, sb = a.summary, b.summary
    assert (sa.entered_unsafe, sa.steps, sa.status, sa.reach_time) == (sb.entered_unsafe, sb.steps, sb.status, sb.reach_time)
    assert sa.min_barrier_margin == pytest.approx(sb.min_barrier_margin, abs=1e-12)


def test_record_every_subsamples_exactly(sim):
    full = sim("example2", "robust", (2.0, 1.0), horizon=2.0)
    sub = sim("example2", "robust", (2.0, 1.0), horizon=2.0, record_every=7)
    assert len(sub.t) == 20000 // 7 + 1
    for attr in ("t", "x", "u", "sigma", "W0", "gain"):
        np.testing.assert_array_equal(getattr(sub, attr), getattr(full, attr)[::7], err_msg=attr)
    # safety is judged at every step, not only the recorded ones
    assert sub.summary.entered_unsafe == full.summary.entered_unsafe
    assert sub.summary.max_abs_u == full.summary.max_abs_u
    assert sub.summary.reach_time == full.summary.reach_time


def test_record_every_does_not_hide_unsafe_steps(sim):
    full = sim("example2", "nominal", (2.0, 1.0), horizon=1.0)
    sub = sim("example2", "nominal", (2.0, 1.0), horizon=1.0, record_every=1000)
    assert len(sub.t) == 11
    assert sub.summary.entered_unsafe is True
    assert sub.summary.first_unsafe_time == full.summary.first_unsafe_time


def test_stop_on_unsafe(sim):
    full = sim("example2", "nominal", (2.0, 1.0))
    tr = sim("example2", "nominal", (2.0, 1.0), stop_on_unsafe=True)
    s = tr.summary
    assert s.status == "stopped in D"
    assert s.first_unsafe_time == full.summary.first_unsafe_time
    assert s.steps == int(round(s.first_unsafe_time / s.dt))
    assert tr.t[-1] == pytest.approx(s.first_unsafe_time, abs=1e-12)
    np.testing.assert_array_equal(tr.x, full.x[: len(tr.t)])


def test_conv_tol_stops_when_converged(sim):
    tr = sim("example2", "robust", (2.0, 1.0), conv_tol=0.1)
    s = tr.summary
    assert s.status == "converged (early stop)" and s.verdict == "safe and converged"
    assert s.final_norm < 0.1
    assert s.steps < 150000
    full = sim("example2", "robust", (2.0, 1.0))
    np.testing.assert_array_equal(tr.x, full.x[: len(tr.t)])
    assert np.all(full.norm[: len(tr.t) - 1] >= 0.1)         # it stopped at the first such step


def test_disturbance_flag(sim, ex2):
    on = sim("example2", "robust", (2.0, 1.0), horizon=1.0)
    off = sim("example2", "robust", (2.0, 1.0), horizon=1.0, disturbance=False)
    np.testing.assert_array_equal(on.x[0], off.x[0])
    assert not np.array_equal(on.x, off.x)
    # step 0 -> 1: the difference is exactly dt * g * delta(0, x0) = 0 (sin 0 = 0); at step 1 it is not
    assert np.array_equal(on.x[1], off.x[1])
    assert not np.array_equal(on.x[2], off.x[2])


def test_summary_fields(sim, ex2):
    tr = sim("example2", "robust", (3.5, 1.5))
    s = tr.summary
    assert s.controller == "robust"
    assert s.tf == ex2.transients[(3.5, 1.5)].tf
    assert s.x0 == [3.5, 1.5]
    assert s.dt == 1e-4 and s.steps == 150000 and len(tr) == 150001
    assert s.max_abs_u == pytest.approx(np.abs(tr.u).max(), rel=1e-12)
    assert set(s.cli_dict()) == {"verdict", "reason", "converged", "entered_unsafe", "first_unsafe_time",
                                 "min_barrier_margin", "reach_time", "final_norm", "max_abs_u", "steps", "status",
                                 "margin_sampled_every", "margin_over", "entered_between_steps", "how",
                                 "recorded_every", "bounds", "hypotheses", "notes", "step_check"}
    assert s.margin_over == "every segment" and not s.entered_between_steps
    assert "every segment of the Euler polygon" in s.how and "150000 steps" in s.how
    assert s.step_check is None                       # safe and converged: no rerun at dt/2
    assert s.verdict == "safe and converged" and s.converged
    assert s.as_dict()["min_barrier_margin"] == s.min_barrier_margin
    np.testing.assert_allclose(tr.norm, np.linalg.norm(tr.x, axis=1))
    nom = sim("example2", "nominal", (3.5, 1.5))
    assert nom.summary.controller == "nominal" and nom.summary.tf is None and nom.summary.reach_time is None


# ============================================================================= metrics
def test_metrics_signed_distances(ex2):
    D = ex2.energy.cbf.unsafe
    c4_point = np.array([2 - math.sqrt(2 / 3), 0.0])          # on dD, closest to the origin
    pts = np.array([[2.0, 0.0], c4_point - [0.1, 0.0], [0.0, 0.0], [2.0, 1.0]])
    d = metrics.signed_distances(D, pts)
    assert d[0] < 0 and d[1] == pytest.approx(0.1, abs=1e-3)
    assert d[2] == pytest.approx(math.sqrt(ex2.energy.constants().c4), abs=1e-3)   # origin to dD
    assert d[3] > 0
    # depth of the centre (2, 0) = its distance to dD, from an independent sampling of dD
    depth = -d[0]
    bd = _ray_boundary_ex2(4000)
    assert depth == pytest.approx(np.linalg.norm(bd - [2.0, 0.0], axis=1).min(), abs=2e-3)


def test_metrics_min_margin_refines(ex2):
    D = ex2.energy.cbf.unsafe
    p = np.array([[0.5, 0.0], [2 - math.sqrt(2 / 3) - 0.05, 0.0]])
    m, i = metrics.min_margin(D, p)
    assert i == 1
    assert m == pytest.approx(0.05, abs=1e-8)


def test_metrics_time_inside(ex2):
    D = ex2.energy.cbf.unsafe
    t = np.arange(6) * 0.1
    pts = np.array([[0, 0], [2, 0], [2, 0.1], [0, 0], [2, 0], [0, 0]], dtype=float)
    assert metrics.time_inside(D, t, pts) == [(0.1, 0.2), (0.4, 0.4)]
    assert metrics.time_inside(D, t, np.zeros((6, 2))) == []


@pytest.mark.slow
@pytest.mark.parametrize("x0, kind", [((3.5, 1.5), "robust"), ((2.0, 1.0), "nominal"), ((3.0, 1.0), "smc"),
                                      ((2.5, 1.25), "nominal")])
def test_the_margin_is_over_every_step_whatever_is_recorded(ex2, x0, kind):
    from ssmc.control import NominalController, RobustController, UnitSMC

    ctrl = {"robust": RobustController(ex2.default_transient(x0), ex2.q), "nominal": NominalController(ex2.gamma),
            "smc": UnitSMC(ex2.q)}[kind]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        full = simulate(ex2.manifold, ctrl, x0, 4.0).summary
        kmin = round(full.min_barrier_margin_time / ex2.dt)
        for rec in (13, 1000, 40000):
            assert kmin % rec != 0                   # the closest step is not a recorded one
            s = simulate(ex2.manifold, ctrl, x0, 4.0, record_every=rec).summary
            assert (s.min_barrier_margin, s.min_barrier_margin_time) == (full.min_barrier_margin,
                                                                          full.min_barrier_margin_time), rec
            assert s.margin_sampled_every == 1 and s.recorded_every == rec
