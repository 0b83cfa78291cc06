"""Benchmark of the full predictor-corrector fluid step: a box of still liquid in a walled tank.

Prints one JSON object: particles, steps, wall seconds, particle-steps per second, device, and a
per-kernel breakdown (Warp's timing API on CUDA; host timers on CPU).

usage: python tools/bench.py [--particles N] [--steps S] [--device DEV] [--dx DX]
       python tools/bench.py --scene scenes/liquid_only.usda --dx 0.0012 --steps 300 --device cuda:0 [--advance 1]
       [--graph]: the timed steps as captured graphs (Simulation.graph; the breakdown is of eager steps)
"""

from __future__ import annotations

import argparse
import json
import math
import time

import warp as wp

from warpgut.stomach.run import PARTICLE_ORDERS, RUN_DEFAULTS


def build(n_target: int, dx: float, device, smoothing_ratio: float = 1.3, wall_pressure: str = "adami",
          sort_particles: bool = False):
    import warpgut as wg

    side = max(8, round(n_target ** (1.0 / 3.0)))
    nx = ny = side
    nz = max(4, round(n_target / (nx * ny)))
    lx, ly, lz = nx * dx, ny * dx, nz * dx
    b = wg.ModelBuilder(dx, smoothing_ratio=smoothing_ratio, gravity=(0, 0, -9.81),
                        reference_speed=math.sqrt(2 * 9.81 * lz), wall_pressure=wall_pressure,
                        sort_particles=sort_particles)
    layers = 3 if wall_pressure == "adami" else 1
    mat = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.2))
    b.add_fluid_block((dx / 2, dx / 2, dx / 2), (lx + dx / 2, ly + dx / 2, lz + dx / 2), mat, hydrostatic=True)
    m = round(1.5 * nz)
    # five walls of a tank, normals into the liquid (3 layers for the Adami wall pressure)
    b.add_wall(wg.sample_plane((-dx / 2, -dx / 2, 0), (1, 0, 0), (0, 1, 0), nx + 2, ny + 2, dx, (0, 0, 1), layers=layers))
    b.add_wall(wg.sample_plane((0, -dx / 2, 0), (0, 1, 0), (0, 0, 1), ny + 2, m, dx, (1, 0, 0), layers=layers))
    b.add_wall(wg.sample_plane((lx + dx, -dx / 2, 0), (0, 1, 0), (0, 0, 1), ny + 2, m, dx, (-1, 0, 0), layers=layers))
    b.add_wall(wg.sample_plane((-dx / 2, 0, 0), (1, 0, 0), (0, 0, 1), nx + 2, m, dx, (0, 1, 0), layers=layers))
    b.add_wall(wg.sample_plane((-dx / 2, ly + dx, 0), (1, 0, 0), (0, 0, 1), nx + 2, m, dx, (0, -1, 0), layers=layers))
    return b.finalize(device)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=8000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--dx", type=float, default=1.0e-3)
    ap.add_argument("--device", default=None)
    ap.add_argument("--smoothing-ratio", type=float, default=1.3, help="h / dx")
    ap.add_argument("--wall-pressure", default="adami", choices=("adami", "penalty"))
    ap.add_argument("--no-reuse", action="store_true", help="rebuild the neighbour lists every step")
    ap.add_argument("--integrator", default="epec", choices=("epec", "pec"),
                    help="the step's scheme (warpgut.solver.INTEGRATORS): two rate evaluations a step or one")
    ap.add_argument("--scene", default="", help="time a meal scene (USD) at --dx in the moving antrum instead of the box")
    ap.add_argument("--advance", type=float, default=0.0,
                    help="with --scene: simulated time [s] of wall motion run, untimed, after the settling and before "
                         "the timed steps (the wall at a later phase of its motion)")
    ap.add_argument("--wall-spacing", type=float, default=1.0,
                    help="with --scene: the antral wall's longest refined edge over dx (ModelBuilder.wall_spacing)")
    ap.add_argument("--wall-layers", type=int, default=None,
                    help="with --scene: the antral wall's layers (default 3; ModelBuilder.mesh_wall_layers)")
    ap.add_argument("--particle-order", default=RUN_DEFAULTS["particle_order"], choices=PARTICLE_ORDERS,
                    help="cells: the liquid and a mesh wall's nodes in Morton order (ModelBuilder.sort_particles; the "
                         "run's default); added: as built; sorted: cells, and the liquid sorted again at every "
                         "neighbour-list rebuild (SolverWCSPH.sort_liquid)")
    ap.add_argument("--graph", action="store_true",
                    help="time the steps as captured graphs (Simulation.graph; the kernel breakdown stays eager)")
    ap.add_argument("--grid-cell", type=float, default=1.0,
                    help="the neighbour search's hash-grid cell over the search radius (the model's 1; finer cells "
                         "test fewer candidates in more cells)")
    ap.add_argument("--sync-check", action="store_true",
                    help="read the neighbour-list displacement check at every step (default on a GPU: a step late)")
    return ap


def _start(args, device) -> tuple:
    """(model, sim, settle time [s], advance steps, build seconds): the box, or the scene started as `warpgut run`
    starts it (liquid settled at t = 0, then the wall moving for --advance), then --warmup steps (compilation)."""
    import warpgut as wg

    t_build = time.perf_counter()
    if args.scene:
        from warpgut.stomach.meal import build_meal, open_to_min_gap, settle_meal
        from warpgut.stomach.scene import read_scene

        scene = read_scene(args.scene)
        model, info = build_meal(scene, dx=args.dx, device=device, wall_spacing=args.wall_spacing,
                                 wall_layers=args.wall_layers,
                                 sort_particles=args.particle_order != "added")
    else:
        model = build(args.particles, args.dx, device, args.smoothing_ratio, args.wall_pressure,
                      args.particle_order != "added")
    t_build = time.perf_counter() - t_build
    if args.grid_cell != 1.0:
        if not args.grid_cell > 0.0:
            raise SystemExit(f"--grid-cell must be positive, got {args.grid_cell}")
        if any(p > 0.0 for p in model.period):
            raise SystemExit("--grid-cell: the periodic box's cells are set by its period")
        model.grid_cell = model.search_radius * args.grid_cell
        model.grid_dims = tuple(min(256, math.ceil(d / args.grid_cell)) for d in model.grid_dims)
    sim = wg.Simulation(model, check_interval=0, neighbor_reuse=not args.no_reuse, integrator=args.integrator)
    sim.solver.lagged_check = sim.solver.lagged_check and not args.sync_check
    sim.solver.sort_liquid = args.particle_order == "sorted"
    settle_s = advance_steps = 0
    if args.scene:
        settle_s = settle_meal(sim, args.dx, scene.gravity, info)
        open_to_min_gap(sim, info)
        while sim.time < args.advance:
            sim.step()
            advance_steps += 1
    sim.graph = args.graph
    for _ in range(args.warmup):  # kernel compilation, first launches and the graphs' captures
        sim.step()
    wp.synchronize_device(device)
    return model, sim, settle_s, advance_steps, t_build


def _kernel_breakdown(sim, device, steps: int) -> dict:
    """Per-kernel time per step [ms] over ``steps`` more eager steps (Warp's timing API; empty off CUDA)."""
    breakdown = {}
    sim.graph, graph = False, sim.graph
    if device.is_cuda:
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        for _ in range(steps):
            sim.step()
        wp.synchronize_device(device)
        for r in wp.timing_end():
            name = r.name.split("(")[0].replace("forward kernel ", "").strip()
            breakdown[name] = breakdown.get(name, 0.0) + r.elapsed / steps
    sim.graph = graph
    return {k: round(v, 4) for k, v in sorted(breakdown.items(), key=lambda kv: -kv[1])}


def main(argv=None):
    args = _parser().parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    device = wp.get_device(args.device) if args.device else wp.get_preferred_device()
    model, sim, settle_s, advance_steps, t_build = _start(args, device)

    rebuilds0, sorts0, t_timed = sim.solver.rebuilds, sim.solver.sorts, sim.time
    t0 = time.perf_counter()
    for _ in range(args.steps):
        sim.step()
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    rebuilds, sorts = sim.solver.rebuilds - rebuilds0, sim.solver.sorts - sorts0

    breakdown = _kernel_breakdown(sim, device, min(20, args.steps))
    health = sim.health()
    out = {
        "scene": args.scene or "fluid box in a walled tank (still liquid, hydrostatic start)",
        "lagged_check": sim.solver.lagged_check,
        "particles": model.particle_count,
        "wall_particles": model.wall_count,
        "dx_m": args.dx,
        "smoothing_ratio": args.smoothing_ratio,
        "wall_pressure": args.wall_pressure,
        "wall_spacing": args.wall_spacing if args.scene else None,
        "wall_layers": (args.wall_layers or 3) if args.scene else None,
        "particle_order": args.particle_order,
        "grid_cell_m": model.grid_cell,
        "steps": args.steps,
        "settle_s": settle_s,
        "advance_steps": advance_steps,
        "timed_from_s": t_timed,
        "dt_s": sim.dt,
        "dt_limits_s": sim.solver.time_step_limits(sim.state),
        "wall_pairs": sim.solver.wall_pair_count,
        "wall_seconds": wall,
        "neighbor_reuse": not args.no_reuse,
        "integrator": args.integrator,
        "graph": args.graph,
        "neighbor_rebuilds": rebuilds,
        "liquid_sorts": sorts,
        "liquid_sorts_before": sorts0,
        "ms_per_step": 1e3 * wall / args.steps,
        "particle_steps_per_second": model.particle_count * args.steps / wall,
        "device": device.name if device.is_cuda else f"cpu ({device.name})",
        "device_alias": str(device),
        "warp": wp.__version__,
        "build_seconds": t_build,
        "breakdown_ms_per_step": breakdown,
        "final_density_error": health["density_error"],
        "final_max_speed_m_s": health["max_speed"],
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
