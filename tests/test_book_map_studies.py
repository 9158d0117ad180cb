"""The studies of the maps chapter (``ssmc.book.map_studies``, chapter 9).

The cell masks and the count rows are checked on small synthetic and real maps; the zoom map of
``X`` (23 x 23 cells over the paper's horizon, a few seconds) pins the numbers the chapter states
about it; the isolated arc, the perturbed start and the transient designs pin the chapter's
claims (``a > 0`` on the arc, a verdict flipped by ``1e-12``, ``t_f = pi``, the automatic margin
at least the paper's).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ssmc import batch, maps
from ssmc.book import map_studies
from ssmc.book.plots import map_figures

from figure_checks import draw

SMALL = [(0.9, 3.1), (-1.1, 1.6)]
ZOOM = [(0.9, 3.1), (-1.1, 1.1)]
KZ = 23


@pytest.fixture(scope="module")
def small_maps(ex2):
    return {kind: maps.safety_map(ex2, kind, SMALL, 6, horizon=6.0) for kind in ("nominal", "robust", "smc")}


@pytest.fixture(scope="module")
def zmap(ex2):
    return maps.safety_map(ex2, "robust", ZOOM, KZ, horizon=ex2.horizon)


def _fake_map(verdict, verdict_half):
    v, vh = np.array(verdict), np.array(verdict_half)
    return SimpleNamespace(verdict=v, verdict_half=vh, excluded=v < 0)


def test_cell_masks():
    m = _fake_map([-1, 0, 0, 1, 1, 2, 0], [-1, 0, 1, 1, 0, 2, 3])
    np.testing.assert_array_equal(map_studies.failed_either(m), [False, False, True, True, True, True, True])
    np.testing.assert_array_equal(map_studies.entered_both(m), [False, False, False, True, False, False, False])


def test_first_in_F(ex2):
    # (3.5, 1.5) and (3.0, 1.5) lie outside X, (2.6, 0.8) in D0 (so in F), (1.0, -1.0) on dX
    tr = SimpleNamespace(t=np.array([0.0, 0.5, 1.5, 2.0]), x=np.array([[3.5, 1.5], [3.0, 1.5], [2.6, 0.8], [1.0, -1.0]]))
    assert map_studies.first_in_F(ex2.manifold, tr) == 1.5
    tr_out = SimpleNamespace(t=tr.t[[0, 1]], x=tr.x[[0, 1]])
    assert map_studies.first_in_F(ex2.manifold, tr_out) is None


def test_grid_numbers(ex2):
    g = map_studies.grid_numbers(ex2, [(-1.0, 5.0), (-2.0, 4.0)], 26, ex2.horizon)
    assert g == {"maps_k": 26, "maps_x1lo": -1.0, "maps_x1hi": 5.0, "maps_x2lo": -2.0, "maps_x2hi": 4.0,
                 "maps_T": 15.0, "maps_dt": 1e-4}
    assert isinstance(g["maps_k"], int) and isinstance(g["maps_T"], float)


def test_count_rows_are_coherent(small_maps):
    rows = map_studies.count_rows(small_maps)
    assert [r["kind"] for r in rows] == ["nominal", "safe SMC", "SMC without $\\phi$"]
    for r, m in zip(rows, small_maps.values()):
        assert r["cells"] == sum(r[v] for v in batch.VERDICTS) == int((~m.excluded).sum())
        assert r["both"] <= r[batch.VERDICTS[1]]
        assert r["both"] == int(np.sum((m.verdict == 1) & (m.verdict_half == 1)))
        assert r["changes"] == int(np.sum(m.verdict[~m.excluded] != m.verdict_half[~m.excluded]))
    # the same grid for the three controllers
    assert len({r["cells"] for r in rows}) == 1


def test_filippov_sample_summarises_its_rows(ex2, small_maps):
    nom = small_maps["nominal"]
    assert map_studies.entered_both(nom).sum() >= 2
    f = map_studies.filippov_sample(ex2, nom, count=2)
    assert f["maps_fil_n"] == 2 and f["maps_fil_ok"] + f["maps_fil_fail"] == 2
    assert f["maps_fil_safe"] <= f["maps_fil_ok"]
    assert f["maps_fil_slide_min"] <= f["maps_fil_slide_max"]
    table = f["tab_maps_filippov"].data
    assert table.startswith("| $x_0$ | safe | min margin |") and len(table.splitlines()) == 4


def test_zoom_numbers_pin_the_chapter(ex2, zmap):
    z = map_studies.zoom_numbers(ex2, zmap, ZOOM, KZ)
    assert z["maps_kz"] == 23 and z["maps_z_h"] == pytest.approx(0.1)
    assert (z["maps_z_cells"], z["maps_z_inX"], z["maps_z_inX_notF"]) == (268, 100, 12)
    assert (z["maps_z_in"], z["maps_z_both"], z["maps_z_changes"]) == (12, 12, 15)
    # every failure starts in F but one, whose reaching path enters F long before t_f
    assert (z["maps_z_bad"], z["maps_z_bad_inF"], z["maps_z_bad_inD0"]) == (27, 26, 4)
    assert (round(z["maps_z_exc_x1"], 6), round(z["maps_z_exc_x2"], 6)) == (1.4, -0.9)
    assert z["maps_z_exc_tF"] < z["maps_z_exc_tf"] / 10
    assert (z["maps_z_nodesign"], z["maps_z_nodesign_safe"]) == (15, 3)
    # the failures at both steps: fast ones next to D, slow ones beside the arc
    assert z["maps_z_fast"] + z["maps_z_slow"] == z["maps_z_both"]
    assert (z["maps_z_fast"], z["maps_z_slow"]) == (7, 5)
    assert z["maps_z_fast_tmax"] < 0.05 <= z["maps_z_slow_tlo"] <= z["maps_z_slow_thi"]
    assert z["maps_z_slow_x1hi"] == pytest.approx(1.1)
    assert z["maps_z_changes_ring"] == 14 <= z["maps_z_changes"]
    assert z["maps_eta"] == pytest.approx(16.0156, abs=1e-4)


def test_isolated_arc(ex2):
    arc = map_studies.isolated_arc(ex2)
    assert len(arc) > 10
    assert ex2.energy.region.contains(arc).all() and not ex2.manifold.F_contains(arc).any()
    assert np.all(np.diff(arc[:, 1]) >= 0)
    a = map_studies.arc_numbers(ex2, arc)
    assert a["maps_arc_amin"] > 0                       # W0 grows along a sliding motion on the arc
    assert a["maps_arc_W0hi"] < -ex2.manifold.eta       # just outside F
    assert a["maps_arc_x2lo"] < a["maps_arc_g0x2"] < a["maps_arc_x2hi"]
    assert a["maps_arc_x1lo"] == pytest.approx(1.0914, abs=1e-4)
    assert a["maps_arc_x1hi"] == pytest.approx(1.0992, abs=1e-4)


def test_perturbation_flips_the_verdict(ex2, zmap):
    p = map_studies.perturbation_study(ex2, zmap, (2.0, -0.9), ex2.horizon)
    assert (p["maps_flip_x1"], round(p["maps_flip_x2"], 6), p["maps_flip_r"], p["maps_eps"]) == (2.0, -0.9, 1.0, 1e-12)
    lines = p["tab_maps_perturb"].data.splitlines()[2:]
    assert lines == ["| 0 | safe and converged | enters $\\mathcal{D}$ at 1.5945 s |",
                     "| +1e-12 | safe and converged | safe and converged |",
                     "| -1e-12 | enters $\\mathcal{D}$ at 1.5752 s | safe and converged |"]


def test_design_study(ex2):
    d = map_studies.design_study(ex2, ex2.horizon)        # asserts t_f = pi and the margins after t_f
    assert d["maps_des_allsafe"].data == "safe"
    assert (d["maps_des_beta0"], d["maps_des_beta1"], d["maps_des_beta2"]) == (2.0, 1.5, 5.0)
    assert d["maps_des_sigma0"] == 6.5                     # the paper's alpha = 3 is not sigma(x0)/2
    assert d["maps_des_am0"] > 2 * d["maps_des_pm0"] - 1e-3
    assert d["maps_des_am2"] > d["maps_des_pm2"]
    assert d["maps_des_am1"] == pytest.approx(d["maps_des_pm1"], abs=1e-3)
    assert d["maps_des_t1"] < 1e-3 and d["maps_des_minmargin"] > 0.14 and d["maps_des_maxfinal"] < 0.02


def test_step_label():
    assert map_figures.step_label(1e-4, 1e-4) == "$dt = 10^{-4}$"
    assert map_figures.step_label(5e-5, 1e-4) == "$dt = 5\\cdot 10^{-5}$"
    assert map_figures.step_label(2.5e-5, 1e-4) == "$dt = 2.5\\cdot 10^{-5}$"


def test_the_disturbance_sweep_section(ex2):
    from ssmc.book.plots import map_figures

    sweeps = map_studies.disturbance_sweep(ex2, [(-1.0, 5.0), (-2.0, 4.0)], 4, 1.0, scales=(0.0, 1.0, 3.0))
    nums = map_studies.sweep_numbers(ex2, sweeps)
    assert nums["maps_sw_rho_scale"] == pytest.approx(1.0, rel=1e-12)     # rho = 5 = max |5 sin 10t|
    assert nums["maps_sw_k"] == 4 and nums["maps_sw_max"] == 3.0
    rob = sweeps["robust"]
    assert nums["maps_sw_rob_safe1"] == pytest.approx(100 * rob.safe_fraction[1])
    assert nums["maps_sw_rob_inDmax"] == rob.maps[2].counts()["entered D"]
    assert nums["maps_sw_cells"] == int(np.sum(~rob.maps[0].excluded))
    fig = map_figures.sweep_figure(sweeps, rho_scale=nums["maps_sw_rho_scale"])
    top, bottom = fig.axes
    assert len(top.lines) == 3 and len(bottom.lines) == 3           # two controllers and the rho line each
    assert len(fig.legends) == 1 and top.get_legend() is None        # the legend is the figure's, below the axes
    np.testing.assert_allclose(top.lines[0].get_ydata(), 100 * rob.safe_fraction)


def test_runs_figure_legends_stay_off_the_data(ex2):
    """Every panel's legend of the single-runs figure lies below its axes, not over the runs."""
    from ssmc.control import UnitSMC
    from ssmc.simulate import simulate

    tr = simulate(ex2.manifold, UnitSMC(ex2.q), (1.1, 0.6), 0.3, record_every=10)
    steps = [(simulate(ex2.manifold, UnitSMC(ex2.q), (2.0, 1.0), 0.3, dt=dt), map_figures.step_label(dt, ex2.dt))
             for dt in (1e-4, 5e-5)]
    fig = map_figures.runs_figure(ex2, [(tr, "from the arc")], steps, eta=ex2.manifold.eta, k=150)
    r = draw(fig)
    axes = fig.axes
    assert len(axes) == 4
    for ax in axes:
        leg = ax.get_legend()
        assert leg is not None
        box, lb = ax.get_window_extent(r), leg.get_window_extent(r)
        assert lb.y1 <= box.y0 + 1e-6                                 # entirely below the panel
        assert not any(lb.overlaps(other.get_window_extent(r)) for other in axes)


def test_arc_maximum_is_the_errata_value(ex2):
    """Chapters 8 and 9 state one value for the largest grad W0 . f on the isolated arc: chapter 9's
    ``maps_arc_amax`` is the check row ``ex2.dW0_on_Ssf`` that chapter 8 quotes."""
    from ssmc import paper

    row = next(r for r in paper.check_rows() if r.id == "ex2.dW0_on_Ssf")
    arc = map_studies.isolated_arc(ex2)
    nums = map_studies.arc_numbers(ex2, arc)
    assert nums["maps_arc_amax"] == pytest.approx(row.computed, rel=1e-12)
    assert nums["maps_arc_amax"] == pytest.approx(28.45, abs=0.01) and not row.agrees


def test_single_runs_figure_names_the_design_that_supplies_phi(ex2):
    """``auto_transient`` refuses the trap cell (it starts in ``F``); the legend names the design
    that supplies its ``phi``, ``design.reaching_design``, as chapter 9 and ``map_studies`` say."""
    from types import SimpleNamespace

    from ssmc.control import UnitSMC
    from ssmc.simulate import simulate

    tr = simulate(ex2.manifold, UnitSMC(ex2.q), (2.0, 1.0), 0.05, record_every=10)
    runs = SimpleNamespace(on_arc={ex2.dt: tr}, trap_auto=tr, trap_map=tr, steps={ex2.dt: tr, ex2.dt / 2: tr})
    fig = map_figures.single_runs_figure(ex2, runs, eta=ex2.manifold.eta)
    labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert any("reaching_design" in lb for lb in labels)
    assert not any("auto_transient" in lb for lb in labels)
