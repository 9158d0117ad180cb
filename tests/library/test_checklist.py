"""The one list of checks (ssmc.checklist) and its two views: the design table and a run's hypotheses."""
import pytest

from ssmc import checklist, checks, examples, hypotheses
from ssmc.checklist import CHECKS, OBTAINED, SCOPES
from ssmc.simulation import simulate


def test_every_entry_is_declared_whole():
    assert len({c.name for c in CHECKS}) == len(CHECKS)
    for c in CHECKS:
        assert c.scope in SCOPES and c.obtained and set(c.obtained) <= set(OBTAINED), c.name
        assert c.row is not None or c.record is not None, c.name
        assert (c.label is None) == (c.row is None), c.name            # a table row has its wording
        assert (c.statement is None) == (c.record is None), c.name     # and so has a run's record
        assert c.scope != "start" or "{x0}" in c.label, c.name
        assert c.replaces is None or c.replaces in {d.name for d in CHECKS if d.scope == "design"}, c.name


def _entry(name):
    return next(c for c in CHECKS if c.name == name)


@pytest.fixture(scope="module")
def example2():
    return examples.get("example2")


def test_the_table_is_the_list_in_order_and_says_how_each_row_was_obtained(example2):
    x0 = tuple(example2.initial_conditions[0])
    tab = checks.check_design(example2.manifold, {x0: example2.default_transient(x0)}, budget=20000)
    entries = [c for c in CHECKS if c.scope == "design" and c.row] + [c for c in CHECKS if c.scope == "start"]
    subject = checklist.Subject(example2.manifold, x0=x0)
    assert [r.name for r in tab] == [c.table_name(subject) for c in entries]
    for row, c in zip(tab, entries):
        assert row.how.startswith(c.obtained), (row.name, row.how)


def test_a_runs_records_are_the_list_in_order_and_say_how_each_was_obtained(example2):
    x0 = example2.initial_conditions[0]
    nominal = example2.controller("nominal")
    tr = simulate(example2.manifold, nominal, x0, 1.0, step_check=False)
    robust = example2.controller("robust", x0=x0)
    tr_robust = simulate(example2.manifold, robust, x0, 1.0, step_check=False)
    design = hypotheses.design_hypotheses(example2.manifold)
    start = hypotheses.run_hypotheses(example2.manifold, robust, x0, tr_robust)
    along = hypotheses.run_hypotheses(example2.manifold, nominal, x0, tr)
    assert [h.name for h in design] == [c.name for c in CHECKS if c.scope == "design" and c.record]
    assert [h.name for h in start] == ["P.1", "P.2", "P.3", "g0 non-singular along the run"]
    assert [h.name for h in along] == ["Assumption 1, item 4"]
    for h in design + start + along:
        c = _entry(h.name)
        assert h.statement == c.statement and h.how.startswith(c.obtained), (h.name, h.how)
    # item 4 along the nominal run replaces its grid reading (which fails here) among the failures
    assert not next(h for h in design if h.name == "Assumption 1, item 4 (grid)").holds
    failed = {h["name"] for h in hypotheses.failed_hypotheses(example2.manifold, nominal, x0, tr)}
    assert "Assumption 1, item 4 (grid)" not in failed
    assert "Assumption 1, item 4 (grid)" in {h["name"] for h in hypotheses.failed_hypotheses(
        example2.manifold, robust, x0, tr_robust)}


def test_a_failing_cbf_condition_ii_names_the_point_where_it_fails():
    # f = (x1, -x1), g = (0, 1) on Example 2's X and B: grad B . g = 0 on x2 = 0, and there, off D
    # (1 < x1 < 2 - sqrt(2/3)), grad B . f = -exp(-h) (dh/dx1) x1 > 0
    import re

    import numpy as np
    import sympy as sp

    import ssmc

    x1, x2 = sp.symbols("x1 x2", real=True)
    plant = ssmc.UncertainSystem((x1, x2), f=[x1, -x1], g=[[0], [1]], rho=1, eps=0, mu=0, name="bad drift")
    X = ssmc.Region.box((x1, x2), [(1, 3), (-1, 1)])
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    B = sp.exp(-h) - sp.exp(-4)
    cbf = ssmc.ControlBarrierFunction((x1, x2), B, X, eps=sp.exp(-4), unsafe_level=h - 4)
    energy = ssmc.EnergyFunction(plant, x1 ** 2 + x1 * x2 + x2 ** 2, cbf, lam=1000, kappa=-0.7)
    rows = {r.name: r for r in ssmc.check_design(ssmc.SafeManifold(energy, F="X"))}
    row = rows["CBF (ii): grad B . g = 0 => grad B . f <= 0"]
    assert row.holds is False and row.how.startswith("sampled (")
    m = re.fullmatch(r"grad B \. f > 0 at \(([-\d.e]+), ([-\d.e]+)\)", row.where)
    assert m, row.where
    p = {x1: float(m.group(1)), x2: float(m.group(2))}
    grad = sp.Matrix([B]).jacobian([x1, x2])
    assert abs(float((grad * plant.g).subs(p)[0])) < 1e-3 * float(grad.norm().subs(p))   # 4 digits of a zero
    assert float((grad * plant.f).subs(p)[0]) > 0
    assert 1 < p[x1] < 2 - np.sqrt(2 / 3) + 1e-3
    assert rows["CBF (i): B > 0 on D"].holds is True and rows["CBF (i): B > 0 on D"].where == ""
