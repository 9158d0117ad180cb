"""ssmc.certify: interval enclosures (cross-checked against mpmath.iv and point values), the
c4 enclosures of both examples, refutations at verified points, a needle of D through dX, the
README's own system, and the refusals of bad budgets."""
from fractions import Fraction

import mpmath
import numpy as np
import pytest
import sympy as sp
from mpmath import iv

import ssmc
from ssmc import certify
from ssmc.errors import SSMCError

x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)


def _fp_env():
    import ctypes
    import ctypes.util
    import struct

    m = ctypes.CDLL(ctypes.util.find_library("m"))
    buf = ctypes.create_string_buffer(256)
    m.fegetenv(buf)
    # the control bits only: MXCSR's low six bits are exception flags any computation may raise
    return struct.unpack_from("<H", buf.raw, 0)[0], struct.unpack_from("<I", buf.raw, 28)[0] & ~0x3F


@pytest.fixture(autouse=True)
def _the_floating_point_environment_is_left_alone():
    """Every test here leaves the process's floating-point environment (rounding mode, x87
    precision, the SSE control register) as it found it: codac changes it, ssmc.certify restores
    it.  (glibc x86-64's fenv_t layout: the x87 control word first, MXCSR at byte 28.)"""
    before = _fp_env()
    yield
    assert _fp_env() == before


def _iv_eval(e, env):
    """mpmath.iv's enclosure of a sympy expression (an independent evaluator for the cross-check)."""
    if e in env:
        return env[e]
    if e.is_Integer:
        return iv.mpf(int(e))
    if e.is_Rational:
        return iv.mpf(int(e.p)) / int(e.q)
    if e is sp.pi:
        return iv.pi
    if e.is_Add:
        out = iv.mpf(0)
        for a in e.args:
            out = out + _iv_eval(a, env)
        return out
    if e.is_Mul:
        out = iv.mpf(1)
        for a in e.args:
            out = out * _iv_eval(a, env)
        return out
    if e.is_Pow:
        b = _iv_eval(e.base, env)
        if e.exp == sp.Rational(1, 2):
            return iv.sqrt(b)
        assert e.exp.is_Integer
        k = int(e.exp)
        return b ** k if k > 0 else 1 / b ** (-k)
    a = _iv_eval(e.args[0], env)
    if isinstance(e, sp.exp):
        return iv.exp(a)
    if isinstance(e, sp.log):
        return iv.log(a)
    if isinstance(e, sp.sin):
        return iv.sin(a)
    if isinstance(e, sp.cos):
        return iv.cos(a)
    if isinstance(e, sp.Abs):
        return abs(a)
    if isinstance(e, sp.tanh):          # mpmath.iv has no tanh: 1 - 2 / (exp(2a) + 1)
        return 1 - 2 / (iv.exp(2 * a) + 1)
    raise AssertionError(f"no iv rule for {e}")


EXPRS = [
    1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2) - 4,
    (sp.Rational(4, 5) + sp.Rational(1, 5) * sp.exp(-100 * sp.Abs(x2))) * sp.tanh(10 * x2) + x2,
    sp.exp(-(1 / (1 - (x1 - 2) ** 2))) * sp.sin(x1 * x2) + sp.cos(3 * x2) ** 3,
    sp.sqrt(x1 ** 2 + x2 ** 2) + sp.log(x1) - sp.pi * x2 / 7,
]


@pytest.mark.parametrize("k", range(len(EXPRS)))
def test_codac_enclosures_agree_with_mpmath_iv_and_contain_point_values(k):
    e = EXPRS[k]
    fun = certify.interval_function([e], (x1, x2))
    num = sp.lambdify((x1, x2), e, "math")
    rng = np.random.default_rng(k)
    for _ in range(40):
        c = np.array([rng.uniform(1.2, 2.8), rng.uniform(-0.8, 0.8)])
        w = rng.uniform(1e-6, 1e-2, size=2)
        box = [(c[0] - w[0], c[0] + w[0]), (c[1] - w[1], c[1] + w[1])]
        enc = fun(box)[0]
        ref = _iv_eval(e, {x1: iv.mpf(list(box[0])), x2: iv.mpf(list(box[1]))})
        # both enclose the same range: they overlap, codac holds mpmath's midpoint, and neither is
        # much wider than the other (no gross overestimation on a small box)
        assert enc.lb() <= float(ref.b) and float(ref.a) <= enc.ub()
        assert enc.lb() <= float(ref.mid) <= enc.ub()
        with certify.interval_mode():              # codac's diam sets the rounding mode
            diam = enc.diam()
        assert diam <= 4 * float(ref.delta) + 1e-12
        for _ in range(5):                         # float values at points of the box
            p = [rng.uniform(*box[0]), rng.uniform(*box[1])]
            assert enc.lb() <= num(*p) <= enc.ub()


def test_exact_numbers_become_intervals_holding_the_exact_value():
    third = certify.exact_interval(sp.Rational(1, 3))
    assert third.ub() > third.lb() and Fraction(third.lb()) < Fraction(1, 3) < Fraction(third.ub())
    pi = certify.exact_interval(sp.pi)
    with mpmath.workdps(50):
        assert pi.ub() > pi.lb() and mpmath.mpf(pi.lb()) < mpmath.pi < mpmath.mpf(pi.ub())
        e4 = certify.exact_interval(sp.exp(-4))
        assert mpmath.mpf(e4.lb()) < mpmath.exp(-4) < mpmath.mpf(e4.ub())
        r2 = certify.exact_interval(sp.sqrt(2) + sp.pi / 2)
        assert mpmath.mpf(r2.lb()) < mpmath.sqrt(2) + mpmath.pi / 2 < mpmath.mpf(r2.ub())
    # the generated code holds no float literal: every constant is an interval kept aside
    fun = certify.interval_function([sp.pi * x1 + sp.Rational(1, 3)], (x1,))
    assert "3.14" not in fun.source and "0.333" not in fun.source
    with pytest.raises(SSMCError, match="not a state"):
        certify.interval_function([x1 + x2], (x1,))
    with pytest.raises(SSMCError, match="cannot enclose"):
        certify.interval_function([sp.Piecewise((x1, x1 > 0), (0, True))], (x1,))


@pytest.mark.parametrize("name, tol", [("example2", 1e-6), ("example3", 1e-3)])
def test_c4_enclosure_holds_the_optimisers_value(name, tol):
    """Example 2: c4 in [1.400680, 1.400681] (width <= 1e-6); Example 3: in [5.628263, 5.629264]
    (width <= 1e-3), then [5.6292633595, 5.6292633596] by the Krawczyk test: the book's erratum
    c4 = 5.629..., not 8.74."""
    m = ssmc.examples.get(name).manifold
    cbf = m.energy.cbf
    states = tuple(m.states)
    _, R = certify.certify_D_inside_X(cbf.unsafe.level, states, m.region.bounds, seconds=5)
    k = m.energy.constants()
    x4, ctr = np.asarray(k.c4_argmin), np.asarray(cbf.unsafe.center)
    cert = certify.enclose_minimum(sum(s ** 2 for s in states), states, R, where=[cbf.unsafe.level],
                                   feasible=[x4 + 1e-9 * (ctr - x4)], tol=tol, seconds=20)
    L, U = cert.enclosure
    assert cert.status == "proved" and U - L <= tol
    # the optimiser's value (an upper bound from a feasible point) is above the certified lower
    # bound and within the tolerance of it
    assert L - 1e-9 <= k.c4 <= L + tol + 1e-9       # SLSQP's point is on dD to 1e-9 only
    assert L <= U and U >= k.c4 - 1e-9
    assert {"example2": 1.4006, "example3": 5.628}[name] < L < {"example2": 1.4007, "example3": 5.6293}[name]
    # the Krawczyk test: one KKT point in a box around the optimiser's holds every live box that
    # may hold the minimiser, so c4 is its ||x||^2, to rounding
    tight = certify.tighten_c4(cert, cbf.unsafe.level, states, x4, seconds=20)
    lo, hi = tight.enclosure
    assert L <= lo <= hi <= U
    if name == "example3":
        assert "Krawczyk" in tight.how and hi - lo < 1e-10 and abs(k.c4 - lo) < 1e-9
    kr = certify.krawczyk_kkt(cbf.unsafe.level, states, x4, 1e-3)
    assert kr is not None and kr["value"].lb() <= k.c4 + 1e-9 and k.c4 - 1e-9 <= kr["value"].ub()


def _verify_refuted(cert, expr, states, where=(), strict=True):
    """The refuting point, evaluated again on the degenerate box: the negation holds there."""
    assert cert.status == "refuted" and cert.point is not None
    vals = certify.interval_function([expr, *where], states)([(v, v) for v in cert.point])
    assert (vals[0].ub() <= 0) if strict else (vals[0].ub() < 0)
    assert all(w.ub() < 0 for w in vals[1:])


def test_refuted_comes_with_a_verified_point():
    # a broken design: Example 2 with kappa = -5, far below -c1 c4: W0 <= 0 inside D (item 1)
    m = ssmc.examples.example2(kappa=-5).manifold
    d = m.energy.cbf.unsafe.level
    W = m.energy.split.inner
    cert = certify.prove(W, tuple(m.states), m.region.bounds, where=[d], set_name="D", seconds=5)
    _verify_refuted(cert, W, tuple(m.states), [d])
    # a barrier/CLF pair violating CBF (i): B = d (positive outside D, not inside)
    cert = certify.prove(d, (x1, x2), [(1, 3), (-1, 1)], where=[d + sp.Rational(1, 100)], seconds=5)
    _verify_refuted(cert, d, (x1, x2), [d + sp.Rational(1, 100)])
    # and a statement that holds is proved, never refuted
    ok = certify.prove(x1 ** 2 + x2 ** 2 - 1, (x1, x2), [(1.5, 3), (-1, 1)], seconds=5)
    assert ok.status == "proved" and ok.bound > 0


def test_a_needle_of_D_through_dX_is_caught():
    # D: a disc of radius 1/2 about (2, 0) with a needle of width ~0.003 along x2 = 0 that reaches
    # both faces x1 = 1 and x1 = 3 of X = (1, 3) x (-1, 1); a 41-per-axis sample passes beside it
    needle = (x1 - 2) ** 2 + x2 ** 2 - sp.Rational(1, 4) - 3 * sp.exp(-(x2 / sp.Rational(3, 1000)) ** 2)
    grid = np.linspace(-1, 1, 42)[1:-1]                 # a sample of the face x1 = 1 misses the needle
    assert np.all(1 + grid ** 2 - 0.25 - 3 * np.exp(-(grid / 0.003) ** 2) > 0)
    cert, box = certify.certify_D_inside_X(needle, (x1, x2), [(1, 3), (-1, 1)], seconds=10)
    _verify_refuted(cert, needle, (x1, x2), strict=False)
    p = cert.point
    assert abs(p[1]) < 0.01 and (p[0] < 1.05 or p[0] > 2.95)         # in the collar, on the needle
    # without the needle the same statement is proved (the symbolic reduction: a box inside X)
    disc = (x1 - 2) ** 2 + x2 ** 2 - sp.Rational(1, 4)
    cert, box = certify.certify_D_inside_X(disc, (x1, x2), [(1, 3), (-1, 1)], seconds=10)
    assert cert.status == "proved" and "symbolically" in cert.how


def test_the_readme_system_is_certified():
    """The README's own 2-D system (f = (x2, 0), g = (0, 1), the barrier of Example 2, lambda and
    kappa from the construction, F = eta): D inside X, c4 (to 1e-6), c3, the lambda bound,
    CBF (i) and (ii), Assumption 1 items 2 and 3 are proved; item 1 is proved on D away from dD
    ({d <= -1e-3}: the construction's kappa = -c1 c4 leaves c1 L + kappa at zero margin, so the
    closed form does not cover dD's neighbourhood); g0 outside F is refuted: det g0 has a verified zero in X minus F (W0 <= -eta),
    where the sampled row of check_design finds zeros as well."""
    system = ssmc.UncertainSystem((x1, x2), f=[x2, 0], g=[[0], [1]], delta=[sp.sin(ssmc.t)], rho=1)
    X = ssmc.Region.box((x1, x2), [(1, 3), (-1, 1)])
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    cbf = ssmc.ControlBarrierFunction((x1, x2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    energy = ssmc.EnergyFunction(system, x1 ** 2 + x1 * x2 + x2 ** 2, cbf)
    manifold = ssmc.SafeManifold(energy, F="eta")
    res = certify.certify_design(manifold, 12)
    for key in ("D inside X", "c4", "c3", "lambda bound", "CBF (i)", "CBF (ii)", "Assumption 1, item 1",
                "Assumption 1, item 2", "Assumption 1, item 3"):
        assert res[key].status == "proved", (key, str(res[key]))
    # kappa = -c1 c4 with the optimiser's c4, which lies within 1e-9 of the certified bound L on
    # either side depending on the machine's last bits: with c1 L + kappa > 0 the closed form
    # proves item 1 on all of D, else the branch and bound proves it away from dD
    item1 = res["Assumption 1, item 1"]
    assert item1.statement in ("W0 > 0 on D", "W0 > 0 on D away from dD (on d <= -0.001)"), item1.statement
    assert ("closed form" in item1.how) == (item1.statement == "W0 > 0 on D")
    L, U = res["c4"].enclosure
    # the optimiser's point is on dD only to its constraint tolerance (1e-9): its value may lie
    # below the certified lower bound by rounding (1e-13 here), never by more
    assert U - L <= 1e-6 and L - 1e-9 <= energy.constants().c4 <= U + 1e-9
    # det g0 vanishes in X minus F = {W0 <= -eta}: a verified zero (the sampled row finds them too)
    _verify_zero(res["g0 non-singular"], manifold)


def _verify_zero(cert, m):
    """A refuted ``det g0 != 0`` of a one-input design: opposite signs of ``det g0`` verified at the
    two ends of the segment, and the segment's box inside ``X minus F = {W0 <= -eta}``."""
    assert cert.status == "refuted" and cert.segment is not None
    f = certify.interval_function([m.g0.inner[0, 0], m.energy.split.inner + m.eta], tuple(m.states))
    p, q = cert.segment
    a, b = f([(v, v) for v in p])[0], f([(v, v) for v in q])[0]
    assert (a.ub() < 0 < b.lb()) or (b.ub() < 0 < a.lb())
    assert f([(min(u, v), max(u, v)) for u, v in zip(p, q)])[1].ub() < 0
    assert all(1 < v < 3 for v in (p[0], q[0])) and all(-1 < v < 1 for v in (p[1], q[1]))


@pytest.mark.filterwarnings("ignore:The balance properties of Sobol")
def test_example2_certified_and_its_table():
    """Example 2 within 20 s: D inside X, c4 (to 1e-6), CBF (i) and (ii), Assumption 1 items 1-3 proved; g0
    refuted outside F (a zero of det g0 in X minus F = {W0 <= -eta}, as the sampled row finds)."""
    m = ssmc.examples.get("example2").manifold
    res = certify.certify_design(m, 20)
    for key in ("D inside X", "c4", "CBF (i)", "CBF (ii)", "Assumption 1, item 1", "Assumption 1, item 2",
                "Assumption 1, item 3", "lambda bound"):
        assert res[key].status == "proved", (key, str(res[key]))
    # the paper's kappa = -0.7 leaves c1 L + kappa = 3.4e-4 > 0: item 1 on all of D, in closed form
    assert res["Assumption 1, item 1"].how.startswith("proved in closed form on all of D")
    assert res["CBF (i)"].how.startswith("proved symbolically on all of D")
    L, U = res["c4"].enclosure
    assert U - L <= 1e-6
    _verify_zero(res["g0 non-singular"], m)
    # the table: the certified rows say how, the others keep theirs
    rows = ssmc.check_design(m, budget=20000, certify=True, certify_budget=20)
    how = {r.name.split(":")[0]: r for r in rows}
    for name in ("CBF (i)", "CBF (ii)", "c4 = min ||x||^2 on dD", "Assumption 1, item 2", "Assumption 1, item 3"):
        assert how[name].how.startswith("proved") and how[name].holds is True, (name, how[name].how)
    assert how["g0 non-singular outside F"].how.startswith("refuted") and how["g0 non-singular outside F"].holds is False
    assert how["g0 non-singular outside F"].where.startswith("at x = (")
    assert any(r.name.startswith("D inside X") and r.holds is True for r in rows)
    for r in rows:
        first = r.how.split(" ", 1)[0]
        assert first in ("proved", "refuted", "undecided", "sampled", "optimised", "at", "closed"), r.how
    # without certify the table is the sampled one, row for row
    plain = ssmc.check_design(m, budget=20000)
    assert [r.name for r in plain] == [r.name for r in rows[:len(plain)]]
    assert not any(r.how.split(" ", 1)[0] in ("proved", "refuted", "undecided") for r in plain)


def test_pole_aware_enclosures_contain_point_values_next_to_dX():
    # det g0 of Example 2 inside X: the barrier's second derivatives, with poles on dX
    m = ssmc.examples.get("example2").manifold
    states = tuple(m.states)
    det = m.g0.inner[0, 0]
    fun = certify.pole_aware_function([det], states, m.energy.cbf.unsafe.level, m.region.bounds)
    assert fun is not None
    plain = certify.interval_function([det], states)
    touching = [(2.9, 3.0), (0.95, 1.0)]                     # a box on the corner of X
    a, b = fun(touching)[0], plain(touching)[0]
    assert np.isfinite(a.ub() - a.lb()) and not np.isfinite(b.ub() - b.lb())
    num = sp.lambdify(states, det, "math")
    rng = np.random.default_rng(7)
    for _ in range(300):
        c = [rng.uniform(1.0, 3.0), rng.uniform(-1.0, 1.0)]
        w = rng.uniform(1e-6, 3e-2, size=2)
        box = [(max(1.0, c[0] - w[0]), min(3.0, c[0] + w[0])), (max(-1.0, c[1] - w[1]), min(1.0, c[1] + w[1]))]
        enc = fun(box)[0]
        assert np.isfinite(enc.lb()) and np.isfinite(enc.ub())
        for _ in range(3):
            p = [rng.uniform(*box[0]), rng.uniform(*box[1])]
            if 1 < p[0] < 3 and -1 < p[1] < 1:
                v = num(*p)
                assert enc.lb() <= v <= enc.ub(), (box, p, v, enc)


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf"), "10", True, None])
def test_bad_budgets_are_refused(bad):
    with pytest.raises(SSMCError, match="seconds|boxes"):
        certify.check_budget("certify_design: seconds", bad)
    m = ssmc.examples.get("example2").manifold
    with pytest.raises(SSMCError, match="certify_design: seconds"):
        certify.certify_design(m, bad)
    with pytest.raises(SSMCError, match="prove: seconds"):
        certify.prove(x1, (x1,), [(1, 2)], seconds=bad)


def test_check_design_refuses_bad_certify_arguments():
    m = ssmc.examples.get("example2").manifold
    with pytest.raises(SSMCError, match="certify must be True or False"):
        ssmc.check_design(m, certify="yes")
    with pytest.raises(SSMCError, match="pass certify=True"):
        ssmc.check_design(m, certify_budget=5)
    with pytest.raises(SSMCError, match="certify_budget"):
        ssmc.check_design(m, certify=True, certify_budget=float("nan"))


def test_outward_printing_rounds_down_then_up():
    assert certify.outward(1.40067954, 1.40068051) == "[1.400679, 1.400681]"
    assert certify.outward(-1.40068051, -1.40067954) == "[-1.400681, -1.400679]"
    assert certify.outward(2.0, 2.0) == "[2, 2]"
    assert certify.outward(-1.23456789e-17, 4.9e-14, 6) == "[-1.23457e-17, 4.90000e-14]"


ROUNDING_SCRIPT = r'''
import ctypes, ctypes.util, json, warnings
import sympy as sp
import ssmc
from ssmc import certify, examples
from ssmc.errors import SSMCWarning

libm = ctypes.CDLL(ctypes.util.find_library("m"))
warnings.simplefilter("ignore", SSMCWarning)
ex = examples.get("example2")

def run():
    ctrl = ssmc.RobustController(ex.default_transient((3.5, 1.5)), ex.q, gamma=ex.gamma)
    s = ssmc.simulate(ex.manifold, ctrl, (3.5, 1.5), 0.5).summary
    return [repr(s.min_barrier_margin), repr(s.final_norm), repr(0.1 + 0.2 / 3.0)]

x = sp.symbols("x", real=True)
before, mode0 = run(), libm.fegetround()
third = certify.interval_function([sp.Integer(1) / (3 * x)], (x,))([(1.0, 1.0)])[0]
cert = certify.prove(x ** 2 + 1, (x,), [(-1.0, 1.0)], above=0.5)
mode1 = libm.fegetround()
after = run()
import codac                      # already imported: codac's own import does not run again
print(json.dumps({"same": before == after, "modes": [mode0, mode1], "width": third.ub() - third.lb(),
                  "status": cert.status}))
'''


def test_certification_leaves_the_rounding_mode_and_other_results_alone():
    """codac sets the processor's rounding mode upward when imported and leaves it so; through
    ssmc.certify it runs in that mode and the caller's is restored: in a fresh process a run is
    bit for bit the same before and after a certification, and 1/3 is still enclosed outward."""
    import json
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", ROUNDING_SCRIPT], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["modes"][0] == out["modes"][1] and out["same"] is True
    assert out["width"] > 0 and out["status"] == "proved"
    # the hazard is real: a bare import of codac changes the mode
    q = subprocess.run([sys.executable, "-c", "import ctypes, ctypes.util; m = ctypes.CDLL(ctypes.util.find_library('m'));"
                        " a = m.fegetround(); import codac; print(a, m.fegetround())"],
                       capture_output=True, text=True, timeout=120)
    a, b = map(int, q.stdout.split())
    assert a != b


@pytest.mark.filterwarnings("ignore:The balance properties of Sobol")
def test_a_box_budget_gives_the_same_certificates_whatever_the_time():
    """With max_boxes, every statement gets a fixed share of the boxes, not a share of the time
    left: two certifications of Example 2 with a generous time agree box for box; in Example 3 a
    budget of 1 000 boxes (500 for c4, which needs about 77 000) leaves c4 undecided and says the
    budget ran out, as a slow machine would leave it too."""
    m = ssmc.examples.get("example2").manifold
    a = certify.certify_design(m, 600, max_boxes=50000)
    b = certify.certify_design(m, 600, max_boxes=50000)
    assert {k: (c.status, c.boxes, c.enclosure) for k, c in a.items()} == \
        {k: (c.status, c.boxes, c.enclosure) for k, c in b.items()}
    assert a["c4"].status == "proved" and a["g0 non-singular"].status == "refuted"
    # CBF (i)'s cross-check gets 20 % of the boxes, and uses them all when it is not decided
    assert a["CBF (i)"].status == "proved" and a["CBF (i)"].boxes <= 10000
    small = certify.certify_design(ssmc.examples.get("example3").manifold, 600, max_boxes=1000)
    assert small["c4"].status == "undecided" and "budget ran out" in small["c4"].how, small["c4"].how
    assert 500 <= small["c4"].boxes < 500 + 8          # the last box popped is split into 2^3


@pytest.mark.parametrize("bad", [0, -1, 2.5, float("nan"), "10", True])
def test_a_bad_box_budget_is_refused(bad):
    m = ssmc.examples.get("example2").manifold
    with pytest.raises(SSMCError, match="certify_design: max_boxes"):
        certify.certify_design(m, 10, max_boxes=bad)


@pytest.mark.filterwarnings("ignore:The balance properties of Sobol")
def test_example3_at_the_chapters_box_budget_proves_the_errata():
    """Chapter 13's budget (200 000 boxes): c4 = 5.6292633596 (the paper's 8.74 is wrong), so the
    paper's lambda = 487.5263 is below the bound (c2 c3 - c1 c4) / eps = 518.129 (refuted), and
    item 1 of Assumption 1 fails at a point of D where W0 < 0 (checked again here in floats);
    |det g0| >= 0.0964 outside X is proved."""
    m = ssmc.examples.get("example3").manifold
    res = certify.certify_design(m, 600, max_boxes=200_000)
    L, U = res["c4"].enclosure
    assert res["c4"].status == "proved" and 5.6292633595 < L <= U < 5.6292633596
    lam = res["lambda bound"]
    assert lam.status == "refuted" and 518.12 < lam.enclosure[0] <= lam.enclosure[1] < 518.14
    assert float(m.energy.lam) == pytest.approx(487.5263)
    item1 = res["Assumption 1, item 1"]
    assert item1.status == "refuted"
    states = tuple(m.states)
    W0 = sp.lambdify(states, m.energy.split.inner, "math")(*item1.point)
    d = sp.lambdify(states, m.energy.cbf.unsafe.level, "math")(*item1.point)
    assert d < 0 and W0 < -2
    g0 = res["g0 non-singular"]
    assert g0.status == "proved" and g0.bound > 0.09
    assert res["D inside X"].status == res["CBF (ii)"].status == "proved"


@pytest.mark.parametrize("expr, x0, kind", [
    (x1 ** 2 + x1 * x2 + x2 ** 2, (1e-3, -2e-3), "minimum"),
    (-(x1 ** 2) - 2 * x2 ** 2 + x1 * x2, (2e-3, 1e-3), "maximum"),
    (x1 ** 2 - x2 ** 2, (1e-3, 1e-3), "saddle"),
    # positive diagonal, indefinite: a negative 2 x 2 minor proves the saddle
    (x1 ** 2 + x2 ** 2 + x3 ** 2 + 4 * x1 * x2, (1e-3, 1e-3, 1e-3), "saddle"),
    (x1 ** 2 + sp.exp(x2) - x2, (0.01, 0.02), "minimum"),
])
def test_krawczyk_verifies_a_critical_point_and_its_kind(expr, x0, kind):
    states = (x1, x2, x3)[:len(x0)]
    kr = certify.krawczyk_critical(expr, states, x0)
    assert kr is not None and kr["kind"] == kind
    with certify.interval_mode():
        assert all(K.lb() <= 0 <= K.ub() and K.diam() < 2e-6 for K in kr["K"])   # the critical point is 0


def test_a_degenerate_critical_point_is_not_verified():
    # x1^4 + x2^2: the Hessian is singular at the origin, so the Krawczyk test cannot isolate it
    kr = certify.krawczyk_critical(x1 ** 4 + x2 ** 2, (x1, x2), (1e-3, 1e-3))
    assert kr is None or kr["kind"] is None


@pytest.mark.filterwarnings("ignore:The balance properties of Sobol")
def test_a_spurious_minimum_is_refuted_and_the_examples_saddles_verified():
    """A single integrator round a disc obstacle has a spurious local minimum of W0 behind it (the
    sampled check fails there): the Krawczyk test verifies it, which refutes "no spurious local
    minimum".  Example 2's one saddle is verified, which leaves the statement undecided: nothing
    excludes other critical points."""
    S = (x1, x2)
    h = 1 / (1 - ((x1 + 2.5) / 1.5) ** 2) + 1 / (1 - (x2 / 1.5) ** 2)
    cbf = ssmc.ControlBarrierFunction(S, sp.exp(-h) - sp.exp(-4), ssmc.Region.box(S, ((-4, -1), (-1.5, 1.5))),
                                      eps=sp.exp(-4), unsafe_level=h - 4)
    system = ssmc.UncertainSystem(S, f=[0, 0], g=[[1, 0], [0, 1]], delta=[sp.sin(ssmc.t) / 2, 0], rho=1)
    m = ssmc.SafeManifold(ssmc.EnergyFunction(system, x1 ** 2 + x2 ** 2, cbf), F="X")
    res = certify.certify_design(m, 60, max_boxes=20000)["no spurious local minimum of W0"]
    assert res.status == "refuted" and "a minimum" in res.how
    assert abs(res.point[0] + 3.9088) < 2e-3 and abs(res.point[1]) < 1e-6
    ex2 = certify.certify_design(ssmc.examples.get("example2").manifold, 60, max_boxes=20000)
    crit = ex2["no spurious local minimum of W0"]
    assert crit.status == "undecided" and "1 of them verified" in crit.how
    assert crit.notes[0].startswith("saddle at x = (2.887")
