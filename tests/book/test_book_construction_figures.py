"""Figures 1-3 and the set primitives of :mod:`ssmc.plotting.theory` (and the analyses they draw)."""
import warnings

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.path import Path

from ssmc import examples
from ssmc.control import RobustController, UnitSMC
from ssmc.plotting import COLORS, save, use_style
from ssmc.simulation import simulate
from ssmc.errors import SSMCWarning
from ssmc.transient import TrigTransient
from ssmc import manifold_checks, metrics
from ssmc.book import construction
from ssmc.book.plots import construction_figures, drawing


@pytest.fixture(scope="module")
def ex():
    use_style()
    return examples.get("example2")


@pytest.fixture(scope="module")
def design(ex):
    return construction.linear_sliding_manifold(ex, [-0.25])


@pytest.fixture(scope="module")
def runs(ex, design):
    tra = simulate(design.manifold, UnitSMC(ex.q), (3.5, 1.5), 6.0, record_every=50)
    trs = simulate(ex.manifold, UnitSMC(ex.q), (2.0, 1.0), 2.0, record_every=50)
    trr = simulate(ex.manifold, RobustController(ex.default_transient((2.0, 1.0)), ex.q), (2.0, 1.0), 4.0,
                   record_every=50)
    return tra, trs, trr


def _paths(artist):
    """The vertex arrays of a contour set / collection."""
    return [p.vertices for p in artist.get_paths() if len(p.vertices)]


def _filled_contains(artist, point):
    return any(Path(p.vertices, p.codes).contains_point(point) for p in artist.get_paths() if len(p.vertices))


def _near(paths, point, tol):
    return min(np.min(np.linalg.norm(v - np.asarray(point), axis=1)) for v in paths) < tol


# --------------------------------------------------------------------------- primitives
def test_draw_D_fills_the_unsafe_set_yellow(ex):
    fig, ax = drawing.new_figure()
    fill = drawing.draw_D(ax, ex.energy.cbf.unsafe, bounds=[[0.5, 3.5], [-1.5, 1.5]], k=300)
    assert fill.get_gid() == "D"
    assert np.allclose(fill.get_facecolor()[0][:3], np.array([int(COLORS["D"][i:i + 2], 16) for i in (1, 3, 5)]) / 255)
    assert _filled_contains(fill, (2.0, 0.0))          # the centre of D
    assert not _filled_contains(fill, (2.0, 0.95))     # in X but h > 4
    assert not _filled_contains(fill, (0.0, 0.0))


def test_draw_D_returns_none_where_D_is_not_in_view(ex):
    fig, ax = drawing.new_figure()
    assert drawing.draw_D(ax, ex.energy.cbf.unsafe, bounds=[[-3, -1], [-1, 1]], k=50) is None


def test_dX_is_a_dashed_black_rectangle(ex):
    fig, ax = drawing.new_figure()
    rect = drawing.draw_X_boundary(ax, ex.energy.region)
    assert rect.get_gid() == "dX"
    assert rect.get_linestyle() == "--"
    assert (rect.get_x(), rect.get_y(), rect.get_width(), rect.get_height()) == (1.0, -1.0, 2.0, 2.0)


def test_manifold_contour_passes_through_the_crossings(ex):
    fig, ax = drawing.new_figure()
    cs = drawing.draw_manifold(ax, ex.manifold, bounds=[[-3, 4], [-2.5, 2.5]], k=500)
    paths = _paths(cs)
    for p in ([2.0, -1.0], [1.0, -0.5], [0.0, 0.0], [-2.0, 1.0]):   # on x1 + 2 x2 = 0, or its ends on dX
        assert _near(paths, p, 0.02), p
    # the unsafe closed branch through D is part of {sigma = 0}
    assert _near(paths, [2.0, 0.0074], 0.02)


def test_manifold_outside_F_drops_the_branch_through_D(ex):
    fig, ax = drawing.new_figure()
    cs = drawing.draw_manifold(ax, ex.manifold, bounds=[[-3, 4], [-2.5, 2.5]], k=500, part="outside_F")
    paths = _paths(cs)
    assert _near(paths, [0.0, 0.0], 0.02)
    assert not _near(paths, [2.0, 0.0074], 0.05)
    cs_in = drawing.draw_manifold(ax, ex.manifold, bounds=[[-3, 4], [-2.5, 2.5]], k=500, part="inside_F")
    assert cs_in.get_gid() == "manifold_in_F"
    assert _near(_paths(cs_in), [2.0, 0.0074], 0.02)
    with pytest.raises(ValueError, match="part"):
        drawing.draw_manifold(ax, ex.manifold, part="some")


def test_scene_outside_F_draws_S_sf_and_returns_its_handles(ex):
    fig, ax = drawing.new_figure()
    h = drawing.scene(ax, ex.manifold, [[0.5, 3.5], [-1.5, 1.5]], k=200, manifold_part="outside_F",
                      manifold_label="S")
    assert [x.get_label() for x in h] == [r"$\mathcal{D}$", r"$\partial\mathcal{X}$", "S"]
    assert len(drawing.find(ax, "manifold")) == 1 and not drawing.find(ax, "manifold_in_F")
    assert [len(drawing.find(ax, g)) for g in ("D", "dX", "origin")] == [1, 1, 1]


def test_draw_signal_bins_as_mean_and_band_or_as_maximum():
    fig, ax = drawing.new_figure()
    t = np.linspace(0.0, 1.0, 10_000)
    switching = np.where(np.arange(10_000) % 2, 1.0, -1.0)
    (mean,) = drawing.draw_signal(ax, t, switching, "C0", bins=100)
    assert len(mean.get_xdata()) == 100 and np.allclose(mean.get_ydata(), 0.0)   # the local average
    assert len(ax.collections) == 1                                              # its min-max band
    (top,) = drawing.draw_signal(ax, t, t, "C1", bins=100, band=False)
    assert np.array_equal(top.get_xdata(), t[::100]) and np.array_equal(top.get_ydata(), t[99::100])
    (raw,) = drawing.draw_signal(ax, t[:150], t[:150], "C2", bins=100, band=False)   # short: as it is
    assert len(raw.get_xdata()) == 150 and len(ax.collections) == 1


def test_new_figure_by_name_with_a_constrained_layout():
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    fig, axd = drawing.new_figure(mosaic=[["a", "b"]], figsize=(4, 2), constrained=True)
    assert sorted(axd) == ["a", "b"] and isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    ln = drawing.mark_tf(axd["a"], 0.5, "tf")
    assert ln.get_gid() == "tf" and tuple(ln.get_xdata()) == (0.5, 0.5)


def test_X_minus_F_and_dD0(ex):
    fig, ax = drawing.new_figure()
    b = [[0.95, 3.05], [-1.05, 1.05]]
    green = drawing.draw_X_minus_F(ax, ex.manifold, b, k=400)
    assert green.get_gid() == "XminusF"
    assert _filled_contains(green, (1.02, 0.0))       # the strip along x1 = 1 is outside F
    assert not _filled_contains(green, (2.0, 0.0))
    red = drawing.draw_D0_boundary(ax, ex.energy, b, k=400)
    assert red.get_gid() == "dD0"
    W = ex.energy.numeric("W0")
    verts = np.concatenate(_paths(red))
    assert np.max(np.abs(W(verts))) < 0.5              # the red line is the level W0 = 0 (grid accuracy)


# --------------------------------------------------------------------------- the figures
@pytest.mark.slow
def test_figure1_has_both_manifolds_and_the_three_trajectories(ex, design, runs):
    fig = construction_figures.figure1(ex, design, *runs, k=200)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    a, b = fig.axes
    assert drawing.find(a, "D") and drawing.find(b, "D")
    assert drawing.find(a, "classical") and not drawing.find(a, "manifold")
    assert drawing.find(a, "trajectory:smc")
    assert drawing.find(b, "manifold") and drawing.find(b, "manifold_in_F")
    assert drawing.find(b, "trajectory:smc") and drawing.find(b, "trajectory:robust")
    line = drawing.find(a, "classical")[0]
    x, y = line.get_data()
    assert np.allclose(y, -design.c[0] * x)
    assert drawing.find(b, "trajectory:robust")[0].get_color() == COLORS["robust"]


def test_figure2_draws_the_nested_sets(ex):
    fig = construction_figures.figure2(ex, k=250)
    ax = fig.axes[0]
    for gid in ("XminusF", "F", "D0", "dD0", "D", "dX"):
        assert drawing.find(ax, gid), gid
    F, D0, D = (drawing.find(ax, g)[0] for g in ("F", "D0", "D"))
    assert _filled_contains(D, (2.0, 0.0)) and _filled_contains(D0, (2.0, 0.0)) and _filled_contains(F, (2.0, 0.0))
    # a point of D0 outside D, and a point of F outside D0
    assert _filled_contains(D0, (2.0, 0.83)) and not _filled_contains(D, (2.0, 0.83))
    assert _filled_contains(F, (2.0, 0.9)) and not _filled_contains(D0, (2.0, 0.9))


def test_figure3_left_and_zoom(ex):
    fig = construction_figures.figure3(ex, k=250)
    a, b = fig.axes[:2]
    assert drawing.find(a, "D") and drawing.find(a, "dX") and drawing.find(a, "manifold")
    assert not drawing.find(a, "XminusF")
    assert drawing.find(b, "XminusF") and drawing.find(b, "dD0") and drawing.find(b, "manifold")
    assert b.get_xlim() == pytest.approx((0.95, 3.05))


def test_sets_and_g0_figures(ex):
    fig = construction_figures.sets_figure(ex, k=200)
    assert all(drawing.find(ax, "U") and drawing.find(ax, "D0") for ax in fig.axes[:2])
    sing = manifold_checks.g0_singularity(ex.manifold)
    fig = construction_figures.g0_figure(ex, sing, k=200)
    assert drawing.find(fig, "g0_zero") and drawing.find(fig, "singular_cells")


def test_corner_figure_marks_the_arc_and_the_F_steps(ex):
    conn = manifold_checks.connectivity(ex.manifold)
    arcs = construction.unsafe_branch_outside_F(ex.manifold)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(ex.manifold, RobustController(ex.default_transient((3.5, 1.5)), ex.q), (3.5, 1.5), 3.2)
    fig = construction_figures.corner_figure(ex, conn, arcs, tr, k=200)
    a, b = fig.axes[:2]
    assert drawing.find(a, "arc_outside_F") and drawing.find(a, "extra_component")
    marks = drawing.find(b, "samples_in_F")[0]
    assert len(marks.get_xdata()) == int(ex.manifold.F_contains(tr.x).sum()) > 0


def test_time_figures(ex):
    x0 = (2.0, 1.0)
    tr = simulate(ex.manifold, RobustController(ex.default_transient(x0), ex.q), x0, 4.0, record_every=20)
    band = metrics.euler_band(ex.manifold, tr)
    fig = construction_figures.lemma1_figure([(x0, tr)], bands=[band])
    assert drawing.find(fig, "sigma") and drawing.find(fig, "phi") and drawing.find(fig, "euler_band")
    assert drawing.find(fig, "gain")
    assert len(drawing.find(fig, "tf")) == 4
    assert fig.axes[3].get_xlabel() == r"$t$ [s]"
    fig = construction_figures.lemma1_figure([(x0, tr)], gain=False)
    assert len(fig.axes) == 3 and not drawing.find(fig, "gain")
    info = {"T_paper": 0.35, "T_comparison": 0.5, "reach_time": tr.summary.reach_time}
    fig = construction_figures.unknown_ic_figure(tr, info)
    assert drawing.find(fig, "T_paper") and drawing.find(fig, "T_comparison")


# --------------------------------------------------------------------------- determinism
@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["png", "svg"])
def test_saved_figure_bytes_are_deterministic(ex, tmp_path, fmt):
    paths = []
    for i in range(2):
        fig = construction_figures.figure3(ex, k=150)
        p = tmp_path / f"f{i}.{fmt}"
        save(fig, p)
        paths.append(p)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[0].stat().st_size > 1000


def _reaching_runs(ex, betas, x0=(2.0, 1.0)):
    """Chapter 5's reaching phases [(beta, trajectory)] from x0 with alpha = sigma(x0)/2."""
    out = []
    for beta in betas:
        phi = TrigTransient.paper_family(float(ex.manifold.sigma_at(x0)[0]) / 2, beta)
        out.append((beta, simulate(ex.manifold, RobustController(phi, ex.q), x0, phi.tf + 1.0, check_phi=False,
                                   step_check=False)))
    return out


def test_beta_figure(ex):
    from types import SimpleNamespace

    scan = SimpleNamespace(scanned=np.array([[-1.0, 0.1], [0.0, 0.15], [1.0, 0.2]]), paper_beta=0.0, paper_margin=0.15)
    runs = _reaching_runs(ex, [2.0])
    fig = construction_figures.beta_figure(ex, [((2.0, 1.0), scan)], runs, k=150)
    a, b = fig.axes[:2]
    (line,) = drawing.find(a, "margin_scan")
    assert np.allclose(line.get_ydata(), [0.1, 0.15, 0.2])
    assert drawing.find(a, "paper_beta") and drawing.find(b, "trajectory:robust") and drawing.find(b, "D")


def test_beta_figure_curves_are_told_apart(ex):
    """Each curve has its own colour and marker (one qualitative palette), not shades of blue,
    and the legends sit below the axes, over no data."""
    from types import SimpleNamespace

    import matplotlib
    from matplotlib.colors import to_rgba

    scans = [((x, 1.0), SimpleNamespace(scanned=np.array([[-1.0, 0.1 + i], [1.0, 0.2 + i]]), paper_beta=None,
                                        paper_margin=None)) for i, x in enumerate((2.0, 2.5, 3.5))]
    runs = _reaching_runs(ex, [-1.0, 0.0, 2.0])
    fig = construction_figures.beta_figure(ex, scans, runs, k=150)
    a, b = fig.axes[:2]
    tab10 = {to_rgba(matplotlib.colormaps["tab10"](j)) for j in range(10)}
    for ax, tag in ((a, "margin_scan"), (b, "trajectory:robust")):
        lines = drawing.find(ax, tag)
        assert len(lines) == 3
        colours = [to_rgba(ln.get_color()) for ln in lines]
        assert len(set(colours)) == 3 and set(colours) <= tab10
        assert len({ln.get_marker() for ln in lines}) == 3
        leg = ax.get_legend()
        fig.canvas.draw()
        box, axbox = leg.get_window_extent(), ax.get_window_extent()
        assert box.y1 <= axbox.y0 + 1           # below the axes
    # x0 in (a) and beta in (b) share no colour and no marker
    la, lb = drawing.find(a, "margin_scan"), drawing.find(b, "trajectory:robust")
    assert not {to_rgba(ln.get_color()) for ln in la} & {to_rgba(ln.get_color()) for ln in lb}
    assert not {ln.get_marker() for ln in la} & {ln.get_marker() for ln in lb}
