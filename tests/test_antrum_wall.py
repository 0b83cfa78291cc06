"""The antral wall in a ModelBuilder model follows the ring motility (paper §2.2.2): positions and velocities
of the ring-rigged wall particles computed on the device against the host motility."""

import numpy as np
import pytest
import warp as wp

import warpgut as wg
from warpgut.stomach import AntralMotility, add_antrum_wall, make_antrum
from warpgut.walls import RingMotion, surface_normals_areas

DX = 4.0e-3
T_PEAK = 10.99  # TAC peak of the default pattern [s] (docs/stomach.md)


@pytest.fixture(scope="module")
def geometry():
    # a coarse mesh keeps the test small: ~1.9k vertices, ~15k wall particles with 3 layers at dx = 4 mm
    return make_antrum(around=24, sections_per_ring=1)


@pytest.fixture(scope="module")
def antrum(geometry, device):
    b = wg.ModelBuilder(DX, reference_speed=0.05)
    fluid = b.add_fluid_material(wg.FluidMaterial())
    # one fluid particle on the centreline: finalize needs a particle (the test moves the wall only)
    b.add_fluid_particles(geometry.ring_centres[27][None, :], fluid)
    # a static wall first, so that the antral group starts at a nonzero offset of the wall arrays
    plate = wg.sample_plane((0.0, 0.0, 0.05), (1, 0, 0), (0, 1, 0), 4, 4, DX, (0, 0, -1))
    b.add_wall(plate)
    motility = AntralMotility(geometry)
    group = add_antrum_wall(b, geometry, motility)
    model = b.finalize(device)
    solver = wg.SolverWCSPH(model)
    return b, model, solver, group, len(plate)


def _walls_at(model, solver, t):
    x = wp.zeros(model.wall_count, dtype=wp.vec3, device=model.device)
    v = wp.zeros(model.wall_count, dtype=wp.vec3, device=model.device)
    solver.update_walls(t, x, v, wp.clone(model.wall_normal), wp.clone(model.wall_area), wp.clone(model.wall_volume))
    return x.numpy().astype(np.float64), v.numpy().astype(np.float64)


def test_antrum_group_layout(antrum):
    _, model, _, group, n_plate = antrum
    motion = model.wall_ring_motion
    assert isinstance(motion, RingMotion) and model.wall_motions[group] is motion
    assert model.wall_rig_start == n_plate
    assert model.wall_rig_start + model.wall_rig_count == model.wall_count
    assert len(motion.rig) == model.wall_rig_count
    c, rate = motion.ring_state(T_PEAK)
    assert c.shape == rate.shape == (motion.ring_count,)
    assert c[0] == c[-1] == 0.0  # the fixed virtual rings
    assert c[1:-2].max() > 0.7  # the TAC's deepest antral ring (0.72), the sphincter's ring aside
    assert 0.0 < motion.max_speed() < 0.05
    assert motion.max_displacement(1.0) > 0.0


def test_wall_at_t0_is_the_motility_at_t0(antrum):
    """The default pattern is periodic and already under way at t = 0 (docs/stomach.md): the waves born at
    -50, -30, -10 s contract the proximal antrum by up to ~0.31 and the sphincter is closed. So the wall at
    t = 0 is not the rest mesh: it is the motility at t = 0, and only points with no contraction sit at rest."""
    _, model, solver, _, _ = antrum
    motion = model.wall_ring_motion
    rig = motion.rig
    x, v = _walls_at(model, solver, 0.0)
    rest = model.wall_rest_x.numpy().astype(np.float64)
    a = model.wall_rig_start
    np.testing.assert_array_equal(rest[a:], rig.rest.astype(np.float32))
    expect = motion.motility.node_positions(0.0, rig)
    assert np.max(np.linalg.norm(x[a:] - expect, axis=1)) < 1e-6
    c0 = motion.motility.node_contraction(0.0, rig)
    assert c0.max() == pytest.approx(1.0)  # the closed sphincter
    still = c0 == 0.0  # the duodenum beyond the fixed virtual ring
    assert still.sum() > 0.1 * len(rig)
    np.testing.assert_array_equal(x[a:][still], rest[a:][still])
    assert np.all(v[a:][still] == 0.0)
    # the static plate does not move
    np.testing.assert_array_equal(x[:a], rest[:a])
    assert np.all(v[:a] == 0.0)


def test_wall_at_rest_when_nothing_contracts(geometry, device):
    """With every ring at zero contraction (a motility whose ring contractions are zero), the wall is at rest."""

    class Resting(AntralMotility):
        def ring_contraction(self, t):
            return np.zeros(np.shape(t) + (len(self.ring_distance),))

    b = wg.ModelBuilder(DX, reference_speed=0.05, wall_pressure="penalty")
    fluid = b.add_fluid_material(wg.FluidMaterial())
    b.add_fluid_particles(geometry.ring_centres[27][None, :], fluid)
    add_antrum_wall(b, geometry, Resting(geometry))
    model = b.finalize(device)
    x, v = _walls_at(model, wg.SolverWCSPH(model), 0.0)
    np.testing.assert_array_equal(x, model.wall_rest_x.numpy())
    assert np.all(v == 0.0)


def test_wall_follows_the_motility_at_the_tac_peak(antrum):
    _, model, solver, _, _ = antrum
    motion = model.wall_ring_motion
    rig = motion.rig
    x, v = _walls_at(model, solver, T_PEAK)
    a = model.wall_rig_start
    expect = motion.motility.node_positions(T_PEAK, rig)  # host, float64: rest - c radial
    err = np.max(np.linalg.norm(x[a:] - expect, axis=1))
    assert err < 1e-6, err
    # the wall really moved: the deepest points moved by about 0.9 of their radial offset
    moved = np.linalg.norm(x[a:] - rig.rest, axis=1)
    assert moved.max() > 5e-3
    # velocities: -dc/dt radial with the host rates of RingMotion.ring_state
    c, rate = motion.ring_state(T_PEAK)
    node_rate = (1.0 - rig.weight) * rate[rig.lower] + rig.weight * rate[rig.lower + 1]
    v_expect = -node_rate[:, None] * rig.radial
    vmax = np.max(np.linalg.norm(v_expect, axis=1))
    assert vmax > 1e-3  # the TAC moves the wall at mm/s
    assert np.max(np.linalg.norm(v[a:] - v_expect, axis=1)) < 1e-5 * vmax


@pytest.mark.parametrize("t", [10.87, 11.5])
def test_wall_velocity_is_the_derivative_of_its_position(antrum, t):
    """Central difference of the device positions over +-5 ms against the device velocities (rel 1e-3 of the
    largest wall speed). Not at T_PEAK itself: the table's amplitude is piecewise linear in the front
    distance, with its TAC-peak row (27.2 mm) reached at 10.99 s, so the ring contractions have a kink in time
    there and the wall velocity jumps (by up to ~0.36 1/s x radial offset at ring 44)."""
    _, model, solver, _, _ = antrum
    a = model.wall_rig_start
    _, v = _walls_at(model, solver, t)
    h = 5.0e-3  # float32 positions: rounding ~1e-8 m / 1e-2 s ~ 1e-6 m/s
    xp, _ = _walls_at(model, solver, t + h)
    xm, _ = _walls_at(model, solver, t - h)
    v_fd = (xp - xm) / (2.0 * h)
    vmax = np.max(np.linalg.norm(v[a:], axis=1))
    assert vmax > 1e-3
    assert np.max(np.linalg.norm(v[a:] - v_fd[a:], axis=1)) < 1e-3 * vmax
    # and the host motility's own velocities (central difference over +-1 ms)
    v_host = model.wall_ring_motion.motility.node_velocities(t, model.wall_ring_motion.rig)
    assert np.max(np.linalg.norm(v[a:] - v_host, axis=1)) < 1e-3 * vmax


def test_a_step_moves_the_antral_wall(antrum):
    _, model, solver, _, _ = antrum
    s0, s1 = model.state(), model.state()
    s0.time = T_PEAK
    solver.step(s0, s1, 1.0e-4)
    a = model.wall_rig_start
    expect = model.wall_ring_motion.motility.node_positions(T_PEAK + 1.0e-4, model.wall_ring_motion.rig)
    assert np.max(np.abs(s1.wall_x.numpy()[a:] - expect)) < 1e-6


def test_second_antrum_is_refused(antrum, geometry):
    b = antrum[0]
    with pytest.raises(wg.InputError, match="already has an antral wall"):
        add_antrum_wall(b, geometry, AntralMotility(geometry))


def test_ring_motion_through_add_wall_is_refused(geometry, device):
    b = wg.ModelBuilder(DX, reference_speed=0.05)
    fluid = b.add_fluid_material(wg.FluidMaterial())
    b.add_fluid_particles(geometry.ring_centres[27][None, :], fluid)
    plate = wg.sample_plane((0.0, 0.0, 0.05), (1, 0, 0), (0, 1, 0), 2, 2, DX, (0, 0, -1))
    b.add_wall(plate, RingMotion(AntralMotility(geometry)))
    with pytest.raises(wg.InputError, match="add_wall_moving_mesh"):
        b.finalize(device)


def test_tabulated_ring_state_matches_the_motility(geometry):
    """RingMotion.ring_state interpolates a table of ring states (host time per step); against the motility
    evaluated at each call: contractions within 1e-6 and rates within 1 % of the peak rate, from the first
    ACW through the TAC, with stage times stepping forward and (as a restart does) back."""
    motility = AntralMotility(geometry)
    table, exact = RingMotion(motility), RingMotion(motility, table_step=0.0)
    times = np.concatenate([np.arange(9.0, 12.0, 3.7e-4), np.arange(10.5, 11.0, 1.3e-3)])
    dc = dr = peak = 0.0
    for t in times:
        (c1, r1), (c0, r0) = table.ring_state(t), exact.ring_state(t)
        dc, dr, peak = max(dc, np.abs(c1 - c0).max()), max(dr, np.abs(r1 - r0).max()), max(peak, np.abs(r0).max())
    assert peak > 0.1
    assert dc < 1e-6 and dr < 0.01 * peak


@pytest.mark.parametrize("t", [T_PEAK, 5.0])
def test_wall_normals_and_areas_follow_the_moving_surface(antrum, t):
    """The rigged wall's normals and areas come from its moving surface (the particles' surface points, refined to
    dx; kernels/walls.py surface_gather): they match the host's area-weighted normals and node areas of that
    surface (walls.surface_normals_areas) to float32, every layer takes its node's, the areas sum to the moved
    surface's area (the rest sum to the rest mesh's), which the rest areas overstate at the TAC peak by > 5 %;
    volumes scale as the areas; the static plate keeps its own."""
    _, model, solver, _, n_plate = antrum
    st = model.state()
    solver.update_walls(t, *solver.wall_arrays(st))
    a, b = model.wall_surface_start, model.wall_surface_start + model.wall_surface_count
    k = model.wall_surface_nodes
    assert (a, b) == (model.wall_rig_start, model.wall_rig_start + model.wall_rig_count) and (b - a) % k == 0
    x, rest = st.wall_x.numpy().astype(np.float64)[a:b], model.wall_rest_x.numpy().astype(np.float64)[a:b]
    surface = model.wall_surface_rest_points.numpy().astype(np.float64) + (x[:k] - rest[:k])
    faces = model.wall_surface_faces.numpy()
    n_host, area_host, _ = surface_normals_areas(surface, faces, model.wall_normal.numpy()[a:a + k])
    n = st.wall_normal.numpy()[a:b]
    closed = area_host < 1e-3 * model.wall_surface_rest_area.numpy()  # collapsed nodes keep their rest normal
    assert np.all(np.sum(n[:k][~closed] * n_host[~closed], axis=1) > 0.9999)
    assert np.abs(n - np.tile(n[:k], ((b - a) // k, 1))).max() == 0.0
    area, rest_area = st.wall_area.numpy()[a:b].astype(np.float64), model.wall_area.numpy()[a:b].astype(np.float64)
    assert rest_area.sum() == pytest.approx(model.wall_surface_rest_area.numpy().sum(), rel=1e-4)
    assert area.sum() == pytest.approx(area_host.sum(), rel=1e-4)
    surf = rest_area > 0
    ratio = st.wall_volume.numpy()[a:b] / model.wall_volume.numpy()[a:b]
    assert np.allclose(ratio[surf], area[surf] / rest_area[surf], rtol=1e-5)
    assert np.all(st.wall_area.numpy()[:n_plate] == model.wall_area.numpy()[:n_plate])
    if t == T_PEAK:
        assert rest_area.sum() > 1.05 * area.sum()


@pytest.mark.parametrize("t", [0.0, T_PEAK])
def test_builder_host_frame_of_the_moving_wall_matches_the_device(antrum, t):
    # ModelBuilder.moving_wall_frame is the host twin of update_walls (the fill's penalty check uses it)
    b, model, solver, group, offset = antrum
    n = model.wall_count
    x, nrm, area = (wp.zeros(n, dtype=wp.vec3, device=model.device), wp.clone(model.wall_normal),
                    wp.clone(model.wall_area))
    solver.update_walls(t, x, wp.zeros(n, dtype=wp.vec3, device=model.device), nrm, area, wp.clone(model.wall_volume))
    hx, hn, ha = b.moving_wall_frame(t)
    np.testing.assert_allclose(hx, x.numpy()[offset:], atol=1e-6 * DX)
    assert np.max(np.linalg.norm(hn - nrm.numpy()[offset:], axis=1)) < 1e-4
    np.testing.assert_allclose(ha, area.numpy()[offset:], rtol=1e-4)  # float32 on the device
