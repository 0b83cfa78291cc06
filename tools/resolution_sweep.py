"""Does every scene start at every resolution? Each scene built, settled and run for a stated simulated time at each dx.

    python tools/resolution_sweep.py --dx 0.004,0.003,0.0025,0.002,0.0015 --hold 0.1 --out sweep_cpu.json
    python tools/resolution_sweep.py --scenes scenes/liquid_only.usda scenes/ep_ys100.usda \\
        --dx 0.0012,0.001,0.0009,0.0008,0.00075,0.0007,0.00065,0.0006,0.00055,0.0005 --device cuda:0 --out sweep.json

Each (scene, dx) starts as `warpgut run` starts it (warpgut.stomach.meal: build_meal, settle_meal,
open_to_min_gap; the run's health bounds, meal.SOLID_DENSITY_TOLERANCE for the beads) and then steps the moving
antrum for --hold seconds after the settle, with a health check every --check-every steps (the run's: every 50).
A row records whether it held (no InstabilityError, no fluid particle through the moving wall), where it stopped
if not (settle or run, t, the message), the peak density ratios rho / rho0 of the liquid and of the beads over
the checks, the closest fluid-wall distance after the settle (in dx), the particle counts, steps and wall times.
Prints a line a case and a markdown table; --out writes the JSON list of rows. --dump DIR writes, for a case that
stops, the particles near the worst one (npz) for a look at why. Each phase of a case (build, settle, run) is
announced on stderr as it starts; --watch N adds a line every N steps there (time, step size, neighbour-list
rebuilds and capacities, wall pairs, fastest particle, wall clock), for a case that slows down.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
import time

import numpy as np

FLUID_TOLERANCE = 0.1
"""The liquid's density bound of a default `warpgut run` (|rho / rho0 - 1|)."""

GAP_SEARCH = 4.0
"""How far the closest fluid-wall distance is looked for [dx]; a larger gap is reported as inf."""


def _peak_ratios(sim) -> tuple[float, float]:
    """Largest rho / rho0 of the liquid and of the solid particles now (NaN where there are none)."""
    m = sim.model
    ratio = sim.state.particle_rho.numpy() / m.material_rho0.numpy()[m.particle_material.numpy()]
    nf = m.fluid_count
    return (float(ratio[:nf].max()) if nf else math.nan,
            float(ratio[nf:m.fluid_count + m.solid_count].max()) if m.solid_count else math.nan)


def _wall_gap(sim, dx: float) -> float:
    """Closest fluid particle to a wall particle [dx] (inf where none is within GAP_SEARCH dx). The search is bounded:
    an unbounded nearest-node query from the liquid's interior, far from every node of a surface, visits most of
    the tree (about 90 s a call at dx 0.5 mm, where the rest of a case takes 45 s)."""
    from scipy.spatial import cKDTree

    nf = sim.model.fluid_count
    if nf == 0 or sim.model.wall_count == 0:
        return math.nan
    d, _ = cKDTree(sim.state.wall_x.numpy()).query(sim.state.particle_x.numpy()[:nf],
                                                   distance_upper_bound=GAP_SEARCH * dx, workers=-1)
    return float(d.min() / dx)


def _dump(sim, path: str, dx: float) -> None:
    """The particles and wall nodes within 4 dx of the particle farthest from its reference density (npz)."""
    m = sim.model
    x = sim.state.particle_x.numpy()
    rho = sim.state.particle_rho.numpy()
    ratio = rho / m.material_rho0.numpy()[m.particle_material.numpy()]
    bad = ~np.isfinite(ratio) | ~np.all(np.isfinite(x), axis=1)
    i = int(np.flatnonzero(bad)[0]) if bad.any() else int(np.argmax(np.abs(ratio - 1.0)))
    c = np.nan_to_num(x[i])  # a non-finite particle: its neighbourhood is then the origin's
    near = np.flatnonzero(np.linalg.norm(x - c, axis=1) < 4 * dx)
    w = sim.state.wall_x.numpy()
    wn = np.flatnonzero(np.linalg.norm(w - c, axis=1) < 4 * dx) if len(w) else np.zeros(0, int)
    np.savez(path, worst=i, ids=near, x=x[near], v=sim.state.particle_v.numpy()[near], rho_ratio=ratio[near],
             wall_ids=wn, wall_x=w[wn], wall_normal=sim.state.wall_normal.numpy()[wn] if len(wn) else w[wn],
             time=sim.time, steps=sim.steps, dx=dx)


def _phase(row: dict, phase: str, t0: float) -> None:
    """row["phase"] = phase, and a line on stderr saying so (so that a case stopped from outside tells where it was)."""
    row["phase"] = phase
    print(f"resolution_sweep: {row['scene']} at dx {row['dx_m'] * 1e3:g} mm: {phase} from "
          f"{time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


def _watch(sim, every: int, label: str, t0: float) -> None:
    """Wrap sim.step so that every ``every`` steps (settle included) a line on stderr says where the case stands."""
    step = sim.step

    def watched():
        step()
        if sim.steps % every == 0:
            s = sim.solver
            speed = float(np.linalg.norm(sim.state.particle_v.numpy(), axis=1).max())
            print(f"resolution_sweep: {label}: step {sim.steps}, t {sim.time:.5g} s, dt {sim.dt:.3g} s, rebuilds "
                  f"{s.rebuilds}, list capacities {'/'.join(map(str, s.list_capacities))}, wall pairs "
                  f"{s.wall_pair_count}, fastest {speed:.3g} m/s, {time.perf_counter() - t0:.1f} s",
                  file=sys.stderr, flush=True)

    sim.step = watched


def run_case(scene_path: str, dx: float, *, hold: float, device, check_every: int = 50,
             dump: str | None = None, watch: int = 0) -> dict:
    """Build, settle and run one scene at dx [m] for hold [s]; the row described in the module docstring. watch: a
    progress line on stderr every this many steps (0: none)."""
    import warpgut as wg
    from warpgut.errors import InputError, InstabilityError
    from warpgut.stomach.meal import SOLID_DENSITY_TOLERANCE, build_meal, open_to_min_gap, settle_meal
    from warpgut.stomach.probes import LeakMeter
    from warpgut.stomach.scene import read_scene

    row = {"scene": os.path.splitext(os.path.basename(scene_path))[0], "dx_m": dx, "hold_s": hold,
           "device": str(device), "particle_order": "cells", "held": False}  # build_meal's (the run's) order
    t0 = time.perf_counter()
    _phase(row, "build", t0)
    try:
        scene = read_scene(scene_path)
        model, info = build_meal(scene, dx=dx, device=device)
    except InputError as e:
        row.update(message=str(e), build_s=time.perf_counter() - t0)
        return row
    row.update(fluid=model.fluid_count, solid=model.solid_count, walls=model.wall_count,
               build_s=time.perf_counter() - t0)
    sim = wg.Simulation(model, check_interval=check_every, density_tolerance=FLUID_TOLERANCE,
                        solid_density_tolerance=SOLID_DENSITY_TOLERANCE)
    if watch:
        _watch(sim, watch, f"{row['scene']} at dx {dx * 1e3:g} mm", t0)
    row["start_peak_fluid_ratio"], row["start_peak_solid_ratio"] = _peak_ratios(sim)
    peak_f = peak_s = math.nan  # over the run after the settle
    leak = LeakMeter(model, info)
    try:
        _phase(row, "settle", t0)
        t1 = time.perf_counter()
        row["settle_time_s"] = settle_meal(sim, dx, scene.gravity, info)  # checked against the run's bounds
        row["settle_s"] = time.perf_counter() - t1
        row["settled_wall_gap_dx"] = _wall_gap(sim, dx)
        row["settled_peak_fluid_ratio"], row["settled_peak_solid_ratio"] = _peak_ratios(sim)
        peak_f, peak_s = row["settled_peak_fluid_ratio"], row["settled_peak_solid_ratio"]
        open_to_min_gap(sim, info)
        row["opened_wall_gap_dx"] = _wall_gap(sim, dx)
        _phase(row, "run", t0)
        t2 = time.perf_counter()
        while sim.time < hold - 1e-12:
            sim.step()
            if sim.steps % check_every == 0:
                f, s = _peak_ratios(sim)
                peak_f, peak_s = float(np.fmax(peak_f, f)), float(np.fmax(peak_s, s))
        sim.check()
        leaks, worst = leak(sim.time, sim.state.particle_x, dx)
        row.update(run_s=time.perf_counter() - t2, steps=sim.steps, end_s=sim.time, leaks=leaks)
        if leaks:
            row["message"] = f"{leaks} fluid particles outside the wall (farthest {worst / dx:.2f} dx)"
        else:
            row["held"] = True
    except InstabilityError as e:
        row.update(message=str(e), stop_s=sim.time, steps=sim.steps)
        if dump:
            os.makedirs(dump, exist_ok=True)
            _dump(sim, os.path.join(dump, f"{row['scene']}_{dx * 1e3:g}mm.npz"), dx)
    f, s = _peak_ratios(sim)
    row["peak_fluid_ratio"], row["peak_solid_ratio"] = float(np.fmax(peak_f, f)), float(np.fmax(peak_s, s))
    row["particle_steps_per_s"] = (row.get("steps", 0) * (model.fluid_count + model.solid_count)
                                   / row["run_s"]) if row.get("run_s") else None
    return row


def table(rows: list[dict]) -> str:
    """Markdown: a row a scene, a column a dx; each cell 'held 1.012' (peak liquid rho / rho0) or where it stopped."""
    dxs = sorted({r["dx_m"] for r in rows}, reverse=True)
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    out = ["| scene | " + " | ".join(f"{d * 1e3:g} mm" for d in dxs) + " |", "|---|" + "---|" * len(dxs)]
    for s in scenes:
        cells = []
        for d in dxs:
            r = next((r for r in rows if r["scene"] == s and r["dx_m"] == d), None)
            if r is None:
                cells.append("")
            elif r["held"]:
                peak = r["peak_fluid_ratio"] if math.isfinite(r.get("peak_fluid_ratio", math.nan)) else r["peak_solid_ratio"]
                cells.append(f"held, {peak:.3f}")
            else:
                where = r["phase"] + (f" t={r['stop_s'] * 1e3:.2f} ms" if r.get("stop_s") is not None else "")
                cells.append(f"**stopped** ({where})")
        out.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--scenes", nargs="+", default=sorted(glob.glob(os.path.join(here, "..", "scenes", "*_*.usda"))),
                    help="scene files (default: every paper scene in scenes/)")
    ap.add_argument("--dx", required=True, help="comma-separated particle spacings [m]")
    ap.add_argument("--hold", type=float, default=0.1, help="simulated time to run after the settle [s]")
    ap.add_argument("--device", default=None, help="Warp device (default: the best present)")
    ap.add_argument("--check-every", type=int, default=50, help="steps between health checks (the run's: 50)")
    ap.add_argument("--out", default=None, help="JSON file of the rows")
    ap.add_argument("--dump", default=None, help="folder for the npz of a stopped case's worst particle's neighbours")
    ap.add_argument("--watch", type=int, default=0, help="a progress line on stderr every N steps (0: none)")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    wp.init()
    device = wp.get_device(args.device) if args.device else wp.get_preferred_device()
    rows = []
    for dx in (float(d) for d in args.dx.split(",")):
        for path in args.scenes:
            row = run_case(path, dx, hold=args.hold, device=device, check_every=args.check_every, dump=args.dump,
                           watch=args.watch)
            row["device_name"] = device.name if device.is_cuda else "cpu"
            row["warp"] = wp.__version__
            rows.append(row)
            print(json.dumps(row), flush=True)
            if args.out:
                with open(args.out, "w") as f:
                    json.dump(rows, f, indent=1)
    print(table(rows))
    return 0 if all(r["held"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
