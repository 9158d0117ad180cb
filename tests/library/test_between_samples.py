"""No verdict or check rests on points it never looked at: minimal systems of our own, one per
kind of failure (the cases a new user found are kept apart from the suite)."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import sympy as sp

from ssmc import manifold_checks
from ssmc.checks import check_design
from ssmc.barrier import ControlBarrierFunction
from ssmc.energy import EnergyFunction
from ssmc.manifold import SafeManifold
from ssmc.systems import Region, UncertainSystem, t
from ssmc.errors import SSMCError, SSMCWarning

x1, x2 = sp.symbols("x1 x2", real=True)
H = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)          # poles on dX, X = (1, 3) x (-1, 1)
B = sp.exp(-H) - sp.exp(-4)


def box():
    return Region.box((x1, x2), [(1, 3), (-1, 1)])


def manifold(level, f=(x2, -x1), delta=(0,), rho=0, Delta_g=None, eps=0.0, mu=0.0, lam=1000, kappa=-0.7):
    S = UncertainSystem((x1, x2), f=list(f), g=[[0], [1]], delta=list(delta), rho=rho, Delta_g=Delta_g,
                        eps=eps, mu=mu)
    cbf = ControlBarrierFunction((x1, x2), B, box(), eps=sp.exp(-4), unsafe_level=level)
    return SafeManifold(EnergyFunction(S, x1 ** 2 + x1 * x2 + x2 ** 2, cbf, lam=lam, kappa=kappa), F="X")


def row(table, start):
    (r,) = [r for r in table if r.name.startswith(start)]
    return r


def test_a_needle_of_D_through_dX_between_the_face_samples_is_refused():
    """D, a needle 2e-4 wide along x1 from 1.6 to 3.2, leaves X through the face x1 = 3 between
    its samples (spacing 0.05): the face minimisation of d finds it."""
    needle = ((x1 - 2.4) / 0.8) ** 2 + ((x2 - 0.0123) / 1e-4) ** 2 - 1
    with pytest.raises(SSMCError, match=r"D: not inside X: .* at x = \[2\.99999.*, 0\.0123\].*optimised: the "
                                        r"minimum of d over the face x1 = 3"):
        ControlBarrierFunction((x1, x2), B, box(), eps=sp.exp(-4), unsafe_level=needle)
    # the same needle kept inside X (it ends at x1 = 2.9) is accepted
    ControlBarrierFunction((x1, x2), B, box(), eps=sp.exp(-4),
                           unsafe_level=((x1 - 2.25) / 0.65) ** 2 + ((x2 - 0.0123) / 1e-4) ** 2 - 1)


@pytest.mark.slow
def test_a_check_over_no_point_of_D_is_inconclusive():
    """D thinner than the sample's spacing (2e-5 across, the grid's spacing is 0.01): no sample
    point lies in D, so CBF (i) looked at nothing and is "inconclusive", never "holds"."""
    thin = ((x1 - 2.0) / 0.5) ** 2 + ((x2 - 0.00123) / 1e-5) ** 2 - 1
    M = manifold(thin, lam=10, kappa=-1)
    r = row(check_design(M), "CBF (i)")
    assert r.holds == "inconclusive"
    assert "over 0 points of D" in r.evidence and "nothing was checked" in r.evidence
    # a D the sample sees: the row holds, on its points
    r = row(check_design(manifold(H - 4)), "CBF (i)")
    assert r.holds is True and " 0 points" not in r.evidence


@pytest.mark.slow
def test_c4_at_a_corner_of_dD_is_not_certified_and_says_so():
    """D a diamond |x1 - 2| + |x2 - 0.3| < 0.5: the nearest point of dD to the origin is its
    corner (1.5, 0.3), where 2x is no multiple of any gradient of d.  c4 comes out right (2.34),
    but its KKT certificate fails, and check_design says so in a row of its own."""
    diamond = sp.Abs(x1 - 2) + sp.Abs(x2 - sp.Rational(3, 10)) - sp.Rational(1, 2)
    M = manifold(diamond, lam=10, kappa=-1)
    k = M.energy.constants()
    assert k.c4 == pytest.approx(1.5 ** 2 + 0.3 ** 2, abs=1e-6)
    r = row(check_design(M), "c4 = min ||x||^2 on dD")
    assert r.holds == "inconclusive"
    assert "not certified" in r.evidence and "corner or kink" in r.evidence and "sampled bound" in r.evidence
    r = row(check_design(manifold(H - 4)), "c4 = min ||x||^2 on dD")
    assert r.holds is True and "KKT point" in r.evidence


@pytest.mark.slow
def test_the_time_bound_is_sampled_over_the_horizon_and_rows_name_their_domain():
    """delta = sin(t) with rho(t) = 1 for t <= 2 pi and 0.5 after (a bound that only fails after
    one period): over [0, 2 pi] the row holds, over a 15 s horizon it fails, and each row says
    which window and how many samples it looked at."""
    rho = sp.Piecewise((1, t <= 2 * sp.pi), (sp.Rational(1, 2), True))
    M = manifold(H - 4, delta=(sp.sin(t),), rho=rho)
    short = row(check_design(M), "Section II: ||delta|| <= rho")
    assert short.holds is True and "on 64 x 64 samples of X x [0, 2 pi]" in short.evidence
    long = row(check_design(M, horizon=15.0), "Section II: ||delta|| <= rho")
    assert long.holds is False and "on 64 x 153 samples of X x [0, 15] s (the horizon)" in long.evidence
    assert "inside X only" in long.evidence


@pytest.mark.slow
def test_states_not_declared_real_are_accepted_with_one_warning():
    """Example 2's f written with plain symbols (no real=True), |x2| included: the real symbols of
    the same names are used, with one warning, and the design and a run work as with real ones."""
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    y1, y2 = sp.symbols("y1 y2")                 # fresh names: the warning is once per name
    s = (sp.Rational(4, 5) + sp.Rational(1, 5) * sp.exp(-100 * sp.Abs(y2))) * sp.tanh(10 * y2) + y2
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        S = UncertainSystem((y1, y2), f=[y2, -s - y1], g=[[0], [1]], delta=[0], rho=0)
        X = Region.box((y1, y2), [(1, 3), (-1, 1)])
        h = 1 / (1 - (y1 - 2) ** 2) + 1 / (1 - y2 ** 2)
        cbf = ControlBarrierFunction((y1, y2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
        E = EnergyFunction(S, y1 ** 2 + y1 * y2 + y2 ** 2, cbf, lam=1000, kappa=-0.7)
    notes = [w for w in caught if issubclass(w.category, SSMCWarning) and "not declared real" in str(w.message)]
    assert len(notes) == 1 and "y1, y2" in str(notes[0].message)
    assert all(s.is_real for s in S.states) and S.states == cbf.states == E.states
    M = SafeManifold(E, F="X")
    run = simulate(M, NominalController(), (3.5, 1.5), 0.5)
    assert np.all(np.isfinite(run.x)) and run.summary.steps == 5000


@pytest.mark.slow
def test_a_run_that_crosses_g0_0_outside_the_checked_box_lists_it():
    """g = (x1 - 12, 0) with V = x1^2 + x2^2: outside X, g0 = (4 x1 - 24)(x1 - 12) vanishes at
    x1 = 6 and x1 = 12, beyond the box the design check samples, which finds g0 non-singular.
    The unit SMC from (13, 3), carried by f = -x toward the origin, crosses x1 = 12: the loop
    sees det g0 change sign, and the run's failed hypotheses say where; |u| reaches 1e5 there."""
    from ssmc.control import UnitSMC
    from ssmc.simulation import simulate

    S = UncertainSystem((x1, x2), f=[-x1, -x2], g=[[x1 - 12], [0]], delta=[0], rho=0)
    cbf = ControlBarrierFunction((x1, x2), B, box(), eps=sp.exp(-4), unsafe_level=H - 4)
    M = SafeManifold(EnergyFunction(S, x1 ** 2 + x2 ** 2, cbf, lam=10, kappa=-1), F="X")
    assert manifold_checks.g0_singularity(M)["holds"] is True      # the sampled box misses both zeros
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        s = simulate(M, UnitSMC(q=0.5), (13.0, 3.0), 1.0).summary
    assert s.g0_along["sign_change_time"] == pytest.approx(0.03, abs=0.005)
    assert s.g0_along["x_sign_change"][0] == pytest.approx(12.0, abs=0.01) and s.max_abs_u > 1e4
    (h,) = [h for h in s.hypotheses if h["name"] == "g0 non-singular along the run"]
    assert h["holds"] is False and "changed sign along the run at t = 0.03" in h["evidence"]
    assert h["how"] == "along the run (every step)"
    # every failed hypothesis says how it was obtained (here the sampled design checks too)
    assert all(x["how"].startswith(("sampled", "along the run", "at a point", "closed form")) for x in s.hypotheses)
    # a start that stays on one side (x1 from 3 down to 0: g0 > 0 throughout) keeps the hypothesis
    s = simulate(M, UnitSMC(q=0.5), (3.0, 3.0), 1.0).summary
    assert s.g0_along["sign_change_time"] is None and s.g0_along["min_abs_det"] > 0
    assert not [h for h in s.hypotheses if h["name"] == "g0 non-singular along the run"]


@pytest.mark.slow
def test_a_verdict_that_is_an_artefact_of_the_step_says_so():
    """f = (-3000 x1, -x2): the stiff mode makes Euler unstable at dt = 1e-3 (|1 - 3| > 1).  The
    run "diverged", and simulate reruns it at dt/2, where it is safe and converged: the reason
    says that the verdict depends on the step, and the verdict itself stays one of the five.  At
    dt = 5e-4 the run is safe and converged, with no step check."""
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    M = manifold(H - 4, f=(-3000 * x1, -x2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        s = simulate(M, NominalController(), (0.5, 2.0), 5.0, 1e-3).summary
    assert s.verdict == "diverged"
    assert s.step_check["dt"] == 5e-4 and s.step_check["verdict"] == "safe and converged"
    assert s.step_check["same"] is False
    assert s.reason.endswith("at dt/2 = 0.0005 s: safe and converged: the verdict depends on the step")
    assert s.cli_dict()["step_check"]["verdict"] == "safe and converged"
    s = simulate(M, NominalController(), (0.5, 2.0), 5.0, 5e-4).summary
    assert s.verdict == "safe and converged" and s.step_check is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        s = simulate(M, NominalController(), (0.5, 2.0), 5.0, 1e-3, step_check=False).summary
    assert s.verdict == "diverged" and s.step_check is None and "dt/2" not in s.reason


@pytest.mark.slow
def test_euler_instability_of_a_stable_mode_is_warned_before_the_run():
    """The Jacobian of f + g u_nom at x0 has the eigenvalue -3000: Euler multiplies that mode by
    |1 - 3000 dt| per step, 2 at dt = 1e-3, so simulate warns before running and names the
    largest stable step, 2/3000; at dt = 5e-4 (|1 - 1.5| < 1) it says nothing."""
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    M = manifold(H - 4, f=(-3000 * x1, -x2))
    with pytest.warns(SSMCWarning, match=r"dt = 0\.001 is beyond Euler's stability at x0 = \[0\.5, 2\.0\].*"
                                         r"eigenvalue -3000.*\|1 \+ dt lambda\| = 2 > 1.*dt < 0\.000667"):
        simulate(M, NominalController(), (0.5, 2.0), 0.01, 1e-3, step_check=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SSMCWarning)
        simulate(M, NominalController(), (0.5, 2.0), 0.01, 5e-4, step_check=False)


@pytest.mark.slow
def test_a_map_of_an_unstable_drift_system_agrees_cell_by_cell_with_simulate():
    """f = (0.3 x1, -x2), g = (0, 1): the input does not reach the unstable mode x1.  From a start
    near the origin the state first enters the convergence ball (x2 decays), then x1 takes it out
    again, towards D.  A map that stopped at the ball called such cells "safe and converged";
    the map runs every cell to the horizon, so each of its 100 verdicts is its own simulate
    verdict, at dt and at dt/2.  A map that opts into conv_tol shows what the early stop hid."""
    from ssmc import batch, maps
    from ssmc.control import NominalController
    from ssmc.problem import Problem
    from ssmc.simulation import simulate
    from ssmc.verdict import convergence_radius

    M = manifold(H - 4, f=(sp.Rational(3, 10) * x1, -x2))
    P = Problem("unstable drift", M.system, M.energy, M, q=0.5, gamma=2.0, initial_conditions=[],
                transients={}, horizon=15.0, dt=1e-3)
    bounds = [(-0.45, 0.45), (-0.45, 0.45)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        m = maps.safety_map(P, "nominal", bounds, 10, horizon=15.0)
        assert not m.excluded.any()
        for i, x0 in enumerate(m.points):
            for dt, v in ((m.dt, m.verdict), (m.dt / 2, m.verdict_half)):
                s = simulate(M, NominalController(), x0, 15.0, dt, record_every=1000, step_check=False).summary
                assert v[i] == batch.VERDICTS.index(s.verdict), (x0.tolist(), dt, s.verdict)
        assert np.sum(m.verdict == batch.VERDICTS.index("safe and converged")) == 0   # x1 = 0 is off the grid
        early = maps.safety_map(P, "nominal", bounds, 10, horizon=15.0, conv_tol=convergence_radius(M.region))
    lied = np.flatnonzero((early.verdict == 0) & (m.verdict != 0))
    assert len(lied) >= 4                      # cells near the origin: "converged" at the ball, not at T


@pytest.mark.slow
def test_a_run_at_rest_inside_the_convergence_radius_is_not_converged():
    """X = (100, 102) x (-1, 1) is far from the origin, so the convergence radius is 10.
    f = (x2, -x2 - x1 (x1 - 3)), g = (0, x1 - 3): the nominal run from (3.5, 0.5) comes to
    rest at x = (2.7, 0), 2.7 from the origin, inside the radius.  It is "safe, not converged",
    and the reason says where it came to rest.  The same rule judges batches and maps."""
    from ssmc import batch
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    X = Region.box((x1, x2), [(100, 102), (-1, 1)])
    h = 1 / (1 - (x1 - 101) ** 2) + 1 / (1 - x2 ** 2)
    cbf = ControlBarrierFunction((x1, x2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    S = UncertainSystem((x1, x2), f=[x2, -x2 - x1 * (x1 - 3)], g=[[0], [x1 - 3]], delta=[0], rho=0)
    M = SafeManifold(EnergyFunction(S, x1 ** 2 + x2 ** 2, cbf, lam=10, kappa=-1), F="X")
    s = simulate(M, NominalController(), (3.5, 0.5), 20.0, 1e-3, record_every=10, step_check=False).summary
    assert s.convergence_radius == pytest.approx(10.0) and s.final_norm < 3.0
    assert s.verdict == "safe, not converged" and not s.converged
    assert s.reason.startswith("stayed out of [D] and came to rest at x = (2.7")
    assert "within the convergence radius 10 but not at the origin" in s.reason
    res = batch.simulate_batch(M, NominalController(), [(3.5, 0.5)], 20.0, 1e-3)
    assert batch.VERDICTS[res.verdict()[0]] == s.verdict and not res.converged[0]


# --- kind 1: the Euler polygon between its steps --------------------------------------------
# x1' = x1 is integrated exactly by Euler (x1_k = 1.5 (1 + dt)^k), x2' = -50 x2 + u stays near 0:
# the wall of D, 8e-4 thick at x1 = c, lies between the steps k = 287 and 288 at dt = 1e-3
# (1e-3 from each), so no step is in D, while one step at dt/2 is.
_XS = 1.5 * 1.001 ** np.arange(400)
_K = int(np.searchsorted(_XS, 2.0))
_C = sp.nsimplify(round((_XS[_K - 1] + _XS[_K]) / 2, 6))
WALL = ((x1 - _C) / sp.Rational(4, 10000)) ** 2 + (x2 / sp.Rational(1, 2)) ** 2 - 1


def _wall():
    return manifold(WALL, f=(x1, -50 * x2), lam=10, kappa=-1)


@pytest.mark.slow
def test_a_thin_wall_crossed_between_two_steps_is_entered():
    """No step of the run lies in the wall (the smallest margin over the steps is positive), but
    the segment between two of them crosses it: the run entered D, at a time on that segment
    where the polygon meets dD, and its margin is the wall's depth along the segment.  At dt/2
    a step lies in the wall: the same verdict."""
    from ssmc import distance, metrics
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    M = _wall()
    D = M.energy.cbf.unsafe
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(M, NominalController(), [1.5, 0.0], 0.5, 1e-3)
    s = tr.summary
    assert not D.contains(tr.x).any()                       # no step in D
    assert metrics.min_margin(D, tr.x)[0] > 5e-4             # the steps' margin is positive
    assert s.entered_unsafe and s.entered_between_steps and s.verdict == "entered D"
    assert "between two steps" in s.reason
    k = int(np.floor(s.first_unsafe_time / 1e-3 + 1e-9))
    assert k == _K - 1                                      # on the segment from step 287 to 288
    frac = s.first_unsafe_time / 1e-3 - k
    p = tr.x[k] + frac * (tr.x[k + 1] - tr.x[k])
    assert abs(distance.boundary_distance(D, p).value) < 1e-9            # where the polygon meets dD
    before = tr.x[k] + (frac - 1e-6) * (tr.x[k + 1] - tr.x[k])
    assert not D.contains(before[None, :])[0]
    assert s.min_barrier_margin < -3e-4                      # about the wall's half-thickness, 4e-4
    assert s.min_barrier_margin > -4e-4 - 1e-12
    assert s.step_check["verdict"] == "entered D"
    assert s.step_check["first_unsafe_time"] >= s.first_unsafe_time - 1e-3


@pytest.mark.slow
def test_a_batch_and_a_recorded_run_find_the_crossing_between_steps():
    """The same rule in simulate_batch (which keeps a few states of each run and repeats the
    stretches that could cross D) and in a run recorded every 50th step: the same crossing time."""
    from ssmc.batch import simulate_batch
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    M = _wall()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        ref = simulate(M, NominalController(), [1.5, 0.0], 0.5, 1e-3, step_check=False).summary
        thin = simulate(M, NominalController(), [1.5, 0.0], 0.5, 1e-3, record_every=50, step_check=False).summary
        res = simulate_batch(M, NominalController(), np.array([[1.5, 0.0], [1.5, 0.9], [2.1, 0.0]]), 0.5, 1e-3)
    assert thin.entered_between_steps and thin.first_unsafe_time == ref.first_unsafe_time
    assert thin.min_barrier_margin == ref.min_barrier_margin
    assert res.entered_unsafe[0] and res.entered_between_steps[0]
    assert res.first_unsafe_time[0] == ref.first_unsafe_time
    assert res.verdict()[0] == batch_verdict("entered D")
    # from x2 = 0.9 (x2 falls fast) and from beyond the wall: what simulate says
    for i, x0 in ((1, [1.5, 0.9]), (2, [2.1, 0.0])):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SSMCWarning)
            other = simulate(M, NominalController(), x0, 0.5, 1e-3, step_check=False).summary
        assert res.entered_unsafe[i] == other.entered_unsafe
        assert res.entered_between_steps[i] == other.entered_between_steps
        assert res.verdict()[i] == batch_verdict(other.verdict)
    assert not res.entered_unsafe[2]


def batch_verdict(name):
    from ssmc import batch
    return batch.VERDICTS.index(name)


def test_the_polygon_minimum_is_below_a_dense_sampling_of_each_segment():
    """The branch and bound over the segments returns a value no larger than the exact distance
    at 201 points of every segment (to 1e-12), and never above the vertices' minimum."""
    from ssmc import distance, metrics

    D = _wall().energy.cbf.unsafe
    rng = np.random.default_rng(7)
    A = np.column_stack([rng.uniform(1.8, 1.999, 12), rng.uniform(-0.6, 0.6, 12)])
    B = A + np.column_stack([rng.uniform(0.0, 0.02, 12), rng.uniform(-0.02, 0.02, 12)])
    B[:4, 0] = np.minimum(B[:4, 0], float(_C) - 5e-4)        # some segments stop short of the wall
    vA, fA = metrics.exact_signed(D, A)
    vB, fB = metrics.exact_signed(D, B)
    vertices = min(vA.min(), vB.min())
    found = metrics.polygon_minimum(D, A, B, vA, vB, fA, fB, vertices)
    value = vertices if found is None else found[0]
    s = np.linspace(0, 1, 201)
    dense = min(metrics.exact_signed(D, a + s[:, None] * (b - a))[0].min() for a, b in zip(A, B))
    assert value <= dense + 1e-12
    assert value <= vertices
    if found is not None:                                   # and it is the value at its point
        j, t = found[1], found[2]
        assert distance.boundary_distance(D, A[j] + t * (B[j] - A[j])).value == pytest.approx(found[0], abs=1e-15)


@pytest.mark.slow
def test_an_input_gain_bound_that_holds_in_X_and_fails_where_the_run_goes_is_reported():
    """Delta_g = -x1^2 / 10 satisfies |Delta_g| <= eps = 0.9 and lambda_min >= mu = -0.9 on X
    (x1 < 3), but beyond x1 = sqrt(10) the input's sign flips (1 + Delta_g < 0).  check_design
    samples X and says so ("inside X only"); the run from (2.9, 0) leaves X under the unstable
    drift 0.3 x1, and simulate reports the bound exceeded along the run, where the state went."""
    from ssmc.control import NominalController
    from ssmc.simulation import simulate

    M = manifold(H - 4, f=(sp.Rational(3, 10) * x1, -x2), Delta_g=[[-x1 ** 2 / 10]], eps=0.9, mu=-0.9,
                 lam=10, kappa=-1)
    r = row(check_design(M), "Section II: ||Delta_g|| <= eps")
    assert r.holds is True and "inside X only" in r.evidence and r.how.startswith("sampled (64 x")
    with pytest.warns(SSMCWarning, match=r"\|\|Delta_g\|\| <= eps: exceeded along the run by up to"):
        s = simulate(M, NominalController(), (2.9, 0.0), 2.0, 1e-3, step_check=False).summary
    b = s.bounds["||Delta_g|| <= eps"]
    assert b["excess"] > 0.1 and b["t"] > 0.29          # x1 = 2.9 e^{0.3 t} passes sqrt(10) at t = 0.288
    assert s.bounds["lambda_min(sym Delta_g) >= mu"]["excess"] > 0.1


@pytest.mark.slow
def test_maps_and_batches_say_how_their_verdicts_were_obtained():
    """A map's and a batch's verdicts name the rule they were obtained by: along the run, every
    step and every segment that could reach D; a positive conv_tol says it is not sound."""
    from ssmc import maps
    from ssmc.batch import simulate_batch
    from ssmc.control import NominalController
    from ssmc.problem import Problem

    M = _wall()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        res = simulate_batch(M, NominalController(), np.array([[1.5, 0.0]]), 0.5, 1e-3)
        early = simulate_batch(M, NominalController(), np.array([[1.5, 0.0]]), 0.5, 1e-3, conv_tol=0.1)
        P = Problem("wall", M.system, M.energy, M, q=0.5, gamma=2.0, initial_conditions=[], transients={},
                    horizon=0.5, dt=1e-3)
        m = maps.safety_map(P, "nominal", [(1.2, 1.6), (-0.3, 0.3)], 3, horizon=0.5)
    assert "every segment of the Euler polygon" in res.how and "run to the horizon" in res.how
    assert "not sound" in early.how
    assert m.how.startswith("9 of 9 grid points run") and "again at dt/2" in m.how


@pytest.mark.slow
def test_a_polygon_along_a_flat_dD_is_searched_in_bounded_work():
    """D a superellipse ((x1 - 2)/0.5)^8 + ((x2 - 0.7)/0.2)^8 < 1, flat to eighth order at its
    bottom (2, 0.5); a segment along x2 = 0.5 across that point lies on dD within rounding: no piece
    can be cleared and none is inside D.  The search keeps at most MAX_PIECES pieces per level,
    ends, finds no entry, and the margin is 0 within 1e-12 (the polygon touches dD; D is open)."""
    from ssmc import metrics

    level = ((x1 - 2) / sp.Rational(1, 2)) ** 8 + ((x2 - sp.Rational(7, 10)) / sp.Rational(1, 5)) ** 8 - 1
    D = ControlBarrierFunction((x1, x2), B, box(), eps=sp.exp(-4), unsafe_level=level).unsafe
    A, Bp = np.array([[1.99, 0.5]]), np.array([[2.01, 0.5]])
    vA, fA = metrics.exact_signed(D, A)
    vB, fB = metrics.exact_signed(D, Bp)
    assert metrics.polygon_entry(D, A, Bp, vA, vB, fA, fB) is None
    found = metrics.polygon_minimum(D, A, Bp, vA, vB, fA, fB, min(vA.min(), vB.min()))
    value = min(vA.min(), vB.min()) if found is None else found[0]
    assert 0 <= value < 1e-12
