"""The library's general plots (ssmc.general_plots) work for any n >= 2 and m >= 1, with the legend off the data."""
from __future__ import annotations

import warnings

import numpy as np

import pytest

from ssmc import examples, general_plots, plotting
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulation import simulate
from ssmc.errors import SSMCError, SSMCWarning

from figure_checks import assert_figure_legends_clear


def _runs(ex, x0, horizon=1.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return [(simulate(ex.manifold, c, x0, horizon, record_every=20), name, name)
                for c, name in ((RobustController(ex.default_transient(x0), ex.q), "robust"),
                                (NominalController(), "nominal"), (UnitSMC(ex.q), "smc"))]


@pytest.mark.slow
@pytest.mark.parametrize("name, panels", [("example2", 1), ("example3", 3)])
def test_phase_portrait_any_n(name, panels):
    ex = examples.get(name)
    fig = general_plots.phase_portrait(ex.manifold, _runs(ex, ex.initial_conditions[0]))
    assert len(fig.axes) == panels
    assert_figure_legends_clear(fig)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["robust", "nominal", "smc"] and "origin" in labels


@pytest.mark.slow
@pytest.mark.parametrize("name, m", [("example2", 1), ("example3", 2)])
def test_time_series_one_panel_row_per_input(name, m):
    ex = examples.get(name)
    fig = general_plots.time_series(_runs(ex, ex.initial_conditions[0]), tf=1.0)
    assert len(fig.axes) == 2 * (m + 1)
    assert_figure_legends_clear(fig)


def test_plots_refuse_bad_runs():
    ex = examples.get("example2")
    with pytest.raises(SSMCError, match="^runs: no trajectory"):
        general_plots.phase_portrait(ex.manifold, [])
    with pytest.raises(SSMCError, match="^pairs: "):
        general_plots.phase_portrait(ex.manifold, _runs(ex, (2.0, 1.0), 0.1), pairs=[(0, 0)])
    with pytest.raises(SSMCError, match="^runs: entry 0 has role 'blue'"):
        tr = _runs(ex, (2.0, 1.0), 0.1)[0][0]
        general_plots.time_series([(tr, "x", "blue")])


def _ulp_noise(a, seed):
    """``a`` with every entry moved up or down by one ulp, at random: another CPU's last bits."""
    rng = np.random.default_rng(seed)
    return np.where(rng.random(a.shape) < 0.5, np.nextafter(a, np.inf), np.nextafter(a, -np.inf))


def _drawn(a, seed=None):
    """A figure of a line, a contour, markers, a polygon and a text, all computed from ``a``,
    drawn; returns the figure and its PNG bytes."""
    import io

    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle

    d = a if seed is None else _ulp_noise(a, seed)
    fig = plotting.figure(figsize=(4, 3))
    ax = fig.subplots()
    t = np.linspace(0.0, 1.0, d.shape[1])
    ax.plot(t, d[0], lw=0.8)
    ax.contour(t, t, np.add.outer(d[1], d[0]), levels=[0.3])
    ax.scatter(t[::50], d[0][::50], s=4)
    ax.fill(t[:40], d[1][:40], alpha=0.3)
    ax.fill_between(t[100:150], d[0][100:150], d[1][100:150], alpha=0.3)
    ax.add_collection(LineCollection([np.column_stack([t[:20], d[1][:20]])]))
    ax.add_collection(PatchCollection([Circle((d[0][5], d[1][5]), 0.05)]))   # drawn as it is
    ax.text(d[0][3], d[1][3], "x")
    ax.text(0.5, 1.02, "title-like", transform=ax.transAxes)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return fig, buf.getvalue()


def _data_of(fig):
    ax = fig.axes[0]
    return ([np.asarray(ln.get_xydata()) for ln in ax.lines]
            + [p.vertices for c in ax.collections[:-1] for p in c.get_paths()]
            + [np.asarray(c.get_offsets()) for c in ax.collections]
            + [np.asarray(p.get_xy()) for p in ax.patches] + [np.asarray(t.get_position()) for t in ax.texts])


def test_figures_snap_their_data_so_last_bits_do_not_reach_the_pixels():
    # Two floating-point environments give a curve's coordinates with other last bits, and the
    # renderer's discrete decisions can turn that into another pixel (seen: chapter 6's Figure 5
    # on an AVX-512 CPU).  plotting.figure draws every data coordinate rounded to 2**-20 of its
    # axis span, so ulp-level differences give the same drawn data and the same PNG bytes.
    rng = np.random.default_rng(7)
    a = np.cumsum(rng.standard_normal((2, 301)), axis=1) / 30.0
    fig0, png0 = _drawn(a)
    for seed in (1, 2, 3):
        fig, png = _drawn(a, seed)
        assert all(np.array_equal(u, v) for u, v in zip(_data_of(fig0), _data_of(fig)))
        assert png == png0
    ax = fig0.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    qx, qy = plotting.snap_quantum(x0, x1), plotting.snap_quantum(y0, y1)
    assert qx <= plotting.SNAP * abs(x1 - x0) and qy <= plotting.SNAP * abs(y1 - y0)
    line = np.asarray(ax.lines[0].get_xydata())
    t = np.linspace(0.0, 1.0, a.shape[1])
    assert np.all(np.abs(line[:, 1] - a[0]) <= qy / 2) and np.all(np.abs(line[:, 0] - t) <= qx / 2)
    assert np.array_equal(line[:, 1] / qy, np.rint(line[:, 1] / qy))      # on the grid, exactly
    assert ax.texts[1].get_position() == (0.5, 1.02)                      # axes coordinates: untouched


def test_snapping_keeps_a_log_axis_relative():
    fig = plotting.figure(figsize=(3, 2))
    ax = fig.subplots()
    y = np.geomspace(1e-9, 1e3, 50)
    ax.semilogy(np.arange(50.0), y)
    plotting.snap_coordinates(fig)
    got = np.asarray(ax.lines[0].get_ydata())
    assert np.all(np.abs(got / y - 1.0) <= 2.0 ** -20)                    # 1e-9 is not rounded away


def test_snapping_keeps_masked_gaps():
    fig = plotting.figure(figsize=(3, 2))
    ax = fig.subplots()
    y = np.ma.masked_greater(np.sin(np.linspace(0.0, 6.0, 40)), 0.8)
    ax.plot(np.linspace(0.0, 6.0, 40), y)
    ax.scatter(np.arange(3.0), np.ma.array([1.0, 2.0, 3.0], mask=[False, True, False]))
    plotting.snap_coordinates(fig)
    got = ax.lines[0].get_ydata()
    assert np.ma.isMaskedArray(got) and np.array_equal(np.ma.getmaskarray(got), np.ma.getmaskarray(y))
    assert np.ma.getmaskarray(ax.collections[0].get_offsets())[1].all()
