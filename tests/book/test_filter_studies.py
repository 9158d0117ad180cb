"""The layout helpers of chapter 12 (ssmc.book.filter_studies): the sweep's rule, the orders of
magnitude of chattering quantities, and the tables' cells."""
from __future__ import annotations

from ssmc.book import filter_studies as fs


def test_the_best_value_is_the_most_safe_then_nearest_the_default():
    values = [1e-4, 1e-3, 1e-2, 1e-1, 1.0]
    assert fs.best_value(values, [24, 24, 24, 19, 15]) == 1e-2
    assert fs.best_value([0.01, 0.1, 1.0, 10.0, 100.0], [15] * 5) == 1.0
    # a tie at equal distance in decades goes to the larger (less conservative) value
    assert fs.best_value([0.1, 10.0], [3, 3]) == 10.0
    assert fs.best_value([0.1, 10.0], [3, 4]) == 10.0
    assert fs.best_value([0.1, 10.0], [4, 3]) == 0.1


def test_orders_of_magnitude():
    assert fs.order_of_magnitude(0) == "0"
    assert fs.order_of_magnitude(7) == "$\\sim 10^{0}$"
    assert fs.order_of_magnitude(10) == "$\\sim 10^{1}$"
    assert fs.order_of_magnitude(99999.0) == "$\\sim 10^{4}$"
    assert fs.order_of_magnitude(1000.0) == "$\\sim 10^{3}$"


def test_the_runs_table_prints_chattering_columns_as_orders():
    row = {"law": "ISSf", "verdict": "safe, not converged", "verdict_half": "safe, not converged",
           "min_psi": 0.0164, "margin": 0.1, "entered": False, "effort": 40.8, "max_u": 9.03,
           "tv": 123.0, "switches": 17, "bound": 0.465, "reach": None}
    text = fs.runs_table([row]).data
    assert "$\\sim 10^{2}$" in text and "$\\sim 10^{1}$" in text
    assert "| no |" in text and text.rstrip().endswith("| - |")
    assert fs.counts_text([0.01, 1.0], [24, 15]) == "0.01: 24, 1: 15"
