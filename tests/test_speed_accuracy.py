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


def test_every_preset_point_is_a_valid_flag_set_of_its_case():
    # each resolution and switch of both presets resolves against its case's parameters (names, types, choices)
    from warpgut.validate import CASES

    sa = load_tool("speed_accuracy")
    for preset in sa.PRESETS.values():
        for case, (_, base, res_grid, variants) in preset.items():
            (key, values), = res_grid.items()
            for extra in [{key: v} for v in values] + variants:
                p = CASES[case].resolve({**base, key: values[0], **extra})
                assert all(p[k] == v for k, v in extra.items())
