"""Safety and convergence maps (ssmc.maps) and the automatic transient (ssmc.design).

* a map is deterministic: two runs give identical verdicts and per-cell results;
* every cell of a map is the single run of :func:`ssmc.simulation.simulate` from that start with
  the same controller and ``phi`` (checked at both steps, for the three controllers);
* the cell bookkeeping (``row``, ``full``, ``nearest``, ``consistent``, ``counts``) is coherent;
* :func:`ssmc.design.auto_transient` never returns a design whose simulated reaching phase
  enters ``D``, and raises :class:`ssmc.design.DesignError` when no ``beta`` is safe.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from ssmc import batch, design, filters, maps
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulation import simulate
from ssmc.errors import SSMCWarning

# a small window around D: cells inside X, in D0, outside X, and excluded ones
SMALL = [(0.9, 3.1), (-1.1, 1.6)]


@pytest.fixture(scope="module")
def small_maps(ex2):
    return {kind: maps.safety_map(ex2, kind, SMALL, 6, horizon=6.0) for kind in maps.KINDS}


def _quiet_simulate(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return simulate(*args, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("kind", maps.KINDS)
def test_map_is_deterministic(ex2, small_maps, kind):
    a = small_maps[kind]
    b = maps.safety_map(ex2, kind, SMALL, 6, horizon=6.0)
    np.testing.assert_array_equal(a.verdict, b.verdict)
    np.testing.assert_array_equal(a.verdict_half, b.verdict_half)
    np.testing.assert_array_equal(a.excluded, b.excluded)
    for res_a, res_b in ((a.result, b.result), (a.result_half, b.result_half)):
        np.testing.assert_array_equal(res_a.final_x, res_b.final_x)
        np.testing.assert_array_equal(res_a.steps, res_b.steps)
        np.testing.assert_array_equal(res_a.entered_unsafe, res_b.entered_unsafe)
    if kind == "robust":
        np.testing.assert_array_equal(a.ratio, b.ratio)


def test_small_maps_cover_every_verdict_of_interest(small_maps):
    """The window is chosen so that the agreement test below sees both verdicts and excluded cells."""
    for kind, verdicts in (("nominal", {1, 2}), ("smc", {0, 1})):
        # the nominal law under the disturbance never settles within the convergence radius: run
        # to the horizon, its cells are "safe, not converged" where they do not enter D
        m = small_maps[kind]
        assert m.excluded.any() and not m.excluded.all()
        assert verdicts <= set(m.verdict[~m.excluded].tolist())
    rob = small_maps["robust"]
    assert len(set(rob.verdict[~rob.excluded].tolist())) >= 2


def _independent_controller(ex, m, i):
    """The controller of cell ``i``, built here from the public constructors (not maps.cell_controller)."""
    if m.kind == "nominal":
        return NominalController(gamma=ex.gamma)
    if m.kind == "smc":
        return UnitSMC(ex.q, gamma=ex.gamma)
    if m.kind in filters.FILTERS:
        return filters.SafetyFilter(m.kind, q=ex.q, gamma=ex.gamma)
    r = m.ratio[m.row[i]]
    s0 = ex.manifold.sigma_at(m.points[i])
    if not np.isfinite(r):  # no safe ratio: the batch runs the cell with phi = 0
        return UnitSMC(ex.q, gamma=ex.gamma)
    return RobustController(design.family(s0, -r * s0 / 2), ex.q, gamma=ex.gamma)


@pytest.mark.slow
@pytest.mark.parametrize("kind", maps.KINDS)
def test_map_agrees_with_single_runs(ex2, small_maps, kind):
    m = small_maps[kind]
    cells = np.flatnonzero(~m.excluded)
    assert len(cells) >= 10
    # every other cell for the paper's laws, every fourth for the four filters (the CI budget)
    for i in cells[::2 if kind in ("nominal", "robust", "smc") else 4]:
        ctrl = _independent_controller(ex2, m, i)
        assert type(ctrl) is type(maps.cell_controller(ex2, m, i))
        r = m.row[i]
        for dt, res, v in ((m.dt, m.result, m.verdict), (m.dt / 2, m.result_half, m.verdict_half)):
            s = _quiet_simulate(ex2.manifold, ctrl, m.points[i], m.horizon, dt=dt, check_phi=False,
                                stop_on_unsafe=True, conv_tol=m.notes["conv_tol"], record_every=1000).summary
            where = f"{kind} cell {m.points[i].tolist()} at dt={dt}"
            assert s.entered_unsafe == bool(res.entered_unsafe[r]), where
            assert s.final_norm == pytest.approx(res.final_norm[r], rel=1e-9, abs=1e-12), where
            assert s.steps == res.steps[r], where
            assert v[i] == batch.VERDICTS.index(s.verdict), where
            # the cell's verdict is the one a plain simulate (no early stop at all) gives
            plain = _quiet_simulate(ex2.manifold, ctrl, m.points[i], m.horizon, dt=dt, check_phi=False,
                                    record_every=1000, step_check=False).summary
            assert v[i] == batch.VERDICTS.index(plain.verdict), where


def test_cell_run_reproduces_the_map(ex2, small_maps):
    m = small_maps["robust"]
    i = int(np.flatnonzero(~m.excluded)[3])
    for dt, res in ((m.dt, m.result), (m.dt / 2, m.result_half)):
        s = maps.cell_run(ex2, m, i, dt=dt, record_every=1000).summary
        assert s.steps == res.steps[m.row[i]]
        assert s.final_norm == res.final_norm[m.row[i]]
    with pytest.raises(ValueError, match="closure of D"):
        maps.cell_controller(ex2, m, int(np.flatnonzero(m.excluded)[0]))


def test_map_bookkeeping(ex2, small_maps):
    m = small_maps["smc"]
    assert m.shape == (6, 6)
    assert np.all(m.verdict[m.excluded] == -1) and np.all(m.consistent[m.excluded])
    inc = np.flatnonzero(~m.excluded)
    np.testing.assert_array_equal(m.row[inc], np.arange(len(inc)))
    assert np.all(m.row[m.excluded] == -1)
    full = m.full(m.result.final_norm)
    np.testing.assert_array_equal(full[inc], m.result.final_norm)
    assert np.all(np.isnan(full[m.excluded]))
    assert m.nearest(m.points[7] + 1e-3) == 7
    c = m.counts()
    assert c["cells"] == len(inc) == sum(c[v] for v in batch.VERDICTS)
    assert c["changes at dt/2"] == int(np.sum(~m.consistent))
    assert np.all(ex2.energy.cbf.unsafe.level_value(m.points[m.excluded]) <= 0)
    with pytest.raises(ValueError, match="kind"):
        maps.safety_map(ex2, "pid", SMALL, 3)


def test_map_where_no_cell_has_a_safe_design(ex2):
    """Every ratio enters D from these starts next to D: the cells run with phi = 0, no crash."""
    m = maps.safety_map(ex2, "robust", [(1.19, 1.21), (0.59, 0.61)], 2, horizon=1.0)
    assert np.all(np.isnan(m.ratio))
    assert np.all(m.verdict == 1)
    assert all(isinstance(maps.cell_controller(ex2, m, i), UnitSMC) for i in range(4))


def _reaching_phase(ex, x0, phi, dt):
    ctrl = RobustController(phi, ex.q, gamma=ex.gamma)
    return _quiet_simulate(ex.manifold, ctrl, x0, phi.tf, dt=dt, check_phi=False).summary


@pytest.mark.slow
@pytest.mark.parametrize("x0, scan", [((3.5, 1.5), 41), ((2.0, 1.0), 41), ((2.5, 1.25), 41),
                                      ((0.5, 2.0), 21), ((4.0, -1.5), 21), ((2.0, -1.2), 21)])
def test_auto_transient_reaching_phase_is_safe(ex2, x0, scan):
    """The returned design is re-simulated from scratch: its reaching phase stays out of D, with the
    margin it reports, and the whole run is safe and converged at dt and dt/2."""
    d = design.auto_transient(ex2, x0, scan=scan)
    assert d.margin > 0
    assert d.phi(0.0)[0] == pytest.approx(ex2.manifold.sigma_at(x0)[0])      # P.2
    assert np.allclose(d.phi(d.tf + 1e-9), 0.0)                            # P.3
    s = _reaching_phase(ex2, x0, d.phi, ex2.dt)
    assert not s.entered_unsafe
    assert s.min_barrier_margin == pytest.approx(d.margin, rel=1e-12)
    assert [v.verdict for v in d.verified] == ["safe and converged"] * 2
    if tuple(x0) in ex2.transients:
        assert d.paper_margin is not None and d.margin >= d.paper_margin - 1e-3


@pytest.mark.parametrize("x0", [(1.2, 0.6), (1.1, 0.6), (1.4589, 0.8098), (2.1669, 0.8391)])
def test_auto_transient_refuses_starts_in_F(ex2, x0):
    # the first edition returned a beta from (1.1, 0.6) whose run later entered D (chapter 9)
    assert ex2.manifold.F_contains(np.asarray(x0))
    with pytest.raises(design.DesignError, match=r"lies in (F \(F = eta\)|D0 \(W0 = )"):
        design.auto_transient(ex2, x0, scan=5)


@pytest.mark.slow
def test_auto_transient_raises_when_no_run_is_safe_and_converged(ex2):
    # a horizon too short to converge: every candidate's reaching phase is safe, no whole run qualifies
    with pytest.raises(design.DesignError, match="gives a run that is safe and converged at dt and dt/2") as err:
        design.auto_transient(ex2, (3.5, 1.5), scan=5, horizon=1.0)
    assert "the safest reaching phases do not give a safe, converged run" in str(err.value)
    assert "safe, not converged at dt" in str(err.value)


def test_auto_transient_bad_input(ex2):
    on_manifold = (-2.0, 1.0)      # x1 + 2 x2 = 0 outside X: sigma(x0) = 0
    with pytest.raises(design.DesignError, match="already on the manifold"):
        design.auto_transient(ex2, on_manifold)
    with pytest.raises(ValueError, match="beta_range"):
        design.auto_transient(ex2, (3.5, 1.5), beta_range=(1.0, -1.0))


# ----------------------------------------------------------------------------- parameter sweeps
SWEEP_BOUNDS = [(-1.0, 5.0), (-2.0, 4.0)]


def test_a_runtime_sweep_reuses_one_module_and_its_scale_one_is_the_default_map(ex2):
    from ssmc import codegen

    base = maps.safety_map(ex2, "smc", SWEEP_BOUNDS, 5, horizon=1.0)
    before = set(codegen.cache.modules)
    sw = maps.sweep(ex2, "smc", "disturbance_scale", [0.0, 1.0, 4.0], SWEEP_BOUNDS, 5, horizon=1.0)
    assert set(codegen.cache.modules) == before                       # no module generated or loaded
    one = sw.maps[1]
    assert np.array_equal(one.verdict, base.verdict) and np.array_equal(one.verdict_half, base.verdict_half)
    for f in ("final_x", "steps", "min_level", "status"):
        assert np.array_equal(getattr(one.result, f), getattr(base.result, f)), f
    # scale 0 is the nominal plant, bit for bit
    inc = base.points[~base.excluded]
    off = batch.quiet(batch.simulate_batch, ex2.manifold, UnitSMC(ex2.q, gamma=ex2.gamma), inc, 1.0,
                      disturbance=False)
    assert np.array_equal(sw.maps[0].result.final_x, off.final_x)
    # a larger disturbance changes the runs
    assert not np.array_equal(sw.maps[2].result.final_x, base.result.final_x)
    assert sw.safe_fraction.shape == (3,) and np.all((0 <= sw.safe_fraction) & (sw.safe_fraction <= 1))
    assert [row[0] for row in sw.table()] == [0.0, 1.0, 4.0]


@pytest.mark.slow
def test_a_q_sweep_matches_maps_built_with_that_gain(ex2):
    sw = maps.sweep(ex2, "robust", "q", [ex2.q, 2.0], SWEEP_BOUNDS, 4, horizon=1.0)
    base = maps.safety_map(ex2, "robust", SWEEP_BOUNDS, 4, horizon=1.0)
    assert np.array_equal(sw.maps[0].result.final_x, base.result.final_x)
    # the cell controller of the q = 2 map carries q = 2, and reproduces its cell
    smap = sw.maps[1]
    i = int(np.flatnonzero(~smap.excluded)[0])
    assert maps.cell_controller(ex2, smap, i).q == 2.0
    s = maps.cell_run(ex2, smap, i).summary
    assert s.steps == int(smap.result.steps[smap.row[i]])


def test_sweep_refusals(ex2):
    with pytest.raises(maps.SSMCError, match=r"^param: expected one of q, gamma, boundary_layer"):
        maps.sweep(ex2, "smc", "kappa", [1.0], SWEEP_BOUNDS, 3)
    with pytest.raises(maps.SSMCError, match=r"^factory: lam is compiled into the generated module"):
        maps.sweep(ex2, "smc", "lam", [1000.0], SWEEP_BOUNDS, 3)
    with pytest.raises(maps.SSMCError, match=r"^values: no values"):
        maps.sweep(ex2, "smc", "q", [], SWEEP_BOUNDS, 3)
    with pytest.raises(maps.SSMCError, match=r"^values\[1\]: must be finite"):
        maps.sweep(ex2, "smc", "q", [1.0, float("nan")], SWEEP_BOUNDS, 3)
    with pytest.raises(maps.SSMCError, match=r"^disturbance_scale: must be >= 0"):
        maps.safety_map(ex2, "smc", SWEEP_BOUNDS, 3, params={"disturbance_scale": -1.0})
    with pytest.raises(maps.SSMCError, match=r"^params: 'rho' is not a runtime parameter"):
        maps.safety_map(ex2, "smc", SWEEP_BOUNDS, 3, params={"rho": 1.0})


@pytest.mark.slow
def test_a_compiled_sweep_says_it_compiles_one_module_per_value(ex2):
    from ssmc import examples

    with pytest.warns(SSMCWarning, match=r"lam is compiled into the generated module, so each of the 1 values"):
        sw = maps.sweep(ex2, "nominal", "lam", [1000.0], SWEEP_BOUNDS, 3, horizon=0.2,
                        factory=lambda v: examples.example2(lam=v))
    # the problem the factory builds (lam = 1000.0, a float: not the same expressions as the
    # example's integer 1000, so not the same module)
    base = maps.safety_map(examples.example2(lam=1000.0), "nominal", SWEEP_BOUNDS, 3, horizon=0.2)
    assert sw.compiled and np.array_equal(sw.maps[0].result.final_x, base.result.final_x)
