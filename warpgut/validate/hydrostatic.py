"""Hydrostatic column (REFERENCE §5): p(z) = rho0 g (H - z), density steady over 10^4 steps."""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, common_params, device_of, register, sim_options

PARAMS = [
    Param("depth", 0.02, "depth H of the water column", "m"),
    Param("density", 1000.0, "reference density rho0", "kg/m^3"),
    Param("viscosity", 0.2, "dynamic viscosity mu", "Pa s"),
    Param("gravity", 9.81, "gravitational acceleration g", "m/s^2"),
    *common_params(1.0e-3),
    Param("steps", 10000, "steps measured after settling"),
    Param("settle_time", 0.1, "damped settling before the measured steps", "s"),
    Param("wall_layers", 3, "layers of wall particles under the column"),
    Param("wall_pressure", "adami", "wall pressure model", choices=("adami", "penalty")),
    Param("density_diffusion", 0.1, "delta of the density diffusion term", positive=False),
    Param("average_periods", 4.0, "acoustic periods 4H/c over which the final pressure is averaged"),
]


@register("hydrostatic", "still water column on a wall: pressure profile and density drift", PARAMS)
def run(p: dict) -> dict:
    import warp as wp

    import warpgut as wg

    dx, depth, g, rho0 = p["dx"], p["depth"], p["gravity"], p["density"]
    nz = int(round(depth / dx))
    n = 9  # lateral periodic cells of the column: 9 dx holds three hash cells
    width = n * dx
    builder = wg.ModelBuilder(
        dx, smoothing_ratio=p["smoothing_ratio"], kernel=p["kernel"], gravity=(0.0, 0.0, -g), reference_speed=math.sqrt(2 * g * depth),
        wall_pressure=p["wall_pressure"], density_diffusion=p["density_diffusion"],
    )
    mat = builder.add_fluid_material(wg.FluidMaterial(rho0, p["viscosity"], name="water"))
    builder.add_fluid_block((0, 0, 0.5 * dx), (width, width, 0.5 * dx + nz * dx), mat, hydrostatic=True)
    builder.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), n, n, dx, (0, 0, 1), layers=p["wall_layers"],
                                    depth0=0.5 * dx))
    builder.set_periodic((0, 0, 0), (width, width, 0), axes=(0, 1))
    model = builder.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))
    if p["settle_time"] > 0:
        sim.settle(p["settle_time"], relaxation_time=4.0 * nz * dx / model.sound_speed)

    z0 = model.particle_q0[:, 2]
    surface0 = z0.max() + 0.5 * dx
    # reference: the weight of the fluid above each particle per unit area, rho0 g (H - z) in the
    # uncompressed column (the initial lattice), so that compression does not enter the reference
    p_ref = rho0 * g * (surface0 - z0)
    layer = np.rint((z0 - z0.min()) / dx).astype(int)
    rho_start = sim.state.particle_rho.numpy()

    period = 4.0 * nz * dx / model.sound_speed
    n_avg = max(1, int(p["average_periods"] * period / sim.dt))
    measured_steps = int(p["steps"])
    sim.run(steps=max(0, measured_steps - n_avg))
    p_sum = np.zeros(model.particle_count)
    for _ in range(min(n_avg, measured_steps)):
        sim.step()
        p_sum += sim.state.particle_pressure.numpy()
    p_mean = p_sum / min(n_avg, measured_steps)
    wp.synchronize()

    layers = np.arange(nz)
    p_layer = np.array([p_mean[layer == k].mean() for k in layers])
    ref_layer = np.array([p_ref[layer == k].mean() for k in layers])
    rel = (p_layer - ref_layer) / ref_layer
    below = layers < nz - 2
    p_err = float(np.max(np.abs(rel[below])))
    p_err_interior = float(np.max(np.abs(rel[below & (layers > 0)])))  # without the layer resting on the wall
    rho_end = sim.state.particle_rho.numpy()
    rho_err = float(np.max(np.abs(rho_end / rho0 - 1.0)))
    drift = float(abs(rho_end.mean() - rho_start.mean()) / rho0)
    return {
        "measured": {
            "pressure_by_layer_Pa": p_layer.tolist(),
            "max_density_error": rho_err,
            "mean_density_drift": drift,
            "layer_height_m": (z0.min() + layers * dx).tolist(),
        },
        "reference": {"pressure_by_layer_Pa": ref_layer.tolist(), "density_kg_m3": rho0},
        "error": {"pressure": p_err, "pressure_above_wall_layer": p_err_interior, "density": rho_err},
        "tolerance": {"pressure": 0.02, "density": 0.01},
        "passed": bool(p_err <= 0.02 and rho_err <= 0.01),
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }
