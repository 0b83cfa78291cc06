"""A Table-1 bead in still liquid stays still and whole (warpgut validate rest), short, on the CPU device.

The 2 s runs (dx 1 and 1.5 mm) are in docs/validation.md; this test guards the fluid-solid coupling on a cheap
coarse case. With the full solid stress across fluid-solid pairs an elastic bead gained energy and broke up within
0.5-1 s (bead speeds 0.02 m/s at 0.5 s, 0.2 m/s by 0.9 s). The bead's lowest particle sits 1.5 dx above the
wall's surface, inside the kernel support of the wall nodes: before the wetted wall entered the solid's pressure
sums (kernels/solid.py solid_rates), its own pressure pushed it towards the wall, a tension grew at the pole and
the elastic-plastic bead yielded (plastic strain 0.024 by 0.08 s and 0.2 by 0.3 s, a particle torn off: two
fragments, in this column at dx 1.5 mm; the narrower, shallower column this test ran before, at the lower
pressure there, stayed below yield either way)."""

from warpgut.validate import run_case


def test_plastic_bead_near_a_wall_at_rest_in_liquid_stays_still_and_whole(device):
    res = run_case("rest", {"kind": "plastic", "dx": 0.0015, "duration": 0.4, "samples": 4, "device": str(device)})
    m, ref = res["measured"], res["reference"]
    speeds = [h["max_bead_speed_m_s"] for h in m["history"]]
    assert max(speeds) < 5e-3 and speeds[-1] < 2e-3, speeds  # settles, no growing mode
    assert m["fragments"] == 1
    assert m["max_damage"] == 0.0
    assert m["max_plastic_strain"] <= res["tolerance"]["plastic_strain"]  # below yield: 100 Pa, Table 1
    # vertical motion bounded by Stokes settling plus a quarter spacing; no sideways drift
    assert abs(m["sink_m"]) <= ref["max_sink_m"]
    assert m["lateral_drift_m"] <= ref["max_lateral_drift_m"]
    assert res["passed"]


def test_a_bead_sliding_along_a_half_wetted_wall_keeps_its_density_and_feels_the_walls_pressure():
    # The EB baseline at dx 1.5 mm (docs/results.md, session 20): bead 1's particles sliding along the TAC's wall,
    # where wet and dry nodes mix, gained 3-13 rho0/s from the wet nodes' continuity term at a steady distance from
    # the wall, to 1.51 rho0. The wall enters a bead particle's momentum (its pressure), not its continuity: the
    # whole column translating along a wall wetted on one half only keeps every bead particle's density rate at 0.
    import numpy as np
    import warp as wp

    from warpgut.validate import CASES
    from warpgut.validate.rest import build

    p = CASES["rest"].resolve({"dx": 0.0015, "depth": 0.012, "width": 0.018, "height": 0.006, "diameter": 0.0072,
                                "device": "cpu"})
    model, sim, info = build(p)
    sim.step()  # neighbour lists, stresses, wall pressures and corrections of the start
    so, st, m = sim.solver, sim.state, model
    v = np.zeros((m.particle_count, 3), np.float32)
    v[:, 0] = 0.05  # liquid and bead along x at 50 mm/s, the wall at rest: no relative motion inside the column
    st.particle_v.assign(v)
    walls = so.wall_arrays(st)
    wet = so._wall_rho.numpy()
    assert (wet > 0).sum() >= m.wall_count // 3  # the liquid wets the wall's top layer at least
    half = np.where(walls[0].numpy()[:, 0] < info["centre"][0], wet, 0.0).astype(np.float32)

    def rates(wall_rho):
        so._solid_rates(st.particle_x, st.particle_v, st.particle_rho, st.solid_stress, walls[0], walls[1], walls[4],
                        wall_rho)
        nf = m.fluid_count
        return so._drho.numpy()[nf:].copy(), so._acc.numpy()[nf:].copy()

    drho_half, acc_half = rates(wp.array(half, device=m.device))
    _, acc_dry = rates(wp.zeros_like(so._wall_rho))
    assert np.abs(drho_half).max() == 0.0
    xs = st.particle_x.numpy()[m.fluid_count:]
    near = (xs[:, 2] < 2.5 * p["dx"]) & (xs[:, 0] < info["centre"][0])
    assert near.any()
    push = acc_half[near, 2] - acc_dry[near, 2]
    assert (push > 0.0).all()  # the wet nodes' pressure holds the lowest particles off the wall
