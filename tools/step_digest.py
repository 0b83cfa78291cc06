"""Does a change to the step change its arithmetic? A scene started as `warpgut run` starts it, run for a stated
simulated time, and printed as one JSON object: a SHA-256 digest of every state array (bitwise identity), the
beads' peak plastic strain and average damage, the largest liquid speed and density ratio.

    python tools/step_digest.py --scene scenes/ep_ys100.usda --dx 0.004 --time 0.2 --out digest.json

Run it on two commits (each installed in its own environment) and compare: equal digests mean the same bits;
otherwise the measures say by how much the runs differ, beside how far --perturb 1e-6 (a rounding-sized shift of
the start) carries one commit's run from itself.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time


def digest(scene_path: str, dx: float, end_time: float, device=None, perturb: float = 0.0,
           integrator: str = "epec", wall_spacing: float = 1.0, wall_layers: int | None = None,
           particle_order: str = "cells", graph: bool = False) -> dict:
    """Build, settle and run scene_path at dx [m] to end_time [s] after the settle; the JSON object above. perturb
    [-]: every particle's start moved by perturb dx along x (1e-6: about the float32 rounding of a position), for
    how far rounding alone carries two runs apart; integrator: the Simulation's (settle included); wall_spacing,
    wall_layers: the antral wall's sampling (build_meal); particle_order: "cells" (Morton order, the run's default)
    or "added" (the order built, as every digest before the setting existed) or "sorted" (the liquid sorted again at
    every rebuild); the per-particle arrays are digested in particle-id order; graph: the steps as captured graphs
    (Simulation.graph), which take the same arithmetic as the eager steps on the CPU."""
    import numpy as np
    import warp as wp

    import warpgut as wg
    from warpgut.ordering import by_id
    from warpgut.stomach.meal import SOLID_DENSITY_TOLERANCE, build_meal, open_to_min_gap, settle_meal
    from warpgut.stomach.scene import read_scene

    device = wp.get_device(device) if device else wp.get_preferred_device()
    scene = read_scene(scene_path)
    model, info = build_meal(scene, dx=dx, device=device, wall_spacing=wall_spacing, wall_layers=wall_layers,
                             sort_particles=particle_order != "added")
    sim = wg.Simulation(model, check_interval=50, solid_density_tolerance=SOLID_DENSITY_TOLERANCE,
                        integrator=integrator, graph=graph)
    sim.solver.sort_liquid = particle_order == "sorted"
    if perturb:
        x = sim.state.particle_x.numpy()
        x[:, 0] += perturb * dx
        sim.state.particle_x.assign(x)
    t0 = time.perf_counter()
    settle_meal(sim, dx, scene.gravity, info)
    open_to_min_gap(sim, info)
    while sim.time < end_time - 1e-12:
        sim.step()
    wall = time.perf_counter() - t0
    arrays = sim.state.numpy()
    ids = arrays["particle_id"]  # the particles' rows in id order: the same digest in any memory order
    arrays = {k: by_id(v, ids) if k.startswith("particle_") and k != "particle_id" else v for k, v in arrays.items()}
    out = {"scene": scene_path, "dx_m": dx, "perturb": perturb, "integrator": integrator,
           "wall_spacing": wall_spacing, "wall_layers": wall_layers or 3, "particle_order": particle_order,
           "wall_particles": model.wall_count, "graph": graph,
           "neighbor_rebuilds": sim.solver.rebuilds,
           "end_time_s": sim.time,
           "steps": sim.steps, "device": str(device), "warp": wp.__version__, "wall_seconds": wall,
           "sha256": {k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()[:16]
                      for k, v in sorted(arrays.items()) if isinstance(v, np.ndarray)}}
    nf, ns = model.fluid_count, model.solid_count
    rho0 = model.material_rho0.numpy()[model.particle_material.numpy()]
    ratio = arrays["particle_rho"] / rho0
    out["fluid_peak_density_ratio"] = float(ratio[:nf].max()) if nf else None
    out["fluid_max_speed_m_s"] = float(np.linalg.norm(arrays["particle_v"][:nf], axis=1).max()) if nf else None
    if ns:
        body = model.particle_body.numpy()[nf:nf + ns]
        for b in np.unique(body):
            sel = body == b
            out.setdefault("beads", {})[int(b)] = {
                "peak_plastic_strain": float(arrays["solid_plastic_strain"][sel].max()),
                "average_damage": float(arrays["solid_damage"][sel].mean()),
                "centroid_m": arrays["particle_x"][nf:nf + ns][sel].mean(axis=0).tolist()}
    return out


def main(argv=None):
    from warpgut.stomach.run import PARTICLE_ORDERS, RUN_DEFAULTS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", required=True)
    ap.add_argument("--dx", type=float, required=True, help="particle spacing [m]")
    ap.add_argument("--time", type=float, default=0.2, help="simulated time after the settle [s]")
    ap.add_argument("--device", default=None)
    ap.add_argument("--perturb", type=float, default=0.0,
                    help="move every particle's start by this fraction of dx along x (1e-6: rounding-sized)")
    ap.add_argument("--integrator", default="epec", choices=("epec", "pec"), help="the step's scheme")
    ap.add_argument("--wall-spacing", type=float, default=1.0, help="the wall mesh's longest refined edge over dx")
    ap.add_argument("--wall-layers", type=int, default=None, help="the wall's layers (default 3)")
    ap.add_argument("--particle-order", default=RUN_DEFAULTS["particle_order"], choices=PARTICLE_ORDERS,
                    help="cells: Morton order (the run's default); added: as built (every digest before the setting); "
                         "sorted: cells, the liquid sorted again at every rebuild (digests of the rows in id order)")
    ap.add_argument("--graph", action="store_true", help="the steps as captured graphs (Simulation.graph)")
    ap.add_argument("--out", default=None, help="JSON file")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    out = digest(args.scene, args.dx, args.time, args.device, args.perturb, args.integrator, args.wall_spacing,
                 args.wall_layers, args.particle_order, args.graph)
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
