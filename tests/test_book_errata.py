"""The computations of the errata chapter (``ssmc.book.errata``) and chapter 1's overview
(``ssmc.book.overview``): the values the chapters state, and the invariants behind them.

The check-table logic is tested on a few hand-made rows (``ssmc.paper.check_rows()`` takes
many seconds; ``tests/test_paper.py`` covers it).  ``ex2``/``ex3`` are the session fixtures of
``conftest.py``."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from ssmc import paper
from ssmc.book import errata, overview
from ssmc.paper import Row

ROOT = Path(__file__).resolve().parents[1]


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
    out = errata.check_entries(_rows())
    assert set(out) == {f"{p}_{k}" for k in ("a_x_1_2_", "b_y", "c_z") for p in "pcna"} | {
        "n_rows", "n_agree", "n_disagree"}
    assert (out["n_rows"], out["n_agree"], out["n_disagree"]) == (3, 2, 1)
    assert out["p_a_x_1_2_"].data == "`not printed`" and out["c_a_x_1_2_"].data == "`0.5`"
    assert out["n_a_x_1_2_"].data == r"not \*printed\*"
    assert out["p_b_y"].data == "`(1, 2.5)`"
    assert out["a_b_y"].data == "agrees" and out["a_c_z"].data == "**disagrees**"


def test_check_table_text():
    lines = errata.check_table_text(_rows()).splitlines()
    assert lines[:2] == ["| id | where | paper | computed | verdict |", "|---|---|---|---|---|"]
    assert lines[2] == r"| `a.x[1,2]` | Sec. 1: \|x\| <= 1 | `not printed` | `0.5` | agrees |"
    assert lines[3] == "| `b.y` | Sec. 2 | `(1, 2.5)` | `(1, 2.5)` | agrees |"
    assert lines[4] == "| `c.z` | Fig. 3 | `W` | `W0` | **disagrees** |"
    assert errata.complete_table(_rows())["tab_check"].data == "\n".join(lines)


def test_eq16_toy_sign():
    """eq. (16) as printed drives sigma away from zero; the minus sign holds it at zero."""
    plus, minus = errata.eq16_toy(+1), errata.eq16_toy(-1)
    assert plus == pytest.approx(9.0296, abs=1e-3)          # ~ 1 + 2 s * g0 k, minus the sine's mean
    assert abs(minus) < 1e-3                                # chattering within one step's reach
    assert errata.eq16_toy(+1, steps=0) == 1.0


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


def test_nominal_item4_and_step(ex2):
    out = errata.nominal_item4_and_step(ex2)
    assert out["e_sl1"] > 0 and out["e_sl2"] > 0 and out["e_rise1"] > 0 and out["e_rise2"] > 0
    assert out["e_sl0"].data == "never slides"
    assert out["e_fil_safe"].data == "safe" and out["e_fild_safe"].data == "safe"
    verdicts = [out[f"e_eu{i}"].data for i in "1234"]
    assert verdicts[2] == "safe" and all(v.startswith("enters $\\mathcal{D}$") for v in verdicts[:2] + verdicts[3:])


def test_reaching_paths_in_F(ex2):
    out = errata.reaching_paths_in_F(ex2)
    assert out["e_F21"] > out["e_F22"] > 0        # both reaching phases visit F
    assert out["e_m21"] > 0.1 and out["e_m22"] > 0.1
    assert out["e_sig21"] == 4.0                  # x1 + 2 x2 at (2, 1)


def test_example3_D0_and_cbf(ex3):
    out = errata.example3_D0_and_cbf(ex3, k=41)
    assert 10 < out["e_frac_D"] < 50              # part of D has W0 <= 0: item 1 fails
    assert out["e_gBf"] != 0


def test_eq16_sign_and_sigma(ex3):
    out = errata.eq16_sign_and_sigma(ex3)            # the run enters X after 0.5 s
    assert out["e_toy_plus"] > 1 and abs(out["e_toy_minus"]) < 1e-3
    assert 0 <= out["e_sig_diff"] < 0.01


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
    assert (out["n_rows"], out["n_agree"], out["n_differ"]) == (3, 2, 1)
    for kind, (n, a, d) in {"computed": (1, 1, 0), "editorial": (1, 0, 1), "not_printed": (1, 1, 0)}.items():
        assert (out[f"n_{kind}_rows"], out[f"n_{kind}_agree"], out[f"n_{kind}_disagree"]) == (n, a, d)
    assert len(out) == 3 + 3 * len(paper.KINDS) and all(isinstance(v, int) for v in out.values())
    with pytest.raises(ValueError):
        overview.check_counts([Row("d", "Sec. 4", 1.0, 1.0, True, "no kind")])


def test_book_documents_and_figure_table():
    docs = overview.book_documents(ROOT / "_toc.yml")
    assert {"intro", "01_introduction", "08_errata"} <= docs
    lines = overview.figure_table(_rows(), {"02_problem"}).splitlines()
    assert lines[0] == "| Figure | what it shows | rebuilt in | status |" and len(lines) == 2 + 7
    assert lines[2].endswith("| {doc}`02_problem` | rebuilt |")
    assert "| (not in the book yet) | not rebuilt yet |" in lines[3]
