"""The validation case "plate" (oscillating cantilever, Gray, Monaghan & Swift 2001; REFERENCE §5), small, on the
CPU device, against the thin-plate period T = 2 pi / omega, omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)).

At the resolution a CPU test affords (H / dx = 4) the SPH plate is ~30 % slow, with or without the Bonet-Lok
gradient correction (the case's default): four layers do not resolve the bending field near the faces. So the
5 % bound is an expected failure here (strict), and the other tests pin what holds: the simulated period is the
SPH discretisation's own (the linearised eigen-period, to 1.5 %), and that eigen-period lies within 5 % of the
theory at H / dx = 16 with the correction (tests/test_gradient_correction.py; the GPU runs at H / dx = 16 are
in docs/validation.md), while the plain sums converge at first order only."""

import math

import numpy as np
import pytest

from warpgut.validate import CASES, plate, run_case

# the default geometry (REFERENCE §5: L = 0.2 m, H = 0.02 m) at H / dx = 4 (other lengths: the eigen-analysis
# tests below, and docs/validation.md)
GEOMETRIES = {"L0.20_H0.02": {"length": 0.2, "thickness": 0.02}}
# a tip speed 1/33 of the default (amplitude 0.08 mm, 0.004 H): the density's change per step at the outer fibre is
# about one float32 unit of rho, as in the GPU plates at H / dx 12-16, so the period pins the compensated density
# sum too (plain float32 sums made this plate 1.8 % slower than its linearised period, and the GPU plates 15-20 %)
TIP_SPEED = 0.0015
XFAIL_5PC = pytest.mark.xfail(
    strict=True,
    reason="H / dx = 4 (the CPU test's resolution) leaves the plate 32 % slow; 5 % needs H / dx >= 12 with the "
           "gradient correction (the GPU and CPU runs in docs/validation.md)")


@pytest.fixture(scope="module", params=sorted(GEOMETRIES))
def plate_run(request, device):
    flags = {**GEOMETRIES[request.param], "tip_speed": TIP_SPEED, "device": str(device)}
    return flags, run_case("plate", flags)


def _discretisation_error(flags):
    p = CASES["plate"].resolve(flags)
    T_ref = plate.thin_plate_period(p["length"], p["thickness"], p["density"], p["youngs_modulus"],
                                    p["poisson_ratio"])
    return plate.linearised_sph_period(p) / T_ref - 1.0, p


def test_fit_recovers_the_period_of_a_sampled_sinusoid():
    T, t = 0.3, np.linspace(0.0, 0.45, 400)
    y = 1e-3 * np.sin(2 * math.pi * t / T) + 2e-5 * np.sin(2 * math.pi * 6.27 * t / T) + 1e-5
    fit = plate.fit_sinusoid(t, y, 2 * math.pi / 0.25)
    assert fit["period"] == pytest.approx(T, rel=2e-3)
    assert fit["amplitude"] == pytest.approx(1e-3, rel=0.03)


@XFAIL_5PC
def test_plate_period_within_5_percent_of_thin_plate_theory(plate_run):
    _, res = plate_run
    assert res["error"]["period"] < 0.05, res["measured"]["period_s"]


def test_plate_period_is_the_sph_discretisation_period(plate_run):
    """The simulated period's distance from the thin-plate theory is the spatial discretisation's (linearised
    SPH), to 0.3 %: the time stepping, the clamp, the float32 sums and the fit add no error of their own."""
    flags, res = plate_run
    err_lin, p = _discretisation_error(flags)
    signed = res["error"]["period_signed"]
    assert signed == pytest.approx(err_lin, abs=0.003)
    dx_over_H = p["dx"] / p["thickness"]
    assert 0.0 < signed < 1.6 * dx_over_H  # too slow, by the first-order surface (and root) error at most
    assert res["measured"]["periods_fitted"] > 1.0 and res["measured"]["fit_rms_residual"] < 0.05
    assert res["measured"]["clamp_max_displacement_m"] < 1e-6 * p["thickness"]
    # small amplitude: the tip moves ~0.004 H (V0 / omega), its mean displacement stays near the axis
    assert res["measured"]["tip_amplitude_m"] == pytest.approx(res["reference"]["tip_amplitude_m"], rel=0.4)
    assert res["measured"]["tip_amplitude_m"] < 0.01 * p["thickness"]
    assert abs(res["measured"]["tip_offset_m"]) < 0.05 * res["measured"]["tip_amplitude_m"]


@pytest.mark.parametrize("geometry", [{"length": 0.2, "thickness": 0.02}, {"length": 0.3, "thickness": 0.02},
                                      {"length": 0.2, "thickness": 0.01}])
def test_plain_sph_plate_converges_to_thin_plate_theory(geometry):
    """The linearised SPH period of the paper's plain sums (no gradient correction, held clamp) tends to the
    thin-plate period as dx / H -> 0 at first order, for three lengths and thicknesses: the error halves from
    H / dx = 8 to 16, and its first-order extrapolation 2 e(16) - e(8) lies within 2 % of the theory (the
    Timoshenko correction is 0.2-0.6 % here)."""
    e8, _ = _discretisation_error({**geometry, "dx": geometry["thickness"] / 8, "gradient_correction": 0})
    e16, _ = _discretisation_error({**geometry, "dx": geometry["thickness"] / 16, "gradient_correction": 0})
    assert 0.0 < e16 < e8 and 0.45 < e16 / e8 < 0.6, (e8, e16)
    assert abs(2.0 * e16 - e8) < 0.02, (e8, e16)


def test_plain_sph_plate_within_5_percent_at_40_particles_through_the_thickness():
    err, _ = _discretisation_error({"length": 0.2, "thickness": 0.02, "dx": 0.0005, "gradient_correction": 0})
    assert 0.0 < err < 0.05, err


def test_held_clamp_compliance_is_first_order():
    """The held block passes on about half the root's stress (a partial hinge): its period exceeds the mirror
    clamp's by ~11 % at L / H = 5, H / dx = 4, and the excess shrinks with dx (3 % at H / dx = 16)."""
    flags = {"length": 0.1, "thickness": 0.02, "gradient_correction": 0}
    gaps = []
    for dx in (0.005, 0.00125):
        held, _ = _discretisation_error({**flags, "dx": dx, "clamp": "held"})
        mirror, _ = _discretisation_error({**flags, "dx": dx, "clamp": "mirror"})
        assert 0.0 < mirror < held, (mirror, held)
        gaps.append((1.0 + held) / (1.0 + mirror) - 1.0)
    assert 0.08 < gaps[0] < 0.14 and gaps[1] < 0.5 * gaps[0], gaps
