"""A wall driven into still liquid at the paper's TAC jet speed (70 mm/s): no particle may cross a wall."""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, common_params, device_of, register, sim_options

PARAMS = [
    Param("speed", 0.07, "piston speed", "m/s"),
    Param("stroke", 0.005, "distance the piston travels", "m"),
    Param("depth", 0.01, "initial liquid depth", "m"),
    Param("length", 0.02, "tank length along the stroke", "m"),
    Param("density", 1000.0, "liquid density", "kg/m^3"),
    Param("viscosity", 0.2, "liquid dynamic viscosity", "Pa s"),
    Param("gravity", 9.81, "gravitational acceleration", "m/s^2"),
    *common_params(0.5e-3),
    Param("wall_layers", 3, "layers of wall particles (1 = the surface nodes only, as the paper)"),
    Param("wall_pressure", "adami", "wall pressure model", choices=("adami", "penalty")),
    Param("check_every", 5, "steps between crossing checks"),
]


@register("piston", "a vertical wall pushed into still liquid: particles crossing any wall", PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg

    dx, speed, depth, length, g = p["dx"], p["speed"], p["depth"], p["length"], p["gravity"]
    n = 9
    width = n * dx
    layers = p["wall_layers"]
    ref = max(speed, math.sqrt(2 * g * depth))
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], kernel=p["kernel"], gravity=(0, 0, -g), reference_speed=ref,
                              wall_pressure=p["wall_pressure"])
    mat = builder.add_fluid_material(wg.FluidMaterial(p["density"], p["viscosity"], name="liquid"))
    builder.add_fluid_block((0.5 * dx, 0, 0.5 * dx), (length - 0.5 * dx, width, 0.5 * dx + depth), mat, hydrostatic=True)
    nx = int(round(length / dx)) + 8
    nz = int(round(3 * depth / dx))
    # bottom (z = 0), far end (x = length), piston (x = 0, moving +x)
    builder.add_wall(wg.sample_plane((-4 * dx, 0, 0), (1, 0, 0), (0, 1, 0), nx, n, dx, (0, 0, 1), layers=layers))
    builder.add_wall(wg.sample_plane((length, 0, -dx), (0, 0, 1), (0, 1, 0), nz, n, dx, (-1, 0, 0), layers=layers))
    stop = p["stroke"] / speed
    piston = wg.LinearMotion((speed, 0.0, 0.0), 0.0, stop)
    builder.add_wall(wg.sample_plane((0, 0, -dx), (0, 0, 1), (0, 1, 0), nz, n, dx, (1, 0, 0), layers=layers), piston)
    builder.set_periodic((0, 0, 0), (0, width, 0), axes=(1,))
    model = builder.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))

    worst = {"behind_piston": 0, "below_bottom": 0, "beyond_end": 0}
    min_gap = math.inf
    peak_speed = 0.0
    end = stop + 0.2 * stop
    while sim.time < end:
        sim.run(steps=int(p["check_every"]))
        x = sim.state.particle_x.numpy()
        xp = speed * min(sim.time, stop)
        counts = {
            "behind_piston": int(np.sum(x[:, 0] < xp)),
            "below_bottom": int(np.sum(x[:, 2] < 0.0)),
            "beyond_end": int(np.sum(x[:, 0] > length)),
        }
        for k, v in counts.items():
            worst[k] = max(worst[k], v)
        peak_speed = max(peak_speed, sim.health()["max_speed"])
        min_gap = min(min_gap, float(np.min(x[:, 0] - xp)), float(np.min(x[:, 2])), float(np.min(length - x[:, 0])))
    crossed = max(worst.values())
    return {
        "measured": {"particles_crossed": worst, "min_distance_to_wall_m": min_gap,
                     "peak_liquid_speed_m_s": peak_speed},
        "reference": {"particles_crossed": 0},
        "error": {"crossed": crossed},
        "tolerance": {"crossed": 0},
        "passed": bool(crossed == 0),
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }
