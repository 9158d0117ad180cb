"""The studies of the maps chapter (``ssmc.book.map_studies``, chapter 9).

The cell masks and the count rows are checked on small synthetic and real maps; the zoom map of
``X`` (23 x 23 cells over the paper's horizon, a few seconds) pins the numbers the chapter states
about it; the isolated arc and the transient designs pin the chapter's claims (``a > 0`` on the
arc, ``t_f = pi``, the automatic margin at least the paper's).

Sensitive cells (``ssmc.book.sensitive_cells``): the tests never read the committed digits study;
they replace ``ssmc.book.digits_table`` by a synthetic study with a few sensitive cells (or record,
as the study does, into a temporary file) and check that the counts, the phrases and the map
images carry exactly those cells.
"""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from ssmc import batch, design, digits, maps, zero_set
from ssmc.book import RECORD_ENV, map_studies
from ssmc.errors import SSMCError
from ssmc.book.plots import map_figures

from figure_checks import draw

#: Every test here builds or reads a study at the chapter's size, or starts processes.
pytestmark = pytest.mark.slow

SMALL = [(0.9, 3.1), (-1.1, 1.6)]
ZOOM = [(0.9, 3.1), (-1.1, 1.1)]
KZ = 23


@pytest.fixture(scope="module")
def small_maps(ex2):
    return {kind: maps.safety_map(ex2, kind, SMALL, 6, horizon=6.0) for kind in ("nominal", "robust", "smc")}


@pytest.fixture(scope="module")
def zmap(ex2):
    return maps.safety_map(ex2, "robust", ZOOM, KZ, horizon=ex2.horizon)


def _study(entries):
    """A synthetic digits study: ``{key: (number of cells, sensitive cells[, base verdicts])}``."""
    table = {}
    for key, (n, cells, *base) in entries.items():
        table[key] = {"kind": "cells", "cells": n, "runs": 3, "sensitive": sorted(int(i) for i in cells),
                      "verdicts": {str(int(i)): [0, 1] for i in cells}}
        if base:
            table[key]["base"] = {str(int(i)): int(v) for i, v in base[0].items()}
    return table


def _use_study(monkeypatch, table):
    monkeypatch.setattr("ssmc.book.digits_table", lambda: table)


def _mesh(ax):
    (mesh,) = [c for c in ax.collections if c.get_gid() == "verdicts"]
    return mesh


def _cyan_cells(mesh):
    """Per drawn cell (in the grid's order): is it drawn in the sensitive colour."""
    fc = np.asarray(mesh.get_facecolor()).reshape(mesh.get_array().shape + (4,))
    return np.all(np.isclose(fc, to_rgba(map_figures.SENSITIVE_COLOR)), axis=-1).T.reshape(-1)


def _fake_map(verdict, verdict_half):
    v, vh = np.array(verdict), np.array(verdict_half)
    return SimpleNamespace(verdict=v, verdict_half=vh, excluded=v < 0)


def test_cell_masks():
    m = _fake_map([-1, 0, 0, 1, 1, 2, 0], [-1, 0, 1, 1, 0, 2, 3])
    np.testing.assert_array_equal(map_studies.failed_either(m), [False, False, True, True, True, True, True])
    np.testing.assert_array_equal(map_studies.entered_both(m), [False, False, False, True, False, False, False])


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


def test_counts_carry_their_sensitive_cells(small_maps, monkeypatch):
    """A synthetic digits study makes a few cells of each overview map sensitive: every count is
    still exact (they add up to the cells), and says how many of its cells are sensitive."""
    entries = {}
    for j, (kind, m) in enumerate(small_maps.items()):
        inc = np.flatnonzero(~m.excluded)
        entries[map_studies.overview_key(kind)] = (m.verdict.size, inc[[j, j + 3, j + 7]])
        entries[map_studies.overview_key(kind) + "_half"] = (m.verdict.size, inc[[j + 3, j + 10]])
    _use_study(monkeypatch, _study(entries))
    sens = map_studies.overview_sensitivity(small_maps)
    rows = map_studies.count_rows(small_maps, sens)
    table = map_studies.counts_table(rows).splitlines()
    assert len(table) == 2 + len(rows)
    for r, (kind, m), line in zip(rows, small_maps.items(), table[2:]):
        s = sens[kind]
        assert s.at_dt.sum() == 3 and s.at_half.sum() == 2 and s.either.sum() == 4
        assert r["cells"] == sum(r[v] for v in batch.VERDICTS) == int((~m.excluded).sum())
        # every sensitive cell at dt is counted under exactly one verdict
        assert sum(r["sensitive"][v] for v in batch.VERDICTS) == int(s.at_dt.sum())
        for code, v in enumerate(batch.VERDICTS):
            assert r["sensitive"][v] == int(np.sum((m.verdict == code) & s.at_dt))
        assert r["sensitive"]["cells"] == int(s.either.sum())
        assert r["sensitive"]["changes"] == int(np.sum(~m.consistent & s.either))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == r["kind"] and cells[1] == f"{r['cells']} (4 sensitive)"
        assert cells[2:] == [map_studies.count_cell(r[key], r["sensitive"][key])
                             for key, _ in map_studies.COUNT_COLUMNS[1:]]


def test_sensitive_cells_count_where_the_unperturbed_run_puts_them(small_maps, monkeypatch):
    """A sensitive cell whose verdict in the study's unperturbed run differs from this run's counts
    under the unperturbed verdict."""
    m = small_maps["robust"]
    i = int(np.flatnonzero(~m.excluded)[0])
    other = 1 if m.verdict[i] != 1 else 0
    key = map_studies.overview_key("robust")
    _use_study(monkeypatch, _study({key: (m.verdict.size, [i], {i: other}), key + "_half": (m.verdict.size, [])}))
    s = map_studies.map_sensitivity(m, key)
    assert s.reference and s.verdict[i] == other
    assert np.array_equal(np.delete(s.verdict, i), np.delete(m.verdict, i))
    (row,) = map_studies.count_rows({"robust": m}, {"robust": s})
    (plain,) = map_studies.count_rows({"robust": m})
    mine = batch.VERDICTS[int(m.verdict[i])]
    assert row[mine] == plain[mine] - 1 and row[batch.VERDICTS[other]] == plain[batch.VERDICTS[other]] + 1
    assert row["sensitive"][batch.VERDICTS[other]] == 1 and row["sensitive"][mine] == 0
    # the map itself is untouched
    assert m.verdict[i] != other


def test_the_half_step_reference_comes_from_the_half_step_entry(small_maps, monkeypatch):
    """A cell sensitive at both steps whose unperturbed verdicts differ between dt and dt/2 (seen
    in chapter 9: safe at dt, entering D at dt/2): each step takes its own entry's base verdict."""
    m = small_maps["robust"]
    i = int(np.flatnonzero(~m.excluded)[0])
    key = map_studies.overview_key("robust")
    _use_study(monkeypatch, _study({key: (m.verdict.size, [i], {i: 0}), key + "_half": (m.verdict.size, [i], {i: 1})}))
    s = map_studies.map_sensitivity(m, key)
    assert s.reference and s.verdict[i] == 0 and s.verdict_half[i] == 1
    assert map_studies.failed_either(s)[i] and not s.consistent[i]


def test_count_phrases():
    assert map_studies.count_phrase(12, 0) == "12"
    assert map_studies.count_phrase(12, 3) == "12, 3 of them sensitive"
    assert map_studies.count_phrase(4, 4) == "4, all of them sensitive"
    assert map_studies.count_cell(1812, 4) == "1812 (4 sensitive)" and map_studies.count_cell(1812, 0) == "1812"
    assert map_studies.percent_phrase(3, 8, 0) == "37.5%"
    assert map_studies.percent_phrase(3, 8, 2) == "37.5% (including 2 sensitive cells)"


def test_a_count_is_glued_as_computed_and_recorded_as_derived(monkeypatch, tmp_path):
    """A count of cells is derived from the cells the study judges, so it is glued as this run
    computes it, even where an earlier study recorded two texts for its key (while it was still
    finding the sensitive cells); the study records it as "derived", not as a verdict."""
    from ssmc.book import portable_value, value_kind

    phrase = map_studies.count_phrase(29, 29)
    assert value_kind(phrase) == "derived" and value_kind("29, all of them sensitive") == "text"
    _use_study(monkeypatch, {"maps_x": {"kind": "text", "runs": 27,
                                        "values": ["28, all of them sensitive", "29, all of them sensitive"]}})
    assert portable_value("maps_x", phrase) == "29, all of them sensitive"
    assert portable_value("maps_x", "29, all of them sensitive").startswith("sensitive: both 28")
    rec = tmp_path / "rec.jsonl"
    monkeypatch.setenv(RECORD_ENV, str(rec))
    portable_value("maps_y", map_studies.count_cell(1812, 4))
    assert json.loads(rec.read_text()) == {"key": "maps_y", "kind": "derived", "value": "1812 (4 sensitive)"}


def test_a_map_resized_since_the_study_is_measured_anew_by_it_and_refused_outside_it(small_maps, monkeypatch,
                                                                                     tmp_path):
    """A study of another grid (the chapter changed its size): while the study records, the map has
    no sensitive cell and no known reference verdicts, so the study measures it anew; outside the
    study the map is refused, naming both sizes."""
    m = small_maps["robust"]
    key = map_studies.overview_key("robust")
    _use_study(monkeypatch, _study({key: (m.verdict.size + 5, [0, 1]), key + "_half": (m.verdict.size + 5, [2])}))
    monkeypatch.setenv(RECORD_ENV, str(tmp_path / "record.jsonl"))
    sens = map_studies.map_sensitivity(m, key)
    assert not sens.either.any() and not sens.reference
    monkeypatch.delenv(RECORD_ENV)
    with pytest.raises(SSMCError, match=f"saw {m.verdict.size + 5} cells, this map has {m.verdict.size}"):
        map_studies.map_sensitivity(m, key)


def test_recording_returns_no_sensitive_cell_and_records_the_verdicts(small_maps, monkeypatch, tmp_path):
    """While the digits study records (before it knows any cell), no cell is sensitive, the
    verdicts of both steps are recorded under the map's keys, and a claim that fails on this
    run's verdicts does not stop the run; outside the study it does."""
    record = tmp_path / "record.jsonl"
    monkeypatch.setenv(RECORD_ENV, str(record))
    _use_study(monkeypatch, {})
    sens = map_studies.overview_sensitivity(small_maps)
    lines = [json.loads(x) for x in record.read_text().splitlines()]
    assert [x["key"] for x in lines] == [map_studies.overview_key(k) + h for k in small_maps for h in ("", "_half")]
    for (kind, m), rec, rec_half in zip(small_maps.items(), lines[::2], lines[1::2]):
        assert rec["kind"] == "cells" and rec["value"] == m.verdict.tolist()
        assert rec_half["value"] == m.verdict_half.tolist()
        assert not sens[kind].either.any() and not sens[kind].reference
    assert map_studies.check_claim(False, sens["robust"], "a claim") is False
    monkeypatch.delenv(RECORD_ENV)
    with pytest.raises(AssertionError, match="a claim"):
        map_studies.check_claim(False, map_studies.map_sensitivity(small_maps["robust"]), "a claim")


def test_maps_figure_colours_the_sensitive_cells(ex2, small_maps):
    """Every overview panel is cyan exactly at its sensitive cells; the legend, in the free
    panel, names the colour once and covers no map."""
    ms = list(small_maps.values())
    masks = []
    for j, m in enumerate(ms):
        mask = np.zeros(m.verdict.size, dtype=bool)
        mask[np.flatnonzero(~m.excluded)[[j, j + 5]]] = True
        masks.append(mask)
    masks[1] = None                                       # a panel without sensitive cells
    fig = map_figures.maps_figure(ex2, ms, sensitive=masks, k=100)
    r = draw(fig)
    for ax, m, mask in zip(fig.axes, ms, masks):
        expect = np.zeros(m.verdict.size, dtype=bool) if mask is None else mask
        np.testing.assert_array_equal(_cyan_cells(_mesh(ax)), expect)
    leg_ax = fig.axes[-1]
    labels = [t.get_text() for t in leg_ax.get_legend().get_texts()]
    assert labels.count(map_figures.SENSITIVE_LABEL) == 1
    box = leg_ax.get_legend().get_window_extent(r)
    assert not any(box.overlaps(ax.get_window_extent(r)) for ax in fig.axes[:3])
    # no sensitive cell: no legend entry
    fig0 = map_figures.maps_figure(ex2, ms, k=100)
    draw(fig0)
    assert map_figures.SENSITIVE_LABEL not in [t.get_text() for t in fig0.axes[-1].get_legend().get_texts()]
    assert not _cyan_cells(_mesh(fig0.axes[0])).any()


def test_filippov_sample_summarises_its_rows(ex2, small_maps):
    nom = small_maps["nominal"]
    assert map_studies.entered_both(nom).sum() >= 2
    f = map_studies.filippov_sample(ex2, nom, count=2)
    assert f["maps_fil_n"] == 2 and f["maps_fil_ok"] <= 2
    assert f["maps_fil_safe"] <= f["maps_fil_ok"]
    assert f["maps_fil_slide_min"] <= f["maps_fil_slide_max"]
    table = f["tab_maps_filippov"].data
    assert table.startswith("| $x_0$ | safe | min margin |") and len(table.splitlines()) == 4
    assert f["maps_fil_sens"] == 0                 # a map the study never saw: nothing is sensitive


def test_filippov_starts_spread_over_the_map_and_move_little_when_a_cell_joins():
    cand = [3, 4, 5, 40, 41, 77, 90, 91, 92]
    picks = map_studies.filippov_starts(cand, 100, 4)
    assert picks == [3, 40, 77, 90]                # the first candidate from 0, 25, 50 and 75 on
    joined = map_studies.filippov_starts(sorted(cand + [30]), 100, 4)
    assert joined == [3, 30, 77, 90]               # only the pick next to the new cell moved
    assert map_studies.filippov_starts([7, 8], 100, 4) == [7, 8]   # fewer candidates than picks
    assert map_studies.filippov_starts([], 100, 4) == []


def test_zoom_numbers_pin_the_chapter(ex2, zmap):
    # a map the digits study does not see: no cell is sensitive, every count a plain number
    z = map_studies.zoom_numbers(ex2, zmap, ZOOM, KZ, sensitivity=map_studies.map_sensitivity(zmap))
    assert z["maps_kz"] == 23 and z["maps_z_h"] == pytest.approx(0.1)
    assert (z["maps_z_cells"], z["maps_z_inX"], z["maps_z_inX_notF"]) == (268, 100, 12)
    assert (z["maps_z_in"], z["maps_z_both"], z["maps_z_changes"]) == ("12", "12", "13")
    # every failure starts in F but two, whose reaching paths enter F long before t_f
    assert (z["maps_z_bad"], z["maps_z_bad_inF"], z["maps_z_bad_inD0"]) == ("25", "23", "4")
    assert z["maps_z_exc_n"] == "2"
    rows = z["tab_maps_z_outside_F"].rows
    assert [r["x0"] for r in rows] == ["(1, 0.4)", "(1.4, -0.9)"]
    assert all(r["tF"] < r["tf"] / 5 and r["verdict"] == "depends on the step" for r in rows)
    assert (z["maps_z_nodesign"], z["maps_z_nodesign_safe"]) == (15, "3")
    # the failures at both steps: fast ones next to D, slow ones beside the arc
    assert (z["maps_z_fast"], z["maps_z_slow"]) == (7, "5")
    assert z["maps_z_fast_tmax"] < 0.05 <= z["maps_z_slow_tlo"] <= z["maps_z_slow_thi"]
    assert z["maps_z_slow_x1hi"] == pytest.approx(1.1)
    assert z["maps_z_changes_ring"] == "11"
    assert z["maps_eta"] == pytest.approx(16.0156, abs=1e-4)


def test_zoom_numbers_carry_sensitive_cells(ex2, zmap, monkeypatch):
    """Two cells entering D at both steps are sensitive at dt, one failing start outside F at
    dt/2 (the study recorded their unperturbed verdicts, this run's): the counts keep them where
    those verdicts put them and say how many are sensitive; the claims still hold."""
    inc = ~zmap.excluded
    both = np.flatnonzero(inc & (zmap.verdict == 1) & (zmap.verdict_half == 1))
    exc = (1.4, -0.9)
    i_exc = zmap.nearest(exc)
    at_dt, at_half = both[:2], [i_exc]
    _use_study(monkeypatch, _study({
        "cells_maps_z": (zmap.verdict.size, at_dt, {i: zmap.verdict[i] for i in at_dt}),
        "cells_maps_z_half": (zmap.verdict.size, at_half, {i: zmap.verdict_half[i] for i in at_half})}))
    sens = map_studies.zoom_sensitivity(zmap)
    assert sens.reference
    assert np.flatnonzero(sens.at_dt).tolist() == sorted(at_dt.tolist())
    assert np.flatnonzero(sens.either).tolist() == sorted(at_dt.tolist() + [i_exc])
    z = map_studies.zoom_numbers(ex2, zmap, ZOOM, KZ, sensitivity=sens)
    assert z["maps_z_in"] == "12, 2 of them sensitive"
    assert z["maps_z_both"] == "12, 2 of them sensitive"
    assert z["maps_z_bad"] == "25, 3 of them sensitive"
    assert z["maps_z_changes"] == "13, 1 of them sensitive"
    # one cell outside F is the sensitive one, and its row says so
    assert z["maps_z_exc_n"] == "2, 1 of them sensitive"
    (row,) = [r for r in z["tab_maps_z_outside_F"].rows if r["x0"] == "(1.4, -0.9)"]
    assert "perturbations" in row["verdict"]
    # fast and slow split the cells with a portable verdict; the sensitive ones are left aside
    slow = int(z["maps_z_slow"].split()[0])
    assert z["maps_z_fast"] + slow == 12 - 2 and z["maps_z_slow"].endswith("(the 2 sensitive ones aside)")


def test_zoom_figure_colours_the_sensitive_cells(ex2, zmap):
    """The zoom map's image: cyan exactly at the sensitive cells, with a legend entry, the
    legend under the axes (off the data), and no step mark on a sensitive cell."""
    inc = np.flatnonzero(~zmap.excluded)
    flips = np.flatnonzero(~zmap.excluded & ~zmap.consistent)
    mask = np.zeros(zmap.verdict.size, dtype=bool)
    mask[[inc[0], inc[40], flips[0]]] = True
    fig = map_figures.zoom_figure(ex2, zmap, k=120, sensitive=mask)
    r = draw(fig)
    (ax,) = fig.axes
    np.testing.assert_array_equal(_cyan_cells(_mesh(ax)), mask)
    leg = ax.get_legend()
    assert map_figures.SENSITIVE_LABEL in [t.get_text() for t in leg.get_texts()]
    assert leg.get_window_extent(r).y1 <= ax.get_window_extent(r).y0 + 1e-6
    (marks,) = [ln for ln in ax.lines if ln.get_gid() == "inconsistent"]
    drawn = {tuple(p) for p in np.column_stack(marks.get_data()).round(9)}
    assert tuple(zmap.points[flips[0]].round(9)) not in drawn
    assert len(drawn) == int(np.sum(~zmap.excluded & ~zmap.consistent)) - 1


def test_isolated_arc(ex2):
    arc = map_studies.isolated_arc(ex2)
    assert len(arc) > 10
    assert ex2.energy.region.contains(arc).all() and not ex2.manifold.F_contains(arc).any()
    assert np.all(np.diff(arc[:, 1]) >= 0)
    # the same arc traced by the library (chapter 9's numbers): W0 grows along a sliding motion
    # on it, just outside F, and g0 changes sign (a vertical tangent) inside its extent
    (traced,) = [a for a in zero_set.spurious_arcs(ex2.manifold) if a["in_X"]]
    (x1lo, x1hi), (x2lo, x2hi) = traced["extent"]
    assert traced["a_min"]["value"] > 0 and traced["W0"].max() < -ex2.manifold.eta
    assert x1lo == pytest.approx(1.0914, abs=1e-4) and x1hi == pytest.approx(1.0992, abs=1e-4)
    g0 = ex2.manifold.numeric("g0")(arc).reshape(-1)
    (flips,) = np.nonzero(np.diff(np.sign(g0)))
    assert len(flips) and x2lo < arc[flips[0], 1] < x2hi


def test_auto_transient_against_the_papers_transients(ex2):
    """auto_transient doubles the reaching-phase margin from (3.5, 1.5), does better from
    (2.5, 1.25) and agrees within the scan's tolerance from (2, 1); every t_f is pi."""
    auto = {x0: design.auto_transient(ex2, x0) for x0 in ex2.initial_conditions}
    assert [float(d.beta[0]) for d in auto.values()] == [2.0, 1.5, 5.0]
    assert all(abs(d.tf - np.pi) < 1e-12 for d in auto.values())
    assert auto[(3.5, 1.5)].margin > 2 * auto[(3.5, 1.5)].paper_margin - 1e-3
    assert auto[(2.5, 1.25)].margin > auto[(2.5, 1.25)].paper_margin
    assert auto[(2.0, 1.0)].margin == pytest.approx(auto[(2.0, 1.0)].paper_margin, abs=1e-3)
    table = map_studies.designs_table([{"x0": "(2, 1)", "paper": "(1, 0)", "paper_margin": 0.123456, "beta": 1.5,
                                        "margin": 0.2, "batch": "none", "min_margin": 0.15, "final": 0.0123}]).data
    assert table.splitlines()[2] == "| (2, 1) | (1, 0) | 0.1235 | 1.5 | 0.2000 | none | 0.1500 | 1.2e-02 |"


def test_step_label():
    assert map_figures.step_label(1e-4, 1e-4) == "$dt = 10^{-4}$"
    assert map_figures.step_label(5e-5, 1e-4) == "$dt = 5\\cdot 10^{-5}$"
    assert map_figures.step_label(2.5e-5, 1e-4) == "$dt = 2.5\\cdot 10^{-5}$"


def test_the_disturbance_sweep_section(ex2, monkeypatch):
    from ssmc.book.plots import map_figures

    from ssmc import maps

    sweeps = {kind: maps.sweep(ex2, kind, "disturbance_scale", (0.0, 1.0, 3.0), [(-1.0, 5.0), (-2.0, 4.0)], 4, 1.0)
              for kind in ("robust", "smc")}
    rob = sweeps["robust"]
    # a synthetic digits study: two cells of the safe-SMC map at s = 3 are sensitive at dt
    m3 = rob.maps[2]
    sens_cells = np.flatnonzero(~m3.excluded)[:2]
    entries = {f"cells_maps_sw_{kind}_s{v:g}{h}":
               (m3.verdict.size, sens_cells if (kind, v, h) == ("robust", 3.0, "") else [])
               for kind in sweeps for v in (0.0, 1.0, 3.0) for h in ("", "_half")}
    monkeypatch.setattr("ssmc.book.digits_table", lambda: _study(entries))
    nums = map_studies.sweep_numbers(sweeps)
    assert nums["maps_sw_k"] == 4 and nums["maps_sw_max"] == 3.0
    assert nums["maps_sw_rob_safe1"] == digits.shown(100 * rob.safe_fraction[1]) + "%"
    k_in = int(np.sum(m3.verdict[sens_cells] == 1))
    assert nums["maps_sw_rob_inDmax"] == map_studies.count_phrase(m3.counts()["entered D"], k_in)
    k_safe = int(np.sum(m3.verdict[sens_cells] == 0))
    assert nums["maps_sw_rob_safemax"].startswith(digits.shown(100 * rob.safe_fraction[2]) + "%")
    assert nums["maps_sw_rob_safemax"].endswith("" if not k_safe else f"(including {k_safe} sensitive cell"
                                                + ("s)" if k_safe > 1 else ")"))
    assert nums["maps_sw_smc_inDmax"] == str(sweeps["smc"].maps[2].counts()["entered D"])
    assert nums["maps_sw_cells"] == int(np.sum(~rob.maps[0].excluded))
    fig = map_figures.sweep_figure(sweeps, rho_scale=1.0)
    top, bottom = fig.axes
    assert len(top.lines) == 3 and len(bottom.lines) == 3           # two controllers and the rho line each
    assert len(fig.legends) == 1 and top.get_legend() is None        # the legend is the figure's, below the axes
    np.testing.assert_allclose(top.lines[0].get_ydata(), 100 * rob.safe_fraction)


def test_runs_figure_legends_stay_off_the_data(ex2):
    """Every panel's legend of the single-runs figure lies below its axes, not over the runs."""
    from ssmc.control import UnitSMC
    from ssmc.simulation import simulate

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
    ``maps_arc_amax`` (the traced arc's maximiser) is the check row ``ex2.dW0_on_Ssf`` that chapter 8 quotes."""
    from ssmc import paper

    row = next(r for r in paper.check_rows() if r.id == "ex2.dW0_on_Ssf")
    (traced,) = [a for a in zero_set.spurious_arcs(ex2.manifold) if a["in_X"]]
    assert traced["a_max"]["value"] == pytest.approx(row.computed, rel=1e-12)
    assert traced["a_max"]["value"] == pytest.approx(28.45, abs=0.01) and not row.agrees


def test_single_runs_figure_names_the_design_that_supplies_phi(ex2):
    """``auto_transient`` refuses the trap cell (it starts in ``F``); the legend names the design
    that supplies its ``phi``, ``design.reaching_design``, as chapter 9 and ``map_studies`` say."""
    from types import SimpleNamespace

    from ssmc.control import UnitSMC
    from ssmc.simulation import simulate

    tr = simulate(ex2.manifold, UnitSMC(ex2.q), (2.0, 1.0), 0.05, record_every=10)
    runs = SimpleNamespace(on_arc={ex2.dt: tr}, trap_auto=tr, trap_map=tr, steps={ex2.dt: tr, ex2.dt / 2: tr})
    fig = map_figures.single_runs_figure(ex2, runs, eta=ex2.manifold.eta)
    labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert any("reaching_design" in lb for lb in labels)
    assert not any("auto_transient" in lb for lb in labels)
