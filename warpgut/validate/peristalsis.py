"""Peristaltic pumping in a tube (Shapiro, Jaffrin & Weinberg 1969; REFERENCE §5): time-mean flow against theory.

A tube along x, periodic over one wavelength, whose wall radius carries a travelling sine wave
h = a (1 + phi sin(2 pi (x - c t) / lambda)) (walls.PeristalticMotion); the liquid starts at rest. With no pressure
rise per wavelength (the periodic box), long waves and Re << 1, the time-mean flow is

    Q / (pi a^2 c) = 1 + phi^2 / 2 - (1 - phi^2)^2 / (1 + 3 phi^2 / 2).

Measured: Q(t) = (1 / lambda) sum_f V_f v_x,f over the liquid (its mean axial momentum per length over rho), averaged
over the last whole wave period of the run. Defaults: a = 5 mm, lambda = 50 mm (a / lambda = 0.1), c = 10 mm/s,
mu = 0.1 Pa s (Re = rho c a / mu = 0.5), phi = 0.4. The wall particles sit dx/2 (and 1.5, 2.5 dx) behind the
surface, the liquid fills the lumen to dx/2 from it, as the plane walls and the meal builder do. They ride the wave,
sampled evenly on the surface at every instant, so each keeps the volume it was given: the tube's material rings,
whose particles bunch at the throat and spread at the crest under fixed volumes, pump 3-11 % too much at
a / dx = 6 (an effective amplitude ~0.07 dx too large), the even wall 1-5 % at a / dx = 4.
"""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, device_of, kernel_param, register, sim_options, step_params

PARAMS = [
    Param("radius", 5.0e-3, "mean tube radius a", "m"),
    Param("occlusion", 0.4, "occlusion ratio phi (wave amplitude over a), 0 <= phi < 1", positive=False),
    Param("wavelength", 0.05, "wavelength lambda (the periodic length of the tube)", "m"),
    Param("wave_speed", 0.01, "wave speed c", "m/s"),
    Param("viscosity", 0.1, "dynamic viscosity mu", "Pa s"),
    Param("density", 1000.0, "liquid density rho", "kg/m^3"),
    Param("periods", 1.5, "simulated time in wave periods (the mean is over the last whole one; >= 1.2)"),
    Param("dx", 1.25e-3, "initial particle spacing (a / dx particles across the mean radius)", "m"),
    Param("smoothing_ratio", 1.3, "h / dx"),
    kernel_param(),
    Param("wall_layers", 3, "wall particle layers"),
    Param("fill", "rings", "how the liquid starts: rings that follow the tube (meeting the wall at dx/2 all round) "
          "or a cubic lattice cut at r <= h - dx/2 (a staircase)", choices=("rings", "lattice")),
    Param("wall_sampling", "wave", "wave: wall particles ride the wave, sampled evenly on the surface (their velocity "
          "that of the wall material); material: they are the wall's material points (rings at radius a that move "
          "radially, bunching at the throat and thinning at the crest, whose fixed particle volumes then overstate "
          "the wave's amplitude)", choices=("wave", "material")),
    Param("wall_stretch", 1, "wall particles carry their rest area and volume times the surface's local stretch (1; "
          "it corrects the material rings' bunching) or keep them (0)", choices=(0, 1)),
    Param("cfl", 1.0, "factor on the eq-4 time step"),
    *step_params(),
    Param("samples", 200, "samples of the flow rate over the run"),
    Param("tolerance", 0.05, "allowed relative error of the time-mean flow"),
    Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
]


def shapiro_flow(occlusion: float) -> float:
    """Q / (pi a^2 c) of Shapiro, Jaffrin & Weinberg (1969), axisymmetric, no pressure rise per wavelength [-]."""
    p2 = occlusion * occlusion
    return 1.0 + 0.5 * p2 - (1.0 - p2) ** 2 / (1.0 + 1.5 * p2)


def tube_wall(radius: float, occlusion: float, wavelength: float, dx: float, layers: int):
    """Wall samples of the tube at rest (radius a, the particles dx/2 + k dx behind the surface), axis x."""
    import warpgut as wg

    nx = round(wavelength / dx)
    nt = max(8, round(2.0 * math.pi * radius / dx))
    x = (np.arange(nx) + 0.5) * dx
    th = 2.0 * math.pi * np.arange(nt) / nt
    X, T = np.meshgrid(x, th, indexing="ij")
    er = np.stack([np.zeros(X.size), np.cos(T.ravel()), np.sin(T.ravel())], 1)
    area = np.full(X.size, 2.0 * math.pi * radius / nt * dx)
    pts, nrm, ar, vol, dep = [], [], [], [], []
    for k in range(int(layers)):
        d = (0.5 + k) * dx
        pts.append(np.stack([X.ravel(), np.zeros(X.size), np.zeros(X.size)], 1) + (radius + d) * er)
        nrm.append(-er)
        ar.append(area if k == 0 else np.zeros_like(area))
        vol.append(area * dx)
        dep.append(np.full(X.size, d))
    return wg.WallSamples(*(np.concatenate(a) for a in (pts, nrm, ar, vol, dep)))


def wave_frame_tube_wall(radius: float, occlusion: float, wavelength: float, dx: float, layers: int):
    """Wall samples of the tube as it stands at t = 0 (surface radius h(x) = a (1 + phi sin(2 pi x / lambda))),
    even on the surface: at each x = (i + 1/2) dx, layer k (dx/2 + k dx behind the surface) holds
    round(2 pi (h + d) / dx) particles, each with the volume of its share of the shell and (first layer) its share
    of the surface area; for PeristalticMotion(travelling=True), under which the sampling stays even."""
    import warpgut as wg

    nx = round(wavelength / dx)
    k = 2.0 * math.pi / wavelength
    pts, nrm, ar, vol, dep = [], [], [], [], []
    for i in range(nx):
        x = (i + 0.5) * dx
        h = radius * (1.0 + occlusion * math.sin(k * x))
        stretch = math.hypot(1.0, radius * occlusion * k * math.cos(k * x))
        for layer in range(int(layers)):
            d = (0.5 + layer) * dx
            r = h + d
            nt = max(8, round(2.0 * math.pi * r / dx))
            th = 2.0 * math.pi * (np.arange(nt) + 0.5 * (i % 2)) / nt
            er = np.stack([np.zeros(nt), np.cos(th), np.sin(th)], 1)
            pts.append(np.array([x, 0.0, 0.0]) + r * er)
            nrm.append(-er)
            ar.append(np.full(nt, 2.0 * math.pi * h / nt * dx * stretch if layer == 0 else 0.0))
            vol.append(np.full(nt, 2.0 * math.pi * r / nt * dx * dx))
            dep.append(np.full(nt, d))
    return wg.WallSamples(*(np.concatenate(a) for a in (pts, nrm, ar, vol, dep)))


def tube_lattice(nx: int, reach: float, dx: float) -> np.ndarray:
    """Points [m] of the cubic lattice (i + 1/2) dx on every axis, nx along x from 0 and -reach..reach across
    (rounded out to whole dx, symmetric about the axis): the lattice that a tube along x is cut from."""
    ny = math.ceil(reach / dx) + 1
    g = (np.arange(-ny, ny) + 0.5) * dx
    X, Y, Z = np.meshgrid((np.arange(nx) + 0.5) * dx, g, g, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)


def ring_fill(radius: float, occlusion: float, wavelength: float, dx: float) -> np.ndarray:
    """Liquid particle positions [m] that follow the tube: at each x = (i + 1/2) dx, rings at r = h - (k + 1/2) dx
    (h = a (1 + phi sin(2 pi x / lambda))) of round(2 pi r / dx) particles, and one on the axis for the remainder
    below dx/2. Unlike a cubic lattice cut at r <= h - dx/2, whose staircase leaves gaps of up to ~1.4 dx before
    the wall's rings, the liquid meets the wall at dx/2 all round."""
    pts = []
    for i in range(round(wavelength / dx)):
        x = (i + 0.5) * dx
        r = radius * (1.0 + occlusion * math.sin(2.0 * math.pi * x / wavelength)) - 0.5 * dx
        k = 0
        while r >= 0.5 * dx:
            nt = max(3, round(2.0 * math.pi * r / dx))
            th = 2.0 * math.pi * (np.arange(nt) + 0.5 * ((i + k) % 2)) / nt
            pts.append(np.stack([np.full(nt, x), r * np.cos(th), r * np.sin(th)], 1))
            r -= dx
            k += 1
        if r > -0.25 * dx:
            pts.append(np.array([[x, 0.0, 0.0]]))
    return np.concatenate(pts)


def build(p: dict):
    """The Model and Simulation of the peristaltic tube for resolved parameters p."""
    import warpgut as wg

    a, phi, lam, c, dx = p["radius"], p["occlusion"], p["wavelength"], p["wave_speed"], p["dx"]
    if not 0.0 <= phi < 1.0:
        raise wg.InputError(f"peristalsis: --occlusion must lie in [0, 1), got {phi}")
    nx = round(lam / dx)
    if abs(nx * dx - lam) > 1e-6 * lam:
        raise wg.InputError(f"peristalsis: --wavelength {lam} must be a whole multiple of --dx {dx}")
    if a * (1.0 - phi) < 1.5 * dx:
        raise wg.InputError(f"peristalsis: the narrowest radius a (1 - phi) = {a * (1 - phi) * 1e3:.2f} mm holds less "
                            f"than 1.5 dx; refine --dx")
    # the liquid's sound speed: 10 x the fastest flow, ~ c (1 + phi)^2 / (1 - phi)^2 at the throat (mass balance)
    u_max = abs(c) * max(2.0, (1.0 + phi) ** 2 / (1.0 - phi) ** 2)
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], kernel=p["kernel"], gravity=(0.0, 0.0, 0.0), reference_speed=u_max,
                              wall_stretch=bool(p["wall_stretch"]))
    mat = builder.add_fluid_material(wg.FluidMaterial(p["density"], p["viscosity"], name="liquid"))
    r_max = a * (1.0 + phi)
    if p["fill"] == "rings":
        pts = ring_fill(a, phi, lam, dx)
    else:
        pts = tube_lattice(nx, r_max, dx)
        h0 = a * (1.0 + phi * np.sin(2.0 * math.pi * pts[:, 0] / lam))
        pts = pts[np.hypot(pts[:, 1], pts[:, 2]) <= h0 - 0.5 * dx]
    builder.add_fluid_particles(pts, mat)
    if p["wall_sampling"] == "wave":
        motion = wg.PeristalticMotion(a, phi, lam, c, travelling=True)
        builder.add_wall(wave_frame_tube_wall(a, phi, lam, dx, p["wall_layers"]), motion)
    else:
        motion = wg.PeristalticMotion(a, phi, lam, c)
        builder.add_wall(tube_wall(a, phi, lam, dx, p["wall_layers"]), motion)
    builder.set_periodic((0.0, 0.0, 0.0), (lam, 0.0, 0.0), axes=(0,))
    reach = r_max + (p["wall_layers"] + 2) * dx
    builder.set_bounds((-dx, -reach, -reach), (lam + dx, reach, reach))
    model = builder.finalize(device_of(p))
    return model, wg.Simulation(model, **sim_options(p))


@register("peristalsis", "peristaltic tube: time-mean flow vs Shapiro, Jaffrin & Weinberg (1969)", PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg

    if p["periods"] < 1.2:
        raise wg.InputError(f"peristalsis: --periods must be >= 1.2 (the mean is over the last whole period), got "
                            f"{p['periods']}")
    model, sim = build(p)
    a, phi, lam, c = p["radius"], p["occlusion"], p["wavelength"], p["wave_speed"]
    T = lam / abs(c)
    t_end = p["periods"] * T
    vol = model.particle_mass.numpy() / model.particle_rho0
    every = t_end / int(p["samples"])
    ts, qs = [], []

    def sample(s):
        v = s.state.particle_v.numpy()
        ts.append(s.time)
        qs.append(float(np.dot(vol, v[:, 0])) / lam)

    sample(sim)
    sim.run(end_time=t_end, callback=sample, callback_interval=every)
    ts, qs = np.array(ts), np.array(qs)
    last = ts >= ts[-1] - T - 1e-12
    # trapezoid mean over the last whole period
    tl, ql = ts[last], qs[last]
    q_mean = float(np.trapezoid(ql, tl) / (tl[-1] - tl[0]))
    theta = q_mean / (math.pi * a * a * c)
    ref = shapiro_flow(phi)
    err = abs(theta / ref - 1.0)
    health = sim.health()
    stride = max(1, len(ts) // 60)
    return {
        "measured": {"flow_rate_m3_s": q_mean, "theta": theta, "mean_window_s": [float(tl[0]), float(tl[-1])],
                     "flow_history": {"t_s": ts[::stride].tolist(), "q_m3_s": qs[::stride].tolist()},
                     "density_error_end": health["density_error"], "max_speed_m_s": health["max_speed"]},
        "reference": {"theta": ref, "flow_rate_m3_s": ref * math.pi * a * a * c,
                      "reynolds": p["density"] * abs(c) * a / p["viscosity"], "a_over_lambda": a / lam},
        "error": {"theta": err, "theta_signed": theta / ref - 1.0},
        "tolerance": {"theta": p["tolerance"]},
        "passed": bool(err <= p["tolerance"]),
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
        "walls": model.wall_count,
    }
