"""The studies of :mod:`ssmc.book.construction` (chapters 2-5 of the book)."""
import math
import warnings

import numpy as np
import pytest
import sympy as sp

from ssmc import examples
from ssmc.control import RobustController, UnitSMC
from ssmc.manifold import SafeManifold
from ssmc.simulation import simulate
from ssmc.errors import SSMCWarning
from ssmc.transient import TrigTransient
from ssmc import tables
from ssmc import manifold_checks, metrics
from ssmc.book import construction
from ssmc.book import overview


@pytest.fixture(scope="module")
def ex():
    return examples.get("example2")


def test_linearization_of_example2(ex):
    A, B = construction.linearization(ex.system)
    # s'(0) = (0.8 + 0.2) * 10 + 1 = 11
    assert np.allclose(A, [[0, 1], [-1, -11]])
    assert np.allclose(B, [[0], [1]])


@pytest.mark.parametrize("method", ["place", "acker"])
def test_linear_manifold_places_the_sliding_pole(ex, method):
    d = construction.linear_sliding_manifold(ex, [-0.25], method=method)
    assert d.c == pytest.approx([0.25, 1.0])
    assert d.reduced_eigenvalues == pytest.approx([-0.25])
    # sigma of the wrapped manifold is c . x everywhere, and g0 = 1
    pts = np.array([[3.5, 1.5], [2.0, 0.0], [-1.0, 2.0]])
    assert d.manifold.numeric("sigma")(pts).reshape(-1) == pytest.approx(pts @ d.c)
    assert d.manifold.numeric("g0")(pts).reshape(-1) == pytest.approx([1.0, 1.0, 1.0])
    # the line x2 = -x1/4 crosses D; its chord ends lie on dD
    ch = d.chord
    assert ch["pierces"] and ch["length"] > 1.0
    lev = ex.energy.cbf.unsafe.level_value(np.array([ch["entry"], ch["exit"]]))
    assert np.abs(lev).max() < 1e-9


def test_linear_manifold_rejects_bad_poles(ex):
    with pytest.raises(ValueError, match="stable"):
        construction.linear_sliding_manifold(ex, [0.5])
    with pytest.raises(ValueError, match="eigenvalues"):
        construction.linear_sliding_manifold(ex, [-1.0, -2.0])
    with pytest.raises(ValueError, match="method"):
        construction.linear_sliding_manifold(ex, [-1.0], method="lqr")


def test_line_far_from_D_does_not_pierce(ex):
    d = construction.linear_sliding_manifold(ex, [-3.0])     # x2 = -3 x1 misses X entirely
    assert not d.chord["pierces"] and d.chord["length"] == 0.0


def test_classical_unit_smc_slides_through_D(ex):
    d = construction.linear_sliding_manifold(ex, [-0.25])
    tr = simulate(d.manifold, UnitSMC(ex.q), (3.5, 1.5), 4.0, record_every=20)
    s = tr.summary
    assert s.entered_unsafe and s.reach_time is not None and s.reach_time < s.first_unsafe_time


def test_branches_of_example2(ex):
    br = construction.manifold_branches(ex.manifold, k=801)
    safe = [b for b in br if b.kind == "safe"]
    assert len(safe) == 1
    ends = safe[0].points[[0, -1]]
    for target in ([1.0, -0.5], [2.0, -1.0]):
        assert np.min(np.linalg.norm(ends - target, axis=1)) < 0.02
    assert not safe[0].in_D.any() and not safe[0].in_F.any()
    assert safe[0].g0.min() > 1.0                      # relative degree one along the safe branch
    unsafe = [b for b in br if b.kind == "unsafe"]
    assert unsafe and any(b.in_D.any() for b in unsafe)


def test_no_eta_separates_the_branches(ex):
    w = construction.eta_window(ex.manifold, construction.manifold_branches(ex.manifold, k=801))
    assert w["eta_upper"] == pytest.approx(ex.manifold.eta, abs=1e-9)
    assert w["eta_lower"] > w["eta_upper"] and not w["exists"]
    arcs = construction.unsafe_branch_outside_F(ex.manifold)
    assert len(arcs) >= 1 and not any(a["in_D"] for a in arcs)
    assert all(a["min_W0_plus_eta"] < 0 for a in arcs)


def test_F_visits_and_euler_band(ex):
    x0 = (3.5, 1.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(ex.manifold, RobustController(ex.default_transient(x0), ex.q), x0, 3.2)
    visits = construction.F_visits(ex.manifold, tr)
    assert visits, "the sliding motion grazes F at the corner (2, -1)"
    assert all(v["phase"] == "sliding" for v in visits)
    assert all(np.linalg.norm(v["x_at_max"] - [2.0, -1.0]) < 0.01 for v in visits)
    assert tr.summary.entered_F_time == pytest.approx(visits[0]["t_start"])
    band = metrics.euler_band(ex.manifold, tr)
    after = tr.t >= tr.summary.reach_time
    assert np.all(metrics.tracking_error(tr)[after] <= band[after])


def test_paper_family_tf_matches_the_transient():
    for a, b in [(3, -1), (2, 2), (2.5, 0.75), (3.25, -1)]:
        assert construction.paper_family_tf(a, b) == pytest.approx(TrigTransient.paper_family(a, b).tf, abs=1e-12)
    assert construction.paper_family_tf(3, -1) == pytest.approx(2 * math.atan(3))


def test_remark2_reaching_time_from_an_unknown_initial_condition(ex):
    from ssmc.book.example_runs import run

    x0 = (3.5, 1.5)
    r = run(ex, x0, "robust", horizon=1.0)
    # the package says phi(0) != sigma(0); chapter 5 prints the warning
    assert r.warnings[0].startswith("phi(0) = [6.0] differs from sigma(x0) = [6.5]")
    phi = ex.default_transient(x0)
    e0 = float(np.linalg.norm(ex.manifold.sigma_at(x0) - phi(0.0)))
    g0 = ex.manifold.numeric("g0")(np.asarray(x0, dtype=float)).reshape(1, 1)
    lmin = float(np.linalg.eigvalsh(g0 @ g0.T).min())
    assert e0 == 0.5 and lmin == pytest.approx(4.0)          # g0 = 2 outside X
    T_comparison, T_paper = e0 / (ex.q * math.sqrt(lmin)), e0 / (ex.q * math.sqrt(2) * math.sqrt(lmin))
    assert T_comparison == pytest.approx(0.5) and T_paper == pytest.approx(0.5 / math.sqrt(2))
    s = r.trajectory.summary
    assert 0 < s.reach_time <= T_comparison and s.min_barrier_margin > 0


def _reaching_run(ex, x0, beta):
    """Chapter 5's reaching phase from x0 with phi = alpha + alpha cos t + beta sin t, alpha = sigma(x0)/2."""
    phi = TrigTransient.paper_family(float(ex.manifold.sigma_at(x0)[0]) / 2, beta)
    return simulate(ex.manifold, RobustController(phi, ex.q), x0, phi.tf + 1.0, check_phi=False, step_check=False)


def test_a_reaching_run_lasts_tf_plus_one_and_clears_D(ex):
    tr = _reaching_run(ex, (2.0, 1.0), 2.0)
    assert tr.t[-1] == pytest.approx(math.pi + 1.0, abs=1e-3)
    assert metrics.min_margin(ex.energy.cbf.unsafe, tr.x[tr.t <= math.pi])[0] > 0


def test_markdown_table():
    md = tables.markdown_table([{"a": 1.23456, "b": "x|y"}, {"a": None, "b": "z"}], [("a", "A"), ("b", "B")],
                                 {"a": ".2f"})
    assert md.splitlines() == ["| A | B |", "|---|---|", "| 1.23 | x\\|y |", "|  | z |"]


def _slopes_on_dD(ex):
    """The slopes x2/x1 over dD (chapter 2): the line x2 = p x1 crosses D iff p lies between."""
    edge = ex.energy.cbf.unsafe.boundary_points(4000)
    assert np.all(edge[:, 0] > 0)
    return edge[:, 1] / edge[:, 0]


def test_the_slopes_on_dD_bracket_the_piercing_designs(ex):
    lo, hi = _slopes_on_dD(ex).min(), _slopes_on_dD(ex).max()
    assert lo < -0.25 < 0 < hi and lo == pytest.approx(-hi, rel=1e-6)     # D is symmetric in x2
    assert construction.linear_sliding_manifold(ex, [0.5 * lo]).chord["pierces"]
    assert not construction.linear_sliding_manifold(ex, [1.05 * lo]).chord["pierces"]


def test_run_rows_and_item4_along_a_nominal_run(ex):
    from ssmc.control import NominalController

    tr = simulate(ex.manifold, NominalController(), (2.0, 1.0), 0.2)
    (row,) = construction.run_rows([("nominal", tr)], ex.energy.cbf.unsafe)
    assert row["entered"] and row["time_in_D"] > 0 and row["min_margin"] < 0
    # the run slides on {b = 0} where item 4 fails: the package check along it says so
    item = ex.energy.assumption1(trajectory=tr.x, gamma=2.0)["4"]
    assert not item["holds"] and item["max_W0dot_along_trajectory"] > 0
    assert np.diff(tr.W0).max() > 0


def test_phi_rows_and_band_ratio(ex):
    rows = construction.phi_rows(ex)
    by_x0 = {r["x0"]: r for r in rows}
    assert not by_x0[(3.5, 1.5)]["P2"] and by_x0[(3.5, 1.5)]["mismatch"] == pytest.approx(0.5)
    assert by_x0[(2.0, 1.0)]["P2"] and by_x0[(2.0, 1.0)]["tf"] == pytest.approx(math.pi)
    assert all(r["tf"] == pytest.approx(r["tf_closed"]) for r in rows)
    tr = simulate(ex.manifold, RobustController(ex.default_transient((2.0, 1.0)), ex.q), (2.0, 1.0), 2.0,
                  record_every=10)
    assert 0 < construction.band_ratio(ex.manifold, tr) <= 1.0


def test_figure_table_rows():
    from ssmc.paper_row import Row

    rows = [Row("a.x", "Sec. 1", 1.0, 1.00001, True, "fine", "computed"),
            Row("fig3.caption_W", "Fig. 3", "W", "W0", False, "typo", "editorial"),
            Row("t.f", "Ex. 3", math.pi / 2, math.pi / 2, True, "fine", "computed", paper_text="π/2"),
            Row("l.x", "Ex. 3", 487.5263, 487.5263398, True, "fine", "reconstruction", paper_text="487.5263")]
    figs = overview.figure_rows(rows, available={"02_problem", "04_manifold"})
    assert [f["number"] for f in figs] == list(range(1, 8))
    assert figs[2]["built"] and "fig3.caption_W" in figs[2]["status"]
    assert figs[3]["status"] == "not rebuilt yet"
    assert tables.format_value(None) == "(not printed)" and tables.format_value([1, 2.5]) == "(1, 2.5)"
    assert tables.sig(1.23456789, 3) == 1.23 and tables.sig(None) is None


# --------------------------------------------------------------------------- the chapters' studies
@pytest.fixture(scope="module")
def ex3():
    return examples.get("example3")


@pytest.fixture(scope="module")
def branches(ex):
    return construction.manifold_branches(ex.manifold, k=801)


def test_formats():
    assert construction.yes_no(True) == "yes" and construction.yes_no(np.bool_(False)) == "no"
    assert construction.fixed4([1.09137, -0.5]) == "(1.0914, -0.5000)"
    assert tables.fmt_point((2, 1), ".1f") == "(2.0, 1.0)" and tables.fmt_point((2.5, 1e-5)) == "(2.5, 1e-05)"


def test_the_bounds_of_example2_hold_over_one_period(ex):
    bounds = ex.system.check_bounds(np.zeros((1, 2)), np.linspace(0.0, 2 * np.pi / 10, 2001))
    assert list(bounds)[0] == "delta_le_rho" and len(bounds) == 3
    assert all(item["holds"] for item in bounds.values())
    assert (float(ex.system.rho), ex.system.eps, ex.system.mu) == (5.0, 0, 0)


def test_where_D_sits(ex):
    unsafe = ex.energy.cbf.unsafe
    assert np.round(unsafe.center, 6) + 0.0 == pytest.approx([2.0, 0.0])
    # on x1 = 2, h = 1 + 1/(1 - x2^2) = 4 at |x2| = sqrt(2/3)
    half = np.abs(unsafe.boundary_points(4000)[:, 1]).max()
    assert half == pytest.approx(math.sqrt(2 / 3), abs=1e-3)


def test_the_classical_gain_places_the_pole(ex):
    import control

    A, _ = construction.linearization(ex.system)
    K = control.place(A[:-1, :-1], A[:-1, -1:], [-0.25])
    assert K.shape == (1, 1) and K[0, 0] == pytest.approx(0.25)
    assert _slopes_on_dD(ex).min() < -0.25


def test_figure1_study(ex):
    runs = construction.figure1_runs(ex, horizon=3.0, record_every=20)
    s = construction.figure1_study(runs, ex.energy.cbf.unsafe)
    g = s.glued
    assert g["chord_len"] == runs["design"].chord["length"] and g["horizon"] == 3.0
    assert g["chord_in1"] < g["chord_out1"]
    # (a) reaches the line outside D, then slides into it; (b) without phi dives in; robust stays out
    assert g["a_reach"] < g["a_enter"] and g["a_depth"] > 0 and g["b_depth"] > 0 and g["c_margin"] > 0
    body = s.shown[0].data.splitlines()[2:]
    assert len(body) == 3 and body[0].startswith("| (a) unit SMC, linear manifold | (3.5, 1.5) | yes |")
    assert body[2].split(" | ")[2] == "no"


def test_constants_numbers(ex, ex3):
    from types import SimpleNamespace

    checks = {"ex3.D_in_D0": SimpleNamespace(computed=-1.23456789),
              "ex3.lambda_sec4_paper_consts": SimpleNamespace(computed=2208.70264),
              "ex3.corrected_pair": SimpleNamespace(computed=(528.1290838282491, -4.0)),
              "ex3.lambda": SimpleNamespace(computed=518.1290838282491)}
    g = construction.constants_numbers(ex, ex3, checks)
    assert g["k2_c1"] == 0.5 and g["k2_c2"] == 1.5 and g["k3_c1"] == ex3.energy.constants().c2 == 0.5
    assert g["k2_c4"] == pytest.approx(g["k2_c4_closed"], rel=1e-5)           # c4 = (2 - sqrt(2/3))^2
    assert g["k2_kappa"] == pytest.approx(-g["k2_c1"] * g["k2_c4"], rel=1e-5)
    assert g["k2_lam_bound"] < 1000                                            # the paper's lambda clears it
    assert g["k3_lam"] == pytest.approx(487.5263) and g["k3_kappa_paper"] == pytest.approx(-8.7462)
    assert g["k3_minW0_dD"] == -1.23456789           # as computed: the digits rule prints it
    # the corrected lambda, like its bound, to 10 digits: 528.1291 with .4f, as chapter 7 prints it
    assert g["k3_fix_lam"] == 528.1290838282491 and f"{g['k3_fix_lam']:.4f}" == "528.1291"
    # Section IV's bound with the printed constants, with c4 = 8.7462 (the row's) and the printed 8.74
    # lambda's bound is the check row's, to 10 digits: 518.1291 with .4f, as chapter 7 prints it
    assert g["k3_lam_bound"] == 518.1290838282491 and f"{g['k3_lam_bound']:.4f}" == "518.1291"
    assert g["k3_lam_sec4"] == 2208.70264 and g["k3_lam_sec4_874"] == pytest.approx((49.2 - 8.74) * math.exp(4), rel=1e-5)
    assert round(g["k3_lam_sec4_874"], 1) == 2209.0
    # min W0 on dD with the paper's pair: the boundary samples lie above the closed form, and close
    assert g["k3_dD_samples"] == 3000 and g["k3_minW0_dD_sampled"] == pytest.approx(-5.92815, abs=1e-5)
    assert set(construction.ENERGY_CHECK_IDS) >= {"ex2.c4", "ex3.D_in_D0", "ex3.corrected_pair"}


def test_the_sets_of_assumption1(ex):
    from ssmc import paper_example2

    e = ex.energy
    items = e.assumption1()
    lam_eps = 1000 * math.exp(-4)
    assert items["2"]["W0_at_origin"] == pytest.approx(-lam_eps - 0.7, abs=1e-4)     # W0(0) = -lambda eps + kappa
    assert float(e.lam * e.cbf.eps - e.kappa) == pytest.approx(-items["2"]["W0_at_origin"], abs=1e-4)
    assert items["3"]["max_W0_on_dX"] < 0 < items["1"]["min_W0_on_dD"]
    # Example 2 has c1 < c2: the closed form c1 c4 + kappa is a lower bound only, below the samples
    assert items["1"]["min_W0_on_dD_source"] == "samples"
    assert 0 < items["1"]["min_W0_on_dD_closed_form"] < items["1"]["min_W0_on_dD"]
    # Figure 4's start (3.5, 1.5), outside X: W0 = 19.75 - lambda e^-4 + kappa > 0, outside U
    s = paper_example2.start_outside_U(ex)
    w0 = 3.5 ** 2 + 3.5 * 1.5 + 1.5 ** 2 - lam_eps - 0.7
    assert s["W0_x0"] == pytest.approx(w0, abs=1e-12) and w0 > 0
    # {W0 <= W0(x0)} meets D: the sampled minimum on dD (an upper bound of the true one, 0.406746)
    # and a point of D next to it are below W0(x0)
    assert 0.406746 - 1e-6 <= s["dD_min"] < s["inD_W0"] < w0 and s["dD_samples"] == 2000


def test_cbf_and_assumption1_tables(ex, ex3):
    both = {"Example 2": ex, "Example 3": ex3}
    conditions = {name: e.energy.cbf.check_conditions(e.system) for name, e in both.items()}
    cbf = construction.cbf_conditions_table(conditions).data.splitlines()
    assert len(cbf) == 4 and all(r.count("| yes |") == 3 for r in cbf[2:])   # every condition holds
    items = {name: e.energy.assumption1() for name, e in both.items()}
    rows = construction.assumption1_table(items).data.splitlines()[2:]
    assert len(rows) == 8
    verdict = {tuple(c.strip() for c in r.strip("|").split("|")[:3]) for r in rows}
    assert ("Example 2", "4 (everywhere)", "no") in verdict and ("Example 3", "1", "no") in verdict
    assert ("Example 2", "1", "yes") in verdict and ("Example 2", "3", "yes") in verdict


def test_item4_table_does_not_say_whether_a_run_enters_D():
    rows = [{"x0": (2.0, 1.0), "formula_holds": False, "observed_max_rise": 2.5, "observed_x": np.array([1.1, 0.0]),
             "a_there": 3.0}]
    md = construction.item4_table(rows).data.splitlines()
    assert md[2].startswith("| (2, 1) | no | 2.5 | (1.1000, 0.0000) | 3")
    # whether a nominal run enters D0 or D changes with the Euler step (chapter 6): not in this table
    assert "enters" not in md[0] and len(md[0].split("|")) == 2 + 5


def test_paper_sigma_matches_the_package(ex):
    # Example 2 as the paper prints it: x1 + 2 x2 - 2 lambda x2 exp(-h) / (x2^2 - 1)^2 in X, x1 + 2 x2 outside
    x1, x2 = ex.states
    inner = x1 + 2 * x2 - 2 * ex.energy.lam * x2 * sp.exp(-ex.notes["h"]) / (x2 ** 2 - 1) ** 2
    fi = sp.lambdify(ex.states, inner)
    m = ex.manifold
    for p in ([1.5, 0.3], [2.2, -0.7], [2.9, 0.95]):
        assert fi(*p) == pytest.approx(float(m.sigma_at(p)[0]), rel=1e-9)
    assert sp.simplify(m.sigma.outer[0] - (x1 + 2 * x2)) == 0


def test_branches_of_example2_lie_partly_in_D(branches):
    closed = [b for b in branches if b.kind == "unsafe"]
    assert len(branches) == 2 and 0 < sum(b.length(b.in_D) for b in closed) < sum(b.length() for b in closed)


def test_eta_from_the_crossings(ex):
    info = ex.manifold.eta_from_crossings()
    e = ex.energy
    eta, (w1, w2) = info["eta"], info["W0"]
    assert eta == ex.manifold.eta and eta == pytest.approx(16.0156, abs=1e-4)
    assert np.allclose(info["points"], [[2, -1], [1, -0.5]]) and w1 == -eta and w2 < w1
    # on dX the barrier is -eps: W0 = V - lambda eps + kappa, with V(2, -1) = 3
    V_corner = float(e.V.subs(dict(zip(ex.states, (2, -1)))))
    assert V_corner == 3.0 and w1 == pytest.approx(V_corner - float(e.lam * e.cbf.eps) - 0.7, abs=1e-4)


def test_connectivity_table(ex):
    con = manifold_checks.connectivity(ex.manifold)
    assert con["components"] == 3 and [len(x) for x in con["points"]] == con["sizes"]
    md = construction.connectivity_table([("paper", ex.manifold)]).data.splitlines()
    # the traced curve has 2 components, the grid test 3: its cells split the thin arc
    assert "components (traced)" in md[0] and "components (grid cells)" in md[0]
    assert manifold_checks.components(ex.manifold)["components"] == 2
    assert md[2] == f"| paper | 2 | 3 | {con['sizes']} | yes |"


def test_no_eta_window_and_the_arcs_outside_F(ex, branches):
    win = construction.eta_window(ex.manifold, branches)
    assert win["eta_upper"] == pytest.approx(ex.manifold.eta, abs=1e-4) and win["eta_lower"] > win["eta_upper"]
    assert not win["exists"]
    (arc,) = construction.unsafe_branch_outside_F(ex.manifold, branches)
    assert arc["start"][1] < arc["end"][1] and arc["min_W0_plus_eta"] < 0 and not arc["in_D"]


def test_eta_window_keeps_a_converged_point_that_slsqp_calls_a_failure(ex, branches, monkeypatch):
    # with OpenBLAS's Prescott kernel SLSQP stops at the same point with "Iteration limit
    # reached"; the refined minimum (a KKT point on sigma = 0) must not fall back to the trace
    from scipy import optimize

    fresh = construction.eta_window(ex.manifold, branches)
    real = optimize.minimize

    def flagged(*args, **kwargs):
        res = real(*args, **kwargs)
        res.success, res.message = False, "Iteration limit reached"
        return res

    monkeypatch.setattr(optimize, "minimize", flagged)
    again = construction.eta_window(ex.manifold, branches)
    assert again["eta_lower"] == fresh["eta_lower"]
    assert np.array_equal(again["argmin_W0_unsafe"], fresh["argmin_W0_unsafe"])
    assert fresh["eta_lower"] == pytest.approx(16.1136957, abs=1e-7)   # not the trace's 16.113714


@pytest.mark.slow
def test_F_visits_at_the_corner(ex):
    from ssmc.book.example_runs import run

    tr = run(ex, (3.5, 1.5), "robust").trajectory
    (v,) = construction.F_visits_by_phase(ex.manifold, tr)[:1]
    assert v["phase"] == "sliding" and v["visits"] >= 1 and 3.0 < v["first"] < 3.2 and v["min_margin"] > 0
    assert 0 < v["max_depth"] < 0.01
    # the count of visits at the corner is a chattering artefact: it changes with the step
    (w,) = construction.F_visits_by_phase(ex.manifold, run(ex, (3.5, 1.5), "robust", dt=ex.dt / 2).trajectory)[:1]
    assert w["visits"] >= 1 and (v["visits"], v["total_time"]) != (w["visits"], w["total_time"])
    # the sliding times through X differ in the 4th digit: 4 significant digits tell them apart
    mX = SafeManifold(ex.energy, F="X")
    slide = [r["total_time"] for x0 in ex.initial_conditions
             for r in construction.F_visits_by_phase(mX, run(ex, x0, "robust").trajectory) if r["phase"] == "sliding"]
    assert len(slide) == 3 and 1.10 < min(slide) < max(slide) < 1.11 and f"{min(slide):.4g}" != f"{max(slide):.4g}"


def _g0_min_on_the_safe_branch():
    """The smallest g0 = d sigma/dx2 = d^2 W0/dx2^2 on the safe branch of Example 2, recomputed with
    plain sympy/scipy: the branch in the corner x1 < -2 x2 of X is a graph x1(x2) for x2 in
    (-1, -1/2) (Brent on the paper's closed form of sigma), and g0 along it is minimised in x2
    with a bounded scalar search around the best of 2001 samples."""
    from scipy.optimize import brentq, minimize_scalar

    x1, x2 = sp.symbols("x1 x2", real=True)
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    sig = x1 + 2 * x2 - 2 * 1000 * x2 * sp.exp(-h) / (x2 ** 2 - 1) ** 2
    S, G = sp.lambdify((x1, x2), sig), sp.lambdify((x1, x2), sp.diff(sig, x2))

    def x1_of(v):
        return brentq(lambda a: S(a, v), 1 + 1e-12, -2 * v - 1e-12, xtol=1e-15)
    vs = np.linspace(-0.99999, -0.50001, 2001)
    vs = vs[[S(1 + 1e-12, v) < 0 < S(-2 * v - 1e-12, v) for v in vs]]     # where the branch crosses x2 = v
    assert len(vs) > 1000
    gs = np.array([G(x1_of(v), v) for v in vs])
    i = int(np.argmin(gs))
    res = minimize_scalar(lambda v: G(x1_of(v), v), bounds=(vs[i - 1], vs[i + 1]), method="bounded",
                          options={"xatol": 1e-13})
    return float(res.fun), (x1_of(res.x), float(res.x)), float(gs[i])


@pytest.mark.slow
def test_g0_on_the_safe_branch(ex, branches):
    from ssmc import zero_set

    sing = manifold_checks.g0_singularity(ex.manifold)
    assert sing["count"] > 0
    safe = branches[0]
    assert safe.kind == "safe"
    G = ex.manifold.numeric("g0")

    def g0(P):
        return G(np.asarray(P, dtype=float)).reshape(len(P))
    lo = zero_set.minimise_on_arc(ex.manifold, safe.points, g0)
    hi = zero_set.maximise_on_arc(ex.manifold, safe.points, g0)
    assert 0 < lo["value"] < hi["value"] and 1.0 < lo["point"][0] < 1.2 and lo["point"][1] < 0
    # the minimum is a minimisation along the branch, not a vertex of the polyline: it agrees with an
    # independent minimisation along the branch as a graph x1(x2), and lies below the vertices' best
    gmin, (a, b), sampled = _g0_min_on_the_safe_branch()
    assert gmin == pytest.approx(1.46371, abs=5e-6) and (round(a, 5), round(b, 5)) == (1.06605, -0.67845)
    assert lo["value"] == pytest.approx(gmin, abs=1e-9) and tuple(lo["point"]) == pytest.approx((a, b), abs=1e-6)
    assert lo["value"] < lo["min_sampled"] and sampled >= gmin
    # the maximum, too, is at least the vertices' best
    assert hi["value"] >= float(safe.g0.max())


def test_phi_table_of_the_redesign(ex):
    x0 = (3.5, 1.5)
    alpha = float(ex.manifold.sigma_at(x0)[0]) / 2
    assert alpha == 3.25                                              # sigma(3.5, 1.5) / 2 = 6.5 / 2
    designed = {ic: TrigTransient.paper_family(alpha, -1.0) if ic == x0 else ex.transients[ic]
                for ic in ex.initial_conditions}
    rows = construction.phi_rows(ex, [(x0, ex.transients[x0]), *designed.items()])
    # the closed forms 2 atan(-alpha/beta), to rounding (the digits rule prints them)
    assert rows[0]["tf"] == pytest.approx(2 * math.atan(3), rel=1e-13)
    assert rows[1]["tf"] == pytest.approx(2 * math.atan(3.25), rel=1e-13) and rows[1]["alpha"] == 3.25
    # the printed t_f = 2.5 is not a zero of the paper's phi = 3 + 3 cos t - sin t: P.3 fails
    assert float(ex.notes["paper_tf"][x0]) == 2.5 and f"{abs(3 + 3 * math.cos(2.5) - math.sin(2.5)):.2g}" == "0.0019"
    body = construction.phi_table(rows, ["paper", "redesign", "paper", "paper"]).data.splitlines()[2:]
    assert len(body) == 4 and body[0].endswith("| yes / no / yes |") and body[1].endswith("| yes / yes / yes |")


@pytest.mark.slow
def test_lemma1_and_theorem1_along_the_robust_runs(ex):
    from ssmc.book.example_runs import run

    x0 = (3.5, 1.5)
    phi = TrigTransient.paper_family(3.25, -1.0)
    tr = simulate(ex.manifold, RobustController(phi, ex.q, gamma=ex.gamma), x0, 8.0, record_every=10,
                  step_check=False)
    s = tr.summary
    assert construction.band_ratio(ex.manifold, tr) <= 1.0 and s.max_W0_rise_after_tf < 0
    assert s.min_barrier_margin > 0 and float(tr.gain.max()) >= float(ex.system.rho) + ex.q == 5.5
    rows = [{"x0": x0, "rise": s.max_W0_rise_after_tf, "entered": s.entered_unsafe, "margin": 0.1, "final": 0.0}]
    theorem = construction.lemma1_tables(rows, 8.0)[1].data
    assert r"$\lVert x(8) \rVert$" in theorem
    # the nominal runs' entry into D depends on the Euler step (chapter 6): not in the table
    assert "nominal" not in theorem and "robust enters" in theorem
    # chapter 5's run is not chapter 6's: there the paper's alpha = 3 over 15 s, where W0 rises after t_f
    assert float(ex.transients[x0].a[0]) == 3.0 and ex.horizon == 15.0
    paper_rise = run(ex, x0, "robust").trajectory.summary.max_W0_rise_after_tf
    assert paper_rise == pytest.approx(1.1e-6, abs=1e-7)


@pytest.mark.slow
def test_beta_scan_from_2_1(ex):
    from ssmc import design
    from ssmc.book import captured

    d = captured(design.auto_transient, ex, (2.0, 1.0), scan=5)[0]
    dist0 = float(metrics.min_margin(ex.energy.cbf.unsafe, np.array([(2.0, 1.0)]))[0])
    assert 0 < float(d.scanned[:, 1].min()) <= d.margin <= dist0 + 1e-9 and d.paper_beta == 2.0
    assert len(construction.beta_table([{"x0": (2.0, 1.0), "worst": 0.1}]).data.splitlines()) == 2 + 1


def test_the_isolated_arc_of_S_sf(ex):
    from ssmc import zero_set

    assert len(zero_set.zero_set_arcs(ex.manifold)) == 2 == manifold_checks.components(ex.manifold)["components"]
    (iso,) = [a for a in zero_set.spurious_arcs(ex.manifold) if a["in_X"]]
    lo, hi = sorted([iso["start"], iso["end"]], key=lambda p: p[1])
    assert (*lo, *hi) == pytest.approx((1.0939, 0.5969, 1.0992, 0.8566), abs=1e-4)
    # a = grad W0 . f > 0 on it (Section IV claims < 0), largest at the lower end
    assert iso["a_max"]["value"] == pytest.approx(28.4506, abs=1e-4) and iso["a_max"]["point"][1] == pytest.approx(0.5969, abs=1e-4)


def test_check_verdicts():
    from types import SimpleNamespace

    checks = {"a": SimpleNamespace(paper=None, paper_text=None, computed=1.0, agrees=True, kind="not printed"),
              "b": SimpleNamespace(paper=8.74, paper_text="8.74", computed=5.62926335, agrees=False, kind="computed"),
              "c": SimpleNamespace(paper=487.5263, paper_text="487.5263", computed=487.52631, agrees=True,
                                   kind="reconstruction")}
    md = construction.check_verdicts(checks, ["a", "b", "c"]).data.splitlines()
    assert md[2] == "| `a` | not printed | 1 | passes |"
    assert md[3] == "| `b` | 8.74 | 5.629263 | **disagrees** |"
    assert md[4] == "| `c` | 487.5263 | 487.5263 | reproduces |"     # a reconstruction never "agrees"
    # displayed in a chapter, a table's numbers are the digits study's: it must have a key
    # (the study records its cells under it); one without a key is refused, not shown at 7 digits
    from ssmc.book import Table
    from ssmc.errors import SSMCError

    assert construction.check_verdicts(checks, ["a"]).key == "shown_check_verdicts"
    with pytest.raises(SSMCError, match="without a key"):
        Table([{"v": 1.0}], [("v", "v")])._repr_markdown_()
    # a list in a cell (grid component sizes) is a text the study judges, not an unchecked object
    cells = Table([{"sizes": [1200, 7], "arr": np.array([1, 2])}], [("sizes", "s"), ("arr", "a")]).cells("t")
    assert cells == [{"sizes": "[1200, 7]", "arr": "[1, 2]"}]


def test_kind_summary():
    from ssmc import paper, paper_row
    from ssmc.book import overview

    rows = paper.check_rows()
    out = overview.kind_summary(rows)
    counts = paper.counts_by_kind(rows)
    for kind, c in counts.items():
        for what in ("rows", "agree", "disagree"):
            assert out[f"n_{kind.replace(' ', '_')}_{what}"] == c[what]
    table = out["tab_kinds"].data
    assert table.count("{doc}`the errata chapter <08_errata>`") == len(paper_row.KINDS) == 4
    assert "| reconstruction |" in table and "reproduces the printed number" in table
