"""The library's general plots work for any n >= 2 and m >= 1, with the legend off the data."""
from __future__ import annotations

import warnings

import pytest

from ssmc import examples, plotting
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulate import simulate
from ssmc.systems import SSMCError, SSMCWarning

from figure_checks import assert_figure_legends_clear


def _runs(ex, x0, horizon=1.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return [(simulate(ex.manifold, c, x0, horizon, record_every=20), name, name)
                for c, name in ((RobustController(ex.default_transient(x0), ex.q), "robust"),
                                (NominalController(), "nominal"), (UnitSMC(ex.q), "smc"))]


@pytest.mark.parametrize("name, panels", [("example2", 1), ("example3", 3)])
def test_phase_portrait_any_n(name, panels):
    ex = examples.get(name)
    fig = plotting.phase_portrait(ex.manifold, _runs(ex, ex.initial_conditions[0]))
    assert len(fig.axes) == panels
    assert_figure_legends_clear(fig)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["robust", "nominal", "smc"] and "origin" in labels


@pytest.mark.parametrize("name, m", [("example2", 1), ("example3", 2)])
def test_time_series_one_panel_row_per_input(name, m):
    ex = examples.get(name)
    fig = plotting.time_series(_runs(ex, ex.initial_conditions[0]), tf=1.0)
    assert len(fig.axes) == 2 * (m + 1)
    assert_figure_legends_clear(fig)


def test_plots_refuse_bad_runs():
    ex = examples.get("example2")
    with pytest.raises(SSMCError, match="^runs: no trajectory"):
        plotting.phase_portrait(ex.manifold, [])
    with pytest.raises(SSMCError, match="^pairs: "):
        plotting.phase_portrait(ex.manifold, _runs(ex, (2.0, 1.0), 0.1), pairs=[(0, 0)])
    with pytest.raises(SSMCError, match="^runs: entry 0 has role 'blue'"):
        tr = _runs(ex, (2.0, 1.0), 0.1)[0][0]
        plotting.time_series([(tr, "x", "blue")])
