"""A free, neutrally buoyant bead on the axis of Poiseuille flow in a tube (Haberman & Sayre 1958; REFERENCE §5):
its steady speed against theory. This is the paper's own appendix validation.

A straight tube of radius R along x, periodic over its length L (a few R), its wall static, the liquid driven by a
body force F per unit mass along x (in a periodic tube it stands for the pressure gradient, F = -dp/dx / rho).
Undisturbed, the flow is Poiseuille's u(r) = F (R^2 - r^2) / (4 nu), centreline speed V0 = F R^2 / (4 nu). A sphere
of radius r = lambda R, an elastic bead (Table 1 moduli, K 21 kPa, nu 0.45: its strain, ~ mu V0 / (r G), stays below
1e-3) of the liquid's density (neutrally buoyant: the body force acts on it as on the liquid, as the pressure
gradient would), sits centred on the axis. Liquid, bead and wall share one cubic lattice, (i + 1/2) dx on every axis
(symmetric about the axis): the liquid fills the points with r <= R - dx/2 outside the bead, the wall the points from
there to R + wall_layers dx (lattice_tube_wall: no gap between liquid and wall, the no-slip surface at R). The liquid
starts with the undisturbed profile (no spin-up) and the bead with the mean of that profile over its particles, both
at the reference density.

Reference (creeping flow, the sphere free of force and torque on the axis):

    U / V0 = (1 - 2/3 lambda^2 - 0.20217 lambda^5) / (1 - 0.75857 lambda^5).

Measured over the last ``average_fraction`` of the run: U, the slope of a least-squares line through the bead's
centroid (mass-weighted, unwrapped across the period) against time; V0 (``--v0 far``, the default), the centreline
speed of the liquid far from the bead: at each sample, a least-squares fit u_x = V0 (1 - r^2 / R_eff^2) to the
liquid particles whose axial distance from the bead's centre is at least ``far_distance`` R, averaged over the
samples. A tube damps the bead's disturbance as exp(-4.47 |x| / R), so that slab carries Poiseuille's profile and its
V0 is Haberman & Sayre's V0 of the same run. It differs from F R^2 / (4 nu) by the bead's extra pressure drop over
the periodic length (the flow rate falls) and by the liquid's slow deceleration as the sheared lattice loses the
order that Cleary's xi was calibrated on (without a bead, at R = 8 dx: the mean flow is 1.5 % low once the wall shear
strain 2 V0 t / R reaches 0.2, 5 % low at 0.5, at Re 0.25 and 0.125 alike). In creeping flow U / V0 depends on neither the flow rate nor the viscosity, so
neither shift enters it, as far as the effective viscosity stays uniform. ``--v0 analytic`` divides by
F R^2 / (4 nu) instead. Checks: |U/V0 / reference - 1| <= tolerance, the bead's centroid within ``axis_tolerance``
dx of the axis at the end, and Re = rho V0 R / mu < 1 (creeping flow, where the reference applies).

Defaults (Table 1 liquid, the paper's flow speeds): R = 5 mm, L = 20 mm, mu = 0.2 Pa s, rho = 1000 kg/m^3,
V0 = 10 mm/s (Re = 0.25), lambda = 0.3.
"""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, device_of, register, sim_options, step_params
from warpgut.validate.peristalsis import tube_lattice

PARAMS = [
    Param("ratio", 0.3, "bead to tube radius lambda = r / R, 0 < lambda < 1", positive=False),
    Param("radius", 5.0e-3, "tube radius R", "m"),
    Param("length", 0.02, "length L of the periodic tube, a few R (rounded to whole dx)", "m"),
    Param("viscosity", 0.2, "liquid dynamic viscosity mu (Table 1)", "Pa s"),
    Param("density", 1000.0, "liquid density rho, also the bead's (neutrally buoyant; Table 1)", "kg/m^3"),
    Param("centreline_speed", 0.01, "centreline speed V0 of the undisturbed flow: sets F = 4 nu V0 / R^2 unless "
          "--force is given", "m/s"),
    Param("force", 0.0, "body force per unit mass F along the axis (0: from --centreline-speed)", "m/s^2",
          positive=False),
    Param("bulk_modulus", 21000.0, "bead bulk modulus K (Table 1)", "Pa"),
    Param("poisson_ratio", 0.45, "bead Poisson's ratio (Table 1)"),
    Param("sound_speed", 0.0, "liquid sound speed c (0: max(10 V0, sqrt(300 mu V0 / (rho r))), which keeps the "
          "viscous pressures near the bead below about 0.01 rho c^2)", "m/s", positive=False),
    Param("viscous_times", 0.4, "simulated time in tube viscous times R^2 / nu"),
    Param("average_fraction", 0.5, "the last fraction of the run over which U and V0 are measured"),
    Param("far_distance", 1.5, "axial distance from the bead's centre, in R, beyond which the liquid is 'far' "
          "(the far V0 is fitted there; at most L / (2 R) - 0.25)"),
    Param("v0", "far", "V0 of U / V0: far = the centreline speed fitted far from the bead; analytic = F R^2 / (4 nu)",
          choices=("far", "analytic")),
    Param("dx", 3.125e-4, "initial particle spacing (R / dx particles across the radius)", "m"),
    Param("smoothing_ratio", 1.3, "h / dx"),
    Param("cfl", 1.0, "factor on the eq-4 time step"),
    *step_params(),
    Param("wall_layers", 3, "depth of the wall, in dx behind the surface (the kernel support: 3 up to h = 1.5 dx)"),
    Param("samples", 40, "samples of the bead and the far flow over the run"),
    Param("axis_tolerance", 0.25, "largest allowed radial drift of the bead's centroid, in dx"),
    Param("tolerance", 0.03, "allowed relative error of U / V0"),
    Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
]


def haberman_sayre(ratio: float) -> float:
    """U / V0 of a free sphere (radius r) on the axis of Poiseuille flow in a tube (radius R), lambda = r / R, in
    creeping flow (Haberman & Sayre 1958) [-]."""
    lam = float(ratio)
    l2, l5 = lam * lam, lam**5
    return (1.0 - 2.0 / 3.0 * l2 - 0.20217 * l5) / (1.0 - 0.75857 * l5)


def _check(p: dict) -> dict:
    """Derived geometry and flow of resolved parameters p; raises InputError before anything is computed."""
    import warpgut as wg

    lam, R, dx = p["ratio"], p["radius"], p["dx"]
    if not (math.isfinite(lam) and 0.0 < lam < 1.0):
        raise wg.InputError(f"drift: --ratio r / R must lie in (0, 1), got {lam!r}")
    force = p["force"]
    if not (math.isfinite(force) and force >= 0.0):
        raise wg.InputError(f"drift: --force must be >= 0 m/s^2 (0: from --centreline-speed), got {force!r}")
    if p["sound_speed"] < 0.0 or not math.isfinite(p["sound_speed"]):
        raise wg.InputError(f"drift: --sound-speed must be >= 0 m/s (0: automatic), got {p['sound_speed']!r}")
    if not 0.0 < p["average_fraction"] <= 1.0:
        raise wg.InputError(f"drift: --average-fraction must lie in (0, 1], got {p['average_fraction']!r}")
    if int(p["samples"]) < 8:
        raise wg.InputError(f"drift: --samples must be >= 8, got {p['samples']!r}")
    r = lam * R
    nx = round(p["length"] / dx)
    length = nx * dx
    if r < 1.5 * dx:
        raise wg.InputError(f"drift: the bead (r = {r * 1e3:.3g} mm) holds fewer than 3 particles across at dx = "
                            f"{dx * 1e3:.3g} mm; refine --dx")
    if R - r < 2.0 * dx:
        raise wg.InputError(f"drift: the gap between bead and wall, R - r = {(R - r) * 1e3:.3g} mm, holds less than "
                            f"2 dx; refine --dx or lower --ratio")
    if p["far_distance"] * R > 0.5 * length - 0.25 * R + 1e-9 * R:
        raise wg.InputError(f"drift: --far-distance {p['far_distance']} R leaves no far slab in a tube of length "
                            f"{length * 1e3:.4g} mm: it must be at most L / (2 R) - 0.25 = "
                            f"{0.5 * length / R - 0.25:.3g}; lengthen --length")
    if p["far_distance"] * R < r + 2.0 * dx:
        raise wg.InputError(f"drift: --far-distance {p['far_distance']} R must clear the bead by 2 dx "
                            f"(>= {(r + 2 * dx) / R:.3g})")
    nu = p["viscosity"] / p["density"]
    if force == 0.0:
        force = 4.0 * nu * p["centreline_speed"] / (R * R)
    v0 = force * R * R / (4.0 * nu)
    c_f = p["sound_speed"] or max(10.0 * v0, math.sqrt(300.0 * p["viscosity"] * v0 / (p["density"] * r)))
    return {"r": r, "nx": nx, "length": length, "nu": nu, "force": force, "v0": v0, "sound_speed": c_f}


def lattice_tube_wall(radius: float, length: float, dx: float, layers: int):
    """Wall particles of a straight tube along x (surface radius R) on the liquid's cubic lattice [m].

    The lattice points ((i + 1/2) dx in x, y and z) with R - dx/2 < r <= R + layers dx, normal -e_r, depth r - R
    behind the surface (negative for the points within dx/2 in front of it). The liquid fills the lattice points with
    r <= R - dx/2, so liquid and wall together fill the lattice without a gap: every liquid particle's kernel support
    is complete, as next to a plane wall, and the Morris et al. (1997) extrapolation v_w = -(depth / d_a) v_a (linear
    across the surface, an interpolation for the points in front of it) puts the no-slip surface at R. (Rings of wall
    particles dx/2 + k dx behind the surface, as peristalsis.tube_wall lays them, leave a gap of 0 to 1.4 dx beyond
    the staircase of a cubic lattice; the viscous sums of the particles there miss those neighbours, and the wall held
    only 25-30 % of the Poiseuille shear at R = 8 dx and 16 dx: the liquid slipped, R_eff ~ 1.25 R.) The penalty of
    §2.1.6 acts only from the points 0.5 to 1.5 dx deep (area dx^2, the node density of a plane's first layer), so that
    a liquid particle at rest dx/2 inside the surface feels none; the Adami wall pressure holds the liquid.
    """
    import warpgut as wg

    pts = tube_lattice(round(length / dx), radius + layers * dx, dx)
    r = np.hypot(pts[:, 1], pts[:, 2])
    keep = (r > radius - 0.5 * dx) & (r <= radius + layers * dx)
    pts, r = pts[keep], r[keep]
    er = np.stack([np.zeros(len(r)), pts[:, 1] / r, pts[:, 2] / r], 1)
    depth = r - radius
    area = np.where((depth >= 0.5 * dx) & (depth < 1.5 * dx), dx * dx, 0.0)
    return wg.WallSamples(pts, -er, area, np.full(len(r), dx**3), depth)


def build(p: dict):
    """The Model and Simulation of the bead in the tube for resolved parameters p; returns (model, sim, info)."""
    import warpgut as wg
    from warpgut.builder import cleary_time_step

    info = _check(p)
    R, dx, r, nx, length = p["radius"], p["dx"], info["r"], info["nx"], info["length"]
    rho, mu, force = p["density"], p["viscosity"], info["force"]
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], gravity=(force, 0.0, 0.0),
                              reference_speed=0.1 * info["sound_speed"], mach=0.1)
    liquid = builder.add_fluid_material(wg.FluidMaterial(rho, mu, name="liquid"))
    bead = wg.SolidMaterial(density=rho, bulk_modulus=p["bulk_modulus"], poisson_ratio=p["poisson_ratio"],
                            kind="elastic", name="bead (elastic, neutrally buoyant)")
    solid = builder.add_solid_material(bead)
    # one lattice for both: (i + 1/2) dx along the axis and across it (symmetric about the axis)
    pts = tube_lattice(nx, R, dx)
    pts = pts[np.hypot(pts[:, 1], pts[:, 2]) <= R - 0.5 * dx]
    centre = np.array([(nx // 2 + 0.5) * dx, 0.0, 0.0])
    inside = np.linalg.norm(pts - centre, axis=1) < r
    r2 = pts[:, 1] ** 2 + pts[:, 2] ** 2
    u = force / (4.0 * info["nu"]) * (R * R - r2)  # Poiseuille's profile
    vf = np.zeros((int((~inside).sum()), 3))
    vf[:, 0] = u[~inside]
    builder.add_fluid_particles(pts[~inside], liquid, velocity=vf)
    u_bead = float(np.mean(u[inside]))  # the bead moves with the mean of the undisturbed flow over it
    builder.add_solid_particles(pts[inside], solid, velocity=(u_bead, 0.0, 0.0))
    # the time step's other limits, and a contact spring soft enough not to shorten it (the bead touches nothing)
    h = p["smoothing_ratio"] * dx
    dt_solid = cleary_time_step(h, bead.p_wave_speed)
    dt_liquid = cleary_time_step(h, info["sound_speed"], mu, rho, p["smoothing_ratio"])
    dt_other = min(dt_solid, dt_liquid)
    builder.set_contact(wg.ContactParams(stiffness=0.25 * rho * dx**3 * (0.2 / dt_other) ** 2))
    builder.add_wall(lattice_tube_wall(R, length, dx, p["wall_layers"]))
    builder.set_periodic((0.0, 0.0, 0.0), (length, 0.0, 0.0), axes=(0,))
    reach = R + (p["wall_layers"] + 2) * dx
    builder.set_bounds((-dx, -reach, -reach), (length + dx, reach, reach))
    model = builder.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))
    n_bead = int(inside.sum())
    info.update(centre=centre, bead_start_speed=u_bead, bead_particles=n_bead,
                volume_ratio=(3.0 * n_bead * dx**3 / (4.0 * math.pi)) ** (1.0 / 3.0) / R,
                dt_limits={"solid_s": dt_solid, "liquid_s": dt_liquid})
    return model, sim, info


def _far_fit(x_f, u_f, bead_x, length, far):
    """(V0, R_eff): least-squares u = a + b r^2 over the liquid at axial distance >= far from bead_x [m/s, m]."""
    d = x_f[:, 0] - bead_x
    d -= length * np.round(d / length)
    sel = np.abs(d) >= far
    r2 = x_f[sel, 1] ** 2 + x_f[sel, 2] ** 2
    A = np.stack([np.ones_like(r2), r2], 1)
    (a, b), *_ = np.linalg.lstsq(A, u_f[sel], rcond=None)
    return float(a), float(math.sqrt(-a / b)) if b < 0.0 and a > 0.0 else float("nan")


class _BeadSeries:
    """Simulation callback sampling the bead and the far flow: time [s], the bead's unwrapped axial centroid
    [m] (across the periodic tube of length ``length`` [m], starting from ``x0``), its radial offset from the
    axis [m] and mean axial velocity [m/s], and the far flow's centreline speed V0 [m/s] and effective wall
    radius [m] (:func:`_far_fit`, liquid at axial distance >= ``far`` [m] from the bead)."""

    def __init__(self, model, x0: float, length: float, far: float):
        self.nf = model.fluid_count
        self.mass = model.particle_mass.numpy()[self.nf:]
        self.length, self.far = length, far
        self.x, self.x_unwrapped = x0, x0
        self.ts, self.xs, self.radial, self.vb, self.v0s, self.reff = [], [], [], [], [], []

    def __call__(self, s) -> None:
        nf, mass, length = self.nf, self.mass, self.length
        x = s.state.particle_x.numpy()
        v = s.state.particle_v.numpy()
        xb = x[nf:]
        # the bead's centroid across the period: offsets from one of its particles by the minimum image
        off = xb[:, 0] - xb[0, 0]
        off -= length * np.round(off / length)
        cx = xb[0, 0] + float(np.dot(mass, off) / mass.sum())
        step = cx - self.x
        step -= length * round(step / length)
        self.x, self.x_unwrapped = cx, self.x_unwrapped + step
        cy, cz = (float(np.dot(mass, xb[:, k]) / mass.sum()) for k in (1, 2))
        self.ts.append(s.time)
        self.xs.append(self.x_unwrapped)
        self.radial.append(math.hypot(cy, cz))
        self.vb.append(float(np.dot(mass, v[nf:, 0]) / mass.sum()))
        a, re = _far_fit(x[:nf], v[:nf, 0], cx, length, self.far)
        self.v0s.append(a)
        self.reff.append(re)


def _bead_speed(p: dict, ts: np.ndarray, xs: np.ndarray):
    """The bead's speed U [m/s]: a line fitted to its axial position ``xs`` [m] against the time ``ts`` [s] over
    the last ``average_fraction`` of the run, and over the two halves of that window. Raises InputError for
    fewer than 4 samples in the window. Returns (window mask, U, [U first half, U second half])."""
    import warpgut as wg

    win = ts >= ts[-1] - p["average_fraction"] * (ts[-1] - ts[0]) - 1e-12
    if win.sum() < 4:
        raise wg.InputError("drift: fewer than 4 samples in the averaging window; raise --samples or "
                            "--average-fraction")
    tw, xw = ts[win], xs[win]
    U = float(np.polyfit(tw, xw, 1)[0])
    half = len(tw) // 2
    U_first, U_second = (float(np.polyfit(tw[sl], xw[sl], 1)[0]) for sl in (slice(0, half + 1), slice(half, None)))
    return win, U, [U_first, U_second]


def _measured(p: dict, series: _BeadSeries, win: np.ndarray, U: float, halves: list, ratio: float, v0_far: float,
              v0_analytic: float, health: dict) -> dict:
    """The case's measurements: the bead's speed ``U`` [m/s] (and over the window's ``halves``), ``ratio`` =
    U / V0 (V0 as ``--v0`` chooses), the far flow's V0 ``v0_far`` [m/s] (mean over the window ``win``) and wall
    radius [m] against the analytic V0 ``v0_analytic`` [m/s], the radial drift [m], a 40-point history of the
    ``series`` and the end state's ``health`` (density error, largest speed)."""
    ts, xs, vb, v0s = map(np.array, (series.ts, series.xs, series.vb, series.v0s))
    tw = ts[win]
    stride = max(1, len(ts) // 40)
    return {
        "u_over_v0": ratio,
        "v0_used": p["v0"],
        "bead_speed_m_s": U,
        "bead_speed_halves_m_s": halves,
        "bead_mean_velocity_m_s": float(np.mean(vb[win])),
        "v0_far_m_s": v0_far,
        "v0_far_over_analytic": v0_far / v0_analytic,
        "effective_wall_radius_m": float(np.nanmean(np.array(series.reff)[win])),
        "u_over_v0_analytic": U / v0_analytic,
        "u_over_v0_far": U / v0_far,
        "radial_drift_m": float(series.radial[-1]),
        "radial_drift_max_m": float(max(series.radial)),
        "mean_window_s": [float(tw[0]), float(tw[-1])],
        "history": {"t_s": ts[::stride].tolist(), "bead_x_m": xs[::stride].tolist(),
                    "bead_v_m_s": vb[::stride].tolist(), "v0_far_m_s": v0s[::stride].tolist()},
        "density_error_end": health["density_error"],
        "max_speed_m_s": health["max_speed"],
    }


@register("drift", "free bead on the axis of Poiseuille flow: its speed vs Haberman & Sayre (1958)", PARAMS)
def run(p: dict) -> dict:
    model, sim, info = build(p)
    R, dx, length = p["radius"], p["dx"], info["length"]
    nu = info["nu"]
    t_end = p["viscous_times"] * R * R / nu
    every = t_end / int(p["samples"])
    series = _BeadSeries(model, float(info["centre"][0]), length, p["far_distance"] * R)
    series(sim)
    sim.run(end_time=t_end, callback=series, callback_interval=every)
    ts, xs, v0s = map(np.array, (series.ts, series.xs, series.v0s))
    win, U, halves = _bead_speed(p, ts, xs)
    v0_far = float(np.mean(v0s[win]))
    v0_analytic = info["v0"]
    v0 = v0_far if p["v0"] == "far" else v0_analytic
    ratio = U / v0
    ref = haberman_sayre(p["ratio"])
    err = abs(ratio / ref - 1.0)
    reynolds = p["density"] * v0_analytic * R / p["viscosity"]
    drift = float(series.radial[-1])
    health = sim.health()
    checks = {
        "speed": bool(err <= p["tolerance"]),
        "on_axis": bool(drift <= p["axis_tolerance"] * dx),
        "creeping_flow": bool(reynolds < 1.0),
    }
    return {
        "measured": _measured(p, series, win, U, halves, ratio, v0_far, v0_analytic, health),
        "reference": {
            "u_over_v0": ref,
            "u_over_v0_at_volume_ratio": haberman_sayre(info["volume_ratio"]),
            "v0_analytic_m_s": v0_analytic,
            "force_m_s2": info["force"],
            "reynolds": reynolds,
            "reynolds_bead": p["density"] * v0_analytic * info["r"] / p["viscosity"],
        },
        "error": {"u_over_v0": err, "u_over_v0_signed": ratio / ref - 1.0, "radial_drift_dx": drift / dx},
        "tolerance": {"u_over_v0": p["tolerance"], "radial_drift_dx": p["axis_tolerance"], "reynolds": 1.0},
        "checks": checks,
        "passed": bool(all(checks.values())),
        "setup": {
            "tube_length_m": length,
            "bead_radius_m": info["r"],
            "bead_particles_across": 2.0 * info["r"] / dx,
            "volume_ratio": info["volume_ratio"],
            "radius_over_dx": R / dx,
            "liquid_sound_speed_m_s": info["sound_speed"],
            "bead_start_speed_m_s": info["bead_start_speed"],
            "end_time_s": t_end,
            "dt_limits": info["dt_limits"],
        },
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
        "bead_particles": model.solid_count,
        "walls": model.wall_count,
    }
