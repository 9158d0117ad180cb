"""The `check` table: every paper number recomputed, and each verdict pinned with its reason."""
import math

import numpy as np
import pytest

from ssmc import paper


@pytest.fixture(scope="module")
def rows():
    return {r.id: r for r in paper.check_rows()}


def test_ids_unique_and_fields_complete():
    rs = paper.check_rows()
    ids = [r.id for r in rs]
    assert len(ids) == len(set(ids))
    for r in rs:
        assert r.where and r.note
        assert set(r.as_dict()) == {"id", "where", "paper", "computed", "agrees", "note"}


def test_many_inconsistencies_found(rows):
    # the issue: "well over a dozen" inconsistencies, each with a row
    assert sum(not r.agrees for r in rows.values()) >= 15


@pytest.mark.parametrize("rid,expected", [
    ("ex2.c1", 0.5), ("ex2.c2", 1.5), ("ex2.c3", 10.0),
    ("ex2.c4", (2 - math.sqrt(2 / 3)) ** 2),
    ("ex2.kappa", -0.5 * (2 - math.sqrt(2 / 3)) ** 2),
    ("ex2.lambda", (1.5 * 10 - 0.5 * (2 - math.sqrt(2 / 3)) ** 2) * math.exp(4)),
    ("ex2.eta", -(3 - 1000 * math.exp(-4) - 0.7)),
    ("ex2.alpha[3.5,1.5]", 3.25), ("ex2.tf[3.5,1.5]", 2 * math.atan(3)),
    ("ex2.tf[2,1]", math.pi), ("ex2.tf[2.5,1.25]", math.pi),
    ("ex3.c1", 0.5), ("ex3.c2", 0.5), ("ex3.c3", 18 + (math.pi / 2 + 1) ** 2),
    ("ex3.tf", math.pi / 2),
])
def test_recomputed_values(rows, rid, expected):
    assert rows[rid].computed == pytest.approx(expected, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("rid", [
    "ex2.kappa", "ex2.lambda", "ex1.grad_e2", "ex2.crossings", "ex2.W0_2m1", "ex2.eta",
    "ex2.tf[3.5,1.5]", "ex2.alpha[2,1]", "ex2.alpha[2.5,1.25]", "ex3.c3", "ex3.sigma0", "ex3.tf",
    "ex3.gradV_g", "ex3.mu", "ex3.smc_crosses_D", "ex3.robust_safe",
])
def test_numbers_that_hold(rows, rid):
    assert rows[rid].agrees, rows[rid]


@pytest.mark.parametrize("rid,why", [
    ("ex2.alpha[3.5,1.5]", "sigma(x0) = 6.5"),
    ("ex2.fig4_x0", "typo"),
    ("ex3.c1", "c1 = c2 = 1/2"), ("ex3.c2", "c1 = c2 = 1/2"),
    ("ex3.c4", "KKT"), ("ex3.kappa", "true c1"),
    ("ex3.lambda", "Section IV"), ("ex3.lambda_sec4_paper_consts", "below"),
    ("ex3.D_in_D0", "outside D0"),
    ("ex3.gradB_g_sign", "-dz/dx3"), ("ex3.gradB_g_zero", "x2 = 2"),
    ("ex3.delta_channel", "5 sqrt(2)"),
    ("lemma1.norm_ineq", ">="), ("remark2.T", "comparison lemma"), ("eq16.sign", "only -"),
    ("remark3.inclusion", "reversed"), ("lemma1.sigma_dot_bracket", "parenthesis"),
    ("ex2.assumption2", "W0 < -eta"), ("ex2.dW0_on_Ssf", "positive"), ("lemma1.P1_vacuous", "all of R"),
    ("ex2.assumption1_item4", "slides along"), ("sec4.X_compact", "open"), ("def1.closure", "closure"), ("ex3.reaching_in_F", "clips X"),
])

def test_numbers_that_do_not_hold(rows, rid, why):
    r = rows[rid]
    assert not r.agrees, r
    assert why in r.note


def test_example3_c4_is_a_certified_minimum(rows):
    from ssmc import examples

    k = examples.get("example3").energy.constants()
    cert = k.c4_certificate
    assert cert["holds"] and cert["constraint_residual"] < 1e-12 and cert["stationarity_residual"] < 1e-8
    assert rows["ex3.c4"].computed == pytest.approx(k.c4)
    # the paper's 8.74 is not the minimum: a point of dD with a smaller norm exists
    assert k.c4 < 8.74 - 3


def test_remark2_T_is_sqrt2_times_the_paper(rows):
    assert "sqrt(2)/2" in rows["remark2.T"].note


def test_example3_lambda_bounds(rows):
    # lambda = 487.5263 clears the bound of the printed formula, but not Section IV's bound
    assert rows["ex3.lambda_printed_formula"].agrees
    assert rows["ex3.lambda"].computed == pytest.approx((0.5 * rows["ex3.c3"].computed - 0.5 * rows["ex3.c4"].computed)
                                                         * math.exp(4), rel=1e-12)
    assert 487.5263 < rows["ex3.lambda"].computed


def test_json_serialisable():
    import json

    text = json.dumps([r.as_dict() for r in paper.check_rows()], default=paper.jsonable)
    data = json.loads(text)
    assert all(isinstance(d["agrees"], bool) for d in data)
    assert np.isfinite([d["computed"] for d in data if isinstance(d["computed"], float)]).all()


def test_where_the_example3_numbers_come_from(rows):
    # 487.5263 is the printed (typo) bound plus 10; 8.74 is ||x||^2 at the dD point below D's centre
    assert rows["ex3.lambda_origin"].agrees
    assert rows["ex3.lambda_origin"].computed == pytest.approx(8.7462 * math.exp(4) + 10, abs=1e-9)
    assert rows["ex3.c4_origin"].agrees
    assert rows["ex3.c4_origin"].computed == pytest.approx(8 + (math.pi / 2 - 1 / math.sqrt(2)) ** 2)
    # and a corrected (lambda, kappa) satisfies Assumption 1 items 1 and 3
    assert rows["ex3.corrected_pair"].agrees


def test_spurious_arc_of_the_manifold(rows):
    # the isolated arc of S_sf: grad W0 . f is positive there, against Sec. IV's claim
    assert rows["ex2.dW0_on_Ssf"].computed > 5
    assert rows["ex2.assumption2"].computed.startswith(("2 ", "3 "))
