"""The outcomes the example chapters (Examples 2 and 3) state, pinned as invariants.

Each test states a verdict the book makes in words (safe or not, converges or not, the same at
half the step or not), never a number to many digits: the chapters glue the numbers, these
tests make sure the words stay true when the package changes.
"""
from __future__ import annotations

import numpy as np
import pytest

from ssmc import examples
from ssmc import filippov, nominal_law
from ssmc.book import example_runs

HALF = 5e-5              # half the paper's Euler step
FINAL_NORM = 0.05        # "converges": ||x|| at the end of the horizon (observed ~5e-3)
EX2_ICS = [(3.5, 1.5), (2.0, 1.0), (2.5, 1.25)]

#: Every test here builds or reads a study at the chapter's size, or starts processes.
pytestmark = pytest.mark.slow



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
        fr = filippov.nominal_filippov(ex2, x0, 3.0, disturbance=dist)
        assert fr.finished and fr.t_end == fr.t[-1] == 3.0
        assert fr.safe and fr.min_margin > 0.05
        assert fr.sliding_intervals and fr.max_W0_rise > 1.0


def test_example2_nominal_filippov_completes_to_the_horizon(ex2):
    """Chapter 6: from (2, 1) the Filippov solution is computed over the whole horizon (15 s)
    without an exception: it arrives on {b = 0} where that attracts, slides on the upper arc
    (x2 > 0) with b = 0, a > 0 and W0 rising, leaves it where a = 0, and stays out of D."""
    fr = filippov.nominal_filippov(ex2, (2.0, 1.0))
    assert fr.status == "finished" and fr.stop_reason is None
    assert fr.t_end == fr.t[-1] == ex2.horizon == 15.0
    assert np.all(np.diff(fr.t) > 0)
    (t0, t1), = fr.sliding_intervals
    assert 0 < t0 < 0.01 and 0.9 < t1 < 1.0
    assert fr.events[0][1].endswith("sliding starts") and fr.events[0][0] == t0
    assert fr.events[1][1] == "sliding ends (a = 0)" and fr.events[1][0] == t1
    on = fr.sliding
    assert fr.t[on].min() == t0 and fr.t[on].max() == t1
    assert np.all(fr.x[on, 1] > 0.8)                      # the upper arc
    nf = nominal_law.nominal_fields(ex2, fr.x[on])
    assert np.abs(nf["b"]).max() < 1e-7 and np.all(nf["a"][:-1] > 0)
    assert np.all(np.diff(fr.W0[on]) > 0) and fr.max_W0_rise == pytest.approx(fr.W0[on][-1] - fr.W0[on][0])
    assert fr.max_W0_rise > 4.0
    assert fr.safe and fr.min_margin > 0.1


def test_example2_nominal_filippov_first_ic_never_slides(ex2):
    """Chapter 6: from (3.5, 1.5) the nominal solution only crosses {b = 0} where a <= 0."""
    fr = filippov.nominal_filippov(ex2, (3.5, 1.5), 5.0)
    assert fr.finished and fr.safe and not fr.sliding_intervals
    crossings = [e for e in fr.events if e[1].startswith("crosses b = 0")]
    assert crossings and len(crossings) == len(fr.events)
    nf = nominal_law.nominal_fields(ex2, np.array([e[2] for e in crossings]))
    assert np.abs(nf["b"]).max() < 1e-8 and np.all(nf["a"] <= 0)


def test_example2_regularized_nominal_converges_to_filippov(ex2):
    """Chapter 6: the bounded law b/(b^2 + eps^2) approaches the Filippov reference as eps -> 0."""
    fr = filippov.nominal_filippov(ex2, (2.0, 1.0), 1.0)
    devs = []
    for eps in (1e-1, 1e-2):
        tt, xx = nominal_law.nominal_regularized(ex2, (2.0, 1.0), 1.0, eps)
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


# --------------------------------------------------------------------------- the chapters' numbers
# Chapters 6 and 7 compute what they glue in their own cells, from the calls below; the values
# checked are the ones the chapters print (to the digits they print), or invariants of them
# (nbval compares every number the pages store).
from types import SimpleNamespace

from ssmc import paper, zero_set
from ssmc.book.example_runs import Run

EX3_X0 = (2.0, 2.5, np.pi)


def _fake_run(kind="robust", x0=(1.0, 2.0), warnings=(), dt=1e-3, **arrays):
    summary = SimpleNamespace(**arrays.pop("summary", {}))
    return Run("fake", x0, kind, dt, 1.0, SimpleNamespace(summary=summary, **arrays), list(warnings))


@pytest.fixture(scope="module")
def ex3():
    return examples.get("example3")


def test_warning_lines_label_every_message():
    runs = [_fake_run("robust", (3.5, 1.5), ["P.2 fails", "second"]), _fake_run("nominal", (2, 1))]
    assert example_runs.warning_lines(runs) == ["robust from (3.5, 1.5): P.2 fails", "robust from (3.5, 1.5): second"]
    assert example_runs.warning_lines(iter(runs[1:])) == []


def test_step_verdict_formats_margin_or_entry_time():
    safe = _fake_run(summary={"safe": True, "min_barrier_margin": 0.14944, "first_unsafe_time": None})
    unsafe = _fake_run(summary={"safe": False, "min_barrier_margin": -0.1, "first_unsafe_time": 0.0352})
    assert example_runs.step_verdict(safe) == "safe, 0.1494"
    assert example_runs.step_verdict(unsafe) == "unsafe, 0.0352 s"


def test_example2_parameters_are_the_papers(ex2):
    assert (float(ex2.energy.lam), float(ex2.energy.kappa), float(ex2.q), float(ex2.system.rho),
            float(ex2.gamma)) == (1000.0, -0.7, 0.5, 5.0, 2.0)
    assert (ex2.dt, ex2.horizon) == (1e-4, 15.0)
    assert float(ex2.manifold.eta) == pytest.approx(16.0156, abs=1e-4)


def test_example2_transients_p2_fails_at_first_ic(ex2):
    phi = ex2.default_transient((3.5, 1.5))
    assert (ex2.manifold.sigma_at((3.5, 1.5))[0], phi(0.0)[0]) == (6.5, 6.0)   # phi(0) != sigma(x0): P.2 fails
    assert (float(phi.a[0]), float(phi.c[0])) == (3.0, -1.0)
    assert phi.tf == pytest.approx(2.498092, abs=5e-7) and ex2.notes["paper_tf_text"][(3.5, 1.5)] == "2.5"
    assert ex2.default_transient((2.0, 1.0)).tf == pytest.approx(np.pi)


def test_isolated_arc_of_S_sf(ex2):
    """Chapter 6, Figure 5: the short arc of S_sf at the upper left (Assumption 2 fails)."""
    (arc,) = [a for a in zero_set.spurious_arcs(ex2.manifold) if a["in_X"]]
    (x1lo, x1hi), (x2lo, x2hi) = arc["extent"]
    assert x1lo == pytest.approx(1.0914, abs=1e-4) and x1hi == pytest.approx(1.0992, abs=1e-4)
    assert x2lo == pytest.approx(0.597, abs=1e-3) and x2hi == pytest.approx(0.856, abs=1e-3)


def test_example2_item4_fails_on_the_zero_set_of_b(ex2):
    item4 = ex2.energy.assumption1()["4"]
    assert not item4["holds"] and item4["max_a_on_b_zero"] == pytest.approx(33.66, abs=0.05)
    assert tuple(item4["counterexample"][:2]) == (pytest.approx(1.101, abs=1e-3), pytest.approx(0.405, abs=1e-3))
    curves = example_runs.zero_set_curves(ex2, [(0.9, 3.1), (-1.1, 1.1)], k=801)
    labels = {lab for c in curves for lab in example_runs.classify_zero_set(c)}
    assert labels == {"attracting", "repelling", "regular"}


def test_example2_run_numbers(ex2):
    """Chapter 6: the numbers read off Figures 4 and 5 and the table of the six runs."""
    runs = example_runs.example2_runs()
    robust, nominal = runs["robust"], runs["nominal"]
    assert example_runs.warning_lines(robust + nominal) == [
        f"robust from (3.5, 1.5): {robust[0].warnings[0]}"] and "P.2 fails" in robust[0].warnings[0]
    r0 = robust[0]
    assert r0.summary.reach_time == pytest.approx(0.009) and r0.trajectory.gain[0] == pytest.approx(17.17, abs=0.01)
    assert r0.summary.tf == pytest.approx(2.4981, abs=1e-4)
    # over 15 s W0 is not monotone after t_f: it decreases at every step until about 8.56 s,
    # then rises by about 1.1e-6 near the origin (chapter 5's 8 s run never sees this)
    w = example_runs.W0_after_tf(r0.trajectory.t, r0.trajectory.W0, r0.summary.tf)
    assert r0.summary.tf + 5.0 < w["mono_until"] < 9.0
    assert 1e-7 < w["rise"] < 1e-5 and w["rise_t"] > w["mono_until"]
    assert min(r.summary.min_barrier_margin for r in robust) == pytest.approx(0.148, abs=1e-3)
    assert max(r.summary.final_norm for r in robust) < 0.01
    assert ex2.manifold.F_contains(robust[1].trajectory.x).sum() * ex2.dt == pytest.approx(0.25, abs=0.01)
    assert nominal[1].summary.first_unsafe_time == pytest.approx(0.0352) and nominal[1].summary.max_abs_u > 1e4
    assert max(np.abs(r.trajectory.u_nom).max() for r in robust) == pytest.approx(6.123, abs=1e-3)


def test_example2_step_study_short_horizon(ex2):
    """The step study's verdicts, on the first 0.2 s (the chapter runs 15 s)."""
    steps = example_runs.example2_step_runs(ex2, dts=(1e-4, 5e-5), horizon_scale=0.2 / 15)
    for x0 in EX2_ICS:
        assert example_runs.step_dependence(steps[("robust", x0)]) == "yes at all 2 steps"
    # a step-dependent verdict is never shown alone: (2.5, 1.25) is safe at 1e-4 only
    assert example_runs.step_dependence(steps[("nominal", (2.5, 1.25))]) == "yes only at dt = 0.0001 (1 of 2)"
    assert example_runs.step_dependence_phrase(steps[("nominal", (2.0, 1.0))]) == "unsafe at all 2 steps tried"
    assert [example_runs.step_verdict(r) for r in steps[("nominal", (2.0, 1.0))]] == [
        "unsafe, 0.0352 s", "unsafe, 0.0140 s"]
    assert max(r.summary.max_abs_u for r in steps[("nominal", (3.5, 1.5))]) == pytest.approx(6.123, abs=1e-3)


def test_example2_filippov_slides_on_the_upper_arc(ex2):
    fil = {(x0, dist): filippov.nominal_filippov(ex2, x0, 1.0, disturbance=dist)
           for dist in (True, False) for x0 in ex2.initial_conditions}
    f21 = fil[((2.0, 1.0), True)]
    (t0, t1), = f21.sliding_intervals
    assert t0 == pytest.approx(0.0072, abs=1e-4) and t1 == pytest.approx(0.9441, abs=1e-4)
    assert f21.max_W0_rise == pytest.approx(4.905, abs=1e-3) and f21.events[0][2][1] == pytest.approx(0.947, abs=1e-3)
    assert all(fr.safe and fr.finished for fr in fil.values())
    r = example_runs.run(ex2, (2.0, 1.0), "nominal", horizon=1.0, record_every=1)
    assert not r.summary.safe and r.summary.first_unsafe_time == pytest.approx(0.0352)
    assert r.dt * r.summary.max_abs_u == pytest.approx(1.933, abs=1e-3)


def test_example3_parameters(ex3):
    s = ex3.system
    assert (float(s.eps), float(s.mu), float(ex3.energy.lam), float(ex3.energy.kappa)) == (0.5, -0.5, 487.5263, -8.7462)
    s0 = ex3.manifold.sigma_at(EX3_X0)
    assert s0[0] == pytest.approx(-2.0) and s0[1] == pytest.approx(np.pi)            # sigma(x0) = phi(0): P.2
    assert ex3.default_transient(EX3_X0).tf == pytest.approx(np.pi / 2) and (ex3.dt, ex3.horizon) == (1e-4, 10.0)


@pytest.fixture(scope="module")
def short3():
    """Example 3's three runs over their first second (the chapter runs 10 s)."""
    return example_runs.example3_runs(horizon_scale=0.1)


def test_example3_the_smc_crossing(ex3, short3):
    """Chapter 7, Figure 7: the SMC run without phi enters D at 0.0304 s, 0.205 deep (over the
    segments of its Euler polygon: 1e-4 deeper than at its steps), for 0.0105 s; the same at half the step."""
    row = example_runs.summary_row(short3["smc"], ex3.energy.cbf.unsafe)
    assert row["first_unsafe_time"] == pytest.approx(0.0304) and row["time_in_D"] == pytest.approx(0.0105)
    assert -row["min_margin"] == pytest.approx(0.2054, abs=1e-4) and short3["robust"].summary.min_barrier_margin > 0.5
    half = {k: example_runs.run(ex3, EX3_X0, k, dt=ex3.dt / 2, horizon_scale=0.1) for k in example_runs.KINDS}
    assert all(half[k].summary.safe == short3[k].summary.safe for k in example_runs.KINDS)
    assert half["smc"].summary.first_unsafe_time == pytest.approx(0.0304)


def test_example3_channels_verdicts(ex3):
    study = example_runs.channel_study(horizon_scale=0.05)
    verdicts = {tuple(res[k].summary.safe for k in example_runs.KINDS) for res in study.values()}
    assert verdicts == {(True, True, False)}
    assert study["both"]["max_delta_norm"] == pytest.approx(5 * np.sqrt(2))
    t_in = [res["smc"].summary.first_unsafe_time for res in study.values()]
    assert (min(t_in), max(t_in)) == (pytest.approx(0.0296), pytest.approx(0.0304))
    nd = example_runs.run(ex3, EX3_X0, "smc", horizon_scale=0.05, disturbance=False).summary
    assert not nd.safe and nd.first_unsafe_time == pytest.approx(0.0306)


def test_example3_corrected_constants_study(ex3):
    """Chapter 7's corrected pair comes from the check rows chapter 3 prints (one source)."""
    rows = {r.id: r for r in paper.check_rows()}
    lam_bound, kappa_c = rows["ex3.lambda"].computed, rows["ex3.kappa"].computed
    assert kappa_c == pytest.approx(-2.8146, abs=1e-4) and f"{lam_bound:.4f}" == "518.1291"
    assert rows["ex3.corrected_pair"].computed[0] == pytest.approx(lam_bound + 10.0)
    assert ex3.energy.assumption1()["1"]["min_W0_on_dD"] < 0              # item 1 fails with the printed pair
    exc = examples.get("example3", lam=float(lam_bound) + 10.0, kappa=float(kappa_c))
    a1 = exc.energy.assumption1()
    assert a1["1"]["holds"] and a1["1"].get("zero_margin") and a1["3"]["holds"]
    smc = example_runs.run(exc, EX3_X0, "smc", horizon_scale=0.1).summary
    assert not smc.safe and f"{smc.first_unsafe_time:.4f}" == "0.0302"


def test_W0_after_tf_reads_monotone_stretch_and_rise():
    t = np.arange(8) * 1.0
    W = np.array([5.0, 6.0, 4.0, 3.0, 2.0, 2.5, 1.0, 1.2])
    w = example_runs.W0_after_tf(t, W, tf=2.0)           # from t = 2: 4, 3, 2, 2.5, 1, 1.2
    assert w == {"mono_until": 4.0, "rise": pytest.approx(0.5), "rise_t": 5.0}
    w = example_runs.W0_after_tf(t, np.linspace(3, 0, 8), tf=1.0)
    assert w == {"mono_until": 7.0, "rise": 0.0, "rise_t": None}


def test_step_dependence_phrases():
    def runs(*verdicts):
        return [_fake_run(dt=dt, summary={"safe": v}) for dt, v in zip((2e-4, 1e-4, 5e-5), verdicts)]
    assert example_runs.step_dependence(runs(True, True, True)) == "yes at all 3 steps"
    assert example_runs.step_dependence(runs(False, False, False)) == "no at all 3 steps"
    assert example_runs.step_dependence(runs(False, True, False)) == "yes only at dt = 0.0001 (1 of 3)"
    assert example_runs.step_dependence(runs(True, False, True)) == "yes only at dt = 0.0002, 5e-05 (2 of 3)"
    assert example_runs.step_dependence_phrase(runs(False, False, False)) == "unsafe at all 3 steps tried"
    assert example_runs.step_dependence_phrase(runs(True, True, True)) == "safe at all 3 steps tried"
    assert (example_runs.step_dependence_phrase(runs(False, False, True))
            == "safe only at $dt$ = 5e-05 s (1 of the 3 steps tried)")

