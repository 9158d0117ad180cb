"""Figures 4-7 and the nominal-law figures of chapters 6 and 7: what their captions claim.

Short runs (a few tenths of the chapters' horizons) keep this quick; the properties tested do
not depend on the horizon: every path inside the axes, one start marker per initial condition,
``t_f`` labelled above the plot area, legends and colour bars off the data and off each other.
"""
from __future__ import annotations

import numpy as np
import pytest

from ssmc import examples, filippov
from ssmc.book import example_runs
from ssmc.book.plots import example_figures
from ssmc.plotting import use_style

from figure_checks import assert_figure_legends_clear, draw


@pytest.fixture(scope="module", autouse=True)
def _style():
    use_style()


@pytest.fixture(scope="module")
def ex2():
    return examples.get("example2")


@pytest.fixture(scope="module")
def runs2():
    return example_runs.example2_runs(horizon_scale=0.1)


@pytest.fixture(scope="module")
def runs3():
    return example_runs.example3_runs(horizon_scale=0.1)


def test_data_limits_hold_every_point_with_a_margin():
    xlim, ylim = example_figures.data_limits([np.array([[0.0, -1.0], [4.0, 1.0]])], [[(1, 3), (-2, 0)]], 0.1)
    assert xlim == pytest.approx((-0.4, 4.4)) and ylim == pytest.approx((-2.3, 1.3))


def test_fig5_draws_every_path_whole_with_a_marker_per_start(ex2, runs2):
    fig = example_figures.fig5(ex2, runs2["robust"], runs2["nominal"])
    r = draw(fig)
    axs = fig.axes[:2]
    for ax, kind in zip(axs, ("robust", "nominal")):
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        for run in runs2[kind]:
            x = run.trajectory.x
            assert x0 < x[:, 0].min() and x[:, 0].max() < x1, f"{run.label}: x1 clipped"
            assert y0 < x[:, 1].min() and x[:, 1].max() < y1, f"{run.label}: x2 clipped"
        starts = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 1]
        assert sorted(ln.get_marker() for ln in starts) == sorted(example_figures.IC_MARKERS)
    # the robust path from (3.5, 1.5) reaches x1 ~ 4.09 within the first 1.5 s: inside the axes
    assert axs[0].get_xlim()[1] > 4.09
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert r"$\{\sigma = 0\} \cap \mathcal{F}$" in labels and r"$\mathcal{S}_{\mathrm{sf}}$" in labels
    assert sum(lab.startswith("$x_0=$") for lab in labels) == 3
    assert_figure_legends_clear(fig, r)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["fig4", "fig6"])
def test_tf_is_labelled_above_the_plot_area(ex2, runs2, runs3, which):
    if which == "fig4":
        fig = example_figures.fig4(ex2, runs2["robust"][0], runs2["nominal"][0])
        tf = runs2["robust"][0].summary.tf
    else:
        fig = example_figures.fig6(examples.get("example3"), runs3["robust"], runs3["nominal"])
        tf = runs3["robust"].summary.tf
    r = draw(fig)
    found = 0
    for ax in fig.axes:
        for sec in [c for c in ax.get_children() if hasattr(c, "get_xticklabels") and c is not ax]:
            for lab in sec.get_xticklabels():
                if lab.get_text() == r"$t_f$":
                    found += 1
                    assert lab.get_window_extent(r).y0 >= ax.get_window_extent(r).y1 - 0.5   # above the data
                    assert sec.get_xticks()[0] == pytest.approx(tf)
    assert found == 2                                    # on both panels of the first row
    assert not [t for ax in fig.axes for t in ax.texts if "t_f" in t.get_text()]   # no label over the data


def test_nominal_map_colour_bar_and_legend_overlap_nothing(ex2):
    box = [(0.9, 3.1), (-1.1, 1.1)]
    nmap = example_runs.nominal_map(ex2, box, k=41)
    curves = example_runs.zero_set_curves(ex2, box, k=201)
    x0 = ex2.initial_conditions[1]
    eul = [example_runs.run(ex2, x0, "nominal", dt=dt, horizon=0.1) for dt in (1e-4, 5e-5)]
    fil = filippov.nominal_filippov(ex2, x0, 0.1)
    fig = example_figures.fig_nominal_map(ex2, nmap, curves, eul, fil)
    r = draw(fig)
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    (cbar,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(panels) == 2
    cb = cbar.get_tightbbox(r)
    for ax in panels:
        assert not cb.overlaps(ax.get_tightbbox(r)), "the colour bar overlaps a panel or its labels"
    assert not [ax for ax in panels if ax.get_legend() is not None]      # no legend inside a panel
    assert_figure_legends_clear(fig, r)
    fig = example_figures.fig_nominal_time(ex2, eul, fil, tmax=0.1)
    r = draw(fig)
    assert not [ax for ax in fig.axes if ax.get_legend() is not None]
    assert_figure_legends_clear(fig, r)


def test_fig7_titles_match_panels_and_3d_panels_are_large(runs3):
    ex3 = examples.get("example3")
    unsafe = ex3.energy.cbf.unsafe
    surf = example_runs.surface_grid(unsafe, n_theta=12, n_phi=8, bisections=30)
    shadows = example_runs.projection_shadows(unsafe, k=41, k_other=11)
    fig = example_figures.fig7(ex3, runs3, surf, shadows)
    r = draw(fig)
    ax3, axz = fig.axes[:2]
    assert axz.get_title() == r"zoom on $\mathcal{X}$ (dashed box)"
    # the zoom shows X: its limits hold X's box
    b = ex3.energy.region.bounds_float()
    for lim, (lo, hi) in zip((axz.get_xlim(), axz.get_ylim(), axz.get_zlim()), b):
        assert lim[0] <= lo and hi <= lim[1]
    W, H = fig.get_size_inches() * fig.dpi
    for ax in (ax3, axz):
        e = ax.get_window_extent(r)
        # each 3-D panel: well over a third of the width (the first edition's were under 0.32)
        # and over 40 % of the height
        assert e.width > 0.36 * W and e.height > 0.4 * H
        # the title sits inside the panel's own box, just above the 3-D drawing
        t = ax.title.get_window_extent(r)
        assert e.y0 < t.y0 and t.y1 <= e.y1 + 1
    assert_figure_legends_clear(fig, r)


@pytest.mark.slow
def test_channel_figure_legend_off_the_data(runs3):
    study = example_runs.channel_study(horizon_scale=0.02)
    fig = example_figures.fig_channels(study)
    r = draw(fig)
    assert not [ax for ax in fig.axes if ax.get_legend() is not None]
    assert_figure_legends_clear(fig, r)
