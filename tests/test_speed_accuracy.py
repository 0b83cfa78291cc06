"""tools/speed_accuracy.py: the observed order it reports is the slope of log error against log dx."""

import pytest
from _tools import load_tool


def test_observed_order_of_synthetic_series():
    sa = load_tool("speed_accuracy")
    points = [{"case": "a", "series": "dx", "flags": {"dx": dx}, "error": 3.0 * dx**2} for dx in (0.4, 0.2, 0.1)]
    points += [{"case": "b", "series": "dx", "flags": {"dx": dx}, "error": 0.5 * dx} for dx in (0.3, 0.1)]
    points += [{"case": "a", "series": "cfl=0.5", "flags": {"dx": 0.2}, "error": 1.0},  # switches: not in the order
               {"case": "b", "series": "dx", "flags": {"dx": 0.05}, "error": None}]  # an unstable run: left out
    orders = sa.observed_orders(points)
    assert orders["a"]["order"] == pytest.approx(2.0, abs=1e-9)
    assert orders["a"]["pairwise"] == pytest.approx([2.0, 2.0], abs=1e-9)
    assert orders["b"]["order"] == pytest.approx(1.0, abs=1e-9) and orders["b"]["dx"] == [0.3, 0.1]
