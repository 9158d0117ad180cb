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
