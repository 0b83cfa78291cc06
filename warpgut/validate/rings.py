"""Colliding rubber rings (Gray, Monaghan & Swift 2001; REFERENCE §5): the tensile instability of SPH stress.

Two annular rings (inner radius r_in, outer r_out, in the x-y plane) move toward each other along x, each at
speed_fraction c0 (c0 = sqrt(K / rho), eq 7; Gray et al.: 0.059 c0), collide and rebound. The rings are a few
particle layers of a short periodic z axis: the 2D rings of Gray et al. as an infinitely long pair of tubes
(plane strain). The layer count is the least that holds three hash cells of the search radius (2 + skin) h,
ceil(3 x 2.3 h / dx): 11 at h = 1.5 dx.

Both rings are ONE body (one add_solid_particles call). In warpgut, particles of different bodies meet only
through the spring-dashpot contact, which never puts SPH stress between them, so the tensile instability
would not show. As one body, the SPH stress acts across the contact as in Gray et al.: on rebound the
contact zone goes into tension, and so do the inner fibres of the rings where the flattened rings bend most
(the near and far sides at y = 0, then the top and bottom: ~15 % strain, principal stress up to ~2 MPa, the
density down ~8 %). Without the artificial stress (tensile_correction 0) the rings crack there and break up;
with Gray's correction (0.3, exponent n = 4, f = W(r) / W(dx), dx the initial spacing) they rebound whole.

Smoothing length h = 1.5 dx (Gray et al.'s and PySPH's ring runs; Monaghan 2000's about 1.7). The outcome
depends on h / dx, through where the nearest lattice neighbours sit on the cubic spline: Swegle's tension
instability needs W'' > 0, i.e. q = r / h > 2/3. At h = 1.3 dx (the package default) they sit at q = 0.77,
inside the unstable range at rest, and the corrected rings still broke (in 2 halves at dx = 2.5 mm, in 4
quarters at 2 mm). At h = 1.5 dx they sit at the inflection (q = 2/3): the corrected rings rebound whole at
dx = 2.5 and 3 mm, the uncorrected ones break (both rings in two at 2.5 mm, in 4 pieces each at 3 mm). At
h = 1.7 dx (q = 0.59, stable up to 13 % stretch) the uncorrected rings no longer break at dx = 2.5 and 3 mm
(a 1-particle chip, none), so the correction shows nothing there. The demonstration is also resolution
bound: at h = 1.5 dx and dx = 2 mm (5 particles across the wall) one corrected ring still cracks at the near
and far sides (the density falls 14 % there and the run stops on the 10 % density check); at h = 1.7 dx and
dx = 2 mm the corrected rings rebound whole. Artificial viscosity alpha = beta = 1 (Gray et al.; PySPH's
ElasticSolidsScheme; beta = 2 changed nothing at dx = 2 mm).

Measured at the end (duration 1.5 crossing times: the rings touch until ~1.1-1.2 and must be more than the
bond distance apart to count as two): warpgut.analysis.fragments (bond 1.5 dx) of the whole body (2 = two
separated rings) and of each ring's own particles (1 each = no ring broke; any fragment counts, a chip of a
few particles as much as a ring broken in two: the sizes and the largest fragment's share are reported), the
rings' centroid velocities (restitution = separation speed / approach speed) and, per sample, the fragment
counts and the gap between the rings (first_break_s: the first sample with a ring in pieces; last_contact_s:
the last with the rings within the bond distance). Reference: Gray et al.'s outcome for the given correction
(rebound whole when it is on; numerical fracture, i.e. not two whole separated rings, when it is off).
error: |fragments - 2| of the whole body, and pieces - 2 with pieces = the rings' fragments summed (the whole
body can count 2 while both rings are broken and their pieces still bonded across the contact, as in the
uncorrected run at the defaults); both are 0 for a whole rebound.

Defaults: dx = 2.5 mm (4 particles across the wall), 7744 particles, 1230 steps, ~90-130 s on one CPU core.
"""

from __future__ import annotations

import math

import numpy as np

from warpgut.builder import SEARCH_SKIN
from warpgut.validate.base import Param, device_of, register, sim_options, step_params

PARAMS = [
    Param("inner_radius", 0.03, "inner radius of each ring", "m"),
    Param("outer_radius", 0.04, "outer radius of each ring", "m"),
    Param("density", 1200.0, "density rho", "kg/m^3"),
    Param("youngs_modulus", 1.0e7, "Young's modulus E (bulk modulus K = E / (3 (1 - 2 nu)))", "Pa"),
    Param("poisson_ratio", 0.4, "Poisson's ratio nu"),
    Param("speed_fraction", 0.059, "speed of each ring toward the other, as a fraction of c0 = sqrt(K / rho)"),
    Param("gap", 4.0, "initial gap between the rings' particle surfaces, in dx"),
    Param("duration", 1.5, "simulated time in units of 2 r_out / (speed_fraction c0) (the crossing time)"),
    Param("tensile_correction", 0.3, "Gray's artificial-stress coefficient (0 = off)", positive=False),
    Param("av_alpha", 1.0, "linear artificial-viscosity coefficient", positive=False),
    Param("av_beta", 1.0, "quadratic artificial-viscosity coefficient", positive=False),
    Param("bond_distance", 1.5, "fragment bond length, in dx"),
    Param("dx", 0.0025, "initial particle spacing", "m"),
    Param("smoothing_ratio", 1.5, "h / dx (1.5: Gray et al.; at 1.3 the corrected rings break too, at 1.7 the "
                                  "uncorrected ones hold)"),
    Param("cfl", 1.0, "factor on the eq-4 time step"),
    *step_params(),
    Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
]


def annulus_points(center, r_in: float, r_out: float, dx: float, layers: int) -> np.ndarray:
    """Cubic-lattice points (spacing dx, centred on ``center`` in x-y) with r_in < r < r_out in x-y, in
    ``layers`` z layers at (k + 0.5) dx [m]."""
    n = int(math.ceil(r_out / dx)) + 1
    g = (np.arange(-n, n + 1)) * dx
    gx, gy = np.meshgrid(g, g, indexing="ij")
    r = np.hypot(gx, gy)
    keep = (r > r_in) & (r < r_out)
    xy = np.stack([gx[keep], gy[keep]], -1)
    z = (np.arange(layers) + 0.5) * dx
    pts = np.concatenate([np.column_stack([xy, np.full(len(xy), zk)]) for zk in z])
    pts[:, 0] += center[0]
    pts[:, 1] += center[1]
    return pts


def _two_rings(p: dict, speed: float):
    """The particles of the two rings of the case parameters ``p``: centred at x = -/+ xc [m], their particle
    surfaces ``gap`` dx apart, moving toward each other at ``speed`` [m/s] each, in the least number of z layers
    that holds three hash cells of the search radius (2 + skin) h (the periodic axis).

    Returns (pts [n, 3] m, vel [n, 3] m/s, ring [n] (0 or 1), layers, xc [m])."""
    r_in, r_out, dx = p["inner_radius"], p["outer_radius"], p["dx"]
    # z layers: the least that holds three hash cells of the search radius (2 + skin) h (periodic axis)
    layers = int(math.ceil(3.0 * (2.0 + SEARCH_SKIN) * p["smoothing_ratio"] - 1.0e-9))
    # particle surfaces (r_out - dx/2 at the lattice points nearest the axis) gap * dx apart
    xc = r_out + 0.5 * p["gap"] * dx
    a = annulus_points((-xc, 0.0), r_in, r_out, dx, layers)
    b = annulus_points((xc, 0.0), r_in, r_out, dx, layers)
    pts = np.concatenate([a, b])
    vel = np.zeros_like(pts)
    vel[: len(a), 0] = speed
    vel[len(a):, 0] = -speed
    ring = np.concatenate([np.zeros(len(a), np.int64), np.ones(len(b), np.int64)])
    return pts, vel, ring, layers, xc


def _ring_model(wg, p: dict, pts: np.ndarray, vel: np.ndarray, K: float, layers: int, t_end: float, speed: float):
    """The model of both rings (one body of the elastic "rubber", bulk modulus ``K`` [Pa]) from the particles
    ``pts`` [n, 3] m and velocities ``vel`` [n, 3] m/s, periodic over ``layers`` dx in z and bounded in x-y by
    what the rings can reach by ``t_end`` [s] at ``speed`` [m/s]. Returns (model, material index, body index)."""
    dx = p["dx"]
    W = layers * dx
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], gravity=(0.0, 0.0, 0.0))
    mat = builder.add_solid_material(wg.SolidMaterial(
        density=p["density"], bulk_modulus=K, poisson_ratio=p["poisson_ratio"], kind="elastic",
        tensile_correction=p["tensile_correction"], av_alpha=p["av_alpha"], av_beta=p["av_beta"], name="rubber"))
    body = builder.add_solid_particles(pts, mat, velocity=vel)  # both rings: one body
    builder.set_periodic((0, 0, 0), (0, 0, W), axes=(2,))
    reach = 2.0 * speed * t_end + 4.0 * p["outer_radius"]
    builder.set_bounds((-reach, -reach, -W), (reach, reach, 2 * W))
    return builder.finalize(device_of(p)), mat, body


def _ring_stats(sim, ring: np.ndarray):
    """The rings' mean positions [m] and velocities [m/s] (lists of two [3] arrays) and all positions [n, 3] m
    of the simulation ``sim`` (solid particles only, in the order of ``ring``)."""
    x = sim.state.particle_x.numpy()
    v = sim.state.particle_v.numpy()
    return ([x[ring == k].mean(0) for k in (0, 1)], [v[ring == k].mean(0) for k in (0, 1)], x)


def _outcome(x: np.ndarray, model, ring: np.ndarray, body: int, dx: float, bond: float):
    """Fragments of the whole body, per ring (sizes, largest first) and the rings' gap [dx] in x-y (the
    z axis is periodic; x-y distance is the shortest distance between the tubes), for the positions ``x``
    [n, 3] m and the bond length ``bond`` [dx]. Returns (fragments, [sizes of ring 0, sizes of ring 1], gap)."""
    from scipy.spatial import cKDTree

    from warpgut.analysis import fragments

    whole = fragments(x, model.particle_body_np, dx, bond_distance=bond).count(body)
    fr = fragments(x, ring, dx, bond_distance=bond)
    sizes = [[f.count for f in fr.of_body(k)] for k in (0, 1)]
    d, _ = cKDTree(x[ring == 0, :2]).query(x[ring == 1, :2])
    return int(whole), sizes, float(d.min() / dx)


def _collide(sim, model, ring: np.ndarray, body: int, p: dict, t_end: float, n_samples: int = 40):
    """Run the simulation ``sim`` to ``t_end`` [s], sampling ``n_samples`` times: the centre distance [m], the
    rings' x velocities [m/s], the fragments (whole and per ring) and the rings' gap [dx] (:func:`_outcome`).
    Returns (history, the smallest centre distance [m])."""
    history = []
    min_distance = math.inf
    for k in range(1, n_samples + 1):
        sim.run(end_time=k * t_end / n_samples)
        cen, vc, x = _ring_stats(sim, ring)
        d = float(cen[1][0] - cen[0][0])
        min_distance = min(min_distance, d)
        whole_k, sizes_k, gap_k = _outcome(x, model, ring, body, p["dx"], p["bond_distance"])
        history.append({"t_s": sim.time, "centre_distance_m": d, "ring0_vx_m_s": float(vc[0][0]),
                        "ring1_vx_m_s": float(vc[1][0]), "fragments": whole_k,
                        "fragments_per_ring": [len(sizes_k[0]), len(sizes_k[1])], "ring_gap_dx": gap_k})
    return history, min_distance


def _measured(sim, model, ring: np.ndarray, body: int, p: dict, history: list, min_distance: float,
              speed: float) -> dict:
    """The case's measurements at the end of the run: fragments (whole body and per ring, their sizes), the
    outcome ("rebound whole" when both rings are whole and separating, else "numerical fracture"), the relative
    speed [m/s] and restitution (over the approach speed 2 ``speed``), the smallest centre distance [m], the gap
    [dx], the first sample with a broken ring and the last in contact [s], and the sampled ``history``."""
    bond = p["bond_distance"]
    _, vc, x = _ring_stats(sim, ring)
    whole, sizes, gap = _outcome(x, model, ring, body, p["dx"], bond)
    per_ring = [len(sizes[0]), len(sizes[1])]
    separating = bool(vc[1][0] - vc[0][0] > 0.0)
    rebound_whole = bool(whole == 2 and per_ring == [1, 1] and separating)
    observed = "rebound whole" if rebound_whole else "numerical fracture"
    broke = [h["t_s"] for h in history if max(h["fragments_per_ring"]) > 1]
    n_ring = [int(np.sum(ring == k)) for k in (0, 1)]
    return {
        "fragments": int(whole),
        "fragments_per_ring": per_ring,
        "pieces": int(sum(per_ring)),
        "fragment_sizes_per_ring": [sizes[0][:10], sizes[1][:10]],
        "largest_fragment_fraction_per_ring": [sizes[k][0] / n_ring[k] for k in (0, 1)],
        "outcome": observed,
        "separating": separating,
        "relative_speed_after_m_s": float(vc[1][0] - vc[0][0]),
        "restitution": float((vc[1][0] - vc[0][0]) / (2.0 * speed)),
        "min_centre_distance_m": min_distance,
        "ring_gap_dx": gap,
        "first_break_s": broke[0] if broke else None,
        "last_contact_s": max([h["t_s"] for h in history if h["ring_gap_dx"] <= bond], default=None),
        "history": history,
    }


@register("rings", "colliding rubber rings (one body): rebound whole with the tensile correction, break without",
          PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg

    r_in, r_out, rho, E, nu, dx = (p["inner_radius"], p["outer_radius"], p["density"], p["youngs_modulus"],
                                   p["poisson_ratio"], p["dx"])
    if not -1.0 < nu < 0.5:
        raise wg.InputError(f"rings: --poisson-ratio must lie in (-1, 0.5), got {nu}")
    if not r_out - r_in >= 3.0 * dx:
        raise wg.InputError(f"rings: the ring wall r_out - r_in = {r_out - r_in} m must hold >= 3 particles at "
                            f"dx = {dx}")
    K = E / (3.0 * (1.0 - 2.0 * nu))
    c0 = math.sqrt(K / rho)
    speed = p["speed_fraction"] * c0
    pts, vel, ring, layers, xc = _two_rings(p, speed)
    t_cross = 2.0 * r_out / speed
    t_end = p["duration"] * t_cross
    model, mat, body = _ring_model(wg, p, pts, vel, K, layers, t_end, speed)
    sim = wg.Simulation(model, **sim_options(p))
    # the solid particles are the only ones, in the order given
    assert model.fluid_count == 0 and np.all(model.particle_body_np == body)

    history, min_distance = _collide(sim, model, ring, body, p, t_end)
    measured = _measured(sim, model, ring, body, p, history, min_distance, speed)
    corrected = p["tensile_correction"] > 0.0
    expected = "rebound whole" if corrected else "numerical fracture"
    return {
        "measured": measured,
        "reference": {"fragments": 2, "fragments_per_ring": [1, 1], "pieces": 2, "outcome": expected,
                      "approach_speed_m_s": 2.0 * speed, "c0_m_s": c0,
                      "initial_centre_distance_m": 2.0 * xc},
        "error": {"fragments": abs(measured["fragments"] - 2), "pieces": measured["pieces"] - 2},
        "tolerance": {"fragments": 0, "pieces": 0},
        "passed": bool(measured["outcome"] == expected),
        "p_wave_speed_m_s": model.materials[mat].p_wave_speed,
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
        "z_layers": layers,
    }
