"""The analyses of :mod:`ssmc.analysis` (chapters 1-5 of the book)."""
import math
import warnings

import numpy as np
import pytest

from ssmc import examples
from ssmc.control import RobustController, UnitSMC
from ssmc.simulate import simulate
from ssmc.systems import SSMCWarning
from ssmc.transient import TrigTransient
from ssmc import tables
from ssmc import metrics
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
    assert d.manifold.numeric("sigma")(pts).reshape(-1) == pytest.approx(d.sigma(pts))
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


def test_connectivity_cells_agree_with_the_manifold(ex):
    c = construction.connectivity_cells(ex.manifold)
    ref = ex.manifold.connectivity()
    assert c["components"] == ref["components"] and c["sizes"] == ref["sizes"]
    assert [len(x) for x in c["cells"]] == c["sizes"]
    assert c["cell_size"] == pytest.approx([9.6 / 800] * 2)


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


def test_unknown_initial_condition_numbers(ex):
    x0 = (3.5, 1.5)
    phi = TrigTransient.paper_family(3, -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(ex.manifold, RobustController(phi, ex.q), x0, 1.0)
    info = construction.unknown_initial_condition(ex, x0, phi, tr)
    assert info["mismatch"] == pytest.approx(0.5)
    assert info["lambda_min"] == pytest.approx(4.0)          # g0 = 2 outside X
    assert info["T_comparison"] == pytest.approx(0.5)
    assert info["T_paper"] == pytest.approx(0.5 / math.sqrt(2))
    assert info["reach_time"] <= info["T_comparison"]


def test_beta_runs(ex):
    runs = construction.beta_runs(ex, (2.0, 1.0), [2.0])
    beta, tr, margin = runs[0]
    assert beta == 2.0 and margin > 0 and tr.t[-1] == pytest.approx(math.pi + 1.0, abs=1e-3)


def test_markdown_table():
    md = tables.markdown_table([{"a": 1.23456, "b": "x|y"}, {"a": None, "b": "z"}], [("a", "A"), ("b", "B")],
                                 {"a": ".2f"})
    assert md.splitlines() == ["| A | B |", "|---|---|", "| 1.23 | x\\|y |", "|  | z |"]


def test_piercing_pole_range_brackets_the_design(ex):
    lo, hi = construction.piercing_pole_range(ex.energy.cbf.unsafe)
    assert lo < -0.25 < 0 < hi and lo == pytest.approx(-hi, rel=1e-6)     # D is symmetric in x2
    assert construction.linear_sliding_manifold(ex, [0.5 * lo]).chord["pierces"]
    assert not construction.linear_sliding_manifold(ex, [1.05 * lo]).chord["pierces"]


def test_run_rows_and_item4_along(ex):
    from ssmc.control import NominalController

    tr = simulate(ex.manifold, NominalController(), (2.0, 1.0), 0.2)
    (row,) = construction.run_rows([("nominal", tr)], ex.energy.cbf.unsafe)
    assert row["entered"] and row["time_in_D"] > 0 and row["min_margin"] < 0
    r = construction.item4_along(ex.energy, tr)
    # W0 jumps where a > 0: the run slides on {b = 0} where item 4 fails; the package check agrees
    assert not r["observed_holds"] and r["a_there"] > 0 and r["entered_D0"]
    assert not r["formula_holds"] and r["formula_max_W0dot"] > 0


def test_phi_rows_and_band_ratio(ex):
    rows = construction.phi_rows(ex)
    by_x0 = {r["x0"]: r for r in rows}
    assert not by_x0[(3.5, 1.5)]["P2"] and by_x0[(3.5, 1.5)]["mismatch"] == pytest.approx(0.5)
    assert by_x0[(2.0, 1.0)]["P2"] and by_x0[(2.0, 1.0)]["tf"] == pytest.approx(math.pi)
    assert all(r["tf"] == pytest.approx(r["tf_closed"]) for r in rows)
    tr = simulate(ex.manifold, RobustController(ex.default_transient((2.0, 1.0)), ex.q), (2.0, 1.0), 2.0,
                  record_every=10)
    assert 0 < construction.band_ratio(ex.manifold, tr) <= 1.0


def test_check_and_figure_tables():
    from ssmc.paper import Row

    rows = [Row("a.x", "Sec. 1", 1.0, 1.00001, True, "fine", "computed"),
            Row("fig3.caption_W", "Fig. 3", "W", "W0", False, "typo", "editorial")]
    md = tables.check_table(rows).splitlines()
    assert md[0] == "```{table}" and md[-1] == "```" and ":class: ssmc-checks" in md
    head = md.index("| id | kind | paper | computed | agrees | where, and why |")
    assert "`a.x` | computed |" in md[head + 2] and "| editorial |" in md[head + 3] and "| no |" in md[head + 3]
    figs = overview.figure_rows(rows, available={"02_problem", "04_manifold"})
    assert [f["number"] for f in figs] == list(range(1, 8))
    assert figs[2]["built"] and "fig3.caption_W" in figs[2]["status"]
    assert figs[3]["status"] == "not rebuilt yet"
    assert tables.format_value(None) == "(not printed)" and tables.format_value([1, 2.5]) == "(1, 2.5)"
    assert tables.sig(1.23456789, 3) == 1.23 and tables.sig(None) is None
