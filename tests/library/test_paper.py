"""The `check` table: every paper number recomputed, and each verdict pinned with its reason.

Rows come in four kinds (:data:`ssmc.paper_row.KINDS`).  Only ``"computed"`` rows count as computed
findings, and their verdicts are not read from ``agrees``: each computed row's comparison with the
paper is redone here from its ``paper`` and ``computed`` values (see ``COMPARE``), and ``agrees``
must match it.  ``"reconstruction"`` rows recompute how a wrong printed number arises; whether
they reproduce it is redone too (``RECONSTRUCT``), and they are counted apart, never as
agreements.  ``"editorial"`` rows are readings of the text, counted apart.  A slip (``SLIPS``)
never agrees.
"""
import math
import re
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from ssmc import paper, paper_row


@pytest.fixture(scope="module")
def rows():
    return {r.id: r for r in paper.check_rows()}


# ---------------------------------------------------------------------------------------------
# the kind of every row, pinned

NOT_PRINTED = {"ex2.c1", "ex2.c2", "ex2.c3", "ex2.c4", "ex2.W0_1m05", "ex2.W0_x0", "ex3.corrected_pair", "ex3.eps"}
RECONSTRUCTION = {"ex3.c4_origin", "ex3.lambda_origin", "ex3.lambda_printed_formula"}
#: the rows chapter 8 lists as slips: a slip never agrees, even where the intended value is right
SLIPS = {"ex2.crossings", "ex2.x0_on_dX", "lemma1.sigma_bar_order", "ex2.kappa"}
EDITORIAL = {
    "ex2.x0_on_dX", "ex2.fig4_x0", "ex3.gradB_g_sign", "ex3.gradB_g_zero", "ex3.delta_channel",
    "lemma1.norm_ineq", "eq14.sign", "remark3.inclusion", "lemma1.sigma_dot_bracket", "fig7.caption",
    "fig3.caption_W", "sec4.X_compact", "lemma1.sigma_bar_order", "def1.closure", "thm1.missing_term",
    "ex3.gradV_zero_notation",
}


# ---------------------------------------------------------------------------------------------
# how each computed row compares with the paper, redone from its own paper/computed values

def _half_unit(printed):
    """Half a unit of the last digit of a number as the paper prints it."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0 ** -decimals


def printed(text):
    """The paper prints the decimal fraction ``text``: agreement to half a unit of its last digit."""
    def cmp(r):
        assert r.paper == float(text), (r.id, r.paper, text)
        return abs(float(r.computed) - float(text)) < _half_unit(text)
    cmp.margin = lambda r: abs(float(r.computed) - float(text)) - _half_unit(text)
    return cmp


def exact(value):
    """The paper states ``value`` as exact (an integer parameter, pi, a stated identity)."""
    def cmp(r):
        assert np.allclose(np.asarray(r.paper, dtype=float), value, rtol=0, atol=1e-15), (r.id, r.paper)
        return bool(np.allclose(np.asarray(r.computed, dtype=float), value, rtol=0, atol=1e-9))
    cmp.margin = lambda r: float(np.max(np.abs(np.asarray(r.computed, dtype=float) - value))) - 1e-9
    return cmp


def truncated(text):
    """``text`` is the computed value cut (not rounded) after the printed digits."""
    d = len(text.split(".")[1])

    def cmp(r):
        assert r.paper == float(text)
        return math.floor(float(r.computed) * 10 ** d + 1e-9) == round(float(text) * 10 ** d)
    return cmp


def exceeds(r):
    """The paper's lambda must exceed the computed bound."""
    return float(r.paper) > float(r.computed)


def lower_bound(r):
    """The paper's mu must be below the computed worst lambda_min(sym Delta_g)."""
    return float(r.computed) >= float(r.paper)


def _grad_e2(r):
    m = re.fullmatch(r"difference (.+), outside X (.+)", r.computed)
    return sp.sympify(m[1]) == 0 and sp.sympify(m[2]) == 0


def _printed_points(r):
    """The points of the printed set {x : x = (2, -1), x = (1, -1/2)}."""
    return [tuple(float(sp.sympify(v)) for v in m.split(","))
            for m in re.findall(r"x = \(([^)]*)\)", r.paper)]


def _crossings(r):
    # read as printed, the set asks x to equal every listed point at once: empty for two points
    pts = _printed_points(r)
    literal = [p for p in pts if all(np.allclose(p, q) for q in pts)]
    got = sorted(r.computed)
    return len(got) == len(literal) and bool(np.allclose(np.array(got, float).reshape(-1, 2),
                                                         np.array(sorted(literal), float).reshape(-1, 2), atol=1e-9))


def _item4(r):
    # the claim: dW0/dt < 0 along each nominal trajectory (off D0); the row lists the positive maxima
    if r.computed == "holds":
        return True
    vals = [float(v) for v in re.findall(r"max dW0/dt (\S+?)(?:;|$)", r.computed)]
    assert r.computed.startswith("fails from ") and vals
    return all(v < 0 for v in vals)


def _tf_is_a_zero_of_phi(r):
    # P.3: phi is continuous and zero from t_f on, so the printed t_f must be a zero of the
    # printed phi = 3 + 3 cos t - sin t; it is not, phi(2.5) = -0.0019 (and the first zero is 2 atan 3)
    assert r.paper == 2.5
    assert float(r.computed) == pytest.approx(2 * math.atan(3), abs=1e-12)
    return abs(3 + 3 * math.cos(r.paper) - math.sin(r.paper)) < 1e-9


def _g0_nonsingular(r):
    return r.computed == "non-singular"


def _connected(r):
    return int(re.fullmatch(r"(\d+) components", r.computed)[1]) == 1


def _negative(r):
    return r.computed is None or float(r.computed) < 0


def _phi_values():
    """The values the paper's three phi = alpha + alpha cos t + beta sin t take on [0, t_f]."""
    out = []
    for a, b in [(3, -1), (2, 2), (2.5, 0.75)]:
        tf = 2 * math.atan(-a / b) if b < 0 else math.pi
        t = np.linspace(0, tf, 2001)
        out.append(a + a * np.cos(t) + b * np.sin(t))
    return np.concatenate(out)


def _P1(r):
    # 'sigma = phi keeps x out of D' fails as soon as sigma takes on D every value phi takes
    lo, hi = map(float, re.fullmatch(r"sigma spans \[(\S+), (\S+)\] on D", r.computed).groups())
    v = _phi_values()
    return not (lo <= v.min() and v.max() <= hi)


def _positive_on_dD(r):
    return float(r.computed) >= -1e-9


def _gradV_g(r):
    x1, x2, x3 = sp.symbols("x1 x2 x3")
    assert r.paper == "(x1 cos x3 + x2 sin x3, x3)"
    want = [x1 * sp.cos(x3) + x2 * sp.sin(x3), x3]
    got = sp.sympify(r.computed, locals={"x1": x1, "x2": x2, "x3": x3})
    return len(got) == 2 and all(sp.simplify(g - w) == 0 for g, w in zip(got, want))


def _remark2_T(r):
    loc = {n: sp.Symbol(n, positive=True) for n in ("e0", "q", "lambda_min")}
    return sp.simplify(sp.sympify(r.paper, locals=loc) - sp.sympify(r.computed, locals=loc)) == 0


def _crosses_D(r):
    return bool(re.fullmatch(r"enters D at t = \S+ s", r.computed))


def _avoids_D(r):
    return r.computed == "avoids D"


def _outside_F_before_tf(r):
    if r.computed == "stays outside X":
        return True
    t = float(re.fullmatch(r"enters X at t = (\S+) s", r.computed)[1])
    return t >= math.pi / 2          # Example 3: t_f = pi/2


COMPARE = {
    # Section IV states kappa = -c1 c4 as an identity; the printed -0.7 is compared with it exactly
    "ex2.kappa": exact(-0.7),
    "ex2.lambda": exceeds,
    "ex1.grad_e2": _grad_e2,
    "ex2.crossings": _crossings,
    "ex2.W0_2m1": printed("-16.0156"),
    "ex2.eta": printed("16.0156"),
    "ex2.alpha[3.5,1.5]": exact(3.0),
    "ex2.alpha[2,1]": exact(2.0),
    "ex2.alpha[2.5,1.25]": exact(2.5),
    "ex2.tf[3.5,1.5]": _tf_is_a_zero_of_phi,
    "ex2.tf[2,1]": exact(math.pi),
    "ex2.tf[2.5,1.25]": exact(math.pi),
    "ex2.assumption1_item4": _item4,
    "ex2.assumption2": _connected,
    "ex2.dW0_on_Ssf": _negative,
    "ex2.g0_singular": _g0_nonsingular,
    "lemma1.P1_vacuous": _P1,
    "ex3.c1": exact(1.0),
    "ex3.c2": exact(2.0),
    "ex3.c3": printed("24.6"),
    "ex3.c4": printed("8.74"),
    "ex3.kappa": printed("-8.7462"),
    "ex3.lambda_sec4_paper_consts": exceeds,
    "ex3.lambda": exceeds,
    "ex3.D_in_D0": _positive_on_dD,
    "ex3.sigma0": exact([-2.0, math.pi]),
    "ex3.tf": exact(math.pi / 2),
    "ex3.gradV_g": _gradV_g,
    "ex3.mu": lower_bound,
    "remark2.T": _remark2_T,
    "ex3.smc_crosses_D": _crosses_D,
    "ex3.robust_safe": _avoids_D,
    "ex3.reaching_in_F": _outside_F_before_tf,
}

#: whether each reconstruction reproduces the printed (wrong) number, redone
RECONSTRUCT = {
    "ex3.lambda_printed_formula": exceeds,   # the printed inequality, with the printed constants
    "ex3.c4_origin": truncated("8.74"),
    "ex3.lambda_origin": printed("487.5263"),
}

#: computed rows whose recomputed comparison fails, and the reason their note gives
COMPUTED_DISAGREE = {
    "ex2.kappa": "rounded to one decimal", "ex2.crossings": "empty",
    "ex2.alpha[3.5,1.5]": "sigma(x0) = 6.5",
    "ex3.c1": "c1 = c2 = 1/2", "ex3.c2": "c1 = c2 = 1/2",
    "ex3.c4": "KKT", "ex3.kappa": "true c1",
    "ex3.lambda": "Section IV", "ex3.lambda_sec4_paper_consts": "below",
    "ex3.D_in_D0": "outside D0",
    "remark2.T": "comparison lemma",
    "ex2.assumption2": "W0 < -eta", "ex2.dW0_on_Ssf": "positive", "lemma1.P1_vacuous": "all of R",
    "ex2.assumption1_item4": "slides along", "ex3.reaching_in_F": "clips X",
    "ex2.tf[3.5,1.5]": "jumps by 0.0019", "ex2.g0_singular": "changes sign outside F",
}

#: editorial rows that disagree with the paper, and the reason their note gives
EDITORIAL_DISAGREE = {
    "ex2.fig4_x0": "typo",
    "ex3.gradB_g_sign": "-dz/dx3", "ex3.gradB_g_zero": "x2 = 2",
    "ex3.delta_channel": "5 sqrt(2)",
    "lemma1.norm_ineq": ">=", "eq14.sign": "only -",
    "remark3.inclusion": "reversed", "lemma1.sigma_dot_bracket": "parenthesis",
    "fig7.caption": "green", "fig3.caption_W": "W is W0",
    "sec4.X_compact": "open", "def1.closure": "closure", "thm1.missing_term": "dropped",
    "ex3.gradV_zero_notation": "x2-axis",
    "ex2.x0_on_dX": "edge of the box", "lemma1.sigma_bar_order": "not defined for m > 1",
}


def _looks_computed(v):
    """A value that reads as a computation: a number, an array, or text with a decimal result."""
    if not isinstance(v, str):
        return True
    try:
        float(v)
        return True
    except ValueError:
        return bool(re.search(r"\d\.\d{2,}|\d[eE][+-]?\d", v))


# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_ids_unique_and_fields_complete():
    rs = paper.check_rows()
    ids = [r.id for r in rs]
    assert len(ids) == len(set(ids))
    for r in rs:
        assert r.where and r.note
        assert set(r.as_dict()) == {"id", "where", "paper", "computed", "agrees", "note", "kind", "paper_text"}
        assert r.as_dict()["kind"] == r.kind


def test_every_kind_is_in_KINDS(rows):
    assert paper_row.KINDS == ("computed", "reconstruction", "editorial", "not printed")
    assert all(r.kind in paper_row.KINDS for r in rows.values())
    assert {r.kind for r in rows.values()} == set(paper_row.KINDS)


def test_the_kind_of_each_row(rows):
    want = {i: "not printed" if i in NOT_PRINTED else "editorial" if i in EDITORIAL else
            "reconstruction" if i in RECONSTRUCTION else "computed" for i in rows}
    assert {i: r.kind for i, r in rows.items()} == want
    assert set(COMPARE) == {i for i, r in rows.items() if r.kind == "computed"}
    assert set(RECONSTRUCT) == {i for i, r in rows.items() if r.kind == "reconstruction"}


def test_row_rejects_an_unknown_kind():
    with pytest.raises(ValueError, match="kind"):
        paper_row.Row("a.x", "Sec. 1", 1.0, 1.0, True, "fine", kind="typed")


def test_not_printed_rows_and_only_they_have_no_paper_value(rows):
    for r in rows.values():
        assert (r.paper is None) == (r.kind == "not printed"), r


def test_editorial_rows_claim_nothing_computed(rows):
    ed = [r for r in rows.values() if r.kind == "editorial"]
    assert ed
    for r in ed:
        assert isinstance(r.paper, str) and isinstance(r.computed, str), r
        assert not _looks_computed(r.computed), r
    # the test above can tell: computed rows do carry computed-looking values
    assert _looks_computed(rows["ex3.smc_crosses_D"].computed) and _looks_computed(rows["ex3.c4"].computed)


@pytest.mark.parametrize("rid", sorted(COMPARE))
def test_computed_verdict_is_the_recomputed_comparison(rows, rid):
    r = rows[rid]
    assert r.kind == "computed"
    assert COMPARE[rid](r) == r.agrees, r


@pytest.mark.parametrize("rid", sorted(RECONSTRUCT))
def test_reconstruction_verdict_is_recomputed(rows, rid):
    r = rows[rid]
    assert r.kind == "reconstruction" and r.note.startswith("a reconstruction")
    assert RECONSTRUCT[rid](r) == r.agrees, r
    assert r.agrees                      # each reproduces the printed number ...
    assert paper_row.verdict(r) == "reproduces"


def test_reconstructions_reproduce_wrong_numbers_and_are_not_agreements(rows):
    # ... and the number each reproduces is wrong: 8.74 is not c4, 487.5263 is below Section IV's bound
    assert not COMPARE["ex3.c4"](rows["ex3.c4"]) and not rows["ex3.lambda"].agrees
    counts = paper.counts_by_kind()
    assert counts["reconstruction"] == {"rows": 3, "agree": 3, "disagree": 0}
    comp = [r for r in paper.check_rows() if r.kind == "computed"]
    assert counts["computed"]["agree"] == sum(COMPARE[r.id](r) for r in comp)
    assert not RECONSTRUCTION & {r.id for r in comp}


@pytest.mark.parametrize("rid", sorted(SLIPS))
def test_a_slip_never_agrees(rows, rid):
    r = rows[rid]
    assert r.agrees is False and r.note.startswith("a slip"), r
    assert paper_row.verdict(r) == "disagrees"


def test_the_slips_intended_values_are_right(rows):
    # ex2.crossings: the intended set, "x = (2, -1) or x = (1, -1/2)", is the recomputed one
    assert sorted(_printed_points(rows["ex2.crossings"])) == sorted(rows["ex2.crossings"].computed) \
        == [(1.0, -0.5), (2.0, -1.0)]
    # ex2.kappa: -c1 c4 = -(2 - sqrt(2/3))^2 / 2 rounds to the printed -0.7 but is not it
    k = -0.5 * (2 - math.sqrt(2 / 3)) ** 2
    assert round(k, 1) == -0.7 and abs(k + 0.7) > 1e-4
    assert rows["ex2.kappa"].computed == pytest.approx(k, rel=1e-12)


def test_counts_by_kind(rows):
    rs = paper.check_rows()
    counts = paper.counts_by_kind()
    assert list(counts) == list(paper_row.KINDS)
    assert counts == paper.counts_by_kind(rs)
    assert sum(c["rows"] for c in counts.values()) == len(rs)
    for kind, c in counts.items():
        mine = [r for r in rs if r.kind == kind]
        assert c["rows"] == len(mine) == c["agree"] + c["disagree"]
        assert c["agree"] == sum(bool(r.agrees) for r in mine)
    # the computed counts, redone from the comparisons rather than from agrees
    comp = [r for r in rs if r.kind == "computed"]
    assert counts["computed"]["disagree"] == sum(not COMPARE[r.id](r) for r in comp)
    assert counts["not printed"]["disagree"] == 0
    # a hand-made table
    mk = lambda i, ok, kind: paper_row.Row(i, "w", 1.0, 1.0, ok, "n", kind=kind)
    small = [mk("a", True, "computed"), mk("b", False, "computed"), mk("c", False, "editorial"),
             mk("d", True, "reconstruction")]
    assert paper.counts_by_kind(small) == {"computed": {"rows": 2, "agree": 1, "disagree": 1},
                                           "reconstruction": {"rows": 1, "agree": 1, "disagree": 0},
                                           "editorial": {"rows": 1, "agree": 0, "disagree": 1},
                                           "not printed": {"rows": 0, "agree": 0, "disagree": 0}}
    with pytest.raises(ValueError):
        paper.counts_by_kind([paper_row.Row("d", "w", 1.0, 1.0, True, "n")])


def test_many_inconsistencies_found(rows):
    # the issue: "well over a dozen" inconsistencies; counted over the computed rows only, and
    # from the recomputed comparisons, not from agrees
    found = {i for i, r in rows.items() if r.kind == "computed" and not COMPARE[i](r)}
    assert found == set(COMPUTED_DISAGREE)
    assert SLIPS <= set(COMPUTED_DISAGREE) | set(EDITORIAL_DISAGREE)
    assert len(found) > 12
    # the readings of the text are counted apart
    assert {i for i, r in rows.items() if r.kind == "editorial" and not r.agrees} == set(EDITORIAL_DISAGREE)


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
    "ex2.lambda", "ex1.grad_e2", "ex2.W0_2m1", "ex2.eta",
    "ex2.alpha[2,1]", "ex2.alpha[2.5,1.25]", "ex3.c3", "ex3.sigma0", "ex3.tf",
    "ex3.gradV_g", "ex3.mu", "ex3.smc_crosses_D", "ex3.robust_safe",
])
def test_numbers_that_hold(rows, rid):
    r = rows[rid]
    assert r.kind == "computed" and COMPARE[rid](r), r


@pytest.mark.parametrize("rid", sorted(COMPUTED_DISAGREE))
def test_numbers_that_do_not_hold(rows, rid):
    r = rows[rid]
    assert r.kind == "computed"
    cmp = COMPARE[rid]
    assert not cmp(r), r
    if hasattr(cmp, "margin"):       # a number: off by more than the paper's last printed digit
        assert cmp.margin(r) > 0, r
    elif cmp is exceeds:             # a bound the paper's lambda does not clear
        assert float(r.paper) <= float(r.computed), r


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
    assert exceeds(rows["ex3.lambda_printed_formula"])
    assert rows["ex3.lambda"].computed == pytest.approx((0.5 * rows["ex3.c3"].computed - 0.5 * rows["ex3.c4"].computed)
                                                         * math.exp(4), rel=1e-12)
    assert 487.5263 < rows["ex3.lambda"].computed


def test_json_serialisable():
    import json

    text = json.dumps([r.as_dict() for r in paper.check_rows()], default=paper.jsonable)
    data = json.loads(text)
    assert all(isinstance(d["agrees"], bool) and d["kind"] in paper_row.KINDS for d in data)
    assert np.isfinite([d["computed"] for d in data if isinstance(d["computed"], float)]).all()


def test_where_the_example3_numbers_come_from(rows):
    # 487.5263 is the printed (typo) bound plus 10; 8.74 is ||x||^2 at the dD point below D's centre
    assert RECONSTRUCT["ex3.lambda_origin"](rows["ex3.lambda_origin"])
    assert rows["ex3.lambda_origin"].computed == pytest.approx(8.7462 * math.exp(4) + 10, abs=1e-9)
    assert RECONSTRUCT["ex3.c4_origin"](rows["ex3.c4_origin"])
    assert rows["ex3.c4_origin"].computed == pytest.approx(8 + (math.pi / 2 - 1 / math.sqrt(2)) ** 2)
    # and a corrected (lambda, kappa) -- bound + 10 and -c1 c4 -- satisfies Assumption 1 items 1 and 3
    lam, kap = rows["ex3.corrected_pair"].computed
    assert lam == pytest.approx(rows["ex3.lambda"].computed + 10, abs=1e-9)
    assert kap == pytest.approx(-rows["ex3.c1"].computed * rows["ex3.c4"].computed, abs=1e-12)
    assert rows["ex3.corrected_pair"].agrees


def test_spurious_arc_of_the_manifold(rows):
    # the isolated arc of S_sf: grad W0 . f is positive there, against Sec. IV's claim
    assert rows["ex2.dW0_on_Ssf"].computed == pytest.approx(28.4506, abs=1e-4)
    assert rows["ex2.assumption2"].computed == "2 components"
    assert "(1.0939, 0.5969) to (1.0992, 0.8566)" in rows["ex2.assumption2"].note


def test_tf_of_the_first_x0_is_an_erratum(rows):
    r = rows["ex2.tf[3.5,1.5]"]
    assert r.agrees is False and r.kind == "computed"
    assert abs(3 + 3 * math.cos(2.5) - math.sin(2.5)) == pytest.approx(0.0019, abs=5e-5)
    assert "jumps by 0.0019" in r.note and "P.3" in r.note


def test_g0_singular_row(rows):
    r = rows["ex2.g0_singular"]
    assert (r.kind, r.paper, r.agrees) == ("computed", "g0 non-singular", False)
    m = re.search(r"(\d+) grid cells with x1 in \[(\S+), (\S+)\], x2 in \[(\S+), (\S+)\]", r.computed)
    assert int(m[1]) > 0
    lo, hi = float(m[2]), float(m[3])
    assert 1.0 < lo < hi < 1.2                    # near the left edge of X, in X minus F
    # an independent look: d sigma/dx2 changes sign along x2 = 0 between x1 = lo and hi
    from ssmc import examples

    ex = examples.get("example2")
    g0 = ex.manifold.numeric("g0")
    x1 = np.linspace(1.001, 1.3, 3001)
    v = g0(np.column_stack([x1, np.zeros_like(x1)])).reshape(-1)
    flips = x1[np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))]
    assert len(flips) and np.all((flips > lo - 0.01) & (flips < hi + 0.01))
    assert not np.any(ex.manifold.F_contains(np.column_stack([flips, np.zeros_like(flips)])))


def test_lambda_sec4_gives_both_c4(rows):
    r = rows["ex3.lambda_sec4_paper_consts"]
    # the row says which c4 its value uses: 8.7462 (kappa's), not the printed 8.74
    assert "c4 = 8.7462" in r.where and "kappa" in r.where
    assert r.computed == pytest.approx((2 * 24.6 - 8.7462) * math.exp(4), rel=1e-12)
    assert f"{(2 * 24.6 - 8.7462) * math.exp(4):.1f}" == "2208.7" and "2208.7" in r.note
    assert f"{(2 * 24.6 - 8.74) * math.exp(4):.1f}" in r.note and "Used: c4 = 8.7462" in r.note


def test_min_W0_on_dD_is_the_closed_form(rows):
    from ssmc import examples

    ex = examples.get("example3")
    k = ex.energy.constants()
    i1 = ex.energy.assumption1()["1"]
    closed = 0.5 * k.c4 - 8.7462
    assert rows["ex3.D_in_D0"].computed == closed == i1["min_W0_on_dD"]
    assert i1["min_W0_on_dD_source"] == "closed form" and i1["closed_form_exact"]
    assert round(closed, 5) == -5.93157
    # the 3000 boundary samples lie above it, and close
    assert closed <= i1["min_W0_on_dD_sampled"] <= closed + 0.01
    assert round(i1["min_W0_on_dD_sampled"], 5) == -5.92815
    assert "-5.93157" in rows["ex3.D_in_D0"].note and "-5.92815" in rows["ex3.D_in_D0"].note


def test_corrected_pair_has_zero_margin(rows):
    from ssmc import examples

    k = examples.get("example3").energy.constants()
    lam, kap = rows["ex3.corrected_pair"].computed
    exc = examples.get("example3", lam=lam, kappa=kap)
    i1 = exc.energy.assumption1()["1"]
    assert i1["min_W0_on_dD"] == 0.0 and i1["zero_margin"] and i1["holds"]
    assert 0 < i1["min_W0_on_dD_sampled"] < 0.01            # the samples miss the minimiser
    W = exc.energy.numeric("W0")
    assert float(W(k.c4_argmin)) == pytest.approx(0.0, abs=1e-9)   # W0 = 0 on dD: zero margin
    assert "zero margin" in rows["ex3.corrected_pair"].note and "= 0 to rounding by construction" in rows["ex3.corrected_pair"].note


def test_reaching_in_F_does_not_put_a_hypothesis_in_the_paper(rows):
    # Lemma 1 states no condition on x(t); only its proof's inequalities are for x outside F_r
    r = rows["ex3.reaching_in_F"]
    assert r.paper == "the lemma states no condition on x(t); its proof argues only for x outside F_r"
    assert "outside F for t < t_f" not in r.paper
    # the condition is the book's (chapter 6, Remark 6.1), and this run breaks it before t_f
    assert "Remark 6.1" in r.note and "fails" in r.note and not r.agrees
    t = float(re.fullmatch(r"enters X at t = (\S+) s", r.computed)[1])
    assert 0 < t < math.pi / 2


# ---------------------------------------------------------------------------------------------
# the paper's printed text, and where the rows say a statement is

#: the paper's LaTeX source, beside the repository (as tests/book/test_equation_numbers.py reads it)
_SRC = Path(__file__).resolve().parents[3] / "shared" / "paper" / "safe-sliding-mode-control.tex"
TEX = _SRC.read_text(encoding="utf-8") if _SRC.exists() else None


def _is_number(v):
    vals = v if isinstance(v, (list, tuple)) else [v]
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals)


def _value_of_text(text):
    """The value of a printed text: ``"487.5263"``, ``"π/2"``, ``"(-2, π)"``."""
    expr = sp.sympify(text.replace("π", "pi").replace("(", "[").replace(")", "]"))
    return [float(e) for e in expr] if isinstance(expr, (list, tuple)) else float(expr)


def test_numeric_paper_values_carry_the_printed_text(rows):
    numeric = [r for r in rows.values() if r.paper is not None and _is_number(r.paper)]
    assert len(numeric) > 20
    for r in numeric:
        assert r.paper_text is not None, r.id
        assert np.allclose(_value_of_text(r.paper_text), r.paper, rtol=0, atol=1e-15), (r.id, r.paper_text)
    # statements are their own text; an unprinted value has none
    assert all(r.paper_text is None for r in rows.values() if r.paper is None or isinstance(r.paper, str))


def test_printed_text_as_the_paper_prints_it(rows):
    assert {rows[i].paper_text for i in ("ex3.lambda", "ex3.lambda_origin", "ex3.lambda_printed_formula",
                                         "ex3.lambda_sec4_paper_consts")} == {"487.5263"}
    assert rows["ex2.tf[2,1]"].paper_text == rows["ex2.tf[2.5,1.25]"].paper_text == "π"
    assert rows["ex3.tf"].paper_text == "π/2" and rows["ex2.tf[3.5,1.5]"].paper_text == "2.5"
    assert paper_row.paper_shown(rows["ex3.lambda"]) == "487.5263" and paper_row.paper_shown(rows["ex3.tf"]) == "π/2"
    assert paper_row.paper_shown(rows["ex2.c1"]) == "not printed"
    with pytest.raises(ValueError):
        paper_row.Row("a.x", "w", None, 1.0, True, "n", kind="not printed", paper_text="1")


@pytest.mark.skipif(TEX is None, reason="the paper's LaTeX source is not beside the repository")
def test_printed_text_is_in_the_papers_source(rows):
    tex = TEX.replace(" ", "")
    for r in rows.values():
        if r.paper_text is None:
            continue
        for tok in re.findall(r"-?\d+(?:\.\d+)?|π(?:/2)?", r.paper_text):
            t = tok.replace("π", "\\pi")
            assert t in tex, (r.id, tok)
    for t in ("t_f=\\pi$", "t_f=\\pi/2$", "\\lambda=487.5263", "\\kappa=-0.7$", "\\kappa=-c_1c_4=-8.7462"):
        assert t in tex, t


@pytest.mark.skipif(TEX is None, reason="the paper's LaTeX source is not beside the repository")
def test_locators_name_the_section_the_text_is_in(rows):
    sec3b = TEX.index("\\subsection{Robust stabilization and safety}")
    sec4 = TEX.index("\\section{Numerical examples}")
    # 'from now on g0 is non-singular' opens Section III-B
    assert sec3b < TEX.index("From now on we assume that the matrix $g_0") < sec3b + 200
    assert "III-B" in rows["ex2.g0_singular"].where and "III-A" not in rows["ex2.g0_singular"].where
    # the kappa rule and the lambda bound are Section IV's opening text, not eq. (6) of Example 1
    rule = TEX.index("$\\kappa=-c_1c_4$", sec4)
    assert sec4 < TEX.index("\\lambda>\\dfrac{c_2c_3-c_1c_4}{\\epsilon}", sec4) < rule < TEX.index("\\begin{example}", sec4)
    assert "\\kappa=-c_1c_4" not in TEX[:sec4].replace(" ", "")
    for rid in ("ex2.kappa", "ex2.lambda"):
        assert "Sec. IV, opening" in rows[rid].where and "eq. (6): " not in rows[rid].where, rows[rid].where
    # Example 1 prints the values right after eq. (6)
    w = TEX.index("\\label{ec:function_W_ex}")
    assert TEX.index("with $\\lambda=1000$ and $\\kappa=-0.7$", w) - w < 300


def test_W0_at_the_main_runs_start(rows):
    r = rows["ex2.W0_x0"]
    # outside X, W0 = V - lambda e^-4 + kappa with V = x1^2 + x1 x2 + x2^2
    w0 = 3.5 ** 2 + 3.5 * 1.5 + 1.5 ** 2 - 1000 * math.exp(-4) - 0.7
    assert r.kind == "not printed" and r.paper is None and r.computed == pytest.approx(w0, abs=1e-12)
    assert w0 == pytest.approx(0.734361, abs=1e-6) and w0 > 0
    # item 3 holds (W0 < 0 on dX: 13 - 1000 e^-4 - 0.7 at the corner (3, 1)), so the check passes
    assert 13 - 1000 * math.exp(-4) - 0.7 < 0 and r.agrees
    assert "outside U" in r.note and "meets D" in r.note and "item 3" in r.note
