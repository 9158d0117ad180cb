"""The design cache: what a design's checks compute is kept on disk (``ssmc.memo``), keyed by the
design's inputs and the package's code; what is read back equals a fresh computation, a design
that differs in one input never reads another's, and a damaged or misplaced entry heals.

The design is the README's 2-D example (about 3 s to build and check afresh).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import sympy as sp

import ssmc
from ssmc import memo
from ssmc.errors import SSMCError

x1, x2 = sp.symbols("x1 x2", real=True)


def design(rho=1):
    system = ssmc.UncertainSystem((x1, x2), f=[x2, 0], g=[[0], [1]], delta=[sp.sin(ssmc.t)], rho=rho)
    X = ssmc.Region.box((x1, x2), [(1, 3), (-1, 1)])
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    cbf = ssmc.ControlBarrierFunction((x1, x2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    return ssmc.SafeManifold(ssmc.EnergyFunction(system, x1 ** 2 + x1 * x2 + x2 ** 2, cbf), F="eta")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMC_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("SSMC_MEMO", raising=False)
    monkeypatch.delenv("SSMC_MEMO_DIR", raising=False)      # the results cache under this cache directory
    return tmp_path / "memo"


@pytest.fixture(scope="module")
def fresh():
    """The rows and constants computed with the disk cache off."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SSMC_MEMO", "off")
    try:
        m = design()
        return [r.as_dict() for r in ssmc.check_design(m)], m.energy.constants()
    finally:
        mp.undo()


def entries(cache, name):
    return sorted(cache.glob(f"{name}-*.json"))


def test_a_design_built_again_reads_its_results_and_they_equal_a_fresh_computation(cache, fresh):
    rows, k = fresh
    first = [r.as_dict() for r in ssmc.check_design(design())]
    # the rays cast on dD (c4's optimiser starts from them), the barrier's construction, the checks, c4
    assert [p.name.split("-")[0] for p in sorted(cache.iterdir())] == ["barrier.boundary_points", "barrier.construction",
                                                                        "checks.design", "energy.c4"]
    again = design()                          # new objects, the same inputs: one entry each still
    assert [r.as_dict() for r in ssmc.check_design(again)] == first == rows
    assert len(entries(cache, "checks.design")) == 1
    k2 = again.energy.constants()
    assert (k2.c4, k2.lam_bound, k2.kappa, k2.c4_certificate) == (k.c4, k.lam_bound, k.kappa, k.c4_certificate)
    assert np.array_equal(k2.c4_argmin, k.c4_argmin) and k2.c4_argmin.dtype == k.c4_argmin.dtype


def test_a_design_that_differs_in_one_input_gets_its_own_entry(cache, fresh):
    ssmc.check_design(design())
    other = ssmc.check_design(design(rho=2))
    assert len(entries(cache, "checks.design")) == 2
    name = "Section II: ||delta|| <= rho"
    (mine,) = [r["evidence"] for r in fresh[0] if r["name"] == name]
    (theirs,) = [r.evidence for r in other if r.name == name]
    assert mine.startswith("max ||delta|| - rho = -0.0003108") and theirs.startswith("max ||delta|| - rho = -1 ")
    # rho is not an input of the barrier or of c4: those are shared
    assert len(entries(cache, "barrier.construction")) == len(entries(cache, "energy.c4")) == 1


@pytest.mark.parametrize("damage", ["truncated", "garbage", "stale key"])
def test_a_damaged_or_misplaced_entry_is_named_and_recomputed(cache, fresh, capfd, damage):
    ssmc.check_design(design())
    (path,) = entries(cache, "checks.design")
    if damage == "truncated":
        path.write_text(path.read_text()[:-40])
    elif damage == "garbage":
        path.write_bytes(b"\x00\xff garbage")
    else:       # a sealed, intact entry of another design, under this design's name
        ssmc.check_design(design(rho=2))
        (other,) = [p for p in entries(cache, "checks.design") if p != path]
        path.write_text(other.read_text())
    capfd.readouterr()
    assert [r.as_dict() for r in ssmc.check_design(design())] == fresh[0]
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and path.name in err[0] and "recomputed" in err[0], err
    if damage == "stale key":
        assert "another key" in err[0]
    assert memo.stored("checks.design", memo.canonical(design()), "budget 2000000", "horizon None") == fresh[0]


def test_a_barrier_checked_with_another_point_budget_gets_its_own_entry(cache):
    from ssmc import sampling

    design()
    old = sampling.set_point_budget(10 ** 5)
    try:
        design()
    finally:
        sampling.set_point_budget(old)
    assert len(entries(cache, "barrier.construction")) == 2


def test_a_refused_barrier_is_refused_again_with_the_same_message(cache):
    X = ssmc.Region.box((x1, x2), [(1, 3), (-1, 1)])
    h = 1 / (1 - (x1 - 2.5) ** 2) + 1 / (1 - x2 ** 2)          # D reaches the face x1 = 3 of X

    def build():
        return ssmc.ControlBarrierFunction((x1, x2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    with pytest.raises(SSMCError, match="D: not inside X") as first:
        build()
    assert len(entries(cache, "barrier.construction")) == 1
    with pytest.raises(SSMCError) as again:
        build()
    assert str(again.value) == str(first.value)


def test_a_stored_computation_gives_its_warnings_again(cache):
    def compute():
        warnings.warn("a thin set may pass between the samples", ssmc.SSMCWarning)
        return 1.5
    for _ in range(2):      # computed and stored, then read back: the same warning, from this line
        with pytest.warns(ssmc.SSMCWarning, match="a thin set may pass between the samples") as caught:
            assert memo.cached("test.warned", compute) == 1.5
        assert [w.filename for w in caught] == [__file__]


def test_canonical_texts_are_exact_and_refuse_what_they_cannot_describe():
    assert memo.canonical(design()) == memo.canonical(design())
    assert memo.canonical(design()) != memo.canonical(design(rho=2))
    assert memo.canonical(sp.Float(0.1)) != memo.canonical(sp.Rational(1, 10))
    assert memo.canonical(np.array([0.1])) != memo.canonical(np.array([0.1], dtype=np.float32))
    from fractions import Fraction

    assert memo.canonical(Fraction(1, 10)) != memo.canonical(0.1) and memo.canonical(1) != memo.canonical(1.0)
    with pytest.raises(TypeError, match="no canonical text for a object"):
        memo.canonical(object())


def test_the_rays_cast_on_dD_are_read_back_bit_for_bit(cache, monkeypatch):
    """The 4 000 samples of dD the margin's distances start from are cast once, stored, and read
    back by a new object with the same inputs as the same floats a fresh computation gives."""
    unsafe = design().energy.cbf.unsafe
    before = len(entries(cache, "barrier.boundary_points"))
    first = unsafe.boundary_points(4000)
    assert len(entries(cache, "barrier.boundary_points")) == before + 1
    again = design().energy.cbf.unsafe.boundary_points(4000)      # a new object: read from disk
    assert len(entries(cache, "barrier.boundary_points")) == before + 1
    monkeypatch.setenv("SSMC_MEMO", "off")
    fresh = design().energy.cbf.unsafe.boundary_points(4000)
    assert again.shape == (4000, 2) and again.tobytes() == first.tobytes() == fresh.tobytes()
