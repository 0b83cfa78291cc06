"""Transient plane Poiseuille flow (Morris, Fox & Zhu 1997; REFERENCE §5)."""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, common_params, device_of, register, sim_options

PARAMS = [
    Param("gap", 1.0e-3, "distance L between the plates", "m"),
    Param("density", 1000.0, "reference density rho0", "kg/m^3"),
    Param("viscosity", 1.0e-3, "dynamic viscosity mu (nu = mu / rho0)", "Pa s"),
    Param("force", 1.0e-4, "body force per unit mass F along x", "m/s^2"),
    *common_params(5.0e-5),
    Param("times", "0.0225,0.045,0.1125", "comma-separated times (s) at which to compare", positive=False),
    Param("steady_decay_times", 8.0, "run to this many slowest decay times L^2/(pi^2 nu) for the steady state "
          "(0 skips it)", positive=False),
    Param("wall_layers", 3, "layers of wall particles behind each plate"),
    Param("wall_pressure", "adami", "wall pressure model", choices=("adami", "penalty")),
]


def morris_series(y, t, gap, nu, force, terms=200):
    """Morris et al. (1997) eq for u(y, t) of plane Poiseuille flow started from rest [m/s]."""
    y = np.asarray(y, dtype=np.float64)
    u = force / (2 * nu) * y * (gap - y)
    for n in range(terms):
        k = 2 * n + 1
        u -= (4 * force * gap**2 / (nu * math.pi**3 * k**3) * np.sin(k * math.pi * y / gap)
              * math.exp(-(k**2) * math.pi**2 * nu * t / gap**2))
    return u


@register("poiseuille", "plane Poiseuille flow started from rest: centreline speed vs the series", PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg

    gap, dx, rho0, force = p["gap"], p["dx"], p["density"], p["force"]
    nu = p["viscosity"] / rho0
    ny = int(round(gap / dx))
    if ny < 4:
        raise wg.InputError(f"poiseuille: the gap holds {ny} particles at dx = {dx}; use a smaller dx")
    times = sorted(float(t) for t in str(p["times"]).split(",") if t.strip())
    if p["steady_decay_times"] < 0:
        raise wg.InputError(f"poiseuille: --steady-decay-times must be >= 0, got {p['steady_decay_times']}")
    tau = gap**2 / (math.pi**2 * nu)
    t_steady = p["steady_decay_times"] * tau
    vmax = force * gap**2 / (8 * nu)
    n = 9
    width = n * dx
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], kernel=p["kernel"], gravity=(force, 0.0, 0.0),
                              reference_speed=vmax, wall_pressure=p["wall_pressure"])
    mat = builder.add_fluid_material(wg.FluidMaterial(rho0, p["viscosity"], name="fluid"))
    builder.add_fluid_block((0, 0, 0), (width, gap, width), mat)
    layers = p["wall_layers"]
    builder.add_wall(wg.sample_plane((0, -0.5 * dx, 0), (1, 0, 0), (0, 0, 1), n, n, dx, (0, 1, 0), layers=layers,
                                    depth0=0.5 * dx))
    builder.add_wall(wg.sample_plane((0, gap + 0.5 * dx, 0), (1, 0, 0), (0, 0, 1), n, n, dx, (0, -1, 0), layers=layers,
                                    depth0=0.5 * dx))
    builder.set_periodic((0, 0, 0), (width, 0, width), axes=(0, 2))
    model = builder.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))

    y0 = model.particle_q0[:, 1]
    centre = np.abs(y0 - 0.5 * gap) < 0.51 * dx  # the one or two particle rows nearest the centreline
    measured, reference, errors = {}, {}, {}
    for t in [*times, t_steady] if t_steady > 0 else times:
        sim.run(end_time=t)
        u = sim.state.particle_v.numpy()[:, 0]
        key = "steady" if t == t_steady else f"{t:g}"
        measured[key] = float(np.mean(u[centre]))
        reference[key] = float(np.mean(morris_series(y0[centre], sim.time, gap, nu, force)))
        errors[key] = abs(measured[key] - reference[key]) / reference[key]
    profile_u = sim.state.particle_v.numpy()[:, 0]
    err = max(errors.values())
    return {
        "measured": {"centreline_speed_m_s": measured, "steady_profile_rms_error": float(
            np.sqrt(np.mean((profile_u - morris_series(y0, sim.time, gap, nu, force)) ** 2)) / vmax)},
        "reference": {"centreline_speed_m_s": reference, "v_max_m_s": vmax},
        "error": {"centreline": err, "by_time": errors},
        "tolerance": {"centreline": 0.03},
        "passed": bool(err <= 0.03),
        "particles_across_gap": ny,
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }
