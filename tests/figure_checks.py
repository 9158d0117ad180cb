"""Shared checks of the figure tests: nothing a figure adds (a legend) may cover its data."""
from __future__ import annotations


def draw(fig):
    """Draw ``fig`` on an Agg canvas and return the renderer (extents are known only after a draw)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def assert_figure_legends_clear(fig, r=None):
    """``fig`` has a figure legend, and no figure legend overlaps any axes with its labels
    (``get_tightbbox``): it covers neither data nor tick labels."""
    r = draw(fig) if r is None else r
    assert fig.legends, "the figure legend is missing"
    for leg in fig.legends:
        box = leg.get_window_extent(r)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_tightbbox(r)), "a legend overlaps an axes (data or labels)"


def assert_axes_legends_clear(fig, count, r=None):
    """``fig`` has ``count`` axes legends, and none overlaps any of its axes (so none covers data)."""
    r = draw(fig) if r is None else r
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == count
    for leg in legends:
        assert not any(leg.get_window_extent(r).overlaps(ax.get_window_extent(r)) for ax in fig.axes)
