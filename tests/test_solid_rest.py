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


def _rest_column_rates():
    """The rest column at dx 1.5 mm after one step, and rates(wall_rho) -> (drho, acc) of its bead particles from
    one solid_rates launch with the wall nodes' mirrored densities wall_rho (0: dry)."""
    import warp as wp

    from warpgut.validate import CASES
    from warpgut.validate.rest import build

    p = CASES["rest"].resolve({"dx": 0.0015, "depth": 0.012, "width": 0.018, "height": 0.006, "diameter": 0.0072,
                                "device": "cpu"})
    model, sim, info = build(p)
    sim.step()  # neighbour lists, stresses, wall pressures and corrections of the start
    so, st, m = sim.solver, sim.state, model
    walls = so.wall_arrays(st)

    def rates(wall_rho):
        so._solid_rates(st.particle_x, st.particle_v, st.particle_rho, st.solid_stress, walls[0], walls[1], walls[4],
                        wp.array(wall_rho, dtype=float, device=m.device))
        nf = m.fluid_count
        return so._drho.numpy()[nf:].copy(), so._acc.numpy()[nf:].copy()

    return p, sim, info, walls, rates


def test_a_bead_sliding_along_a_half_wetted_wall_keeps_its_density_and_feels_the_walls_pressure():
    # The EB baseline at dx 1.5 mm (docs/results.md, 2026-12-16, commit 5f09473): bead 1's particles sliding along
    # the TAC's wall, where wet and dry nodes mix, gained 3-13 rho0/s from the wet nodes' continuity term at a steady
    # distance from the wall, to 1.51 rho0. The wall enters a bead particle's momentum (its pressure), not its
    # continuity: the whole column translating along a wall wetted on one half only keeps every bead particle's
    # density rate at 0.
    import numpy as np

    p, sim, info, walls, rates = _rest_column_rates()
    m, st = sim.model, sim.state
    v = np.zeros((m.particle_count, 3), np.float32)
    v[:, 0] = 0.05  # liquid and bead along x at 50 mm/s, the wall at rest: no relative motion inside the column
    st.particle_v.assign(v)
    wet = sim.solver._wall_rho.numpy()
    assert (wet > 0).sum() >= m.wall_count // 3  # the liquid wets the wall's top layer at least
    half = np.where(walls[0].numpy()[:, 0] < info["centre"][0], wet, 0.0).astype(np.float32)

    drho_half, acc_half = rates(half)
    _, acc_dry = rates(np.zeros_like(wet))
    assert np.abs(drho_half).max() == 0.0
    xs = st.particle_x.numpy()[m.fluid_count:]
    near = (xs[:, 2] < 2.5 * p["dx"]) & (xs[:, 0] < info["centre"][0])
    assert near.any()
    push = acc_half[near, 2] - acc_dry[near, 2]
    assert (push > 0.0).all()  # the wet nodes' pressure holds the lowest particles off the wall


def test_a_wet_wall_never_draws_a_bead_in_tension_towards_it():
    # The EP baseline at dx 1.5 mm (docs/results.md, 2026-12-16, commit d8e6660): a surface particle of bead 1
    # stretched in the TAC (0.92 rho0) was drawn into the wall, 1.4 -> 0.14 dx in 5 ms, its density falling to
    # 0.43 rho0, by the wet nodes' (P_a / rho_a^2 + P_w / rho_w^2) with P_a < 0. Every bead particle under an
    # isotropic tension of a tenth of the bulk modulus (2.1 kPa): the wet wall's share of each one's acceleration is
    # not towards the wall (it was down to -58.7 m/s^2 before the wall pushed only), and under the same compression
    # it still pushes every near particle away.
    import numpy as np

    p, sim, info, walls, rates = _rest_column_rates()
    so, m, st = sim.solver, sim.model, sim.state
    wet = so._wall_rho.numpy()
    xs = st.particle_x.numpy()[m.fluid_count:]
    rho = st.particle_rho.numpy()[m.fluid_count:]
    near = xs[:, 2] < 2.5 * p["dx"]
    assert near.sum() >= 4
    shares = {}
    for sign in (1.0, -1.0):  # tension, compression
        stress = sign * 0.1 * p["bulk_modulus"]  # the rest case's bead: K = 21 kPa (Table 1)
        so._sigma_rho2.assign(np.einsum("s,ij->sij", stress / rho**2, np.eye(3)).astype(np.float32))
        _, acc_wet = rates(wet)
        _, acc_dry = rates(np.zeros_like(wet))
        shares[sign] = acc_wet[:, 2] - acc_dry[:, 2]  # the wall lies below, its normal +z
    assert shares[1.0].min() >= 0.0, shares[1.0].min()
    assert (shares[-1.0][near] > 0.0).all()


def test_the_bead_pairs_summed_in_lanes_are_the_serial_sum_to_rounding():
    # solid.solid_pair_terms: SOLID_PAIR_LANES threads a bead particle, each summing every lanes-th listed pair, then
    # solid_rates adding the lanes, against one lane (the list's serial sum): the same density rates, accelerations
    # and stress rates of every bead particle to float32 rounding of ~100-term sums (a lane's dropped pair: order 1)
    import numpy as np

    from warpgut.kernels import solid

    p, sim, info, walls, rates = _rest_column_rates()
    so, st, m = sim.solver, sim.state, sim.model
    wall_rho = so._wall_rho.numpy().copy()
    out = {}
    for lanes in (solid.SOLID_PAIR_LANES, 1):
        so._allocate_solid_pairs((lanes, m.solid_count))
        drho, acc = rates(wall_rho)
        out[lanes] = (drho, acc, so._dS.numpy().copy())
    assert solid.SOLID_PAIR_LANES > 1
    (drho, acc, dS), (drho1, acc1, dS1) = out[solid.SOLID_PAIR_LANES], out[1]
    for a, b in ((drho, drho1), (dS, dS1)):
        assert np.abs(b).max() > 0.0
        assert np.abs(a - b).max() <= 1e-5 * np.abs(b).max()
    # the accelerations are sums of pressure terms of order g that cancel to ~0.02 g at rest: rounding of those terms
    assert np.abs(acc - acc1).max() <= 1e-5 * 9.81
