"""Where each method fails and what the user sees (tools/stability.py, docs/validation.md "Stability"): each
failure mode is detected and reported with a message that names its cause, and the same case runs clean below
its threshold. The small cases of the tool, on the CPU device (~35 s on one core).

- CFL factor: a dam break (fluid) and a free breathing bead (solid) at CFL 1 run clean; far above their limits
  (~2 for both, tools/stability.py measures them) the run stops with an InstabilityError telling the user to lower
  the CFL factor, and no non-finite state is ever returned silently.
- Tensile correction: the colliding rings break up without it and rebound whole with it in
  tests/test_solid_rings.py (not re-run here); here the cheaper Swegle test (a periodic block in uniform tension)
  shows the same instability: its lattice pairs up without the correction and holds with it.
- Wall penalty: a still column on a penalty wall 1e-6 as strong as the default leaks: the leak meter of `warpgut
  run` catches it and the Simulation reports the liquid that fell out of the domain, naming the wall.
- Mach number: a dam break whose sound speed is the flow speed (reference speed 1/10 of the rule) stops on the
  density check, which tells the user to raise the reference speed.
"""

import math
import re

import numpy as np
import pytest
from _tools import load_tool

import warpgut as wg

st = load_tool("stability")


# CFL factor -----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fluid_cfl_1(device):
    return st.fluid_cfl_probe(1.0, device=device)


def test_fluid_at_cfl_1_runs_clean(fluid_cfl_1):
    r = fluid_cfl_1
    assert r["status"] == "stable", r["message"]
    assert r["health"]["nonfinite"] == 0 and r["health"]["escaped"] == 0
    assert r["peak_speed_m_s"] < r["speed_bound_m_s"]
    assert r["health"]["density_error"] < 0.1
    assert r["answer"] > 0.05  # the front ran 60 mm along the floor (from the 20 mm column)


@pytest.mark.parametrize("cfl", [4.0, 30.0])
def test_fluid_far_above_the_cfl_limit_stops_naming_the_cfl_factor(device, cfl):
    r = st.fluid_cfl_probe(cfl, device=device)
    assert r["status"] == "unstable"
    assert r["message"].startswith("simulation unstable at t = ")
    assert "lower the CFL factor" in r["message"]
    assert r["error_step"] <= 50  # within the first health-check interval


def test_solid_at_cfl_1_runs_clean(device):
    r = st.solid_cfl_probe(1.0, device=device)
    assert r["status"] == "stable", r["message"]
    assert r["health"]["max_speed"] < r["initial_peak_speed_m_s"]  # the breathing decays, no energy gained
    assert r["health"]["density_error"] < 0.01


@pytest.mark.parametrize("cfl", [4.0, 30.0])
def test_solid_far_above_the_cfl_limit_stops_naming_the_cfl_factor(device, cfl):
    r = st.solid_cfl_probe(cfl, device=device)
    assert r["status"] == "unstable"
    assert "density departs" in r["message"] and "a solid straining or breaking up" in r["message"]
    assert "lower the CFL factor" in r["message"]
    assert _worst(r["message"])[0] == "solid"  # the message names the particle that departs most


@pytest.mark.parametrize("cfl", [4.0, 30.0])
def test_no_non_finite_state_is_returned_silently(device, cfl):
    # every normal return of Simulation.run ends with a health check: the state it leaves is finite
    _, sim = st.dam_break(cfl=cfl, device=device)
    with pytest.raises(wg.InstabilityError, match="lower the CFL factor"):
        for _ in range(100):
            sim.run(steps=5)
            assert sim.health()["nonfinite"] == 0
    # with the default check interval (50 steps) the run stops at or before the first check after the first
    # non-finite value (found by a twin run without checks, health read every step)
    _, twin = st.dam_break(cfl=cfl, device=device, check_interval=0)
    first = st.first_nonfinite_step(twin, end_time=1.0)
    _, sim = st.dam_break(cfl=cfl, device=device)
    with pytest.raises(wg.InstabilityError) as err:
        sim.run(end_time=1.0)
    assert first is None or err.value.step <= math.ceil(first / sim.check_interval) * sim.check_interval
    assert "lower the CFL factor" in str(err.value)


# tensile correction (the rings: tests/test_solid_rings.py) ------------------------------------------------------
def test_without_the_tensile_correction_a_stretched_block_fractures(device):
    r = st.tensile_probe(0.0, tension=0.05, device=device)
    assert r["fractured"] and r["outcome"] == "numerical fracture"
    assert r["paired"] > 0.1 and r["min_pair_dx"] < 0.3  # 38 % of the particles paired, nearest 0.08 dx measured
    assert "tensile instability" in r["tensile_message"] and "tensile correction" in r["tensile_message"]


def test_with_the_tensile_correction_the_stretched_block_holds(device):
    r = st.tensile_probe(0.3, tension=0.05, device=device)
    assert not r["fractured"] and r["outcome"] == "lattice holds"
    assert r["min_pair_dx"] > 0.8  # 0.91 dx measured
    assert r["status"] == "completed" and not r["tensile_message"]


# wall penalty ---------------------------------------------------------------------------------------------------
def test_too_soft_a_wall_penalty_leaks_and_is_reported(device):
    r = st.soft_wall_probe(1.0e-6, device=device, stop_on_leak=False)
    assert r["detected"] and r["leaks"] > 0
    assert "fluid particles went through the wall" in r["leak_message"]  # the leak meter of `warpgut run`
    # the Simulation by itself: the leaked liquid falls out of the domain, and the message names the wall
    assert r["status"] == "unstable" and r["error_time_s"] > r["first_leak_s"]
    assert "left the domain" in r["message"] and "wall whose penalty is too soft" in r["message"]


@pytest.mark.parametrize("strength, wall_pressure", [(1.0, "penalty"), (1.0e-6, "adami")])
def test_default_strength_or_adami_wall_holds_the_column(device, strength, wall_pressure):
    r = st.soft_wall_probe(strength, wall_pressure=wall_pressure, device=device)
    assert not r["detected"] and r["leaks"] == 0
    assert r["status"] == "completed", r["message"]


# Mach number ----------------------------------------------------------------------------------------------------
def test_too_high_a_mach_number_stops_on_the_density_error(device):
    r = st.mach_probe(0.1, device=device)
    assert r["status"] == "unstable" and r["detected"]
    assert "density departs" in r["message"] and "limit 10%" in r["message"]
    assert "raise the reference speed" in r["message"]
    assert r["max_density_error"] > 0.1
    kind, ratio, beyond = _worst(r["message"])
    assert kind == "fluid" and abs(ratio - 1.0) > 0.1 and beyond >= 1


def test_a_fully_damaged_solid_particle_may_expand_but_not_compress(device):
    # damage 1 takes a particle's tension away (Benz & Asphaug), so its density falls freely as it comes loose:
    # the health check counts only its compression; an undamaged particle's expansion still stops the run
    model, sim = st.breathing_bead(3.0e-3, device=device)
    nf, ns = model.fluid_count, model.solid_count
    rho0 = float(model.materials[0].density)

    def health(damage: float, ratio: float) -> dict:
        rho = np.full(model.particle_count, rho0, np.float32)
        rho[nf + ns // 2] = ratio * rho0
        sim.state.particle_rho.assign(rho)
        d = np.zeros(ns, np.float32)
        d[ns // 2] = damage
        sim.state.solid_damage.assign(d)
        return sim.health()

    assert health(1.0, 0.7)["density_error"] == 0.0
    assert health(1.0, 1.2)["density_error"] == pytest.approx(0.2, rel=1e-5)
    assert health(0.99, 0.7)["density_error"] == pytest.approx(0.3, rel=1e-5)
    health(1.0, 0.7)
    sim.check()  # all particles at rho0 but the loose one
    health(0.0, 0.85)
    with pytest.raises(wg.InstabilityError, match=r"density departs 15\.0%") as err:
        sim.check()
    assert _worst(str(err.value))[:2] == ("solid", pytest.approx(0.85, rel=1e-5))
    health(1.0, 0.85)
    sim.check()


def test_the_solids_density_tolerance_is_their_own(device):
    # Simulation.solid_density_tolerance bounds the bead particles alone (meal runs: 0.25, for a plastic bead's
    # parting pairs); the liquid keeps density_tolerance, and each phase's breach names a particle of that phase
    dx = 3.0e-3
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, 0.0), reference_speed=0.1)
    b.add_fluid_block((0.0, 0.0, 0.0), (0.03, 0.03, 0.03), b.add_fluid_material(wg.FluidMaterial()))
    b.add_solid_sphere((0.1, 0.015, 0.015), 0.0127, b.add_solid_material(wg.SolidMaterial(**st.BEAD, kind="elastic")))
    b.set_bounds((-0.1, -0.1, -0.1), (0.2, 0.1, 0.1))
    model = b.finalize(device)
    sim = wg.Simulation(model, solid_density_tolerance=0.25, check_interval=0)
    nf, ns = model.fluid_count, model.solid_count
    assert nf > 0 and ns > 0
    rho0 = model.material_rho0.numpy()[model.particle_material.numpy()].astype(np.float32)
    assert sim.solid_tolerance == 0.25 and sim.density_tolerance == 0.1

    def check(fluid_ratio: float, solid_ratio: float) -> dict:
        rho = rho0.copy()
        rho[nf // 2] *= fluid_ratio
        rho[nf + ns // 2] *= solid_ratio
        sim.state.particle_rho.assign(rho)
        return sim.health()

    h = check(1.05, 0.8)
    assert h["fluid_density_error"] == pytest.approx(0.05, rel=1e-4)
    assert h["solid_density_error"] == pytest.approx(0.2, rel=1e-4)
    assert h["density_error"] == pytest.approx(0.2, rel=1e-4)
    sim.check()  # a solid particle 20 % off is within its 25 %
    check(1.0, 0.7)
    with pytest.raises(wg.InstabilityError, match=r"30\.0% from the reference in a solid \(limit 25%\)") as err:
        sim.check()
    assert _worst(str(err.value))[:2] == ("solid", pytest.approx(0.7, rel=1e-5))
    check(1.15, 1.0)
    with pytest.raises(wg.InstabilityError, match=r"15\.0% from the reference in the liquid \(limit 10%\)") as err:
        sim.check()
    assert _worst(str(err.value))[:2] == ("fluid", pytest.approx(1.15, rel=1e-5))
    sim.solid_density_tolerance = None  # back to the liquid's bound
    check(1.0, 0.8)
    with pytest.raises(wg.InstabilityError, match=r"in a solid \(limit 10%\)"):
        sim.check()


def _worst(message: str) -> tuple[str, float, int]:
    """(kind, rho / rho0, particles beyond the limit) of the worst particle an InstabilityError names."""
    m = re.search(r"worst: (fluid|solid) particle \d+.*rho / rho0 = ([0-9.]+), (\d+) particles beyond", message)
    assert m, message
    return m.group(1), float(m.group(2)), int(m.group(3))


def test_at_mach_0_1_the_density_error_stays_small(fluid_cfl_1):
    # the same dam break at the package's reference speed (the CFL-1 run above): c = 10 sqrt(2 g H)
    assert fluid_cfl_1["status"] == "stable"
    assert fluid_cfl_1["peak_speed_m_s"] / fluid_cfl_1["sound_speed_m_s"] < 0.15
    assert fluid_cfl_1["health"]["density_error"] < 0.05
