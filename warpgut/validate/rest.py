"""A bead of the paper's Table 1 resting in still liquid (issue 3): it must stay still and whole.

Setup: one sphere (diameter d, the bead material of Table 1, elastic, elastic-plastic or elastic-brittle) in a
column of still liquid (Table 1: rho 1000 kg/m^3, mu 0.2 Pa s) over a wall, periodic sideways (a square array
of beads, ``width`` apart), under gravity. The liquid fills a cubic lattice, less the lattice points inside the
bead, so the two share one lattice with no gap or overlap; both start at the hydrostatic density of their own
equation of state (eq 3 for the liquid, eq 6 for the bead), so the bead's initial stress is the liquid's
pressure, sigma = -p I. The bead starts ``height`` above the wall, so no contact carries it: it is held by the
liquid's pressure and sinks by its excess weight (rho_s - rho_f) V g against the viscous drag.

Reference: the Stokes settling speed U = 2 (rho_s - rho_f) g a^2 / (9 mu) (an upper bound: neighbours of the
periodic array and the wall slow it). Over ``duration`` the centroid may move at most U t plus
``drift_tolerance`` dx vertically and ``drift_tolerance`` dx sideways; the bead must stay one fragment with
no damage above ``damage_tolerance`` and no plastic strain above ``plastic_tolerance`` (the stress of a bead
at rest is the liquid's pressure plus a deviatoric part of order (rho_s - rho_f) g d, far below the yield
stress, and its strain far below the threshold strain).
"""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, device_of, kernel_param, register, sim_options, step_params

PARAMS = [
    Param("kind", "plastic", "bead material", choices=("elastic", "plastic", "brittle")),
    Param("diameter", 12.7e-3, "bead diameter d (Table 1)", "m"),
    Param("bead_density", 1005.0, "bead density (Table 1)", "kg/m^3"),
    Param("bulk_modulus", 21000.0, "bead bulk modulus K (Table 1)", "Pa"),
    Param("poisson_ratio", 0.45, "bead Poisson's ratio (Table 1)"),
    Param("yield_stress", 100.0, "yield stress of the plastic bead (Table 1 baseline)", "Pa"),
    Param("threshold_strain", 0.025, "threshold strain of the brittle bead (Table 1 baseline)"),
    Param("tensile_correction", 0.3, "Gray's artificial-stress coefficient (0 = off)", positive=False),
    Param("gradient_correction", 0, "Bonet & Lok kernel-gradient correction in the bead (1 = on)", choices=(0, 1)),
    Param("av_alpha", 1.0, "linear artificial-viscosity coefficient of the bead", positive=False),
    Param("av_beta", 1.0, "quadratic artificial-viscosity coefficient of the bead", positive=False),
    Param("prestress", 1, "1: the bead starts at the liquid's hydrostatic pressure; 0: unstressed", positive=False),
    Param("density", 1000.0, "liquid density (Table 1)", "kg/m^3"),
    Param("viscosity", 0.2, "liquid dynamic viscosity (Table 1)", "Pa s"),
    Param("gravity", 9.81, "gravitational acceleration g", "m/s^2"),
    Param("reference_speed", 0.0, "liquid reference speed (sound speed = 10x; 0: sqrt(2 g depth))", "m/s",
          positive=False),
    Param("width", 0.027, "periodic width of the column (the spacing of the bead array)", "m"),
    Param("depth", 0.03, "liquid depth", "m"),
    Param("height", 0.009, "initial height of the bead's centre above the wall", "m"),
    Param("duration", 2.0, "simulated time", "s"),
    Param("drift_tolerance", 0.25, "allowed drift beyond Stokes settling, in dx"),
    Param("damage_tolerance", 0.01, "largest allowed particle damage"),
    Param("plastic_tolerance", 1e-3, "largest allowed particle plastic strain"),
    Param("dx", 1.0e-3, "initial particle spacing (1.5 mm also holds: 8.5 particles across the bead, see docs)", "m"),
    Param("smoothing_ratio", 1.3, "h / dx"),
    kernel_param(),
    Param("cfl", 1.0, "factor on the eq-4 time step"),
    *step_params(),
    Param("samples", 20, "centroid samples over the run"),
    Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
]


def build(p: dict):
    """The Model and Simulation of the resting bead for resolved parameters p; returns (model, sim, info)."""
    import warpgut as wg

    dx, d, g = p["dx"], p["diameter"], p["gravity"]
    n = int(round(p["width"] / dx))
    nz = int(round(p["depth"] / dx))
    width, depth = n * dx, nz * dx
    a = 0.5 * d
    if p["height"] < a + dx:
        raise wg.InputError(f"rest: --height {p['height']} must exceed the bead radius plus dx ({a + dx:.4g} m), "
                            "so that the bead starts clear of the wall")
    if p["height"] + a + dx > depth:
        raise wg.InputError(f"rest: the bead (top at {p['height'] + a:.4g} m) must lie under the liquid surface "
                            f"(--depth {depth:.4g} m) with dx to spare")
    if width < d + 4 * dx:
        raise wg.InputError(f"rest: --width {width:.4g} m must exceed the bead diameter by 4 dx")
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], kernel=p["kernel"], gravity=(0.0, 0.0, -g),
                              reference_speed=p["reference_speed"] or math.sqrt(2.0 * g * depth))
    fluid = builder.add_fluid_material(wg.FluidMaterial(p["density"], p["viscosity"], name="liquid"))
    kind = p["kind"]
    solid = builder.add_solid_material(wg.SolidMaterial(
        density=p["bead_density"], bulk_modulus=p["bulk_modulus"], poisson_ratio=p["poisson_ratio"], kind=kind,
        yield_stress=p["yield_stress"], threshold_strain=p["threshold_strain"], tensile_correction=p["tensile_correction"],
        gradient_correction=bool(p["gradient_correction"]), av_alpha=p["av_alpha"], av_beta=p["av_beta"],
        name=f"bead ({kind})"))
    # one lattice for both, (i + 1/2) dx sideways and k dx (k >= 1) up from the wall particles at z = 0
    # (its surface lies dx/2 above them); the bead centre on a lattice point
    axes = [(np.arange(n) + 0.5) * dx, (np.arange(n) + 0.5) * dx, (np.arange(nz) + 1.0) * dx]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    centre = np.array([(n // 2 + 0.5) * dx, (n // 2 + 0.5) * dx, round(p["height"] / dx) * dx])
    inside = np.linalg.norm(pts - centre, axis=1) < a
    if pts[inside, 2].min() < 2.0 * dx - 1e-9:
        raise wg.InputError(f"rest: --height {p['height']} puts the bead's lowest particle at "
                            f"{pts[inside, 2].min():.4g} m, less than 2 dx above the wall particles: it would rest "
                            "on the wall; raise --height")
    surface = np.array([0.0, 0.0, (nz + 0.5) * dx])
    builder.add_fluid_particles(pts[~inside], fluid, density=builder.hydrostatic_density(pts[~inside], surface,
                                                                                          fluid))
    mat = builder.materials[solid]
    p_hydro = p["density"] * g * (surface[2] - pts[inside, 2]) * float(p["prestress"])
    body = builder.add_solid_particles(pts[inside], solid, density=mat.density + p_hydro / mat.sound_speed**2)
    builder.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), n, n, dx, (0, 0, 1), layers=3,
                                    depth0=0.5 * dx))
    builder.set_periodic((0, 0, 0), (width, width, 0), axes=(0, 1))
    model = builder.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))
    stokes = 2.0 * (p["bead_density"] - p["density"]) * g * a * a / (9.0 * p["viscosity"])
    return model, sim, {"body": body, "centre": centre, "stokes_speed": stokes, "material": mat}


@register("rest", "a Table 1 bead resting in still liquid stays still and whole", PARAMS)
def run(p: dict) -> dict:
    from warpgut import analysis

    model, sim, info = build(p)
    nf, dx = model.fluid_count, p["dx"]
    mass = model.particle_mass.numpy()[nf:]
    body = model.particle_body_np[nf:]

    def centroid():
        return analysis.centroid(sim.state.particle_x.numpy()[nf:], mass)

    def shape():
        return analysis.elongation(sim.state.particle_x.numpy()[nf:], p["diameter"], dx=dx)

    c0, elongation0 = centroid(), shape()
    history = []
    for k in range(1, int(p["samples"]) + 1):
        sim.run(end_time=k * p["duration"] / int(p["samples"]))
        c = centroid()
        v = sim.state.particle_v.numpy()
        history.append({"t_s": sim.time, "dz_m": float(c[2] - c0[2]),
                        "dxy_m": float(np.hypot(*(c[:2] - c0[:2]))),
                        "max_bead_speed_m_s": float(np.linalg.norm(v[nf:], axis=1).max()),
                        "max_liquid_speed_m_s": float(np.linalg.norm(v[:nf], axis=1).max())})
    x = sim.state.particle_x.numpy()[nf:]
    damage = sim.state.solid_damage.numpy()
    eps_p = sim.state.solid_plastic_strain.numpy()
    n_frag = analysis.fragments(x, body, dx, damage=damage).count(info["body"])
    elongation = shape()
    c = centroid()
    sink = float(c0[2] - c[2])
    side = float(np.hypot(*(c[:2] - c0[:2])))
    allowed_sink = abs(info["stokes_speed"]) * sim.time + p["drift_tolerance"] * dx
    allowed_side = p["drift_tolerance"] * dx
    checks = {
        "vertical_drift": abs(sink) <= allowed_sink,
        "lateral_drift": side <= allowed_side,
        "one_fragment": n_frag == 1,
        "damage": float(damage.max()) <= p["damage_tolerance"],
        "plastic_strain": float(eps_p.max()) <= p["plastic_tolerance"],
    }
    return {
        "measured": {"sink_m": sink, "lateral_drift_m": side, "fragments": int(n_frag),
                     "max_damage": float(damage.max()), "max_plastic_strain": float(eps_p.max()),
                     "elongation_change": elongation / elongation0 - 1.0,
                     "history": history},
        "reference": {"stokes_speed_m_s": info["stokes_speed"], "max_sink_m": allowed_sink,
                      "max_lateral_drift_m": allowed_side, "fragments": 1},
        "error": {"sink": abs(sink) / allowed_sink, "lateral_drift": side / allowed_side},
        "tolerance": {"sink": 1.0, "lateral_drift": 1.0, "damage": p["damage_tolerance"],
                      "plastic_strain": p["plastic_tolerance"]},
        "checks": checks,
        "passed": bool(all(checks.values())),
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
        "bead_particles": model.solid_count,
    }
