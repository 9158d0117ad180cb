"""The digits rule of :mod:`ssmc.digits`, and the book's use of it.

* the rule: digits that survive the widened range, never padded; integers exact only when they
  do not vary; ranges when fewer than 2 digits hold; verdicts that vary are "sensitive";
* the perturbation: relative 1e-12, reproducible per seed, the identity when off;
* the book: no ``{glue:text}`` role carries a numeric format spec (the glued text is the shown
  text), and every glued number has its entry in ``ssmc/book/digits.json``.
"""
from __future__ import annotations

import glob
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from ssmc import digits
from ssmc.digits import Spread, format_sig, portable_digits, shown
from ssmc.errors import SSMCError

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- the rule
@pytest.mark.parametrize("v, d, text", [
    (2.4980915053, 6, "2.49809"),      # chapter 5's t_f: rounded, not padded (was "2.498090")
    (2.5, 6, "2.5"),                   # trailing zeros are never printed
    (1.1835034, 6, "1.1835"),          # 2 - sqrt(2/3): "1.18350" would pad a zero
    (132668, 2, "1.3·10⁵"),            # no insignificant zeros: "130000" would claim 6 digits
    (132668, 6, "132668"),
    (1000.0, 6, "1000"),
    (2.3e-6, 3, "2.3·10⁻⁶"),
    (0.000123456, 3, "0.000123"),
    (-0.5540594, 4, "-0.5541"),
    (0.0, 6, "0"),
])
def test_format_sig(v, d, text):
    assert format_sig(v, d) == text


def test_format_sig_nonfinite():
    assert [format_sig(x, 4) for x in (math.inf, -math.inf, math.nan)] == ["inf", "-inf", "nan"]


def test_every_point_of_the_widened_range_prints_the_same():
    rng = np.random.default_rng(7)
    for _ in range(300):
        v = float(rng.uniform(-1, 1) * 10.0 ** rng.integers(-6, 7))
        width = abs(v) * 10.0 ** rng.uniform(-13, -1)
        sp = Spread(v - width * rng.uniform(), v + width * rng.uniform(), 9)
        d = portable_digits(sp)
        lo, hi = sp.widened()
        if d == 0:
            continue
        texts = {format_sig(x, d) for x in np.linspace(lo, hi, 41)}
        assert len(texts) == 1, (sp, d, texts)
        # and it is the largest such count (below the presentation limit)
        if d < digits.MAX_DIGITS:
            assert format_sig(lo, d + 1) != format_sig(hi, d + 1)


def test_widening_is_ten_times_the_range_and_at_least_rel():
    lo, hi = Spread(1.0, 1.0 + 1e-6).widened()
    assert lo == pytest.approx(1.0 - 1e-5, rel=0, abs=1e-15)
    assert hi == pytest.approx(1.0 + 1e-6 + 1e-5, rel=0, abs=1e-15)
    lo, hi = Spread(3.0, 3.0).widened()
    assert hi - lo == pytest.approx(2 * 3e-12, rel=1e-9)


def test_a_sensitive_number_prints_as_an_outward_range():
    # the Filippov margin of the issue: 0.1316876754 and 0.1316866882 under 1e-12 perturbations
    sp = Spread(0.1316866882, 0.1316876754, 8)
    # widened by 10 x 9.9e-7 on each side: [0.1316768, 0.1316976] holds 4 digits
    assert shown(0.1316870000, sp) == "0.1317"
    # fewer than two digits hold: the range the runs gave, rounded outward at its width's digit
    sp = Spread(0.14784, 0.14993, 8)
    assert shown(0.148, sp) == "between 0.147 and 0.150"
    for lo, hi in [(0.0117, 0.02), (-0.7279, -0.7191), (1.0, 3.0), (3.1e-9, 3.6e-9), (-2.3e4, 2.5e5)]:
        text = shown(lo, Spread(lo, hi, 8))
        a, b = (float(x.replace("·10", "e").translate(str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")))
                for x in text[len("between "):].split(" and "))
        assert a <= lo and b >= hi and (b - a) <= 3 * (hi - lo) + 1e-300, (lo, hi, text)


def test_integers_exact_only_when_they_do_not_vary():
    assert shown(150000, Spread(150000, 150000, 17), integer=True) == "150000"
    varying = shown(132668, Spread(131876, 132668, 17), integer=True)
    assert varying.startswith("about ") or varying.startswith("between "), varying
    assert "132668" not in varying


def test_a_value_outside_its_study_range_is_refused():
    with pytest.raises(SSMCError, match="outside the range"):
        shown(0.2, Spread(0.1, 0.1000001, 8))


def test_sensitive_text():
    assert digits.sensitive_text(["unsafe", "safe"]) == "sensitive: both safe and unsafe occur under 1e-12 perturbations"
    with pytest.raises(SSMCError):
        digits.sensitive_text(["safe", "safe"])
    # more than two: never a count; a phrase whose numbers vary prints their ranges
    assert digits.sensitive_text(["enters X at t = 0.6119 s", "enters X at t = 0.6128 s", "enters X at t = 0.6121 s"]) \
        == "sensitive: enters X at t = [0.6119, 0.6128] s under 1e-12 perturbations"
    assert digits.sensitive_text(["from (2, 1): 4.72; (2.5, 1.25): 5.76", "from (2, 1): 5.64; (2.5, 1.25): 5.76",
                                  "from (2, 1): 10.1; (2.5, 1.25): 5.69"]) == \
        "sensitive: from (2, 1): [4.72, 10.1]; (2.5, 1.25): [5.69, 5.76] under 1e-12 perturbations"
    assert digits.sensitive_text(["safe", "unsafe", "stopped"]) == \
        "sensitive: safe, stopped and unsafe occur under 1e-12 perturbations"
    many = digits.sensitive_text([f"{i} x{'y' * (i % 2)}" for i in range(9)])
    assert many.startswith("sensitive: 0 x, 1 xy, 2 x, 3 xy, 4 x, … and 8 x occur") and "9" not in many
    assert digits.sensitive_text(["$(2, 1)$ and $(2.5, 1.25)$", "$(2.5, 1.25)$"]) == \
        "sensitive: both “$(2, 1)$ and $(2.5, 1.25)$” and “$(2.5, 1.25)$” occur under 1e-12 perturbations"
    assert digits.sensitive_text(["safe, 0.02", "unsafe, 0.03 s", "unsafe, 0.08 s"]) == \
        "sensitive: safe, 0.02; unsafe, 0.03 s and unsafe, 0.08 s occur under 1e-12 perturbations"


# --------------------------------------------------------------------------- the perturbation
def test_perturbation_is_relative_1e12_reproducible_and_off_by_default():
    x = np.array([3.5, 1.5, -2.0, 0.0])
    assert np.array_equal(digits.perturbed(x), x)
    with digits.perturbation(5):
        a = digits.perturbed(x)
        a2 = digits.perturbed(x)
    with digits.perturbation(5):
        b = digits.perturbed(x)
    assert np.array_equal(a, b)                       # the same seed, the same perturbation
    assert not np.array_equal(a, a2)                  # each call draws afresh
    rel = np.abs(a - x) / np.where(x == 0, 1.0, np.abs(x))
    assert np.all(rel <= digits.REL * (1 + 1e-3)) and np.any(a != x)
    assert a[3] == 0.0                                # zero stays zero (a relative perturbation)
    assert np.array_equal(digits.perturbed(x), x)     # off again after the block


@pytest.mark.slow
def test_the_continuous_solvers_start_from_the_perturbed_state(ex2):
    """The digits study perturbs the start of every continuous-time solution, as it does for
    ``simulate``: within 1e-12 of x0, and exactly x0 with no perturbation."""
    from ssmc import continuous, filippov, sliding
    from ssmc.control import RobustController

    x0 = np.array([2.5, 1.25])
    ctrl = RobustController(ex2.default_transient(tuple(x0)), ex2.q)
    runs = {
        "variable_step_run": lambda: continuous.variable_step_run(ex2.manifold, ctrl, x0, 1e-3, budget=200)["x"][0],
        "sliding_reference": lambda: sliding.sliding_reference(ex2.manifold, ex2.default_transient(tuple(x0)), x0,
                                                                   1e-3).sols[0].y[:, 0],
        "nominal_filippov": lambda: filippov.nominal_filippov(ex2, x0, 1e-3).x[0],
    }
    for name, start in runs.items():
        assert np.array_equal(start(), x0), name
        with digits.perturbation(11):
            s = start()
        assert not np.array_equal(s, x0) and np.all(np.abs(s - x0) <= 1.001e-12 * np.abs(x0)), name


def test_c4_holds_when_its_optimiser_starts_are_perturbed():
    """c4 (SLSQP from boundary samples, from the centre of D found by Nelder-Mead) is the same
    to 1e-12 when every start point is perturbed, and is the paper's 2 - sqrt(2/3) squared."""
    from ssmc import examples

    want = (2 - math.sqrt(2 / 3)) ** 2
    values = []
    for seed in (None, 3, 4):
        with digits.perturbation(seed):
            ex = examples.example2()                 # fresh: nothing cached from another run
            values.append(ex.energy.constants().c4)
    assert all(abs(v - want) <= 1e-12 * want for v in values), values


def test_perturbation_refuses_a_bad_seed(monkeypatch):
    with pytest.raises(SSMCError, match="seed"):
        with digits.perturbation("one"):
            pass


# --------------------------------------------------------------------------- the book
NOTEBOOKS = sorted(glob.glob(str(ROOT / "book" / "*.ipynb")))


def _markdown(nb):
    return "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")


def test_no_glue_text_role_has_a_format_spec():
    """A glued number is glued as the text the page shows: a format spec in the role would make
    myst-nb parse it back into a float and reformat (and pad) it."""
    bad = []
    for path in NOTEBOOKS:
        md = _markdown(json.load(open(path, encoding="utf-8")))
        bad += [f"{Path(path).name}: {m}" for m in re.findall(r"\{glue:text\}`[^`]*:[^`]*`", md)]
    assert not bad, bad


def _glued_numbers(nb):
    """The keys of the glued outputs stored in a notebook whose stored value is a Python number."""
    out = []
    for c in nb["cells"]:
        for o in c.get("outputs", []):
            meta = o.get("metadata", {}).get("scrapbook")
            if meta:
                text = o.get("data", {}).get("application/papermill.record/text/plain", "")
                if re.fullmatch(r"-?[0-9.e+-]+|nan|inf|-inf", text):
                    out.append(meta["name"])
    return out


def test_no_notebook_glues_a_float():
    """Stored glued values are strings (the shown text), never a float's repr."""
    bad = {Path(p).name: _glued_numbers(json.load(open(p, encoding="utf-8"))) for p in NOTEBOOKS}
    assert not any(bad.values()), {k: v for k, v in bad.items() if v}


def test_every_portable_image_exclusion_is_listed_in_the_guarantees_with_its_reason():
    from tests.nbval_strict import PORTABLE_IMAGE_EXCLUSIONS

    readme = (ROOT / "docs" / "guarantees.md").read_text(encoding="utf-8")
    section = readme.split("**Figures not compared byte for byte in the second environment**", 1)[1]
    section = section.split("\n\n", 2)[1]       # the list
    for name in PORTABLE_IMAGE_EXCLUSIONS:
        assert f"`{name}`" in section, name
    assert section.count("`fig") == len(PORTABLE_IMAGE_EXCLUSIONS)


def _study_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "dev" / "digits_study.py"
    spec = importlib.util.spec_from_file_location("digits_study_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_more_seeds_never_make_an_undefined_number_defined():
    """dev/digits_study.py adds a later study's runs to the committed entry: a number that was
    non-finite in some earlier run stays "undefined in some runs" when the new runs all have it,
    and two defined studies widen the range."""
    study = _study_script()
    undefined = {"kind": "float", "lo": None, "hi": None, "runs": 6, "values": ["0.9", "1.4", "nan"],
                 "text": "sensitive: undefined in some runs under 1e-12 perturbations"}
    defined = {"kind": "float", "base": 1.1, "lo": 1.1, "hi": 1.1, "runs": 4, "digits": 7, "text": "1.1"}
    for prev, new in ((undefined, defined), (defined, undefined)):
        e = study.accumulate(prev, new)
        assert e["lo"] is None and e["runs"] == 10 and "undefined in some runs" in e["text"]
        assert set(e["values"]) == {"0.9", "1.4", "nan", "1.1"}
    wider = study.accumulate(dict(defined, lo=1.0, hi=1.0, runs=2, base=1.0),
                             dict(defined, lo=1.2, hi=1.3, base=1.2))
    assert (wider["lo"], wider["hi"], wider["runs"]) == (1.0, 1.3, 6) and wider["text"].startswith("between")


def test_rounded_coordinates_have_no_negative_zero():
    # a KKT point's coordinate that is zero to rounding printed "-0.0" on one CPU, "0.0" on another
    got = digits.rounded([1.1835034, -1e-13], 6)
    assert got == [1.183503, 0.0] and math.copysign(1.0, got[1]) == 1.0
    assert digits.rounded(np.array([[-0.0, 2.5e-5], [-3.14159, 1.0]]), 4) == [[0.0, 0.0], [-3.1416, 1.0]]
    assert math.copysign(1.0, digits.rounded(-4e-9, 3)) == 1.0


def test_the_problem_numbers_are_perturbed_by_value_exponents_and_geometry_kept():
    """``perturbed_expr``: off by default; under a perturbation every number of ``f`` or of
    ``lambda`` moves by at most 1e-12 relative, one value gets one factor wherever it occurs,
    an exponent stays an integer and a number of a region or barrier stays exact."""
    import sympy as sp

    x, y = sp.symbols("x y", real=True)
    expr = sp.Rational(4, 5) * sp.tanh(10 * x) + 7 * y ** 2 + sp.Rational(4, 5) * y
    assert digits.perturbed_expr(expr) is expr
    from ssmc.systems import Region

    Region.box((x, y), [(7, 9), (-7, 7)])         # a region: its numbers are geometry, kept exact
    with digits.perturbation(21):
        p = digits.perturbed_expr(expr)
        p2 = digits.perturbed_expr([expr, sp.Matrix([[expr]])])
    pt = {x: 0.3, y: -1.7}
    exact, moved = float(expr.subs(pt)), float(p.subs(pt))
    assert moved != exact and abs(moved - exact) <= 3e-12 * abs(exact)
    nums = sorted(float(a) for a in p.atoms(sp.Number))
    assert any(abs(v - 0.8) < 1e-11 and v != 0.8 for v in nums)
    assert len([v for v in nums if abs(v - 0.8) < 1e-11]) == 1          # the two 4/5 got one factor
    assert 7.0 in nums and 2 in [int(e.exp) for e in p.atoms(sp.Pow)]  # geometry and exponent exact
    assert p2[0] == p and p2[1][0, 0] == p                               # a seed's factors are fixed


def test_a_perturbed_problem_is_one_problem_its_design_numbers_hold_to_1e9():
    """Example 2 built under a perturbation: lambda, kappa and the coefficients of f move, the
    geometry (X, B, D) does not, so the design stays valid and eta moves by about 1e-12; the
    transient alpha + alpha cos t + beta sin t keeps its zero at pi and t_f = 2 atan(-alpha/beta)
    moves within 1e-11; the generated loop is another module."""
    from ssmc import codegen, examples
    from ssmc.transient import TrigTransient

    base = examples.example2()
    with digits.perturbation(23):
        ex = examples.example2()
        key = codegen.model_key(ex.manifold)
        src = codegen.generate_source(ex.manifold)
        phi = TrigTransient.paper_family(alpha=3.7, beta=-1.3)    # (3 and 1 are numbers of X: exact)
        eta = float(ex.manifold.eta)
    eta0 = float(base.manifold.eta)
    assert eta != eta0 and abs(eta - eta0) <= 1e-9 * eta0
    assert key != codegen.model_key(base.manifold)
    assert "1000.0" not in src.replace("1000.00000000", "") and re.search(r"\b(999\.9999999|1000\.000000000)\d*", src)
    assert phi.a[0] == phi.b[0] != 3.7 and abs(phi.a[0] - 3.7) <= 4e-12
    assert phi.a[0] + phi.b[0] * math.cos(math.pi) == 0.0
    tf0 = TrigTransient.paper_family(alpha=3.7, beta=-1.3).tf
    assert phi.tf != tf0 and abs(phi.tf - tf0) <= 1e-11
    assert abs(tf0 - 2 * math.atan(3.7 / 1.3)) <= 1e-12    # the exact t_f of alpha = 3.7, beta = -1.3
    with digits.perturbation(23):                            # alpha = 3, a number of X, stays exact
        assert examples.example2().transients[(3.5, 1.5)].a[0] == 3.0


def test_every_figure_that_varies_under_perturbation_is_listed_in_the_guarantees():
    """The figures the digits study saw change under 1e-12 perturbations are not compared on
    another machine (tests/nbval_strict.py): docs/guarantees.md names each, with the reason."""
    from tests.nbval_strict import PORTABLE_IMAGE_EXCLUSIONS, perturbation_sensitive_figures

    readme = (ROOT / "docs" / "guarantees.md").read_text(encoding="utf-8")
    section = readme.split("**Figures whose pixels vary under 1e-12 perturbations.**", 1)[1].split("\n\n", 2)[1]
    names = {n for names in perturbation_sensitive_figures().values() for n in names}
    assert names, "the committed study lists no figure"
    for name in sorted(names - set(PORTABLE_IMAGE_EXCLUSIONS)):
        assert f"`{name}`" in section, name
    assert section.count("`fig") == len(names - set(PORTABLE_IMAGE_EXCLUSIONS))


def test_a_perturbed_run_starts_from_its_start_perturbed_once(ex2):
    """``simulate`` perturbs ``x0`` once, with the first draw of the seed, as the digits study
    assumed when it chose the printed digits."""
    from ssmc import NominalController, simulate

    x0 = np.array([2.0, 1.0])
    with digits.perturbation(7):
        expected = digits.perturbed(x0)
    with digits.perturbation(7):
        tr = simulate(ex2.manifold, NominalController(), x0, 0.01, step_check=False)
    assert not np.array_equal(expected, x0)
    assert np.array_equal(tr.x[0], expected)
