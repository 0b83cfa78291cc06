"""Where each method fails and what the user sees (issue: stability map; docs/validation.md "Stability").

    python tools/stability.py                               # CPU, small cases: ~6 min on one core
    python tools/stability.py --only cfl-fluid cfl-solid    # a subset
    python tools/stability.py --device cuda:0 --dx-fluid 1e-3 --dx-solid 0.5e-3 --out stability.json

Each probe builds a small model (here, or a validation case), runs it for a fixed simulated time as a user's run
would (Simulation.run: health checks every 50 steps and at the end) and records what the package reports:

- cfl-fluid: the largest stable CFL factor (the factor on the eq-4 step) of a dam break: a 20 x 40 mm column of
  Table 1 liquid collapsing along a 100 mm tank (Adami walls, periodic across over 9 dx) for 1.5 sqrt(H / g). A
  run is "unstable" when the Simulation stops with an InstabilityError, "wrong" when it finishes with a peak speed
  above 2 sqrt(2 g H) or a front position more than 2 dx from the first run's, "stable" otherwise. Doubling from
  CFL 1, then bisection.
- cfl-solid: the same for an elastic solid: a free Table 1 bead (d 12.7 mm; no liquid, wall or gravity) started
  unstressed with the breathing velocity field v = s (x - c) (volumetric strain ~1 %), for 30 breathing periods;
  "wrong" when its peak speed ends above 1.5x the initial one (a free elastic body with artificial viscosity can
  only lose energy). A soft contact spring keeps dt the eq-4 step 0.5 h / c_p.
- tensile: Swegle's test: a periodic block of the bead material in uniform tension (rho = rho0 (1 - t)), its
  lattice jittered by 0.01 dx, with Gray's correction on (0.3) and off, 500 steps at h = 1.3 dx: numerical fracture
  is the lattice pairing up (particles closer than PAIRED dx to a neighbour). The health checks do not see it.
- rings: the colliding rubber rings (warpgut validate rings) with the correction on and off: the case's outcome and
  fragments at the end (tests/test_solid_rings.py asserts both).
- soft-wall: a still liquid column on a flat wall of the paper's penalty alone (wall_pressure "penalty", one layer),
  its lattice over the middle of the wall cells, the strength scaled down (and the Adami wall at the softest):
  fluid particles more than warpgut.stomach.probes.LEAK_TOLERANCE dx behind the wall surface are leaks, reported with
  the message `warpgut run` gives for leaks through the stomach wall, next to what the Simulation itself reports
  (the leaked liquid falls out of the domain).
- mach: the dam break with the reference speed (sound speed = 10 x reference speed) cut below the rule
  sqrt(2 g H): the peak density error, and the Simulation's density check stopping the run.

Prints each run, then a table, and writes JSON (--out). Each probe is seconds to a minute on one CPU core.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time

import numpy as np

LIQUID = {"density": 1000.0, "viscosity": 0.2}
"""Table 1 liquid."""
BEAD = {"density": 1005.0, "bulk_modulus": 21000.0, "poisson_ratio": 0.45}
"""Table 1 bead (elastic here)."""
G = 9.81


# models -------------------------------------------------------------------------------------------------------
def dam_break(dx: float = 2.0e-3, *, cfl: float = 1.0, height: float = 0.04, width: float = 0.02,
              length: float = 0.1, reference_speed: float | None = None, device=None, check_interval: int = 50,
              integrator: str = "epec"):
    """A column of Table 1 liquid (width x height, periodic across over 9 dx) released at the left end of a tank
    of ``length`` (Adami walls, 3 layers) under gravity. reference_speed default sqrt(2 g height) (the paper's
    rule, the sound speed 10x); integrator: the Simulation's (warpgut.solver.INTEGRATORS). Returns (model, sim)."""
    import warpgut as wg

    nx, nz = round(width / dx), round(height / dx)
    nl = round(length / dx)
    ny = 9  # periodic across: 9 dx holds three hash cells at h = 1.3 dx
    wy = ny * dx
    ref = reference_speed or math.sqrt(2.0 * G * nz * dx)
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, -G), reference_speed=ref)
    mat = b.add_fluid_material(wg.FluidMaterial(LIQUID["density"], LIQUID["viscosity"], name="liquid"))
    # wall surfaces at x = 0.5 dx, x = (nl + 0.5) dx, z = 0.5 dx; their first layers dx/2 behind them
    b.add_fluid_block((0.5 * dx, 0.0, 0.5 * dx), ((0.5 + nx) * dx, wy, (0.5 + nz) * dx), mat, hydrostatic=True)
    wall_height = round(1.5 * nz)
    b.add_wall(wg.sample_plane((-2.5 * dx, 0, 0), (1, 0, 0), (0, 1, 0), nl + 6, ny, dx, (0, 0, 1), layers=3,
                               depth0=0.5 * dx))
    b.add_wall(wg.sample_plane((0, 0, 0.5 * dx), (0, 0, 1), (0, 1, 0), wall_height, ny, dx, (1, 0, 0), layers=3,
                               depth0=0.5 * dx))
    b.add_wall(wg.sample_plane(((nl + 1) * dx, 0, 0.5 * dx), (0, 0, 1), (0, 1, 0), wall_height, ny, dx, (-1, 0, 0),
                               layers=3, depth0=0.5 * dx))
    b.set_periodic((0, 0, 0), (0, wy, 0), axes=(1,))
    model = b.finalize(device)
    return model, wg.Simulation(model, cfl=cfl, check_interval=check_interval, integrator=integrator)


def breathing_bead(dx: float = 1.0e-3, *, cfl: float = 1.0, diameter: float = 12.7e-3, strain: float = 0.01,
                   tensile_correction: float = 0.3, device=None, check_interval: int = 50, integrator: str = "epec"):
    """A free elastic Table 1 bead (no gravity, liquid or wall) started unstressed with v = s (x - c), s set so
    that the peak volumetric strain of its breathing mode is about ``strain``; dt is the eq-4 step of the solid,
    0.5 h / c_p (c_p = sqrt((K + 4G/3) / rho)). Returns (model, sim)."""
    import warpgut as wg

    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, 0.0))
    # a soft contact spring (no other body to touch): its step 0.2 sqrt(m / k) stays above the eq-4 step, which
    # then sets dt (the paper's k = 10 N/m would set it at dx = 1 mm: 6.3e-5 s against 1.3e-4 s)
    b.set_contact(wg.ContactParams(stiffness=1.0))
    mat = wg.SolidMaterial(**BEAD, kind="elastic", tensile_correction=tensile_correction, name="bead")
    mid = b.add_solid_material(mat)
    radius = 0.5 * diameter
    k = math.ceil(radius / dx) + 1
    g = np.arange(-k, k + 1) * dx
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pts = pts[np.linalg.norm(pts, axis=1) < radius]  # the lattice of add_solid_sphere, centred on the origin
    # breathing mode ~ pi c_p / R: displacement amplitude s R / omega, volumetric strain ~ 3 s / omega
    omega = math.pi * mat.p_wave_speed / radius
    s = strain * omega / 3.0
    b.add_solid_particles(pts, mid, velocity=s * pts)
    reach = 4.0 * diameter
    b.set_bounds((-reach,) * 3, (reach,) * 3)
    model = b.finalize(device)
    return model, wg.Simulation(model, cfl=cfl, check_interval=check_interval, integrator=integrator)


def stretched_block(dx: float = 1.0e-3, *, tension: float = 0.02, tensile_correction: float = 0.3,
                    smoothing_ratio: float = 1.3, cells: int | None = None, jitter: float = 0.01, seed: int = 0,
                    device=None, check_interval: int = 50):
    """Swegle's test of the tensile instability: a periodic block of the Table 1 bead material (cells^3 particles,
    periodic on all three axes, so that nothing relaxes the stress) at density rho0 (1 - tension), i.e. in uniform
    hydrostatic tension P = -c^2 rho0 tension (eq 6), its lattice jittered by ``jitter`` dx (seeded). cells default:
    the least that holds three hash cells of the search radius. Returns (model, sim)."""
    import warpgut as wg
    from warpgut.builder import SEARCH_SKIN

    n = cells or math.ceil(3.0 * (2.0 + SEARCH_SKIN) * smoothing_ratio - 1.0e-9)
    b = wg.ModelBuilder(dx, smoothing_ratio=smoothing_ratio, gravity=(0.0, 0.0, 0.0))
    b.set_contact(wg.ContactParams(stiffness=1.0))  # one body, no contact: keep dt the eq-4 step
    mat = wg.SolidMaterial(**BEAD, kind="elastic", tensile_correction=tensile_correction, name="bead")
    mid = b.add_solid_material(mat)
    g = (np.arange(n) + 0.5) * dx
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pts += np.random.default_rng(seed).normal(0.0, jitter * dx, pts.shape)
    b.add_solid_particles(pts, mid, density=mat.density * (1.0 - tension))
    b.set_periodic((0, 0, 0), (n * dx,) * 3, axes=(0, 1, 2))
    model = b.finalize(device)
    return model, wg.Simulation(model, check_interval=check_interval)


def penalty_column(dx: float = 2.0e-3, *, strength: float = 1.0, height: float = 0.03, offset: float = 0.5,
                   wall_pressure: str = "penalty", device=None, check_interval: int = 50):
    """A still liquid column of ``height`` (hydrostatic start) on a flat wall, periodic sideways over 9 x 9 dx:
    by default the paper's wall, the penalty alone on one layer of wall particles (wall_pressure "penalty"; "adami":
    the package default, three layers), with wall_strength = strength x c^2 and no dashpot (wall_damping 0: the
    paper's penalty, the one this probe maps). offset [dx]: the liquid lattice
    shifted sideways from the wall's; 0.5 puts every liquid column over the middle of a cell of four wall
    particles, the weakest spot of the penalty (aligned columns, offset 0, held at 1e-7). Returns (model, sim)."""
    import warpgut as wg

    nz = round(height / dx)
    n = 9
    w = n * dx
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, -G), reference_speed=math.sqrt(2.0 * G * nz * dx),
                        wall_pressure=wall_pressure, wall_strength=strength, wall_damping=0.0)
    mat = b.add_fluid_material(wg.FluidMaterial(LIQUID["density"], LIQUID["viscosity"], name="liquid"))
    o = offset * dx
    b.add_fluid_block((o, o, 0.5 * dx), (w + o, w + o, (0.5 + nz) * dx), mat, hydrostatic=True)
    layers = 1 if wall_pressure == "penalty" else 3
    b.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), n, n, dx, (0, 0, 1), layers=layers,
                               depth0=0.5 * dx))
    b.set_periodic((0, 0, 0), (w, w, 0), axes=(0, 1))
    model = b.finalize(device)
    return model, wg.Simulation(model, cfl=1.0, check_interval=check_interval)


# running ------------------------------------------------------------------------------------------------------
def run_for(sim, end_time: float, *, monitor=None, every: int = 10, samples: int = 50,
            max_steps: int | None = None) -> dict:
    """Run ``sim`` to end_time [s] and say what happened: status "completed" or "unstable" (an InstabilityError:
    its message, time, step and health report), the peak speed over the run, the health at the end, the wall time.

    Without a monitor the run is what a user's is: one Simulation.run(end_time=...) (health checks every
    check_interval steps and at the end), sampling the peak speed ``samples`` times. With monitor(sim) -> dict
    (which may raise an InstabilityError of its own) it runs in chunks of ``every`` steps, calling it after each,
    up to max_steps steps if given."""
    from warpgut.errors import InstabilityError

    t0 = time.perf_counter()
    out = {"status": "completed", "message": "", "error_time_s": None, "error_step": None, "error_report": None,
           "peak_speed_m_s": 0.0}

    def sample(s):
        out["peak_speed_m_s"] = max(out["peak_speed_m_s"], s.health()["max_speed"])

    try:
        if monitor is None:
            sim.run(end_time=end_time, callback=sample, callback_interval=end_time / samples)
        else:
            while sim.time < end_time - 1e-12 and (max_steps is None or sim.steps < max_steps):
                sim.run(steps=every)  # ends with Simulation.check(): a normal return means a healthy state
                sample(sim)
                out.update(monitor(sim) or {})
    except InstabilityError as e:
        out.update(status="unstable", message=str(e), error_time_s=e.time, error_step=e.step,
                   error_report={k: v for k, v in e.report.items() if k != "contact_history_overflow"})
    out["steps"] = sim.steps
    out["time_s"] = sim.time
    out["dt_s"] = sim.dt
    out["health"] = {k: v for k, v in sim.health().items() if k != "contact_history_overflow"}
    out["wall_s"] = time.perf_counter() - t0
    return out


def first_nonfinite_step(sim, end_time: float, max_steps: int = 100000) -> int | None:
    """The first step after which some particle is non-finite, running ``sim`` (build it with check_interval=0)
    step by step with a health check each step; None if none by end_time. A non-positive eq-4 step (the
    Simulation's own guard) counts as that step."""
    from warpgut.errors import InstabilityError

    while sim.time < end_time - 1e-12 and sim.steps < max_steps:
        try:
            sim.step()
        except InstabilityError:
            return sim.steps
        if sim.health()["nonfinite"]:
            return sim.steps
    return None


def fluid_cfl_probe(cfl: float, *, dx: float = 2.0e-3, duration: float = 1.5, device=None,
                    integrator: str = "epec") -> dict:
    """The dam break at a CFL factor for ``duration`` x sqrt(H / g): "stable", "unstable" (InstabilityError) or
    "wrong" (finished, but the peak speed beyond 2 sqrt(2 g H)). Its answer: the front position at the end, which
    bisect_cfl compares with the first run's (within 2 dx)."""
    height = 0.04
    model, sim = dam_break(dx, cfl=cfl, height=height, device=device, integrator=integrator)
    end = duration * math.sqrt(height / G)
    bound = 2.0 * math.sqrt(2.0 * G * height)
    res = run_for(sim, end)
    res["speed_bound_m_s"] = bound
    if res["status"] == "completed":
        res["status"] = "stable" if res["peak_speed_m_s"] <= bound else "wrong"
        # the answer: how far the front ran along the floor from the wall the column stood against
        res["answer"] = float(sim.state.particle_x.numpy()[: model.fluid_count, 0].max() - 0.5 * dx)
        res["answer_name"] = "front_m"
        res["answer_tolerance"] = 2.0 * dx
    res.update(cfl=cfl, dx=dx, particles=model.particle_count, fluid=model.fluid_count, end_time_s=end,
               sound_speed_m_s=model.sound_speed)
    return res


def solid_cfl_probe(cfl: float, *, dx: float = 1.0e-3, periods: float = 30.0, device=None,
                    integrator: str = "epec") -> dict:
    """The breathing bead at a CFL factor for ``periods`` breathing periods: "stable", "unstable" or "wrong"
    (finished, but the peak speed at the end above 1.5x the initial one: energy grew)."""
    model, sim = breathing_bead(dx, cfl=cfl, device=device, integrator=integrator)
    mat = model.materials[0]
    omega = math.pi * mat.p_wave_speed / (0.5 * 12.7e-3)
    end = periods * 2.0 * math.pi / omega
    v0 = float(np.linalg.norm(model.particle_v0, axis=1).max())
    res = run_for(sim, end)
    if res["status"] == "completed":
        res["status"] = "stable" if res["health"]["max_speed"] <= 1.5 * v0 else "wrong"
    res.update(cfl=cfl, dx=dx, particles=model.particle_count, end_time_s=end, initial_peak_speed_m_s=v0,
               p_wave_speed_m_s=mat.p_wave_speed)
    return res


def bisect_cfl(probe, *, start: float = 1.0, limit: float = 16.0, tolerance: float = 0.05, log=print, **kw) -> dict:
    """The largest CFL factor at which ``probe`` (fluid_cfl_probe or solid_cfl_probe) is stable: from ``start``
    (must be stable), doubling until unstable (up to ``limit``), then bisecting to a relative ``tolerance``. A run
    whose answer (if the probe gives one) departs from the first run's by more than its answer_tolerance is
    "wrong". Returns {"largest_stable": cfl, "smallest_unstable": cfl, "runs": [probe results]}; the runs say
    what failed at each factor. Assumes one threshold (stable below, not above), which the runs let one check."""
    runs = []

    def run(c):
        r = probe(c, **kw)
        ref = runs[0] if runs else None
        if ref is not None and r["status"] == "stable" and "answer" in ref and "answer" in r:
            r["answer_error"] = abs(r["answer"] - ref["answer"])
            if r["answer_error"] > r["answer_tolerance"]:
                r["status"] = "wrong"
                r["message"] = (f"{r['answer_name']} {r['answer']:.4g} differs from {ref['answer']:.4g} at cfl "
                                f"{ref['cfl']:g} by more than {r['answer_tolerance']:.3g}")
        runs.append(r)
        log(f"  cfl {c:7.4f}: {r['status']:8s} {r['steps']:6d} steps  {r['wall_s']:6.1f} s  "
            f"{r['message'][:110]}")
        return r["status"] == "stable"

    if not run(start):
        return {"largest_stable": None, "smallest_unstable": start, "runs": runs}
    lo, hi = start, None
    c = start
    while hi is None:
        c *= 2.0
        if c > limit:
            return {"largest_stable": lo, "smallest_unstable": None, "runs": runs}
        if run(c):
            lo = c
        else:
            hi = c
    while (hi - lo) > tolerance * lo:
        mid = 0.5 * (lo + hi)
        if run(mid):
            lo = mid
        else:
            hi = mid
    return {"largest_stable": lo, "smallest_unstable": hi, "runs": runs}


PAIRED = 0.5
"""A particle whose nearest neighbour is closer than this many dx has paired up: the clumping of the tensile
instability (numerical fracture: the lattice breaks into pairs and clusters with voids between them)."""


def pair_distances(x: np.ndarray, period: float) -> np.ndarray:
    """Nearest-neighbour distance [m] of each particle of a block periodic over ``period`` [m] on all axes."""
    from scipy.spatial import cKDTree

    y = np.mod(x, period)
    d, _ = cKDTree(y, boxsize=period).query(y, k=2)
    return d[:, 1]


def tensile_probe(correction: float, *, tension: float = 0.02, dx: float = 1.0e-3, steps: int = 500,
                  smoothing_ratio: float = 1.3, device=None) -> dict:
    """The stretched block (Swegle's test) with Gray's correction ``correction`` for ``steps`` steps: the smallest
    nearest-neighbour distance and the share of paired particles (< PAIRED dx); "fractured" when particles have
    paired up, with the message the tool prints; also any InstabilityError of the Simulation itself."""
    model, sim = stretched_block(dx, tension=tension, tensile_correction=correction, smoothing_ratio=smoothing_ratio,
                                 device=device)
    period = model.period[0]
    history = []

    def monitor(s):
        d = pair_distances(s.state.particle_x.numpy(), period) / dx
        history.append({"step": s.steps, "min_pair_dx": float(d.min()), "paired": float(np.mean(d < PAIRED))})
        return {}

    res = run_for(sim, math.inf, monitor=monitor, every=50, max_steps=steps)
    last = history[-1] if history else {"min_pair_dx": math.nan, "paired": math.nan}
    fractured = bool(last["paired"] > 0.0)
    first = next((h["step"] for h in history if h["paired"] > 0.0), None)
    res.update(tensile_correction=correction, tension=tension, dx=dx, smoothing_ratio=smoothing_ratio,
               particles=model.particle_count, min_pair_dx=last["min_pair_dx"], paired=last["paired"],
               first_paired_step=first, fractured=fractured, history=history,
               outcome="numerical fracture" if fractured else "lattice holds",
               simulation_error=res["message"],
               tensile_message=(f"tensile instability: {100 * last['paired']:.0f}% of the particles paired closer than "
                                f"{PAIRED:g} dx to a neighbour by step {sim.steps} (numerical fracture under "
                                f"{100 * tension:g}% tension); turn Gray's tensile correction on "
                                f"(SolidMaterial.tensile_correction, 0.3)" if fractured else ""))
    return res


def rings_probe(correction: float, *, dx: float = 3.0e-3, device=None) -> dict:
    """The colliding rubber rings (validate case "rings") with Gray's correction ``correction``: fragments at the
    end and the case's outcome ("rebound whole" or "numerical fracture"); tests/test_solid_rings.py asserts both."""
    from warpgut.validate import run_case

    res = run_case("rings", {"dx": dx, "tensile_correction": correction, "device": str(device or "")})
    m = res["measured"]
    return {"tensile_correction": correction, "dx": dx, "outcome": m["outcome"], "fragments": m["fragments"],
            "fragments_per_ring": m["fragments_per_ring"], "pieces": m["pieces"],
            "largest_fragment_fraction_per_ring": m["largest_fragment_fraction_per_ring"],
            "first_break_s": m["first_break_s"], "restitution": m["restitution"], "steps": res["steps"],
            "wall_s": res["wall_seconds"], "particles": res["particles"]}


def plane_leaks(sim, surface_z: float, dx: float):
    """Leak meter of a horizontal wall whose surface is at z = surface_z [m]: fluid particles farther than
    warpgut.stomach.probes.LEAK_TOLERANCE dx below it; returns (count, farthest depth [m])."""
    from warpgut.stomach.probes import LEAK_TOLERANCE

    z = sim.state.particle_x.numpy()[: sim.model.fluid_count, 2]
    depth = surface_z - z
    return int(np.count_nonzero(depth > LEAK_TOLERANCE * dx)), float(max(0.0, depth.max()))


def leak_error(leaks: int, worst: float, t: float, step: int):
    """The InstabilityError that `warpgut run` raises for fluid through the wall (warpgut.stomach.run)."""
    from warpgut.errors import InstabilityError

    return InstabilityError(f"{leaks} fluid particles went through the wall by t = {t:.4g} s (farthest "
                            f"{worst * 1e3:.2f} mm outside)", t, step)


def soft_wall_probe(strength: float, *, dx: float = 2.0e-3, duration: float = 0.1, wall_pressure: str = "penalty",
                    device=None, stop_on_leak: bool = True) -> dict:
    """The penalty column with wall_strength ``strength`` (x c^2; the default is 1) for ``duration`` [s]: leaks
    through the wall (count, first time, the message `warpgut run` gives for leaks through the stomach wall);
    stop_on_leak=False runs on to show what the Simulation reports by itself (message, time)."""
    model, sim = penalty_column(dx, strength=strength, wall_pressure=wall_pressure, device=device)
    surface = 0.5 * dx  # sample_plane's depth0: the surface dx/2 in front of the wall particles at z = 0
    seen = {"leaks": 0, "first_leak_s": None, "deepest_m": 0.0, "leak_message": ""}

    def monitor(s):
        n, worst = plane_leaks(s, surface, dx)
        seen["deepest_m"] = max(seen["deepest_m"], worst)
        if n and seen["first_leak_s"] is None:
            seen["first_leak_s"] = s.time
            err = leak_error(n, worst, s.time, s.steps)
            seen["leak_message"] = str(err)
            if stop_on_leak:
                raise err
        seen["leaks"] = max(seen["leaks"], n)
        return dict(seen)

    res = run_for(sim, duration, monitor=monitor)
    res.update(seen)
    res["leaks"] = max(res["leaks"], plane_leaks(sim, surface, dx)[0])
    res.update(strength=strength, wall_pressure=wall_pressure, dx=dx, particles=model.particle_count,
               end_time_s=duration, detected=bool(res["first_leak_s"] is not None))
    return res


def mach_probe(speed_ratio: float, *, dx: float = 2.0e-3, duration: float = 1.5, device=None) -> dict:
    """The dam break with reference speed = speed_ratio x sqrt(2 g H) (1: the package's rule, Mach 0.1 at the
    free-fall speed sqrt(2 g H); 0.1: sound speed = that speed, Mach 1): the peak density error, the peak flow Mach
    number (peak speed / c, sampled every 5 steps) and what the Simulation reports."""
    height = 0.04
    model, sim = dam_break(dx, height=height, reference_speed=speed_ratio * math.sqrt(2.0 * G * height),
                           device=device)
    peak = {"max_density_error": 0.0}

    def monitor(s):
        peak["max_density_error"] = max(peak["max_density_error"], s.health()["density_error"])
        return dict(peak)

    res = run_for(sim, duration * math.sqrt(height / G), monitor=monitor, every=5)
    if res["error_report"]:  # the figures of the failed check (a density stop, not a blow-up: finite)
        peak["max_density_error"] = max(peak["max_density_error"], res["error_report"]["density_error"])
        if math.isfinite(res["error_report"]["max_speed"]):
            res["peak_speed_m_s"] = max(res["peak_speed_m_s"], res["error_report"]["max_speed"])
    res.update(peak)
    res.update(speed_ratio=speed_ratio, dx=dx, sound_speed_m_s=model.sound_speed,
               reference_mach=math.sqrt(2.0 * G * height) / model.sound_speed,
               flow_mach=res["peak_speed_m_s"] / model.sound_speed, particles=model.particle_count,
               detected=res["status"] == "unstable")
    return res


# main ---------------------------------------------------------------------------------------------------------
PROBES = ("cfl-fluid", "cfl-solid", "tensile", "rings", "soft-wall", "mach")


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _limits(r: dict) -> str:
    def f(c):
        return "-" if c is None else f"{c:.3g}"

    return f"stable at {f(r['largest_stable'])}, fails at {f(r['smallest_unstable'])}"


def _first_unstable_message(r: dict) -> str:
    """The message of the smallest unstable CFL factor of a bisection (what the user sees just past the limit)."""
    bad = sorted((x for x in r["runs"] if x["status"] != "stable"), key=lambda x: x["cfl"])
    return bad[0]["message"] if bad else ""


def _cfl(args, dev, results: dict, solid: bool) -> list[tuple]:
    """Probe cfl-fluid (the dam break) or cfl-solid (the free bead): its CFL limit by bisect_cfl; its results into
    ``results``, its table row returned."""
    if solid:
        print(f"cfl-solid: free breathing bead (Table 1, elastic), dx = {args.dx_solid * 1e3:g} mm, "
              f"{args.solid_periods:g} periods", flush=True)
        probe, kw, key = solid_cfl_probe, {"dx": args.dx_solid, "periods": args.solid_periods}, "cfl_solid"
    else:
        print(f"cfl-fluid: dam break (H 40 mm, Table 1 liquid), dx = {args.dx_fluid * 1e3:g} mm, "
              f"{args.fluid_duration:g} sqrt(H/g)", flush=True)
        probe, kw, key = fluid_cfl_probe, {"dx": args.dx_fluid, "duration": args.fluid_duration}, "cfl_fluid"
    r = bisect_cfl(probe, device=dev, tolerance=args.tolerance, integrator=args.integrator, **kw)
    results[key] = r
    first = r["runs"][0]
    size = f"dx {kw['dx'] * 1e3:g} mm, " + (f"{first['particles']} particles" if solid else f"{first['fluid']} fluid")
    name = "CFL factor, solid (free bead)" if solid else "CFL factor, fluid (dam break)"
    return [(name, size, _limits(r), _first_unstable_message(r))]


def _tensile(args, dev, results: dict) -> list[tuple]:
    """Probe tensile: the stretched block with and without the tensile correction; its results into ``results``, its table rows returned."""
    rows = []
    print(f"tensile: periodic block in uniform tension (Swegle), dx = {args.dx_solid * 1e3:g} mm, h = 1.3 dx, "
          f"{args.tensile_steps} steps", flush=True)
    results["tensile"] = []
    for t in _floats(args.tensions):
        for corr in (0.0, 0.3):
            r = tensile_probe(corr, tension=t, dx=args.dx_solid, steps=args.tensile_steps, device=dev)
            results["tensile"].append(r)
            print(f"  tension {100 * t:g}%, correction {corr:g}: {r['outcome']}, nearest pair "
                  f"{r['min_pair_dx']:.2f} dx, {100 * r['paired']:.0f}% paired, {r['wall_s']:.1f} s; "
                  f"Simulation: {r['simulation_error'] or 'no error'}", flush=True)
            seen = r["simulation_error"] or ("no error raised; " + (r["tensile_message"] or "lattice intact"))
            rows.append((f"tensile correction {corr:g}, tension {100 * t:g}%",
                         f"dx {args.dx_solid * 1e3:g} mm, {r['particles']} particles",
                         f"{r['outcome']} (nearest pair {r['min_pair_dx']:.2f} dx)", seen))
    return rows


def _rings(args, dev, results: dict) -> list[tuple]:
    """Probe rings: the colliding rings with and without the tensile correction; its results into ``results``, its table rows returned."""
    rows = []
    print(f"rings: colliding rubber rings, dx = {args.dx_rings * 1e3:g} mm", flush=True)
    results["rings"] = []
    for corr in (0.3, 0.0):
        r = rings_probe(corr, dx=args.dx_rings, device=dev)
        results["rings"].append(r)
        print(f"  correction {corr:g}: {r['outcome']}, fragments per ring {r['fragments_per_ring']}, "
              f"{r['wall_s']:.1f} s", flush=True)
        rows.append((f"rings, tensile correction {corr:g}", f"dx {args.dx_rings * 1e3:g} mm",
                     f"{r['outcome']}: fragments per ring {r['fragments_per_ring']}",
                     "the case's outcome and fragment counts (no error raised)"))
    return rows


def _soft_wall(args, dev, results: dict) -> list[tuple]:
    """Probe soft-wall: the column on ever softer penalty walls (and the Adami wall at the softest); its results into ``results``, its table rows returned."""
    rows = []
    print(f"soft-wall: still column on a penalty wall, dx = {args.dx_fluid * 1e3:g} mm", flush=True)
    results["soft_wall"] = []
    strengths = _floats(args.wall_strengths)
    cases = [(s, "penalty") for s in strengths] + [(min(strengths), "adami")]
    for s, model in cases:
        r = soft_wall_probe(s, dx=args.dx_fluid, wall_pressure=model, device=dev, stop_on_leak=False)
        results["soft_wall"].append(r)
        when = f"{r['error_time_s']:.3g} s" if r["error_time_s"] is not None else "-"
        print(f"  {model} wall, strength {s:g} c^2: leaks {r['leaks']}, first at {r['first_leak_s']}; "
              f"Simulation at {when}: {r['message'] or 'no error'}", flush=True)
        seen = (f"leak meter at {r['first_leak_s']:.3g} s: {r['leak_message']}; Simulation at {when}: "
                f"{r['message'] or 'no error'}") if r["detected"] else (r["message"] or "no leak, no error")
        rows.append((f"wall strength {s:g} c^2 ({model})", f"dx {args.dx_fluid * 1e3:g} mm",
                     f"{r['leaks']} particles through" if r["detected"] else "holds", seen))
    return rows


def _mach(args, dev, results: dict) -> list[tuple]:
    """Probe mach: the dam break at lower reference speeds; its results into ``results``, its table rows returned."""
    rows = []
    print(f"mach: dam break with a low reference speed, dx = {args.dx_fluid * 1e3:g} mm", flush=True)
    results["mach"] = []
    for k in _floats(args.speed_ratios):
        r = mach_probe(k, dx=args.dx_fluid, duration=args.fluid_duration, device=dev)
        results["mach"].append(r)
        print(f"  reference speed x{k:g}: c = {r['sound_speed_m_s']:.3g} m/s, Mach of sqrt(2 g H) "
              f"{r['reference_mach']:.2f}, peak flow Mach {r['flow_mach']:.2f}, "
              f"peak density error {100 * r['max_density_error']:.1f}%: {r['status']}; {r['message']}", flush=True)
        outcome = (f"Mach {r['reference_mach']:.2f} (flow {r['flow_mach']:.2f}), density error "
                   f"{100 * r['max_density_error']:.1f}%")
        rows.append((f"reference speed x{k:g} (c {r['sound_speed_m_s']:.3g} m/s)", f"dx {args.dx_fluid * 1e3:g} mm",
                     outcome, r["message"] or "no error"))
    return rows


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    ap.add_argument("--only", nargs="+", choices=PROBES, default=list(PROBES), help="probes to run (default all)")
    ap.add_argument("--dx-fluid", type=float, default=2.0e-3, help="dx of the dam break and the wall column [m]")
    ap.add_argument("--dx-solid", type=float, default=1.0e-3, help="dx of the bead and the stretched block [m]")
    ap.add_argument("--dx-rings", type=float, default=3.0e-3, help="dx of the rings [m] (at most 3.3 mm)")
    ap.add_argument("--fluid-duration", type=float, default=1.5, help="dam break run, in sqrt(H / g)")
    ap.add_argument("--solid-periods", type=float, default=30.0, help="bead run, in breathing periods")
    ap.add_argument("--tolerance", type=float, default=0.05, help="relative width of the CFL bisection")
    ap.add_argument("--tensions", default="0.02,0.05", help="tensions of the stretched block (rho = rho0 (1 - t))")
    ap.add_argument("--tensile-steps", type=int, default=500, help="steps of the stretched block")
    ap.add_argument("--wall-strengths", default="1,1e-4,1e-5,1e-6", help="penalty strengths (x c^2) to probe")
    ap.add_argument("--speed-ratios", default="1,0.5,0.3,0.2,0.1", help="reference speeds / sqrt(2 g H) to probe")
    ap.add_argument("--integrator", default="epec", choices=("epec", "pec"),
                    help="the step's scheme of the CFL probes (warpgut.solver.INTEGRATORS)")
    ap.add_argument("--out", default="", help="write the results as JSON here")
    return ap


SECTIONS = {"cfl-fluid": functools.partial(_cfl, solid=False), "cfl-solid": functools.partial(_cfl, solid=True),
            "tensile": _tensile, "rings": _rings, "soft-wall": _soft_wall, "mach": _mach}
"""Each probe's runner, in PROBES' order."""


def main(argv=None) -> int:
    args = _parser().parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    dev = wp.get_device(args.device)
    results: dict = {"device": str(dev), "warp": wp.__version__, "args": vars(args)}
    rows = []

    def save():
        if args.out:
            with open(args.out, "w") as f:
                json.dump(results, f, indent=1, default=float)

    t_all = time.perf_counter()
    for probe in PROBES:
        if probe in args.only:
            rows += SECTIONS[probe](args, dev, results)
            save()
    results["wall_s"] = time.perf_counter() - t_all
    save()

    print(f"\n{dev}, {results['wall_s']:.0f} s in all")
    print("| probe | resolution | outcome | what the user sees |")
    print("|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
