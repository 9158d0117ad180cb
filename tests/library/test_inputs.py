"""Bad input: every ValueError names the argument at fault.  And the SSMCWarnings."""
from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
import sympy as sp

import ssmc
from ssmc import examples
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.barrier import ControlBarrierFunction
from ssmc.energy import EnergyFunction
from ssmc.manifold import SafeManifold
from ssmc.simulation import simulate, validate_x0
from ssmc.steps import validate_step
from ssmc.systems import Region, UncertainSystem
from ssmc.errors import SSMCError, SSMCWarning, check_finite_vector
from ssmc.transient import TrigTransient

x, y = sp.symbols("x y", real=True)


@pytest.fixture(scope="module")
def robust2(ex2):
    return RobustController(ex2.transients[(2.0, 1.0)], ex2.q)


# ============================================================================= x0
def test_x0_inside_D(ex2, robust2):
    with pytest.raises(ValueError, match=r"^x0: .*inside the unsafe set D"):
        simulate(ex2.manifold, robust2, (2.0, 0.0), 1.0)
    with pytest.raises(ValueError, match=r"^x0: .*inside the unsafe set D"):
        simulate(ex2.manifold, robust2, (2.0 - math.sqrt(2 / 3) + 1e-6, 0.0), 1.0)


def test_x0_inside_D_example3(ex3):
    ctrl = RobustController(ex3.transients[(2.0, 2.5, math.pi)], ex3.q)
    with pytest.raises(ValueError, match=r"^x0: .*inside the unsafe set D"):
        simulate(ex3.manifold, ctrl, (2.0, 2.0, math.pi / 2), 1.0)


def _exact_point_on_dD(ex2):
    """A float point with d(x) == 0.0 exactly (bisection in x2 along several x1)."""
    un = ex2.energy.cbf.unsafe

    def d(p):
        return float(un.level_value(np.array(p)))
    for x1 in np.linspace(2.0, 2.5, 400):
        lo, hi = 0.0, 0.999
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            v = d([x1, mid])
            if v == 0.0:
                return np.array([x1, mid])
            lo, hi = (mid, hi) if v < 0 else (lo, mid)
        for c in (lo, hi):
            if d([x1, c]) == 0.0:
                return np.array([x1, c])
    return None


def test_x0_on_boundary_of_D(ex2, robust2):
    p = _exact_point_on_dD(ex2)
    assert p is not None, "no float point with d(x) == 0 found"
    assert float(ex2.energy.cbf.unsafe.level_value(p)) == 0.0
    with pytest.raises(ValueError, match=r"^x0: .*on the boundary of the unsafe set D"):
        validate_x0(ex2.manifold, p)
    with pytest.raises(ValueError, match=r"^x0: .*on the boundary of the unsafe set D"):
        simulate(ex2.manifold, robust2, p, 1.0)


def test_x0_just_outside_D_is_accepted(ex2):
    p = np.array([2 - math.sqrt(2 / 3) - 1e-6, 0.0])
    np.testing.assert_array_equal(validate_x0(ex2.manifold, p), p)


@pytest.mark.parametrize("bad", [(1.0,), (1.0, 2.0, 3.0), [[1.0, 2.0]], (), "ab", None, ("a", 1.0)])
def test_x0_wrong_length_or_type(ex2, robust2, bad):
    with pytest.raises(ValueError, match=r"^x0: expected 2 numbers"):
        simulate(ex2.manifold, robust2, bad, 1.0)


@pytest.mark.parametrize("bad", [(math.nan, 1.0), (math.inf, 1.0), (1.0, -math.inf)])
def test_x0_non_finite(ex2, robust2, bad):
    with pytest.raises(ValueError, match=r"^x0: every entry must be finite"):
        simulate(ex2.manifold, robust2, bad, 1.0)


def test_x0_wrong_length_example3(ex3):
    with pytest.raises(ValueError, match=r"^x0: expected 3 numbers"):
        simulate(ex3.manifold, NominalController(), (2.0, 2.5), 1.0)
    with pytest.raises(ValueError, match=r"^x0: expected 3 numbers"):
        ex3.manifold.sigma_at((1.0, 2.0))


def test_check_finite_vector_names_argument():
    with pytest.raises(ValueError, match=r"^point: "):
        check_finite_vector([1, math.nan], 2, "point")
    np.testing.assert_array_equal(check_finite_vector([1, 2], 2, "point"), [1.0, 2.0])


# ============================================================================= dt, horizon, options
@pytest.mark.parametrize("dt", [0.0, -1e-4])
def test_dt_not_positive(ex2, robust2, dt):
    with pytest.raises(ValueError, match=r"^dt: must be > 0"):
        simulate(ex2.manifold, robust2, (2.0, 1.0), 1.0, dt=dt)


@pytest.mark.parametrize("dt", [math.nan, math.inf, -math.inf])
def test_dt_not_finite(ex2, robust2, dt):
    with pytest.raises(ValueError, match=r"^dt: must be finite"):
        simulate(ex2.manifold, robust2, (2.0, 1.0), 1.0, dt=dt)


def test_dt_not_a_number(ex2, robust2):
    with pytest.raises(ValueError, match=r"^dt: expected a number"):
        simulate(ex2.manifold, robust2, (2.0, 1.0), 1.0, dt="small")


@pytest.mark.parametrize("horizon", [0.0, -1.0])
def test_horizon_not_positive(ex2, robust2, horizon):
    with pytest.raises(ValueError, match=r"^horizon: must be > 0"):
        simulate(ex2.manifold, robust2, (2.0, 1.0), horizon)


@pytest.mark.parametrize("horizon", [math.nan, math.inf])
def test_horizon_not_finite(ex2, robust2, horizon):
    with pytest.raises(ValueError, match=r"^horizon: must be finite"):
        simulate(ex2.manifold, robust2, (2.0, 1.0), horizon)


def test_dt_larger_than_horizon():
    with pytest.raises(ValueError, match=r"^dt: 1 exceeds the horizon 0.1 s; a run needs dt <= horizon$"):
        validate_step(1.0, 0.1)
    assert validate_step(1e-4, 15.0) == (1e-4, 150000, 1e-4)
    assert validate_step(0.3, 0.3) == (0.3, 1, 0.3)


def test_the_horizon_is_honoured_exactly(ex2, robust2):
    from ssmc.continuous import ClosedLoop
    from ssmc.steps import step_time

    dt, n, last = validate_step(0.3, 1.0)
    assert (dt, n) == (0.3, 4) and last == 1.0 - 3 * 0.3 and 0 < last < dt
    assert step_time(4, dt, n, last) == 3 * 0.3 + last and abs(step_time(4, dt, n, last) - 1.0) < 1e-15
    x0 = (2.0, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(ex2.manifold, robust2, x0, 1.0, dt=0.01 * 0.3)   # 333.33 steps: the last is 1/3 of one
        whole = simulate(ex2.manifold, robust2, x0, 333 * 0.003, dt=0.003)
    s = tr.summary
    assert s.steps == 334 and len(tr.t) == 335 and abs(tr.t[-1] - 1.0) < 1e-15 and s.final_time == tr.t[-1]
    # the first 333 steps are the whole run's, bit for bit; the last is one Euler step of length dt_last
    np.testing.assert_array_equal(tr.x[:334], whole.x)
    xdot = ClosedLoop(ex2.manifold, robust2)(whole.t[-1], whole.x[-1])
    _, _, h = validate_step(0.003, 1.0)
    np.testing.assert_array_equal(tr.x[-1], whole.x[-1] + h * xdot)
    # a batch ends at the same state
    from ssmc import batch

    b = batch.simulate_batch(ex2.manifold, robust2, [x0], 1.0, 0.003, stop_on_unsafe=False, conv_tol=0.0)
    np.testing.assert_array_equal(b.final_x[0], tr.x[-1])
    assert int(b.steps[0]) == 334


@pytest.mark.slow
def test_the_cli_honours_the_horizon(cli_main):
    import json

    base = ["simulate", "example2", "--x0", "3.5", "1.5"]
    rc, out, err = cli_main(*base, "--dt", "20", "--horizon", "15")
    assert rc == 2 and out == "" and err == "ssmc: error: dt: 20 exceeds the horizon 15 s; a run needs dt <= horizon\n"
    rc, out, err = cli_main(*base, "--dt", "0.3", "--horizon", "1", "--controller", "nominal", "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert s["steps"] == 4 and s["status"] == "horizon reached" and "at t = 1 s" in s["reason"], s


@pytest.mark.parametrize("rec", [0, -3, "x"])
def test_record_every_invalid(ex2, robust2, rec):
    with pytest.raises(ValueError, match=r"^record_every: "):
        simulate(ex2.manifold, robust2, (2.0, 1.0), 0.01, record_every=rec)


def test_backend_unknown(ex2, robust2):
    with pytest.raises(ValueError, match=r"^backend: "):
        simulate(ex2.manifold, robust2, (2.0, 1.0), 0.01, backend="cuda")


def test_manifold_wrong_type(ex2, robust2):
    with pytest.raises(ValueError, match=r"^manifold: expected a SafeManifold"):
        simulate(ex2.energy, robust2, (2.0, 1.0), 1.0)


# ============================================================================= examples, controllers, phi
def test_unknown_example_name():
    with pytest.raises(ValueError, match=r"^example: unknown example 'nope'"):
        examples.get("nope")


def test_unknown_example3_channel():
    with pytest.raises(ValueError, match=r"^channel: "):
        examples.example3(channel="third")


@pytest.mark.parametrize("ctrl", ["robust", None, 3.0, object()])
def test_controller_wrong_type(ex2, ctrl):
    with pytest.raises(ValueError, match=r"^controller: expected NominalController, RobustController, UnitSMC or SafetyFilter"):
        simulate(ex2.manifold, ctrl, (2.0, 1.0), 1.0)


def test_phi_wrong_number_of_components(ex2, ex3):
    two = TrigTransient.cosine([1.0, 2.0])
    with pytest.raises(ValueError, match=r"^phi: has 2 components, the system has m = 1"):
        simulate(ex2.manifold, RobustController(two, 0.5), (2.0, 1.0), 1.0)
    with pytest.raises(ValueError, match=r"^phi: has 2 components"):
        two.check(ex2.manifold, (2.0, 1.0))
    one = TrigTransient.paper_family(1.0, 0.0)
    with pytest.raises(ValueError, match=r"^phi: has 1 components, the system has m = 2"):
        simulate(ex3.manifold, RobustController(one, 2.0), (2.0, 2.5, math.pi), 1.0)


def test_phi_wrong_type():
    with pytest.raises(ValueError, match=r"^phi: expected a TrigTransient"):
        RobustController(lambda t: 0.0, 0.5)


def test_trig_transient_no_common_zero():
    # 1 + cos t vanishes at pi, 3pi; cos t at pi/2, 3pi/2, ...: no common zero
    with pytest.raises(ValueError, match=r"^phi: the components have no common zero"):
        TrigTransient([1.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    # |a| > sqrt(b^2 + c^2): never zero
    with pytest.raises(ValueError, match=r"^phi: the components have no common zero"):
        TrigTransient([3.0], [1.0], [1.0])


def test_trig_transient_identically_zero():
    with pytest.raises(ValueError, match=r"^phi: identically zero"):
        TrigTransient([0.0], [0.0], [0.0])


def test_trig_transient_bad_coefficients():
    with pytest.raises(ValueError, match=r"^phi: coefficient a must be finite"):
        TrigTransient([math.nan], [1.0], [0.0])
    with pytest.raises(ValueError, match=r"^phi: coefficient c must be finite"):
        TrigTransient([0.0], [1.0], [math.inf])
    with pytest.raises(ValueError, match=r"^phi: a, b, c must be vectors of one length"):
        TrigTransient([0.0, 1.0], [1.0], [0.0])


@pytest.mark.parametrize("q", [-0.5, 0.0, math.nan, math.inf, "big"])
def test_q_invalid(ex2, q):
    phi = ex2.transients[(2.0, 1.0)]
    with pytest.raises(ValueError, match=r"^q: "):
        RobustController(phi, q)
    with pytest.raises(ValueError, match=r"^q: "):
        UnitSMC(q)


@pytest.mark.parametrize("gamma", [-2.0, 0.0, math.nan])
def test_gamma_invalid(ex2, gamma):
    with pytest.raises(ValueError, match=r"^gamma: "):
        NominalController(gamma=gamma)
    with pytest.raises(ValueError, match=r"^gamma: "):
        RobustController(ex2.transients[(2.0, 1.0)], 0.5, gamma=gamma)


def test_boundary_layer_negative(ex2):
    with pytest.raises(ValueError, match=r"^boundary_layer: "):
        RobustController(ex2.transients[(2.0, 1.0)], 0.5, boundary_layer=-1e-3)
    with pytest.raises(ValueError, match=r"^boundary_layer: "):
        UnitSMC(0.5, boundary_layer=-1.0)


def test_controllers_accept_valid_values(ex2):
    c = RobustController(ex2.transients[(2.0, 1.0)], "0.5", gamma=3, boundary_layer=0)
    assert (c.q, c.gamma, c.boundary_layer) == (0.5, 3.0, 0.0)
    assert UnitSMC(2).q == 2.0 and NominalController().gamma == 2.0


# ============================================================================= the system, regions, energy
def _sys(**kw):
    base = dict(states=(x, y), f=[y, -x], g=[[0], [1]])
    base.update(kw)
    return UncertainSystem(**base)


def test_system_f_not_zero_at_origin():
    with pytest.raises(ValueError, match=r"^f: the paper needs f\(0\) = 0"):
        _sys(f=[y + 1, -x])
    with pytest.raises(ValueError, match=r"^f: the paper needs f\(0\) = 0"):
        _sys(f=[sp.cos(x), -x])


@pytest.mark.parametrize("eps", [1.0, 1.5, -0.1])
def test_system_eps_out_of_range(eps):
    with pytest.raises(ValueError, match=r"^eps: the paper needs 0 <= eps < 1"):
        _sys(eps=eps)


@pytest.mark.parametrize("mu", [-1.0, -2.0])
def test_system_mu_out_of_range(mu):
    with pytest.raises(ValueError, match=r"^mu: the paper needs mu > -1"):
        _sys(mu=mu)


def test_system_wrong_shapes():
    with pytest.raises(ValueError, match=r"^g: expected 2 rows"):
        _sys(g=[[0], [1], [0]])
    with pytest.raises(ValueError, match=r"^f: expected shape"):
        _sys(f=[y, -x, 0])
    with pytest.raises(ValueError, match=r"^delta: expected shape \(1, 1\)"):
        _sys(delta=[1, 2])
    with pytest.raises(ValueError, match=r"^Delta_g: expected shape \(1, 1\)"):
        _sys(Delta_g=[[0, 0], [0, 0]])
    with pytest.raises(ValueError, match=r"^delta: expected shape \(2, 1\)"):
        _sys(g=[[1, 0], [0, 1]], delta=[1])


def test_system_unknown_symbols():
    z = sp.Symbol("z")
    with pytest.raises(ValueError, match=r"^f: unknown symbols"):
        _sys(f=[z * y, -x])
    with pytest.raises(ValueError, match=r"^delta: unknown symbols"):
        _sys(delta=[z])
    with pytest.raises(ValueError, match=r"^rho: must depend on t only"):
        _sys(rho=x)


def test_system_no_states():
    with pytest.raises(ValueError, match=r"^states: "):
        UncertainSystem((), f=[], g=[])


def test_system_valid_and_nominal():
    s = _sys(delta=[sp.sin(sp.Symbol("t", real=True))], rho=1, eps=0.5, mu=-0.5)
    assert (s.n, s.m, s.eps, s.mu) == (2, 1, 0.5, -0.5)
    nom = s.nominal()
    assert nom.delta == sp.zeros(1, 1) and nom.eps == 0.0 and nom.rho == 0


@pytest.mark.parametrize("bounds", [[(3, 1), (-1, 1)], [(1, 3), (1, 1)], [(1, 3), (2, -2)]])
def test_region_box_lo_not_below_hi(bounds):
    with pytest.raises(ValueError, match=r"^bounds: need lo < hi"):
        Region.box((x, y), bounds)


def test_region_box_wrong_count():
    with pytest.raises(ValueError, match=r"^bounds: expected 2 \(lo, hi\) pairs"):
        Region.box((x, y), [(1, 3)])


def test_cbf_eps_not_positive():
    X = Region.box((x, y), [(1, 3), (-1, 1)])
    with pytest.raises(ValueError, match=r"^eps: the CBF must equal a negative constant"):
        ControlBarrierFunction((x, y), sp.exp(-x), X, eps=0, unsafe_level=x - 2)


def test_energy_lam_not_positive():
    X = Region.box((x, y), [(1, 3), (-1, 1)])
    h = 1 / (1 - (x - 2) ** 2) + 1 / (1 - y ** 2)
    cbf = ControlBarrierFunction((x, y), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    with pytest.raises(ValueError, match=r"^lam: must be positive"):
        EnergyFunction(_sys(), x ** 2 + y ** 2, cbf, lam=-1, kappa=0)


@pytest.mark.parametrize("kw, message", [
    (dict(q=math.nan), r"^Problem 'example2': q: must be finite"),
    (dict(gamma=0.0), r"^Problem 'example2': gamma: must be > 0"),
    (dict(horizon=-1.0), r"^Problem 'example2': horizon: must be > 0"),
    (dict(dt=20.0), r"^Problem 'example2': dt = 20 exceeds the horizon 15 s"),
    (dict(q=True), r"^Problem 'example2': q: expected a number"),
    (dict(manifold="sigma"), r"^Problem 'example2': manifold must be a SafeManifold, got str"),
])
def test_problem_refuses_its_numbers_and_parts_when_built(ex2, kw, message):
    import dataclasses

    with pytest.raises(SSMCError, match=message):
        dataclasses.replace(ex2, **kw)


def test_problem_refuses_parts_of_another_construction(ex2, ex3):
    import dataclasses

    with pytest.raises(SSMCError, match=r"must be one construction"):
        dataclasses.replace(ex2, energy=ex3.energy)
    assert dataclasses.replace(ex2, q=0.25).controller("smc").q == 0.25


def test_manifold_F_invalid(ex2):
    with pytest.raises(ValueError, match=r"^F: expected 'X', 'D0', 'eta' or a number"):
        SafeManifold(ex2.energy, F="Y")
    with pytest.raises(ValueError, match=r"^F: eta must be finite"):
        SafeManifold(ex2.energy, F=math.nan)


# ============================================================================= warnings
def test_warning_phi0_differs_from_sigma0_in_simulate(ex2):
    ctrl = RobustController(ex2.transients[(3.5, 1.5)], ex2.q)
    with pytest.warns(SSMCWarning, match=r"phi\(0\) = \[6\.0\] differs from sigma\(x0\) = \[6\.5\]"):
        tr = simulate(ex2.manifold, ctrl, (3.5, 1.5), 0.01)
    assert tr.summary.status == "horizon reached"


def test_warning_recorded_by_cached_run(sim):
    tr = sim("example2", "robust", (3.5, 1.5))
    msgs = [w for w in tr.caught_warnings if issubclass(w.category, SSMCWarning)]
    assert len(msgs) == 1 and "differs from sigma(x0)" in str(msgs[0].message)
    assert [w for w in sim("example2", "robust", (2.0, 1.0)).caught_warnings
            if issubclass(w.category, SSMCWarning)] == []


def test_no_warning_when_phi0_equals_sigma0(ex2, recwarn):
    ctrl = RobustController(ex2.transients[(2.5, 1.25)], ex2.q)
    simulate(ex2.manifold, ctrl, (2.5, 1.25), 0.01)
    assert not [w for w in recwarn if issubclass(w.category, SSMCWarning)]


def test_warning_x0_in_D0(ex2):
    """Just outside D but where W0 > 0 (inside D0): Lemma 1 assumes x0 outside D0."""
    p = (2 + math.sqrt(2 / 3) + 0.01, 0.0)
    assert float(ex2.energy.numeric("W0")(np.array(p))) > 0
    with pytest.warns(SSMCWarning, match=r"lies in D0"):
        simulate(ex2.manifold, NominalController(), p, 0.001)


@pytest.mark.parametrize("tf", [0.0, -1.0, math.nan, math.inf, "soon"])
def test_typed_tf_invalid(tf):
    with pytest.raises(ValueError, match=r"^tf: "):
        TrigTransient.paper_family(2, 2, tf=tf)


def test_manifold_sigma_from_invalid(ex2):
    with pytest.raises(ValueError, match=r"^sigma_from: expected 'W0' or 'V'"):
        SafeManifold(ex2.energy, F="X", sigma_from="B")


@pytest.mark.parametrize("kw, message", [
    ({"record_every": 0.5}, r"^record_every: expected a whole number, got 0.5"),
    ({"record_every": 2.7}, r"^record_every: expected a whole number, got 2.7"),
    ({"record_every": 0}, r"^record_every: must be between 1 and"),
    ({"record_every": 2 ** 63}, r"^record_every: must be between 1 and 4.61e\+18, got 9223372036854775808"),
    ({"record_every": True}, r"^record_every: expected a whole number, got True"),
    ({"band_factor": float("nan")}, r"^band_factor: must be finite, got nan"),
    ({"conv_tol": float("nan")}, r"^conv_tol: must be finite, got nan"),
    ({"conv_tol": -1.0}, r"^conv_tol: must be >= 0, got -1.0"),
])
def test_simulate_validates_every_argument(ex2, kw, message):
    ctrl = RobustController(ex2.default_transient((2.0, 1.0)), ex2.q)
    with pytest.raises(SSMCError, match=message):
        simulate(ex2.manifold, ctrl, (2.0, 1.0), 0.01, **kw)


def test_paper_family_validates_its_numbers():
    assert TrigTransient.paper_family("3", -1).a[0] == 3.0      # a number in a string is a number
    with pytest.raises(SSMCError, match=r"^alpha: expected a number, got 'x'"):
        TrigTransient.paper_family("x", -1)
    with pytest.raises(SSMCError, match=r"^beta: must be finite, got nan"):
        TrigTransient.paper_family(1.0, float("nan"))


def test_every_smoothness_check_warns_when_it_cannot_decide(monkeypatch):
    """f and g (Lipschitz), B_in and V (C^2) share one refusal-or-warning rule
    (ssmc.smoothness.require): a test that cannot decide warns, naming the object; V used to
    stay silent.  The test is made undecided by injection."""
    from ssmc import smoothness

    monkeypatch.setattr(smoothness, "smoothness",
                        lambda expr, states, box, **kw: {"holds": "undecided", "kink_sets": ["Abs(x1 - 2)"]})
    # the injection is not the package's code: nothing may be read from or kept in ssmc.memo
    monkeypatch.setenv("SSMC_MEMO", "off")
    x1, x2 = sp.symbols("x1 x2", real=True)
    with pytest.warns(SSMCWarning) as caught:
        plant = UncertainSystem((x1, x2), f=[x2, 0], g=[[0], [1]])
        X = Region.box((x1, x2), [(1, 3), (-1, 1)])
        h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
        cbf = ControlBarrierFunction((x1, x2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
        EnergyFunction(plant, x1 ** 2 + x1 * x2 + x2 ** 2, cbf, lam=1000, kappa=-0.7)
    heads = [str(w.message).split(" across ")[0] for w in caught if "could not decide" in str(w.message)]
    assert heads == ["f: could not decide whether it is locally Lipschitz",
                     "g: could not decide whether it is locally Lipschitz",
                     "CBF: could not decide whether B_in is C^2", "V: could not decide whether V is C^2"]
    # each warning points at the line of the caller that built the object
    assert all(w.filename == __file__ for w in caught if "could not decide" in str(w.message))


def test_problem_controller_is_the_one_controller_by_name(ex2):
    assert ex2.controller("nominal") == NominalController(gamma=ex2.gamma)
    assert ex2.controller("smc", boundary_layer=0.01) == UnitSMC(ex2.q, gamma=ex2.gamma, boundary_layer=0.01)
    phi = ex2.default_transient((3.5, 1.5))
    assert ex2.controller("robust", x0=(3.5, 1.5)) == RobustController(phi, ex2.q, gamma=ex2.gamma)
    assert ex2.controller("robust", phi, q=0.25).q == 0.25
    with pytest.raises(SSMCError, match="^phi: the robust law needs its planned transient"):
        ex2.controller("robust")
    with pytest.raises(SSMCError, match="^kind: expected one of nominal, robust, smc, cbf-qp, robust-cbf, issf, tissf, got 'sliding'"):
        ex2.controller("sliding")


# ---------------------------------------------------------------- the manifold's public checks
@pytest.mark.parametrize("call, arg", [
    (lambda m: ssmc.connectivity(m, k=1), "connectivity: k"),
    (lambda m: ssmc.connectivity(m, bounds=[[1, -1], [0, 1]]), "connectivity: bounds"),
    (lambda m: ssmc.zero_set_arcs(m, bounds=[1, 2, 3]), "zero_set_arcs: bounds"),
    (lambda m: ssmc.zero_set_arcs(m, k=0), "zero_set_arcs: k"),
    (lambda m: ssmc.g0_singularity(m, k=-3), "g0_singularity: k"),
    (lambda m: ssmc.g0_singularity(m, rel_tol=float("nan")), "g0_singularity: rel_tol"),
    (lambda m: ssmc.components(m.energy), "components: expected a SafeManifold"),
])
def test_the_manifold_checks_refuse_bad_arguments_naming_them(ex2, call, arg):
    with pytest.raises(SSMCError, match=re.escape(arg)):
        call(ex2.manifold)


@pytest.mark.parametrize("rho", [float("nan"), float("inf"), -1.0])
def test_a_bound_of_delta_that_is_not_a_finite_non_negative_number_is_refused(rho):
    x1, x2 = sp.symbols("x1 x2", real=True)
    with pytest.raises(SSMCError, match="rho: the bound of"):
        ssmc.UncertainSystem((x1, x2), f=[x2, 0], g=[[0], [1]], delta=[sp.sin(ssmc.t)], rho=rho)


def test_check_design_refuses_a_horizon_that_is_not_a_positive_time(ex2):
    with pytest.raises(SSMCError, match="check_design: horizon"):
        ssmc.check_design(ex2.manifold, horizon=-1)


@pytest.mark.parametrize("V, kw", [("x1**2 - x2**2", {}), ("x1**2 + x2**2", {"c1": -1.0, "c2": 1.0}),
                                   ("x1**2 + x2**2", {"c1": 2.0, "c2": 1.0})])
def test_a_V_that_is_not_positive_definite_is_refused_as_not_a_clf(ex2, V, kw):
    x1, x2 = ex2.system.states
    with pytest.raises(SSMCError, match="V: not a CLF"):
        EnergyFunction(ex2.system, sp.sympify(V, locals={"x1": x1, "x2": x2}), ex2.energy.cbf, **kw)
