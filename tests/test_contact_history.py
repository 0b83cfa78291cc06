"""Tangential contact spring with history (Cundall & Strack 1979; paper §2.1.5) on the CPU device: the incline
case against its analytic references, and the history slots of the State across a neighbour-list rebuild,
a checkpoint/resume and a slot overflow."""

import math

import numpy as np
import pytest

import warpgut as wg
from warpgut.validate import run_case

DX = 1.0e-3
K_N = 5.0
RHO = 1005.0
G = 9.81
ANGLE = math.radians(10.0)


def test_tangential_contact_defaults_and_refusals():
    c = wg.ContactParams(stiffness=7.0)
    assert abs(c.effective_tangential_stiffness - 2.0) < 1e-12  # 2/7 k_n
    assert c.effective_tangential_damping_ratio == c.damping_ratio
    c = wg.ContactParams(stiffness=7.0, tangential_stiffness=3.0, tangential_damping_ratio=0.0)
    assert c.effective_tangential_stiffness == 3.0 and c.effective_tangential_damping_ratio == 0.0
    with pytest.raises(wg.InputError, match="tangential_stiffness"):
        wg.ContactParams(tangential_stiffness=0.0)  # no spring would mean no friction (c_t ~ sqrt(k_t))


def test_contact_time_step_covers_the_tangential_spring(device):
    b = wg.ModelBuilder(DX, gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=RHO, bulk_modulus=1e6, poisson_ratio=0.3))
    b.add_solid_box((0, 0, 0), (2 * DX, 2 * DX, 2 * DX), mat)
    b.set_contact(wg.ContactParams(stiffness=K_N, tangential_stiffness=4.0 * K_N))
    m = b.finalize(device)
    assert abs(m.contact_time_step - 0.2 * math.sqrt(RHO * DX**3 / (4.0 * K_N))) < 1e-12
    assert m.contact_history_slots == 17  # one wall slot + 16 particle slots
    s = m.state()
    assert s.contact_partner.shape == (17, 8) and np.all(s.contact_partner.numpy() == -1)


@pytest.fixture(scope="module")
def incline(device):
    return run_case("incline", {"device": str(device)})


def test_block_below_the_friction_angle_sticks_on_its_tangential_springs(incline):
    m, r = incline["measured"], incline["reference"]
    # no creep: below one spacing over the paper's 60 s (the dashpot-regularised Coulomb of before: ~3e-4 m/s)
    assert m["creep_speed_m_s"] < r["creep_speed_max_m_s"], (m, r)
    assert r["regularised_coulomb_creep_m_s"] > 10 * r["creep_speed_max_m_s"]
    # the springs carry the downhill weight: mean xi = M g sin(theta) / (k_t N)
    assert abs(m["spring_displacement_m"] / r["spring_displacement_m"] - 1.0) < 0.05, (m, r)
    assert m["history_overflow"] == 0


def test_block_above_the_friction_angle_slides_with_coulomb_acceleration(incline):
    m, r = incline["measured"], incline["reference"]
    assert abs(m["acceleration_m_s2"] / r["acceleration_m_s2"] - 1.0) < 0.05, (m, r)  # g (sin - mu cos)
    assert incline["passed"]


# ---------------------------------------------------------------------------------------------------------
def _stack(device, *, shift=0.0, gravity=True, slots=16):
    """Two 4 mm cubes (64 particles each) stacked on a plane, gravity tilted by 10 degrees (below the friction
    angle): wall and particle-particle contacts whose springs are loading. shift offsets the upper cube
    sideways [dx]; each cube starts at its static normal overlap."""
    a, n = 4 * DX, 4
    m_p = RHO * DX**3
    gvec = (G * math.sin(ANGLE), 0.0, -G * math.cos(ANGLE)) if gravity else (0.0, 0.0, 0.0)
    b = wg.ModelBuilder(DX, smoothing_ratio=1.3, gravity=gvec)
    mat = b.add_solid_material(wg.SolidMaterial(density=RHO, bulk_modulus=1e6, poisson_ratio=0.3))
    gn = G * math.cos(ANGLE) if gravity else 0.0
    z0 = 0.5 * DX + 2 * n**3 * m_p * gn / (n * n * K_N)
    b.add_solid_box((0, 0, z0 - 0.5 * DX), (a, a, z0 - 0.5 * DX + a), mat)
    z1 = z0 + a - (n**3 * m_p * gn / (n * n * K_N) if gravity else 0.4 * DX)
    b.add_solid_box((shift * DX, shift * DX, z1 - 0.5 * DX), (shift * DX + a, shift * DX + a, z1 - 0.5 * DX + a), mat)
    b.add_wall(wg.sample_plane((-4 * DX, -4 * DX, 0.0), (1, 0, 0), (0, 1, 0), 12, 12, DX, (0, 0, 1)))
    b.set_contact(wg.ContactParams(stiffness=K_N, friction=0.25, history_slots=slots))
    return b.finalize(device)


def _history(state):
    """{(solid index, partner): xi} of every occupied slot."""
    p, xi = state.contact_partner.numpy(), state.contact_xi.numpy()
    return {(int(s), int(p[q, s])): xi[q, s] for q, s in zip(*np.nonzero(p != -1))}


def _max_diff(h1, h2):
    assert set(h1) == set(h2)
    return max(float(np.abs(h1[k] - h2[k]).max()) for k in h1)


def _reverse_lists(solver):
    """Rebuild the neighbour lists and reverse each particle's list: a rebuild that orders neighbours anew."""
    for cnt, lst in ((solver._nbr_count, "_nbr"), (solver._wall_nbr_count, "_wall_nbr")):
        c, nb = cnt.numpy(), getattr(solver, lst).numpy()
        for i in range(len(c)):
            nb[: c[i], i] = nb[: c[i], i][::-1].copy()
        getattr(solver, lst).assign(nb)
    solver._number_wall_pairs()  # the compact pairs (their nodes) follow the reversed wall list, as after a rebuild


def _clear_history(state):
    state.contact_partner.fill_(-1)
    state.contact_xi.zero_()


def _run(model, steps, at=None, action=None):
    sim = wg.Simulation(model)
    for k in range(steps):
        if k == at:
            action(sim)
        sim.step()
    return sim


def test_history_survives_a_neighbour_list_rebuild(device):
    model = _stack(device)
    ns, n0 = model.solid_count, 150
    ref = _run(model, 2 * n0)

    def rebuild(sim):
        assert sim.solver.update_neighbors(sim.state, force=True)
        _reverse_lists(sim.solver)

    reb = _run(model, 2 * n0, n0, rebuild)
    lost = _run(model, 2 * n0, n0, lambda sim: _clear_history(sim.state))
    h_ref, h_reb = _history(ref.state), _history(reb.state)
    scale = max(float(np.abs(v).max()) for v in h_ref.values())
    assert scale > 1e-7  # the springs are loaded (xi of order 1e-6 m)
    # the contacts present are exactly the other-body pairs closer than dx and the particles within dx/2 of
    # the wall, each pair stored at both ends with opposite xi (Newton's third law)
    x = ref.state.particle_x.numpy()[model.fluid_count:]
    body = model.particle_body_np[model.fluid_count:]
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    pairs = set(zip(*np.nonzero((d < DX) & (body[:, None] != body[None]))))
    assert {k for k in h_ref if k[1] >= 0} == {(a, c + model.fluid_count) for a, c in pairs}
    assert {k[0] for k in h_ref if k[1] == -2} == set(np.flatnonzero(x[:, 2] < 0.5 * DX).tolist())
    for (a, c) in pairs:
        assert np.abs(h_ref[(a, c)] + h_ref[(c, a)]).max() < 1e-3 * scale
    # the rebuild (neighbours re-ordered) changes only the summation order: float32 round-off
    d_reb = _max_diff(h_ref, h_reb)
    assert d_reb < 1e-3 * scale
    dx_reb = float(np.abs(reb.state.particle_x.numpy() - ref.state.particle_x.numpy()).max())
    assert dx_reb < 1e-8  # a few float32 ulps of the coordinates (ulp 4.7e-10 m at 4 mm)
    # losing the history at the same step instead shows at once
    h_lost = _history(lost.state)
    assert _max_diff(h_ref, h_lost) > max(0.05 * scale, 100 * d_reb)
    assert float(np.abs(lost.state.particle_x.numpy() - ref.state.particle_x.numpy()).max()) > 100 * max(dx_reb, 1e-10)
    assert ref.solver.contact_history_overflow == 0 and ns == 128


def test_resume_from_a_checkpoint_reproduces_the_run(device):
    model = _stack(device)
    n0 = 150
    sim = _run(model, n0)
    sim.solver.update_neighbors(sim.state, force=True)  # the resumed run starts with a fresh list, so does this one
    snap = {k: (v.numpy().copy() if hasattr(v, "numpy") else v) for k, v in vars(sim.state).items()}
    for _ in range(n0):
        sim.step()

    def resume(with_history):
        res = wg.Simulation(model)
        for k, v in snap.items():
            if k == "time":
                res.state.time = v
            elif with_history or not k.startswith("contact_"):
                getattr(res.state, k).assign(v)
        for _ in range(n0):
            res.step()
        return res

    same = resume(True)
    assert np.array_equal(same.state.particle_x.numpy(), sim.state.particle_x.numpy())
    assert np.array_equal(same.state.contact_xi.numpy(), sim.state.contact_xi.numpy())
    assert np.array_equal(same.state.contact_partner.numpy(), sim.state.contact_partner.numpy())
    assert abs(same.time - sim.time) < 1e-15
    # without the contact history the springs restart from zero: the run departs from the original
    other = resume(False)
    assert float(np.abs(other.state.particle_x.numpy() - sim.state.particle_x.numpy()).max()) > 1e-8


def test_slot_overflow_is_counted(device):
    # upper cube shifted by dx/2 sideways, 0.6 dx above: a particle of its bottom layer touches up to 4 of the
    # lower cube's top layer (at 0.93 dx); with 2 slots the others are counted, two evaluations per step
    model = _stack(device, shift=0.5, gravity=False, slots=2)
    sim = wg.Simulation(model)
    x = sim.state.particle_x.numpy()[model.fluid_count:]
    body = model.particle_body_np[model.fluid_count:]
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    n_c = ((d < DX) & (body[:, None] != body[None])).sum(1)
    assert n_c.max() == 4
    sim.step()
    assert sim.solver.contact_history_overflow == 2 * int(np.maximum(n_c - 2, 0).sum())
    p = sim.state.contact_partner.numpy()
    assert np.all((p[1:] >= 0).sum(0) == np.minimum(n_c, 2))
