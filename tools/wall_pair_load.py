"""How the wall's pair work grows as the antrum moves: a meal scene built at --dx, settled, then run on; at each
of --times [s] the particle-wall list's pairs, their largest and 99th-percentile count on one particle, and the
sum over the liquid's particles of m_i^2 (m_i: particle i's wall pairs), the work of the like-normal weight that
fluid.wall_pair_terms computes for each pair in penalty reach over the owner's m_i pairs (like_normal_surface_weight),
and the steps and neighbour-list builds the flow needed since the last time (the displacement check's, not the
forced build at each time that counts the pairs), as JSON lines.

    python tools/wall_pair_load.py --scene scenes/ep_ys100.usda --dx 0.004 --times 0.01,1,2 --device cpu
"""

import argparse
import json
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", required=True)
    ap.add_argument("--dx", type=float, required=True)
    ap.add_argument("--times", default="0.01,1", help="simulated times [s] after the settle, comma-separated")
    ap.add_argument("--device", default=None)
    ap.add_argument("--integrator", default="pec")
    args = ap.parse_args(argv)
    import warp as wp

    import warpgut as wg
    from warpgut.stomach.meal import build_meal, open_to_min_gap, settle_meal
    from warpgut.stomach.scene import read_scene

    wp.config.log_level = wp.LOG_WARNING
    device = wp.get_device(args.device) if args.device else wp.get_preferred_device()
    scene = read_scene(args.scene)
    model, info = build_meal(scene, dx=args.dx, device=device, sort_particles=True)
    sim = wg.Simulation(model, check_interval=0, integrator=args.integrator)
    settle_meal(sim, args.dx, scene.gravity, info)
    open_to_min_gap(sim, info)
    t0 = time.perf_counter()
    steps0, builds0 = sim.steps, sim.solver.rebuilds
    for when in sorted(float(t) for t in args.times.split(",")):
        while sim.time < when:
            sim.step()
        steps, builds = sim.steps - steps0, sim.solver.rebuilds - builds0
        sim.solver.update_neighbors(sim.state, force=True)
        steps0, builds0 = sim.steps, sim.solver.rebuilds
        m = sim.solver._wall_nbr_count.numpy()[: model.fluid_count].astype(np.int64)
        print(json.dumps({"scene": args.scene, "dx_m": args.dx, "device": str(device), "t_s": sim.time,
                          "steps": sim.steps, "wall_pairs": int(m.sum()), "fluid_with_pairs": int((m > 0).sum()),
                          "pairs_max": int(m.max()), "pairs_p99": float(np.percentile(m[m > 0], 99)),
                          "sum_m2": int((m * m).sum()), "steps_since": steps, "builds_since": builds,
                          "wall_s": time.perf_counter() - t0}), flush=True)


if __name__ == "__main__":
    main()
