"""The computations of the errata chapter (``ssmc.book.errata``) and chapter 1's overview
(``ssmc.book.overview``): the values the chapters state, and the invariants behind them.

The check-table logic is tested on a few hand-made rows (``ssmc.paper.check_rows()`` takes
many seconds; ``tests/library/test_paper.py`` covers it).  ``ex2``/``ex3`` are the session fixtures of
``conftest.py``."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from ssmc import manifold_checks, paper
from ssmc.book import errata, overview
from ssmc.paper import Row

ROOT = Path(__file__).resolve().parents[2]


def _rows():
    return [Row("a.x[1,2]", "Sec. 1: |x| <= 1", None, 0.5, True, "not *printed*", "not printed"),
            Row("b.y", "Sec. 2", [1.0, 2.5], (1.0, 2.5), True, "fine", "computed"),
            Row("c.z", "Fig. 3", "W", "W0", False, "typo", "editorial")]


def test_show_and_glue_key():
    assert errata.show(None) == "not printed"
    assert errata.show(True) == "yes" and errata.show(np.bool_(False)) == "no"
    assert errata.show(1 / 3) == "0.333333" and errata.show([1, 2.5, None]) == "(1, 2.5, not printed)"
    assert errata.show("W0") == "W0"
    assert errata.glue_key("ex2.alpha[3.5,1.5]") == "ex2_alpha_3_5_1_5_"


def test_check_entries():
    out = errata.check_entries(_rows() + [Row("d.w", "Sec. 4", 1.0, 2.0, False, "off", "computed")])
    assert out["n_rows"] == 4
    assert (out["n_computed_rows"], out["n_computed_agree"], out["n_computed_disagree"]) == (2, 1, 1)
    assert (out["n_editorial_rows"], out["n_editorial_agree"], out["n_editorial_disagree"]) == (1, 0, 1)
    assert (out["n_not_printed_rows"], out["n_not_printed_agree"], out["n_not_printed_disagree"]) == (1, 1, 0)
    assert out["p_a_x_1_2_"].data == "`not printed`" and out["c_a_x_1_2_"].data == "`0.5`"
    assert out["n_a_x_1_2_"].data == r"not \*printed\*"
    assert out["p_b_y"].data == "`(1, 2.5)`"
    assert out["a_b_y"].data == "agrees" and out["a_c_z"].data == "**disagrees**"
    assert out["a_a_x_1_2_"].data == "passes"


def test_check_entries_print_the_papers_text_and_count_reconstructions_apart():
    rows = [Row("l.a", "Ex. 3", 487.5263, 2208.7, False, "below", "computed", paper_text="487.5263"),
            Row("t.f", "Ex. 3", math.pi / 2, math.pi / 2, True, "zero of cos", "computed", paper_text="π/2"),
            Row("r.o", "Ex. 3", 487.5263, 487.52634, True, "typo + 10", "reconstruction", paper_text="487.5263"),
            Row("r.n", "Ex. 3", 8.74, 8.75, False, "rounded up", "reconstruction", paper_text="8.74")]
    out = errata.check_entries(rows)
    # as printed, not to six significant digits (487.526) or as a float (1.5708)
    assert out["p_l_a"].data == "`487.5263`" and out["p_t_f"].data == "`π/2`"
    assert out["c_t_f"].data == "`1.570796`"
    # a reconstruction reproduces (or not) a wrong number: its own verdict, its own count
    assert out["a_r_o"].data == "reproduces" and out["a_r_n"].data == "**does not reproduce**"
    assert (out["n_reconstruction_rows"], out["n_reconstruction_agree"], out["n_reconstruction_disagree"]) == (2, 1, 1)
    assert (out["n_computed_rows"], out["n_computed_agree"], out["n_computed_disagree"]) == (2, 1, 1)
    lines = errata.check_table_text(rows).data.splitlines()
    assert lines[2] == "| `l.a` | computed | Ex. 3 | `487.5263` | `2208.7` | **disagrees** |"
    assert lines[4] == "| `r.o` | reconstruction | Ex. 3 | `487.5263` | `487.5263` | reproduces |"


def test_check_table_text():
    lines = errata.check_table_text(_rows()).data.splitlines()
    assert lines[:2] == ["| id | kind | where | paper | computed | verdict |", "|---|---|---|---|---|---|"]
    # a value the paper does not print is the package's own check: it passes or fails
    assert lines[2] == r"| `a.x[1,2]` | not printed | Sec. 1: \|x\| <= 1 | `not printed` | `0.5` | passes |"
    assert lines[3] == "| `b.y` | computed | Sec. 2 | `(1, 2.5)` | `(1, 2.5)` | agrees |"
    assert lines[4] == "| `c.z` | editorial | Fig. 3 | `W` | `W0` | **disagrees** |"
    failing = Row("d.w", "Sec. 4", None, 2.0, False, "off", "not printed")
    assert errata.check_table_text([failing]).data.splitlines()[2].endswith("| **fails** |")
    # the kind column lets a reader recount the per-kind numbers the chapter opens with
    kinds = [ln.split(" | ")[1] for ln in lines[2:]]
    assert kinds == [r.kind for r in _rows()]
    assert errata.complete_table(_rows())["tab_check"].data == "\n".join(lines)


def test_eq14_toy_sign():
    """eq. (14) as printed drives sigma away from zero; the minus sign holds it at zero."""
    plus, minus = errata.eq14_toy(+1), errata.eq14_toy(-1)
    assert plus == pytest.approx(9.0296, abs=1e-3)          # ~ 1 + 2 s * g0 k, minus the sine's mean
    assert abs(minus) < 1e-3                                # chattering within one step's reach
    assert errata.eq14_toy(+1, steps=0) == 1.0


def test_lemma1_norm_inequality():
    """The printed "<=" fails often, the reversed ">=" never (lambda_min bounds from below)."""
    fail_le, fail_ge = errata.norm_inequality_trials(2000)
    assert fail_ge == 0 and 0 < fail_le < 2000
    assert errata.norm_inequality_trials(2000) == (fail_le, fail_ge)     # seeded
    out = errata.lemma1_checks(n_trials=500, seed=1)
    assert out["e_ntrials"] == 500 and out["e_fail_ge"] == 0
    assert out["e_bracket"].data == "$- g_{0} \\left(u_{rob} - 1\\right)$"


def test_sigma_dot_bracket():
    g0, ur = sp.symbols("g_0 u_rob")
    assert sp.simplify(errata.sigma_dot_bracket() - g0 * (1 - ur)) == 0


def test_figure4_and_first_transient(ex2):
    out = errata.figure4_and_first_transient(ex2)
    assert out["e_sig0"] == 6.5                   # x1 + 2 x2 at (3.5, 1.5): alpha = 3.25, not 3
    assert out["e_sig_caption"] == -1.5           # the caption's (3.5, -2.5)
    assert out["e_T_paper"] == pytest.approx(out["e_T_ours"] / math.sqrt(2))
    assert out["e_T_ours"] == pytest.approx(0.5)
    assert 0 < out["e_reach"] < out["e_T_ours"]   # the gain at its bound is much larger than q
    assert out["e_tf_exact"] == pytest.approx(2 * math.atan(3))
    assert 0 < out["e_tf_jump"] < 0.01            # phi is not zero at the printed t_f = 2.5
    assert out["e_tf_consistent"] == pytest.approx(2 * math.atan(3.25))


@pytest.mark.slow
def test_nominal_item4_and_step(ex2):
    out = errata.nominal_item4_and_step(ex2)
    assert out["e_sl1"] > 0 and out["e_sl2"] > 0 and out["e_rise1"] > 0 and out["e_rise2"] > 0
    assert out["e_sl0"].data == "never slides"
    assert out["e_fil_safe"].data == "safe" and out["e_fild_safe"].data == "safe"
    verdicts = [out[f"e_eu{i}"].data for i in "1234"]
    assert verdicts[2] == "safe" and all(v.startswith("enters $\\mathcal{D}$") for v in verdicts[:2] + verdicts[3:])


@pytest.mark.slow
def test_nominal_step_dependence(ex2):
    from ssmc.book import example_runs
    steps = example_runs.example2_step_runs(ex2)
    out = errata.nominal_step_dependence(steps)
    runs21 = steps[("nominal", errata.X0_SECOND)]
    assert out["e_steps_n"] == len(runs21) == len(example_runs.EX2_NOMINAL_STEPS)
    assert out["e_steps_lo"] == min(example_runs.EX2_NOMINAL_STEPS) and out["e_steps_hi"] == max(example_runs.EX2_NOMINAL_STEPS)
    # from (2, 1) the verdict depends on the step (safe at some, unsafe at 1e-4 and 5e-5)
    safe = {r.dt for r in runs21 if r.summary.safe}
    assert 1e-4 not in safe and 5e-5 not in safe and safe
    assert out["e_steps21"].data.startswith("safe only at $dt$")
    assert out["e_steps21"].data == example_runs.step_dependence_phrase(runs21)


def test_lambda_sec4_bounds(ex2, ex3):
    rows = [r for r in paper.check_rows() if r.id.startswith("ex3.")]
    out = errata.lambda_sec4_bounds(ex2, ex3, rows)
    assert out["e_c4_printed"] == 8.74 and out["e_c4_kappa"] == pytest.approx(8.7462)
    # (c2 c3 - c1 c4)/eps with the printed constants (c2 c3 = 2 * 24.6, c1 = 1) and eps = e^-4
    for c4, key in ((out["e_c4_kappa"], "e_lam_sec4"), (out["e_c4_printed"], "e_lam_sec4_874")):
        assert out[key] == pytest.approx((2.0 * 24.6 - 1.0 * c4) / math.exp(-4), rel=1e-5)
    assert out["e_lam_sec4"] < out["e_lam_sec4_874"]     # a smaller c4 gives a larger bound
    assert round(out["e_lam_sec4"], 1) == 2208.7 and round(out["e_lam_sec4_874"], 1) == 2209.0


def test_reaching_paths_in_F(ex2):
    out = errata.reaching_paths_in_F(ex2)
    assert out["e_F21"] > out["e_F22"] > 0        # both reaching phases visit F
    assert out["e_m21"] > 0.1 and out["e_m22"] > 0.1
    assert out["e_sig21"] == 4.0                  # x1 + 2 x2 at (2, 1)


def test_example3_D0_and_cbf(ex3):
    out = errata.example3_D0_and_cbf(ex3, k=41)
    assert 10 < out["e_frac_D"] < 50              # part of D has W0 <= 0: item 1 fails
    assert out["e_gBf"] != 0


def test_eq14_sign_and_sigma(ex3):
    out = errata.eq14_sign_and_sigma(ex3)            # the run enters X after 0.5 s
    assert out["e_toy_plus"] > 1 and abs(out["e_toy_minus"]) < 1e-3
    assert 0 <= out["e_sig_diff"] < 0.01


@pytest.mark.slow
def test_g0_singular(ex2):
    """g0 = d sigma/dx2 of Example 2 changes sign on a curve down the left side of X, outside F."""
    out = errata.g0_singular(ex2, [Row("ex2.g0_singular", "Sec. III-A", "x", "y", False, "", "computed")])
    assert out["e_g0_cells"] > 10 and out["e_g0_grid"] == 401
    assert 1.0 < out["e_g0_x1lo"] < out["e_g0_x1hi"] < 1.2          # inside X = (1, 3) x (-1, 1), left side
    assert -1.0 < out["e_g0_x2lo"] < 0 < out["e_g0_x2hi"] < 1.0
    assert 0 < out["e_g0_mindet"] < 1e-3 and out["e_g0_inv"] == pytest.approx(1 / out["e_g0_mindet"])
    assert out["e_g0_row"].data == "**disagrees**"
    assert errata.g0_singular(ex2)["e_g0_row"].data == "not in the table"
    # each reported cell is singular: det g0 takes both signs at its four corners, outside F
    sing = manifold_checks.g0_singularity(ex2.manifold)
    pts = np.asarray(sing["singular_points"])
    assert not ex2.manifold.F_contains(pts).any()
    (a, b), _ = sing["bounds"]
    h = (b - a) / (sing["grid"] - 1) / 2
    G0 = ex2.manifold.numeric("g0")
    corners = np.stack([G0(pts + [sx * h, sy * h]).reshape(-1) for sx in (-1, 1) for sy in (-1, 1)])
    assert np.all((corners.min(axis=0) <= 0) & (corners.max(axis=0) >= 0))


def test_signed_smc_run_minus_is_the_generated_loop(ex2):
    """sign = -1 is UnitSMC's Euler step, bit for bit; sign = +1 leaves the origin."""
    from ssmc.control import UnitSMC
    from ssmc.simulation import simulate
    x0 = (3.5, 1.5)
    t, x, status = errata.signed_smc_run(ex2, x0, -1, 0.05)
    ref = simulate(ex2.manifold, UnitSMC(q=ex2.q, gamma=ex2.gamma), x0, 0.05)
    assert status == "horizon" and len(t) == len(ref.t)
    assert np.array_equal(x, ref.x)
    tp, xp, _ = errata.signed_smc_run(ex2, x0, +1, 0.05)
    assert np.linalg.norm(xp[-1]) > np.linalg.norm(x[-1])        # +k pushes sigma away from zero
    with pytest.raises(Exception, match="sign"):
        errata.signed_smc_run(ex2, x0, 0, 0.05)


def test_signed_smc_figure(ex2, ex3):
    from ssmc.book.plots import errata_figures
    _, curves = errata.signed_smc_study(ex2, ex3, horizon=0.5)
    fig = errata_figures.signed_smc_figure(curves, {"example2": "Example 2", "example3": "Example 3"})
    axes = fig.axes
    assert len(axes) == 2 and all(ax.get_yscale() == "log" for ax in axes)
    assert [ax.get_title() for ax in axes] == ["Example 2", "Example 3"]
    styles = [ln.get_linestyle() for ax in axes for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
    assert styles.count("-") == styles.count("--") == len(ex2.initial_conditions) + len(ex3.initial_conditions)
    assert not any(ax.get_legend() for ax in axes) and len(fig.legends) == 1   # the legend is under the panels
    # one colour per initial condition, none of them the red the book reserves for the nominal law
    from matplotlib.colors import to_hex
    from ssmc.plotting import COLORS
    colours = {to_hex(ln.get_color()) for ax in axes for ln in ax.get_lines() if len(ln.get_xdata()) > 1}
    assert len(colours) == len(ex2.initial_conditions) + len(ex3.initial_conditions)
    assert to_hex(COLORS["nominal"]) not in colours and "#d62728" not in colours


def test_implementation_choices(ex2, ex3):
    out = errata.implementation_choices(ex2, ex3)
    assert out["i_contains21"].data == "`False`"                 # X is open
    assert out["i_band"] == 4.0 and isinstance(out["i_band"], float)
    tfs = [float(t) for t in out["i_tfs"].data.split(", ")]
    assert tfs == pytest.approx([2 * math.atan(3), math.pi, math.pi, math.pi / 2], abs=1e-6)
    assert out["i_k2"] > ex2.q and out["i_k3"] > ex3.q
    assert 0 < out["i_band2"] < out["i_band3"] < 0.1


def test_check_counts():
    out = overview.check_counts(_rows())
    assert out["n_rows"] == 3
    for kind, (n, a, d) in {"computed": (1, 1, 0), "reconstruction": (0, 0, 0), "editorial": (1, 0, 1),
                            "not_printed": (1, 1, 0)}.items():
        assert (out[f"n_{kind}_rows"], out[f"n_{kind}_agree"], out[f"n_{kind}_disagree"]) == (n, a, d)
    with pytest.raises(ValueError):
        overview.check_counts([Row("d", "Sec. 4", 1.0, 1.0, True, "no kind")])


def test_book_documents_and_figure_table():
    docs = overview.book_documents(ROOT / "_toc.yml")
    assert {"intro", "01_introduction", "08_errata"} <= docs
    lines = overview.figure_table(_rows(), {"02_problem"}).splitlines()
    assert lines[0] == "| Figure | what it shows | rebuilt in | status |" and len(lines) == 2 + 7
    assert lines[2].endswith("| {doc}`02_problem` | rebuilt |")
    assert "| (not in the book yet) | not rebuilt yet |" in lines[3]


@pytest.mark.slow
def test_signed_smc_verdicts_at_two_steps(ex2, ex3):
    """+k leaves the origin at both steps and never enters D; with -k, the runs from (2, 1) and
    Example 3's enter D at both steps, the one from (2.5, 1.25) only at half the step (a jump of
    u_nom), so the chapter states that count with both steps.  The runs that stay out of D with
    -k shrink towards the origin."""
    g, curves = errata.signed_smc_study(ex2, ex3, horizon=2.0, check_dt=5e-5)
    assert len(curves) == 2 * (len(ex2.initial_conditions) + len(ex3.initial_conditions))
    # with +k ||x|| reaches tens within two seconds on both examples, at both steps
    assert g["e_pk2_lo"] > 10 and g["e_pk3"] > 50 and 0 < g["e_pk3_t"] < g["e_pk2_t"] < 2.0
    assert g["e_pk_unsafe"] == g["e_pk_unsafe_2"] == 0
    assert g["e_pk2_lo_2"] > 10 and g["e_pk3_2"] > 50 and g["e_pk_t_2"] < 2.0
    for (name, x0, sign), (t, nx, t_in) in curves.items():
        assert t_in is None or 0 <= t_in <= 2.0
        if sign > 0:
            assert nx[-1] > 3 * nx[0]
        elif t_in is None:
            assert nx[-1] < 0.7 * nx[0], (name, x0)
    assert g["e_mk_safe_hi"] == max(nx[-1] for (_, _, s), (_, nx, t_in) in curves.items() if s < 0 and t_in is None)
    assert g["e_mk_both"].data == "$(2, 1)$, $(2, 2.5, 3.142)$"
    assert g["e_mk_flip"].data == "$(2.5, 1.25)$"
    assert (g["e_mk_unsafe"], g["e_mk_unsafe_2"]) == (2, 3) and g["e_check_dt"] == 5e-5
