"""The solid validation cases "yield" (radial return, eq 12-16) and "brittle-bar" (damage, eq 17-19), small, on
the CPU device, against their analytic references (REFERENCE §5)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import warpgut.validate.brittle_bar as brittle_bar  # noqa: F401  (registers "brittle-bar")
import warpgut.validate.yield_block as yield_block  # noqa: F401  (registers "yield")
from warpgut.materials import SolidMaterial
from warpgut.validate import run_case

SMALL_BAR = {"width_cells": 6, "length_cells": 12}


def test_ramped_strain_is_smooth_and_invertible():
    rate, ramp = 0.1, 0.02
    for t in (0.0, 0.5 * ramp, ramp - 1e-9, ramp, 2 * ramp, 0.3):
        eps, eps_dot, _ = yield_block.ramped_strain(t, rate, ramp)
        assert yield_block.time_for_strain(eps, rate, ramp) == pytest.approx(t, abs=1e-9)
    a, b = yield_block.ramped_strain(ramp - 1e-9, rate, ramp), yield_block.ramped_strain(ramp + 1e-9, rate, ramp)
    assert a[0] == pytest.approx(b[0], abs=1e-9) and a[1] == pytest.approx(b[1], rel=1e-6)
    assert yield_block.ramped_strain(0.0, rate, ramp)[1] == 0.0


def test_eq18_alpha_matches_the_material():
    mat = SolidMaterial(kind="brittle", threshold_strain=0.01, weibull_modulus=6.0)
    a13 = brittle_bar.eq18_alpha13(mat.effective_crack_speed, mat.effective_flaw_density, 6.0)
    assert a13 == pytest.approx(mat.alpha_cbrt, rel=1e-12)
    # eq 17 grows nothing at or below the threshold
    assert np.all(brittle_bar.eq17_rate([0.0, 0.005, 0.01], 6.0, a13, 0.01) == 0.0)
    assert brittle_bar.eq17_rate([0.02], 6.0, a13, 0.01)[0] == pytest.approx(3.0 * a13 * 0.02**2)


@pytest.mark.parametrize(
    "flags",
    [
        {},  # E 50 kPa, nu 0.3, yield 250 Pa, H = E / 4
        {"youngs_modulus": 2.0e4, "poisson_ratio": 0.25, "yield_stress": 120.0, "hardening": 1.0e4},  # H = E / 2
    ],
)
def test_yield_slopes_and_no_plastic_strain_below_yield(device, flags):
    res = run_case("yield", {**SMALL_BAR, **flags, "max_strain": 0.015, "device": str(device)})
    E, H, sy = (res["params"][k] for k in ("youngs_modulus", "hardening", "yield_stress"))
    m = res["measured"]
    assert abs(m["post_yield_slope_Pa"] / (E * H / (E + H)) - 1.0) < 0.05, m
    assert abs(m["pre_yield_slope_Pa"] / E - 1.0) < 0.05, m
    # not one particle anywhere has plastic strain while the gauge is below 98 % of the yield stress
    assert m["max_plastic_strain_below_yield"] == 0.0
    assert m["first_yield"]["stress_ratio"] >= 0.98
    assert m["end_mean_plastic_strain"] > 0.0
    assert m["max_kinetic_to_strain_energy"] < 1e-2  # quasi-static
    assert res["passed"]


def test_yield_elastic_run_has_exactly_zero_plastic_strain(device):
    flags = {**SMALL_BAR, "youngs_modulus": 3.0e4, "yield_stress": 200.0, "device": str(device)}
    flags["max_strain"] = 0.8 * flags["yield_stress"] / flags["youngs_modulus"]
    res = run_case("yield", flags)
    assert res["measured"]["end_max_plastic_strain"] == 0.0
    assert res["measured"]["first_yield"] is None
    assert "post_yield_slope" not in res["error"]
    assert abs(res["measured"]["pre_yield_slope_Pa"] / 3.0e4 - 1.0) < 0.05
    assert res["passed"]


BRITTLE_BAR = {"width_cells": 6, "length_cells": 16}


@pytest.mark.parametrize(
    "flags",
    [
        {},  # E 20 kPa, nu 0.3, TS 0.005, weak section 0.85 TS
        {"youngs_modulus": 3.0e4, "poisson_ratio": 0.2, "threshold_strain": 0.004},
    ],
)
def test_brittle_bar_no_damage_below_threshold(device, flags):
    res = run_case("brittle-bar", {**BRITTLE_BAR, **flags, "stretch": 0.8, "device": str(device)})
    assert res["measured"]["damaged_particles"] == 0
    assert res["measured"]["max_damage"] == 0.0
    assert res["measured"]["fragments"] == 1
    assert res["passed"]


@pytest.mark.parametrize(
    "flags",
    [
        {},
        {"youngs_modulus": 3.0e4, "poisson_ratio": 0.2, "threshold_strain": 0.004},
    ],
)
def test_brittle_bar_breaks_in_two_above_threshold(device, flags):
    res = run_case("brittle-bar", {**BRITTLE_BAR, **flags, "stretch": 1.5, "device": str(device)})
    p, m = res["params"], res["measured"]
    E, nu, ts = p["youngs_modulus"], p["poisson_ratio"], p["threshold_strain"] * p["weak_threshold_ratio"]
    M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))  # K + 4G/3
    assert m["fragments"] == 2, m["fragment_particles"]
    assert min(m["fragment_particles"]) > 0.3 * res["particles"]  # two halves, not a chip
    # damage starts where the uniaxial effective strain E eps / M reaches the threshold (eq 19)
    assert abs(m["onset"]["gauge_strain"] / (ts * M / E) - 1.0) < 0.05, m["onset"]
    assert m["onset"]["in_weak_section"]
    # the first damaged particle follows eq 17 integrated over its own effective strain
    eq17 = m["eq17_first_particle"]
    assert eq17["steps_to_full_damage"] == eq17["steps_to_full_damage_eq17"]
    assert eq17["max_damage_difference"] < 1e-4
    assert res["passed"]


def test_cli_json_contract_when_registered(device):
    out = subprocess.run(
        [sys.executable, "-m", "warpgut", "validate", "brittle-bar", "--width-cells", "6", "--length-cells", "16",
         "--stretch", "0.8", "--device", str(device), "--json"],
        capture_output=True, text=True, timeout=600,
    )
    res = json.loads(out.stdout)
    for key in ("case", "params", "measured", "reference", "error", "tolerance", "passed"):
        assert key in res
    assert res["params"]["stretch"] == 0.8 and math.isfinite(res["reference"]["onset_axial_strain"])
    assert out.returncode == (0 if res["passed"] else 4)  # 4: a case that ran and failed (warpgut.cli)
