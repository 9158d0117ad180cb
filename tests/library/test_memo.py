"""``ssmc.memo``: results kept on disk are what a fresh computation gives, and a bad file heals.

The check rows are computed afresh here once per test run (about 20-35 s) and compared with what
the disk holds: every other process of the suite and every notebook reads them back.
"""
from __future__ import annotations

import math

import pytest

from ssmc import digits, memo, paper
from ssmc.errors import SSMCError


@pytest.fixture(scope="module")
def rows_stored_fresh_and_after():
    before = memo.stored("paper.check_rows")    # what an earlier process stored, if anything
    fresh = paper.check_rows(cache=False)
    after = memo.stored("paper.check_rows")
    return before, [r.as_dict() for r in fresh], after


@pytest.mark.slow
def test_stored_check_rows_equal_a_fresh_computation(rows_stored_fresh_and_after):
    """Bit for bit, on this machine: the rows read back equal the rows just computed, with
    their types (a list of tuples stays one), and so does an entry stored by an earlier process."""
    before, fresh, after = rows_stored_fresh_and_after
    assert after == fresh
    assert [type(r["computed"]) for r in after] == [type(r["computed"]) for r in fresh]
    assert any(isinstance(r["computed"], list) and r["computed"] and isinstance(r["computed"][0], tuple)
               for r in after)
    if before is not None:
        assert before == fresh
    assert [r.as_dict() for r in paper.check_rows()] == fresh


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMC_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("SSMC_MEMO", raising=False)
    monkeypatch.delenv("SSMC_MEMO_DIR", raising=False)      # the results cache under this cache directory
    return tmp_path


def _counting(value):
    calls = []

    def compute():
        calls.append(1)
        return value
    return compute, calls


VALUE = [1.0, -0.0, math.inf, -math.inf, 2 ** 70, True, None, "π/2", (0.1, (2, "a")), [], {"k": [3.5e-300]}]


def test_a_value_comes_back_equal_and_is_computed_once(cache):
    compute, calls = _counting(VALUE)
    assert memo.cached("test.value", compute) == VALUE
    assert memo.cached("test.value", compute) == VALUE
    assert len(calls) == 1
    back = memo.stored("test.value")
    assert back == VALUE and isinstance(back[8], tuple) and isinstance(back[9], list)
    assert type(back[4]) is int and math.copysign(1.0, back[1]) == -1.0


def test_nan_comes_back_as_nan(cache):
    back = memo.cached("test.nan", lambda: [math.nan])
    assert math.isnan(memo.stored("test.nan")[0]) and math.isnan(back[0])


def test_other_parts_are_other_entries(cache):
    assert memo.key("test.k", "a") != memo.key("test.k", "b") != memo.key("test.k")
    memo.cached("test.k", lambda: 1, "a")
    assert memo.stored("test.k", "b", default="none") == "none"


@pytest.mark.parametrize("damage", ["cut", "flipped", "empty", "not json"])
def test_a_damaged_entry_is_named_and_recomputed(cache, capfd, damage):
    compute, calls = _counting([1.5, "x"])
    memo.cached("test.d", compute)
    (path,) = (cache / "memo").glob("test.d-*.json")
    text = path.read_text()
    if damage == "cut":
        path.write_text(text[: len(text) - 3])
    elif damage == "flipped":
        path.write_text(text.replace("1.5", "2.5"))
    elif damage == "empty":
        path.write_text("")
    else:   # sealed, but not what memo writes
        import hashlib

        body = "{oops"
        path.write_text(memo.SEAL + hashlib.sha256(body.encode()).hexdigest() + "\n" + body)
    capfd.readouterr()
    assert memo.cached("test.d", compute) == [1.5, "x"]
    assert len(calls) == 2
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 1 and path.name in err[0] and "recomputed" in err[0]
    assert memo.stored("test.d") == [1.5, "x"]          # healed


def test_an_unwritable_memo_directory_still_gives_the_value(cache, capfd):
    (cache / "memo").write_text("a file where the directory should be")
    compute, calls = _counting(7.25)
    assert memo.cached("test.w", compute) == 7.25
    assert memo.cached("test.w", compute) == 7.25
    assert len(calls) == 2
    err = capfd.readouterr().err.splitlines()
    # one line for the directory (every later store would fail the same way), naming the fault
    assert len(err) == 1 and "could not store test.w-" in err[0] and "memo is not a directory" in err[0]


def test_nothing_is_read_or_written_under_a_perturbation(cache):
    compute, calls = _counting(3.0)
    memo.cached("test.p", compute)
    with digits.perturbation(11):
        assert not memo.enabled()
        assert memo.stored("test.p") is None
        memo.cached("test.p", compute)
        memo.cached("test.q", compute)
    assert len(calls) == 3
    assert sorted(p.name.split("-")[0] for p in (cache / "memo").iterdir()) == ["test.p"]


def test_ssmc_memo_off_computes_every_time(cache, monkeypatch):
    monkeypatch.setenv("SSMC_MEMO", "off")
    compute, calls = _counting(1)
    memo.cached("test.o", compute)
    memo.cached("test.o", compute)
    assert len(calls) == 2 and not (cache / "memo").exists()


def test_an_unknown_ssmc_memo_value_is_refused(cache, monkeypatch):
    monkeypatch.setenv("SSMC_MEMO", "banana")
    with pytest.raises(SSMCError, match="SSMC_MEMO: expected on or off, got 'banana'"):
        memo.cached("test.u", lambda: 1)
    monkeypatch.setenv("SSMC_MEMO", "on")
    assert memo.cached("test.u", lambda: 1) == 1 and memo.stored("test.u") == 1


def test_refresh_recomputes_and_replaces(cache):
    memo.cached("test.r", lambda: 1)
    assert memo.cached("test.r", lambda: 2, refresh=True) == 2
    assert memo.stored("test.r") == 2


def test_a_value_it_cannot_store_is_refused_by_name(cache):
    import numpy as np

    with pytest.raises(SSMCError, match="int64"):
        memo.cached("test.t", lambda: [np.int64(3)])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example2", "example3"])
def test_design_hypotheses_of_an_example_equal_a_fresh_computation(name):
    """``examples.get`` builds an example the cache may answer for (read back from disk when an
    earlier process stored it); the builder called directly gives new objects, computed afresh."""
    from ssmc import examples, hypotheses

    fresh = hypotheses.design_hypotheses(getattr(examples, name)().manifold)
    assert hypotheses.design_hypotheses(examples.get(name).manifold) == fresh
    assert len(fresh) == 6 and all(isinstance(h.holds, bool) for h in fresh)


def test_ssmc_memo_dir_moves_the_results_and_only_them(cache, tmp_path, monkeypatch):
    own = tmp_path / "fresh-results"
    monkeypatch.setenv("SSMC_MEMO_DIR", str(own))
    compute, calls = _counting(2.5)
    assert memo.cached("test.m", compute) == 2.5 and memo.cached("test.m", compute) == 2.5
    assert len(calls) == 1 and memo.directory() == own
    assert [p.name.split("-")[0] for p in own.iterdir()] == ["test.m"] and not (cache / "memo").exists()
