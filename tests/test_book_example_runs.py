"""The outcomes the example chapters (Examples 2 and 3) state, pinned as invariants.

Each test states a verdict the book makes in words (safe or not, converges or not, the same at
half the step or not), never a number to many digits: the chapters glue the numbers, these
tests make sure the words stay true when the package changes.
"""
from __future__ import annotations

import numpy as np
import pytest

from ssmc import examples
from ssmc import continuous
from ssmc.book import example_runs

HALF = 5e-5              # half the paper's Euler step
FINAL_NORM = 0.05        # "converges": ||x|| at the end of the horizon (observed ~5e-3)
EX2_ICS = [(3.5, 1.5), (2.0, 1.0), (2.5, 1.25)]


@pytest.fixture(scope="module")
def ex2():
    return examples.get("example2")


@pytest.fixture(scope="module")
def runs2(ex2):
    """Example 2, robust and nominal from each paper x0 at dt = 1e-4 and 5e-5."""
    return {(kind, x0, dt): example_runs.run(ex2, x0, kind, dt=dt)
            for kind in ("robust", "nominal") for x0 in EX2_ICS for dt in (1e-4, HALF)}


@pytest.fixture(scope="module")
def runs3():
    """Example 3, every controller and disturbance channel, at dt = 1e-4 and 5e-5."""
    out = {}
    for ch in ("first", "second", "both"):
        ex = examples.get("example3", channel=ch)
        x0 = ex.initial_conditions[0]
        for kind in example_runs.KINDS:
            for dt in (1e-4, HALF):
                out[(ch, kind, dt)] = example_runs.run(ex, x0, kind, dt=dt)
    return out


# --------------------------------------------------------------------------- robust runs
@pytest.mark.parametrize("dt", [1e-4, HALF])
@pytest.mark.parametrize("x0", EX2_ICS)
def test_example2_robust_safe_and_converges(runs2, x0, dt):
    """Chapter 6: every robust run is safe, reaches phi, converges, and W0 decreases after t_f."""
    s = runs2[("robust", x0, dt)].summary
    assert s.safe and s.min_barrier_margin > 0.1
    assert s.reach_time is not None and s.reach_time < s.tf
    assert s.final_norm < FINAL_NORM
    assert s.max_W0_rise_after_tf < 1e-4      # only Euler rounding in sliding mode


@pytest.mark.parametrize("channel", ["first", "second", "both"])
@pytest.mark.parametrize("dt", [1e-4, HALF])
def test_example3_robust_safe_and_converges(runs3, channel, dt):
    """Chapter 7: the robust run is safe and converges for every reading of the disturbance."""
    s = runs3[(channel, "robust", dt)].summary
    assert s.safe and s.min_barrier_margin > 0.3
    assert s.reach_time is not None and s.reach_time < s.tf
    assert s.final_norm < FINAL_NORM


def test_example2_robust_from_boundary_passes_through_F(runs2):
    """Chapter 6: from (2, 1), on dX, the reaching path enters F at once (Lemma 1's hypothesis
    x outside F_r fails) and is safe nonetheless."""
    r = runs2[("robust", (2.0, 1.0), 1e-4)]
    assert r.summary.entered_F_time is not None and r.summary.entered_F_time < 0.01
    assert r.summary.safe


# --------------------------------------------------------------------------- SMC without phi
@pytest.mark.parametrize("channel", ["first", "second", "both"])
@pytest.mark.parametrize("dt", [1e-4, HALF])
def test_example3_smc_without_phi_crosses_D(runs3, channel, dt):
    """Chapter 7 / Figure 7: the green trajectory enters D early in its reaching phase, for a
    short time, then leaves it and converges; at both steps and in every channel."""
    r = runs3[(channel, "smc", dt)]
    s = r.summary
    assert s.entered_unsafe and s.first_unsafe_time < 0.1
    assert s.min_barrier_margin < -0.1
    ex = examples.get("example3", channel=channel)
    iv = example_runs.summary_row(r, ex.energy.cbf.unsafe)["intervals_in_D"]
    assert len(iv) >= 1 and iv[-1][1] < 0.2          # it leaves D again, early
    assert s.final_norm < FINAL_NORM


# --------------------------------------------------------------------------- nominal runs
@pytest.mark.parametrize("dt", [1e-4, HALF])
def test_example2_nominal_from_first_ic_is_safe_at_both_steps(runs2, dt):
    """Chapter 6: from (3.5, 1.5) the nominal run never meets {b = 0, a > 0}; it is safe and
    the same at both steps, but does not converge (it oscillates under delta)."""
    s = runs2[("nominal", (3.5, 1.5), dt)].summary
    assert s.safe
    assert s.final_norm > 0.1


@pytest.mark.parametrize("dt", [1e-4, HALF])
def test_example2_nominal_from_boundary_enters_D_by_euler(runs2, dt):
    """Chapter 6: the Euler run of the nominal law from (2, 1) enters D at dt = 1e-4 AND at
    dt = 5e-5.  This is an artefact of the integrator, not a property of the closed loop:
    near the arc {b = grad W0 . g = 0} where a = grad W0 . f > 0, u_nom ~ -2a/b is unbounded;
    an Euler iterate that lands within O(dt) of b = 0 gives |u_nom| = O(1/dt), and one step
    then moves x2 by O(1), into D.  The Filippov solution (next test) is safe."""
    s = runs2[("nominal", (2.0, 1.0), dt)].summary
    assert s.entered_unsafe
    assert s.max_abs_u * dt > 0.5                     # one step can move the state by O(1)


def test_example2_nominal_euler_does_not_converge_in_dt(ex2):
    """Chapter 6, Table 'Euler runs': shrinking the step does not shrink the largest jump
    dt * max|u_nom| of the nominal run from (2, 1) (it stays of order one)."""
    for dt in (1e-4, 1e-6):
        r = example_runs.run(ex2, (2.0, 1.0), "nominal", dt=dt, horizon=1.0, record_every=max(1, int(1e-5 / dt)))
        assert r.summary.max_abs_u * dt > 0.5


@pytest.mark.parametrize("x0", [(2.0, 1.0), (2.5, 1.25)])
def test_example2_nominal_filippov_safe_but_W0_rises(ex2, x0):
    """Chapter 6: the continuous-time nominal loop from (2, 1) and (2.5, 1.25) slides on the
    attracting arc of {b = 0, a > 0} with dW0/dt = a > 0, so item 4 of Assumption 1 fails along
    the trajectory, with and without delta; and it stays out of D."""
    for dist in (True, False):
        fr = continuous.nominal_filippov(ex2, x0, 3.0, disturbance=dist)
        assert fr.safe and fr.min_margin > 0.05
        assert fr.sliding_intervals and fr.max_W0_rise > 1.0


def test_example2_nominal_filippov_first_ic_never_slides(ex2):
    """Chapter 6: from (3.5, 1.5) the nominal solution only crosses {b = 0} where a <= 0."""
    fr = continuous.nominal_filippov(ex2, (3.5, 1.5), 5.0)
    assert fr.safe and not fr.sliding_intervals


def test_example2_regularized_nominal_converges_to_filippov(ex2):
    """Chapter 6: the bounded law b/(b^2 + eps^2) approaches the Filippov reference as eps -> 0."""
    fr = continuous.nominal_filippov(ex2, (2.0, 1.0), 1.0)
    devs = []
    for eps in (1e-1, 1e-2):
        tt, xx = continuous.nominal_regularized(ex2, (2.0, 1.0), 1.0, eps)
        ref = np.column_stack([np.interp(tt, fr.t, fr.x[:, i]) for i in range(2)])
        devs.append(np.abs(xx - ref).max())
    assert devs[1] < devs[0] < 1e-2


@pytest.mark.parametrize("channel", ["first", "second", "both"])
@pytest.mark.parametrize("dt", [1e-4, HALF])
def test_example3_nominal_safe(runs3, channel, dt):
    """Chapter 7: the nominal run of Example 3 avoids D (but does not converge)."""
    s = runs3[(channel, "nominal", dt)].summary
    assert s.safe
    assert s.final_norm > 0.1


# --------------------------------------------------------------------------- the channel
def test_example3_channels_and_rho():
    """Chapter 7: reading 'both' breaks ||delta|| <= rho = 5 (it reaches 5 sqrt 2); the other two keep it."""
    study = example_runs.channel_study(kinds=())
    assert study["both"]["max_delta_norm"] == pytest.approx(5 * np.sqrt(2), rel=1e-6)
    for ch in ("first", "second"):
        assert study[ch]["max_delta_norm"] <= study[ch]["rho"] + 1e-9
    assert examples.get("example3").notes["channel"] == "first"   # the book's recommendation


def test_example3_corrected_constants_same_verdicts():
    """Chapter 7: with kappa = -c1 c4 and lambda = bound + 10, the verdicts are unchanged."""
    ex = examples.get("example3")
    k = ex.energy.constants()
    exc = examples.get("example3", lam=float(k.lam_bound) + 10.0, kappa=float(k.kappa))
    x0 = exc.initial_conditions[0]
    assert example_runs.run(exc, x0, "robust").summary.safe
    assert example_runs.run(exc, x0, "nominal").summary.safe
    assert not example_runs.run(exc, x0, "smc").summary.safe
    assert exc.energy.assumption1()["1"]["holds"] and not ex.energy.assumption1()["1"]["holds"]
