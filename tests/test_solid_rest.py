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
