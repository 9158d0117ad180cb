"""The computations of the errata chapter (``ssmc.book.errata``) and chapter 1's overview
(``ssmc.book.overview``): the values the chapters state, and the invariants behind them.

The check-table logic is tested on a few hand-made rows (``ssmc.paper.check_rows()`` takes
many seconds; ``tests/library/test_paper.py`` covers it).  ``ex2``/``ex3`` are the session fixtures of
``conftest.py``."""
from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np
import pytest
from ssmc import paper
from ssmc.book import errata, overview
from ssmc.paper_row import Row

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
    rows = _rows() + [Row("d.w", "Sec. 4", 1.0, 2.0, False, "off", "computed")]
    out = errata.check_entries(rows, {letter: [r.id for r in rows] for letter in "pcna"})
    assert out["n_rows"] == 4
    assert (out["n_computed_rows"], out["n_computed_agree"], out["n_computed_disagree"]) == (2, 1, 1)
    assert (out["n_editorial_rows"], out["n_editorial_agree"], out["n_editorial_disagree"]) == (1, 0, 1)
    assert (out["n_not_printed_rows"], out["n_not_printed_agree"], out["n_not_printed_disagree"]) == (1, 1, 0)
    assert out["p_a_x_1_2_"].data == "`not printed`" and out["c_a_x_1_2_"].data == "`0.5`"
    assert out["n_a_x_1_2_"].data == r"not \*printed\*"
    assert out["p_b_y"].data == "`(1, 2.5)`"
    assert out["a_b_y"].data == "agrees" and out["a_c_z"].data == "**disagrees**"
    assert out["a_a_x_1_2_"].data == "passes"


def test_check_entries_glue_only_the_quoted_entries():
    out = errata.check_entries(_rows(), {"p": ["b.y"], "a": ["c.z", "a.x[1,2]"]})
    assert {k for k in out if k[:2] in ("p_", "c_", "a_")} == {"p_b_y", "a_c_z", "a_a_x_1_2_"}
    with pytest.raises(KeyError):                          # a quoted row the table does not have
        errata.check_entries(_rows(), {"c": ["no.such_row"]})


def test_the_quoted_entries_are_those_chapter_8_quotes():
    """QUOTED glues exactly the row entries (p_, c_, n_, a_) that chapter 8's prose cites."""
    import json
    import re
    nb = json.loads((ROOT / "book" / "08_errata.ipynb").read_text(encoding="utf-8"))
    prose = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    cited = set(re.findall(r"\{glue(?::\w+)?\}`([pcna]_[^`:]+)", prose))
    cited -= {k for k in cited if re.fullmatch(r"n_(rows|(computed|reconstruction|editorial|not_printed)_\w+)", k)}
    glued = {f"{letter}_{errata.glue_key(rid)}" for letter, ids in errata.QUOTED.items() for rid in ids}
    assert glued == cited and len(glued) == sum(len(ids) for ids in errata.QUOTED.values())


def test_check_entries_print_the_papers_text_and_count_reconstructions_apart():
    rows = [Row("l.a", "Ex. 3", 487.5263, 2208.7, False, "below", "computed", paper_text="487.5263"),
            Row("t.f", "Ex. 3", math.pi / 2, math.pi / 2, True, "zero of cos", "computed", paper_text="π/2"),
            Row("r.o", "Ex. 3", 487.5263, 487.52634, True, "typo + 10", "reconstruction", paper_text="487.5263"),
            Row("r.n", "Ex. 3", 8.74, 8.75, False, "rounded up", "reconstruction", paper_text="8.74")]
    out = errata.check_entries(rows, {letter: [r.id for r in rows] for letter in "pcna"})
    # as printed, not to six significant digits (487.526) or as a float (1.5708)
    assert out["p_l_a"].data == "`487.5263`" and out["p_t_f"].data == "`π/2`"
    assert out["c_t_f"].data == "`1.570796`"
    # a reconstruction reproduces (or not) a wrong number: its own verdict, its own count
    assert out["a_r_o"].data == "reproduces" and out["a_r_n"].data == "**does not reproduce**"
    assert (out["n_reconstruction_rows"], out["n_reconstruction_agree"], out["n_reconstruction_disagree"]) == (2, 1, 1)
    assert (out["n_computed_rows"], out["n_computed_agree"], out["n_computed_disagree"]) == (2, 1, 1)
    lines = errata.check_table(rows).data.splitlines()
    assert lines[2] == "| `l.a` | computed | Ex. 3 | `487.5263` | `2208.7` | **disagrees** |"
    assert lines[4] == "| `r.o` | reconstruction | Ex. 3 | `487.5263` | `487.5263` | reproduces |"


def test_check_table():
    lines = errata.check_table(_rows()).data.splitlines()
    assert lines[:2] == ["| id | kind | where | paper | computed | verdict |", "|---|---|---|---|---|---|"]
    # a value the paper does not print is the package's own check: it passes or fails
    assert lines[2] == r"| `a.x[1,2]` | not printed | Sec. 1: \|x\| <= 1 | `not printed` | `0.5` | passes |"
    assert lines[3] == "| `b.y` | computed | Sec. 2 | `(1, 2.5)` | `(1, 2.5)` | agrees |"
    assert lines[4] == "| `c.z` | editorial | Fig. 3 | `W` | `W0` | **disagrees** |"
    failing = Row("d.w", "Sec. 4", None, 2.0, False, "off", "not printed")
    assert errata.check_table([failing]).data.splitlines()[2].endswith("| **fails** |")
    # the kind column lets a reader recount the per-kind numbers the chapter opens with
    kinds = [ln.split(" | ")[1] for ln in lines[2:]]
    assert kinds == [r.kind for r in _rows()]


def test_the_library_calls_behind_example2s_errata(ex2):
    """What chapter 8's cells compute with the library for Example 2's first run and choices."""
    from ssmc import TrigTransient, simulate
    assert ex2.manifold.sigma_at((3.5, 1.5))[0] == 6.5          # x1 + 2 x2: alpha = 3.25, not 3
    assert ex2.manifold.sigma_at((3.5, -2.5))[0] == -1.5        # the caption's point
    assert ex2.manifold.sigma_at((2.0, 1.0))[0] == 4.0          # on dX, the exterior formula
    assert not ex2.energy.region.contains(np.array((2.0, 1.0)))  # X is open
    assert ex2.default_transient((3.5, 1.5)).tf == pytest.approx(2 * math.atan(3))
    assert TrigTransient.paper_family(3.25, -1).tf == pytest.approx(2 * math.atan(3.25))
    with pytest.warns(Warning):                                   # P.3 fails at the printed t_f
        printed = TrigTransient.paper_family(3, -1, tf=2.5)
    assert 0 < printed.jump_at_tf < 0.01
    tfs = [ex2.default_transient(x0).tf for x0 in ex2.initial_conditions]
    assert tfs == pytest.approx([2 * math.atan(3), math.pi, math.pi], abs=1e-12)
    assert inspect.signature(simulate).parameters["band_factor"].default == 4.0


def test_the_printed_constants_of_example3(ex3):
    """c4 = -kappa/c1 as the printed kappa implies it, and Section IV's bound with either c4."""
    by_id = {r.id: r for r in paper.check_rows() if r.id.startswith("ex3.")}
    c1, c2, c3, c4, kappa = (by_id["ex3." + c].paper for c in ("c1", "c2", "c3", "c4", "kappa"))
    assert (c1, c2, c3, c4) == (1.0, 2.0, 24.6, 8.74) and -kappa / c1 == pytest.approx(8.7462)
    eps = ex3.energy.constants().eps
    assert eps == pytest.approx(math.exp(-4))
    assert round((c2 * c3 - c1 * c4) / eps, 1) == 2209.0
    assert round(by_id["ex3.lambda_sec4_paper_consts"].computed, 1) == 2208.7     # with c4 = 8.7462


@pytest.mark.slow
def test_nominal_filippov_solutions_slide_and_stay_safe(ex2):
    """Item 4 fails along the nominal Filippov solutions from (2, 1) and (2.5, 1.25): they slide
    with W0 rising; the one from (3.5, 1.5) never slides; all are safe, with the disturbance too."""
    from ssmc import nominal_filippov
    fil = {x0: nominal_filippov(ex2, x0, 3.0, disturbance=False) for x0 in ex2.initial_conditions}
    assert not fil[(3.5, 1.5)].sliding_intervals
    for x0 in ((2.0, 1.0), (2.5, 1.25)):
        assert sum(b - a for a, b in fil[x0].sliding_intervals) > 0 and fil[x0].max_W0_rise > 0
        assert nominal_filippov(ex2, x0, 3.0).safe
    assert all(r.safe for r in fil.values())


@pytest.mark.slow
def test_g0_singular(ex2):
    """g0 = d sigma/dx2 of Example 2 changes sign on a curve down the left side of X, outside F."""
    from ssmc import g0_singularity
    sing = g0_singularity(ex2.manifold)
    pts = np.asarray(sing["singular_points"])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert sing["count"] > 10 and sing["grid"] == 401
    assert 1.0 < lo[0] < hi[0] < 1.2                                # inside X = (1, 3) x (-1, 1), left side
    assert -1.0 < lo[1] < 0 < hi[1] < 1.0
    assert 0 < sing["min_abs_det_refined"] < 1e-3
    # each reported cell is singular: det g0 takes both signs at its four corners, outside F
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
    assert g["e_pk_unsafe"] == g["e_pk_unsafe_2"] == 0 and g["e_pk3_2"] > 50
    for (name, x0, sign), (t, nx, t_in) in curves.items():
        assert t_in is None or 0 <= t_in <= 2.0
        if sign > 0:
            assert nx[-1] > 3 * nx[0]
        elif t_in is None:
            assert nx[-1] < 0.7 * nx[0], (name, x0)
    assert g["e_mk_both"].data == "$(2, 1)$, $(2, 2.5, 3.142)$"
    assert g["e_mk_flip"].data == "$(2.5, 1.25)$"
