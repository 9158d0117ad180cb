"""Honest verdicts on any system: every refusal on a minimal broken input next to a working one,
the verdicts of runs that stall, diverge or break a bound, and the checks that scale with n."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import sympy as sp

from ssmc import batch, examples, manifold_checks, sampling, verdict
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.design import DesignError, auto_transient
from ssmc.barrier import ControlBarrierFunction
from ssmc.energy import EnergyFunction
from ssmc.manifold import SafeManifold
from ssmc.simulation import simulate
from ssmc.systems import Region, UncertainSystem, t
from ssmc.errors import SSMCError, SSMCWarning
from ssmc.transient import TrigTransient

x1, x2 = sp.symbols("x1 x2", real=True)
S = (x1, x2)
BOX = ((-4, -1), (-1.5, 1.5))


def _h(cx=-2.5):
    return 1 / (1 - ((x1 - cx) / 1.5) ** 2) + 1 / (1 - (x2 / 1.5) ** 2)


def disc_cbf(X=BOX, B=None, level=None, cx=-2.5):
    """A barrier round an obstacle in the left half-plane, in the paper's exp(-h) form."""
    h = _h(cx)
    return ControlBarrierFunction(S, sp.exp(-h) - sp.exp(-4) if B is None else B, Region.box(S, X),
                                  eps=sp.exp(-4), unsafe_level=h - 4 if level is None else level)


@pytest.fixture(scope="module")
def integrator():
    """A planar single integrator x' = u with a matched disturbance, round the obstacle."""
    sys_ = UncertainSystem(S, f=[0, 0], g=[[1, 0], [0, 1]], delta=[sp.sin(t) / 2, 0], rho=1)
    W0 = EnergyFunction(sys_, x1 ** 2 + x2 ** 2, disc_cbf())
    return SafeManifold(W0, F="X")


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return fn(*a, **kw)


# ----------------------------------------------------------------------------- the error class
def test_ssmc_error_is_the_base_of_bad_input_errors():
    assert issubclass(SSMCError, ValueError) and issubclass(DesignError, SSMCError)


# ----------------------------------------------------------------------------- refusals
def test_working_construction_is_accepted():
    cbf = disc_cbf()
    assert cbf.join == {"value B_in + eps": 0.0, "gradient": 0.0, "Hessian": 0.0}


@pytest.mark.parametrize("kwargs, message", [
    (dict(X=((-1.5, 1.5), (-1.5, 1.5)), cx=0.0), r"^X: its closure .* contains the origin"),
    (dict(X=((0.0, 2.0), (-1.0, 1.0)), cx=1.0), r"^X: its closure .* contains the origin"),   # origin on dX
    (dict(level=(x1 + 2.5) ** 2 + x2 ** 2 - 4), r"^D: not inside X: its level d = .* next to dX"),
    (dict(B=0.36 - (x1 + 2.5) ** 2 - x2 ** 2, level=(x1 + 2.5) ** 2 + x2 ** 2 - 0.36),
     r"^CBF: B_in does not join B = -eps .* smoothly on dX: its value B_in \+ eps is"),
    (dict(B=sp.exp(-_h()) * (1 + sp.Abs(x2)) - sp.exp(-4)),
     r"^CBF: B_in is not C\^2 in X .* first derivative jumps across \{x2 = 0\}"),
    (dict(B=sp.exp(-_h()) * (1 + sp.Max(x2, 0) ** 2) - sp.exp(-4)),
     r"^CBF: B_in is not C\^2 in X .* second derivative jumps"),
    (dict(level=sp.Symbol("y1", real=True) ** 2 - 1), r"^unsafe_level: unknown symbols \['y1'\]"),
    (dict(level=(sp.Symbol("x1") + 2.5) ** 2 + x2 ** 2 - 0.36),
     r"^unsafe_level: the symbol x1 is not the state x1: same name, other assumptions \(.*real=True for the state"),
])
def test_construction_refusals(kwargs, message):
    with pytest.raises(SSMCError, match=message):
        disc_cbf(**kwargs)


def test_a_C2_barrier_with_abs_is_accepted():
    # |x2|^3 is C^2: decided from the derivatives, not from the name Abs
    cbf = disc_cbf(B=sp.exp(-_h()) * (1 + sp.Abs(x2) ** 3) - sp.exp(-4))
    assert cbf.join["value B_in + eps"] == 0.0


def test_non_box_X_is_refused_where_a_box_is_needed():
    X = Region(S, [x1 ** 2 + x2 ** 2 - 1], name="X")
    with pytest.raises(SSMCError, match=r"^X: the construction of W0 \(c3 and the join of B at dX\) needs X to be a box"):
        ControlBarrierFunction(S, x1, X, eps=1, unsafe_level=x1)


@pytest.mark.parametrize("f, ok", [([sp.Abs(x2), 0], True),           # Example 2's |x2|: Lipschitz
                                   ([x2 * sp.Abs(x1), 0], True),
                                   ([sp.sign(x1) * x2, 0], False),     # jumps
                                   ([sp.Heaviside(x1 - 0.3), 0], False),
                                   ([sp.sqrt(sp.Abs(x1)), 0], False)])  # continuous, not Lipschitz
def test_f_must_be_locally_lipschitz(f, ok):
    if ok:
        UncertainSystem(S, f=f, g=[[0], [1]])
    else:
        with pytest.raises(SSMCError, match=r"^f: not locally Lipschitz"):
            UncertainSystem(S, f=f, g=[[0], [1]])


def test_V_must_be_C2():
    sys_ = UncertainSystem(S, f=[0, 0], g=[[1, 0], [0, 1]])
    with pytest.raises(SSMCError, match=r"^V: not C\^2 .* first derivative jumps across \{x1 = 0\}"):
        EnergyFunction(sys_, sp.Abs(x1) + x2 ** 2, disc_cbf())
    EnergyFunction(sys_, sp.Abs(x1) ** 3 + x1 ** 2 + x2 ** 2, disc_cbf(), c1=1, c2=1e3)   # C^2: accepted


def test_cbf_and_system_must_share_symbols():
    y1, y2 = sp.symbols("y1 y2", real=True)
    sys_ = UncertainSystem((y1, y2), f=[0, 0], g=[[1, 0], [0, 1]])
    with pytest.raises(SSMCError, match=r"^cbf: defined on \[x1, x2\], the system on \[y1, y2\]"):
        EnergyFunction(sys_, y1 ** 2 + y2 ** 2, disc_cbf())


# ----------------------------------------------------------------------------- verdicts
def test_paper_robust_runs_are_safe_and_converged():
    ex = examples.get("example2")
    for x0 in ex.initial_conditions:
        s = _quiet(simulate, ex.manifold, RobustController(ex.default_transient(x0), ex.q), x0, 15.0,
                   record_every=50).summary
        assert s.verdict == "safe and converged" and s.converged and s.safe, (x0, s.reason)
        assert s.status == "horizon reached"
        assert s.final_norm <= s.convergence_radius == pytest.approx(0.1)


@pytest.mark.slow
def test_the_stuck_run_is_safe_not_converged(integrator):
    # the robust and plain SMC runs settle at a spurious local minimum of W0 behind the obstacle
    x0 = (-3.9, 0.05)
    s0 = integrator.sigma_at(x0)
    for ctrl in (RobustController(TrigTransient.cosine(s0), q=1), UnitSMC(q=1)):
        s = _quiet(simulate, integrator, ctrl, x0, 20.0, record_every=100).summary
        assert s.verdict == "safe, not converged", s.reason
        assert not s.converged and s.safe
        assert "stalled at x = (-3.90" in s.reason
        assert s.final_state[0] == pytest.approx(-3.9088, abs=2e-3)
    # ... which the critical-point check finds, as a spurious minimum (and the check table fails)
    cp = integrator.energy.critical_points()
    minima = [p for p in cp["points"] if p["kind"] == "minimum"]
    assert not cp["holds"] and len(minima) == 1
    assert np.allclose(minima[0]["x"], [-3.9088, 0.0], atol=1e-3)
    assert all(ev > 0 for ev in minima[0]["hessian_eigenvalues"])


def test_paper_examples_have_one_saddle_and_no_spurious_minimum():
    for name, where in (("example2", (2.89, 0.87)), ("example3", (2.78, 2.78, 2.33))):
        cp = examples.get(name).energy.critical_points()
        assert cp["holds"] and [p["kind"] for p in cp["points"]] == ["saddle"]
        assert np.allclose(cp["points"][0]["x"], where, atol=0.01)


def test_euler_divergence_is_diverged_with_no_reach_time():
    ex = examples.get("example2")
    s = _quiet(simulate, ex.manifold, UnitSMC(ex.q), (3.5, 1.5), 100.0, dt=1.0).summary
    assert s.verdict == "diverged" and s.reach_time is None and not s.converged
    assert s.status == "escaped (diverged)" and s.steps < 100


def test_a_transient_euler_jump_is_not_divergence_but_its_segment_crosses_D():
    # the nominal Euler run from (2, 1) without disturbance jumps to x2 = -32 once and comes back:
    # not divergence (it ends near the origin), but the jump's segment of the Euler polygon goes
    # through D, with no step inside it: the run entered D between two steps
    ex = examples.get("example2")
    tr = _quiet(simulate, ex.manifold, NominalController(), (2.0, 1.0), 15.0, disturbance=False)
    s = tr.summary
    assert tr.norm.max() > 30 and s.status == "horizon reached" and s.final_norm < 0.1
    assert not ex.energy.cbf.unsafe.contains(tr.x).any()
    assert s.verdict == "entered D" and s.entered_between_steps
    k = int(np.floor(s.first_unsafe_time / ex.dt + 1e-9))
    assert np.linalg.norm(tr.x[k + 1] - tr.x[k]) > 1.0          # on a jump


@pytest.mark.slow
def test_disturbance_above_its_bound_is_reported():
    ex = examples.get("example2")
    big = ex.system.with_disturbance(delta=[10 * sp.sin(10 * t)])
    energy = EnergyFunction(big, ex.energy.V, ex.energy.cbf, lam=ex.energy.lam, kappa=ex.energy.kappa)
    man = SafeManifold(energy, F=ex.manifold.eta)
    ctrl = RobustController(ex.default_transient((2.0, 1.0)), ex.q)
    with pytest.warns(SSMCWarning, match=r"\|\|delta\|\| <= rho: exceeded along the run by up to 5"):
        s = simulate(man, ctrl, (2.0, 1.0), 1.0).summary
    assert s.bounds["||delta|| <= rho"]["excess"] == pytest.approx(5.0, abs=1e-3)
    s_ok = _quiet(simulate, ex.manifold, ctrl, (2.0, 1.0), 1.0).summary
    assert s_ok.bounds["||delta|| <= rho"]["excess"] <= 0


def test_hypotheses_listed_next_to_the_verdict():
    ex = examples.get("example2")
    s = _quiet(simulate, ex.manifold, RobustController(ex.default_transient((3.5, 1.5)), ex.q), (3.5, 1.5), 3.0,
               record_every=10).summary
    names = [h["name"] for h in s.hypotheses]
    assert {"P.2", "Assumption 2", "g0 non-singular"} <= set(names)
    assert "P.1" not in names and all(not h["holds"] for h in s.hypotheses)
    assert s.verdict == "safe and converged" or s.verdict == "safe, not converged"
    # along a nominal run, item 4 is read along the run (the paper's way), not on the grid
    sn = _quiet(simulate, ex.manifold, NominalController(), (2.0, 1.0), 3.0).summary
    names = [h["name"] for h in sn.hypotheses]
    assert "Assumption 1, item 4" in names and "Assumption 1, item 4 (grid)" not in names


@pytest.mark.slow
def test_batch_and_single_runs_agree_on_the_verdict():
    ex = examples.get("example2")
    X0 = np.array([[3.5, 1.5], [2.0, 1.0], [2.5, 1.25], [1.2, 1.2]])
    for ctrl in (NominalController(), UnitSMC(ex.q)):
        res = _quiet(batch.simulate_batch, ex.manifold, ctrl, X0, 3.0)
        for i, x0 in enumerate(X0):
            s = _quiet(simulate, ex.manifold, ctrl, x0, 3.0, stop_on_unsafe=True, conv_tol=res.conv_tol,
                       record_every=100).summary
            assert verdict.VERDICTS[res.verdict()[i]] == s.verdict, (x0, s.reason)


def test_convergence_radius_and_divergence_box():
    ex3 = examples.get("example3")
    assert verdict.convergence_radius(ex3.manifold.region) == pytest.approx(0.1 * math.sqrt(2 + (math.pi / 2 - 1) ** 2))
    lo, hi = verdict.divergence_box(examples.get("example2").manifold.region, (3.5, 1.5))
    # half-widths (1.75, 1.25), each raised to half the largest side (1.75), times 10
    assert np.allclose(lo, [1.75 - 17.5, 0.25 - 17.5]) and np.allclose(hi, [1.75 + 17.5, 0.25 + 17.5])


# ----------------------------------------------------------------------------- checks
@pytest.mark.slow
def test_g0_singularity_finds_a_double_zero():
    X = Region.box(S, [(1, 3), (-1, 1)])
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    cbf = ControlBarrierFunction(S, sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    bad = manifold_checks.g0_singularity(SafeManifold(EnergyFunction(UncertainSystem(S, f=[x2, 0], g=[[0], [x1 - 1.5]]),
                                                                     x1 ** 2 + x1 * x2 + x2 ** 2, cbf), F="X"))
    assert not bad["holds"] and bad["count"] == 0        # no sign change: the old test passed it
    assert np.allclose(bad["refined_zeros"][:, 0], 1.5, atol=1e-5)
    good = manifold_checks.g0_singularity(SafeManifold(EnergyFunction(UncertainSystem(S, f=[x2, 0], g=[[0], [1]]),
                                                                      x1 ** 2 + x1 * x2 + x2 ** 2, cbf), F="X"))
    assert good["holds"] and len(good["refined_zeros"]) == 0


def test_check_table_of_example2_names_its_failures():
    tab = examples.get("example2").check()
    failed = {r.name for r in tab.failed}
    assert failed == {"Assumption 1, item 4 (sampled): a < 0 where b = 0, off D0",
                      "Assumption 2: S_sf connected, with the origin", "g0 non-singular outside F",
                      "P.2 from x0 = (3.5, 1.5): phi(0) = sigma(x0)"}
    row = next(r for r in tab if r.name.startswith("Assumption 2"))
    assert "3 component(s) on a 801^2 grid" in row.evidence and row.where.startswith("pieces near (1.0")
    assert "| check | holds | how | evidence | where it fails |" in tab.markdown()


def test_connectivity_is_inconclusive_on_coarse_cells():
    ex = examples.get("example3")
    full = manifold_checks.connectivity(ex.manifold)
    coarse = manifold_checks.connectivity(ex.manifold, budget=100_000)
    assert full["verdict"] == "holds" and full["connected"] is True
    assert coarse["verdict"] == "inconclusive" and coarse["connected"] is None and coarse["grid"] == 46


def test_budget_validation():
    with pytest.raises(SSMCError, match="^budget: expected a whole number"):
        sampling.resolve_budget(10.5)
    pts, info = sampling.points([[0, 1]] * 4, 101, budget=10_000)
    assert info["kind"] == "sobol" and len(pts) == 8192 and np.all((pts >= 0) & (pts <= 1))


def four_state_manifold():
    """A 4-state double integrator (two inputs) round a box-shaped obstacle."""
    xs = sp.symbols("y1:5", real=True)
    c = (2.5, 0.0, 0.0, 0.0)
    X = Region.box(xs, [(1, 4), (-1.5, 1.5), (-1.5, 1.5), (-1.5, 1.5)])
    h = sum(1 / (1 - ((x - ci) / 1.5) ** 2) for x, ci in zip(xs, c))
    cbf = ControlBarrierFunction(xs, sp.exp(-h) - sp.exp(-8), X, eps=sp.exp(-8), unsafe_level=h - 8)
    sys_ = UncertainSystem(xs, f=[xs[1], 0, xs[3], 0], g=[[0, 0], [1, 0], [0, 0], [0, 1]],
                           delta=[sp.sin(t) / 2, 0], rho=1)
    return SafeManifold(EnergyFunction(sys_, sum(x ** 2 for x in xs) + xs[0] * xs[1] + xs[2] * xs[3], cbf), F="X")


_FOUR_STATES = """
import json, resource, sys
sys.path.insert(0, sys.argv[1])
from test_verdicts import four_state_manifold
from ssmc import checks
tab = checks.check_design(four_state_manifold())
# the peak resident set size of this whole process: ru_maxrss is in KiB on Linux, in bytes on macOS
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024)
print(json.dumps({"maxrss_bytes": rss, "rows": [r.as_dict() for r in tab]}))
"""


@pytest.mark.slow
def test_four_states_build_and_check_with_bounded_memory():
    # the first edition needed 11.7 GiB (CBF conditions) and 1.6 GiB (connectivity); the sampling
    # budget bounds it now.  A process of its own (imports included): its peak is not the test run's.
    # How long it takes depends on the machine and its load: benchmarks/four_states.py measures it.
    import json
    import subprocess
    import sys
    from pathlib import Path

    out = subprocess.run([sys.executable, "-c", _FOUR_STATES, str(Path(__file__).parent)], capture_output=True,
                         text=True, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert 0 < res["maxrss_bytes"] < 2 * 2 ** 30, res["maxrss_bytes"]
    rows = {r["name"]: r for r in res["rows"]}
    con = rows["Assumption 2: S_sf connected, with the origin"]
    assert con["holds"] == "inconclusive"                   # 37^4 cells within the budget: too coarse
    assert "quasi-random points" in rows["CBF (i): B > 0 on D"]["evidence"]      # beyond the 201^4 grid
    assert all(r["evidence"] for r in res["rows"])


# ----------------------------------------------------------------------------- automatic phi
def test_auto_transient_refuses_a_start_in_F():
    with pytest.raises(DesignError, match=r"^x0: \[1.1, 0.6\] lies in F"):
        auto_transient(examples.get("example2"), (1.1, 0.6))


@pytest.mark.slow
def test_auto_transient_is_safe_over_the_whole_run_at_two_steps():
    d = auto_transient(examples.get("example2"), (2.0, 1.0))
    assert [s.verdict for s in d.verified] == ["safe and converged"] * 2
    assert [s.dt for s in d.verified] == [1e-4, 5e-5]


def test_auto_transient_refuses_when_every_reaching_phase_enters_D(monkeypatch):
    # every candidate's reaching phase enters D (margin < 0): a DesignError, not a crash
    from ssmc import design

    monkeypatch.setattr(design, "reaching_margin", lambda *a, **k: -0.25)
    with pytest.raises(DesignError, match=r"best reaching margin -0.25 at beta = "):
        design.auto_transient(examples.get("example2"), (3.5, 1.5), scan=3)


def _box_barrier(n, inner):
    """A barrier on X = (1, 4) x (-1.5, 1.5)^(n-1) round the ball of radius 0.6 at (2.5, 0, ...);
    ``inner(xs, lo, hi)`` gives B_in + eps."""
    xs = sp.symbols(f"z1:{n + 1}", real=True)
    lo, hi = [1] + [-1.5] * (n - 1), [4] + [1.5] * (n - 1)
    r2 = (xs[0] - 2.5) ** 2 + sum(x ** 2 for x in xs[1:])
    return ControlBarrierFunction(xs, inner(xs, lo, hi) - 1, Region.box(xs, list(zip(lo, hi))), eps=1,
                                  unsafe_level=r2 - 0.36)


@pytest.mark.parametrize("n, seen", [(2, "a grid of 41 points on each of its 4 faces"),
                                     (4, "8192 quasi-random points on each of its 8 faces"),
                                     (6, "2048 quasi-random points on each of its 12 faces")])
def test_a_join_whose_hessian_does_not_vanish_is_refused_and_says_what_it_sampled(n, seen):
    # (x - lo)^2 (hi - x)^2 on every axis: the value and the gradient vanish on dX, the Hessian does not
    def inner(xs, lo, hi):
        return sp.Mul(*[((x - a) * (b - x)) ** 2 for x, a, b in zip(xs, lo, hi)])
    with pytest.raises(SSMCError, match=rf"^CBF: B_in does not join .*: its Hessian is .* \(the worst of {seen}, "):
        _box_barrier(n, inner)


@pytest.mark.parametrize("n", [4, 6])
def test_the_join_sample_fits_the_point_budget_counting_every_entry(n):
    def inner(xs, lo, hi):
        return sp.exp(-sum(1 / ((x - a) * (b - x)) for x, a, b in zip(xs, lo, hi)))
    cbf = _box_barrier(n, inner)
    assert cbf.join == {"value B_in + eps": 0.0, "gradient": 0.0, "Hessian": 0.0}
    js = cbf.join_sample
    entries = 1 + n + n * (n + 1) // 2                       # the value, the gradient, the Hessian's triangle
    assert js["kind"] == "sobol" and js["points"] == 2 * n * js["per_face"]
    assert 2 * js["points"] * entries <= sampling.POINT_BUDGET < 4 * js["points"] * entries   # both insets
