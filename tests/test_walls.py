"""Wall particles sampled from meshes, and the piston check of the issue: no fluid through a moving wall."""

import numpy as np
import pytest

import warpgut as wg
from warpgut.validate import run_case


def test_mesh_nodes_are_spaced_no_wider_than_dx_and_carry_the_area():
    import trimesh

    mesh = trimesh.creation.box((0.02, 0.01, 0.012))
    dx = 1.0e-3
    s = wg.sample_mesh(mesh, dx, fluid_side="inside")
    assert s.areas.sum() == pytest.approx(mesh.area, rel=1e-9)
    # inward normals: from each node, a small step along its normal lands inside the box
    assert np.all(mesh.contains(s.points + 1e-4 * s.normals))
    # spacing: every node has another node within dx
    from scipy.spatial import cKDTree

    d, _ = cKDTree(s.points).query(s.points, k=2)
    assert d[:, 1].max() <= dx + 1e-12


def test_a_mesh_wall_sampled_at_spacing_two_has_its_nodes_about_dx_apart_and_the_same_area():
    # walls.sample_mesh spacing: edges halved until none exceeds spacing dx, so they lie in (spacing/2, spacing] dx
    import trimesh
    from scipy.spatial import cKDTree

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    dx = 1.0e-3
    fine = wg.sample_mesh(mesh, dx, fluid_side="inside")
    even = wg.sample_mesh(mesh, dx, fluid_side="inside", spacing=2.0)
    assert even.areas.sum() == pytest.approx(fine.areas.sum(), rel=1e-9)
    d_fine = cKDTree(fine.points).query(fine.points, k=2)[0][:, 1]
    d_even = cKDTree(even.points).query(even.points, k=2)[0][:, 1]
    assert d_even.max() <= 2.0 * dx + 1e-12
    assert 0.75 * dx <= np.median(d_even) <= 1.5 * dx  # about dx (1.38 dx here), where spacing 1 leaves ~dx / 2
    assert np.median(d_fine) <= 0.7 * dx
    assert len(even.points) <= 0.4 * len(fine.points)
    with pytest.raises(wg.InputError, match="wall_spacing"):
        wg.ModelBuilder(dx, wall_spacing=2.5)
    with pytest.raises(wg.InputError, match="mesh_wall_layers"):
        wg.ModelBuilder(dx, mesh_wall_layers=0)
    assert wg.ModelBuilder(dx, mesh_wall_layers=2).wall_layers() == 2


def test_piston_at_tac_jet_speed_lets_no_particle_through(device):
    res = run_case("piston", {"dx": 1.0e-3, "device": str(device)})
    assert res["passed"], res["measured"]
    assert res["measured"]["particles_crossed"] == {"behind_piston": 0, "below_bottom": 0, "beyond_end": 0}
    assert res["measured"]["peak_liquid_speed_m_s"] >= 0.07  # the liquid was pushed at least at the piston speed


def _penalty_push(device, planes: int, crowding: bool) -> float:
    """Normal acceleration [m/s^2] of one still liquid particle 0.6 dx above a plane wall sampled ``planes`` times
    over (each copy's nodes on the same lattice, with the same areas: a wall whose nodes crowd), penalty walls."""
    dx = 1.0e-3
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, 0.0), reference_speed=0.1, wall_pressure="penalty",
                        wall_crowding=crowding, wall_damping=0.0)  # the penalty's push alone, no dashpot
    fluid = b.add_fluid_material(wg.FluidMaterial(density=1000.0, viscosity=1.0e-3))
    b.add_fluid_particles([[0.0, 0.0, 0.6 * dx]], fluid)
    for _ in range(planes):
        b.add_wall(wg.sample_plane((-6 * dx, -6 * dx, 0.0), (1, 0, 0), (0, 1, 0), 12, 12, dx, (0, 0, 1)))
    sim = wg.Simulation(b.finalize(device))
    sim.step()
    return float(sim.state.particle_v.numpy()[0, 2]) / sim.dt


def test_wall_crowding_counts_a_crowded_wall_once(device):
    one, twice = _penalty_push(device, 1, True), _penalty_push(device, 2, True)
    plain_one, plain_twice = _penalty_push(device, 1, False), _penalty_push(device, 2, False)
    assert one > 0.0
    # the plain sum pushes twice as hard off a wall whose nodes are doubled; the crowding divisor pushes as off one
    # wall, and leaves a wall at its rest spacing as it was (a plane lattice's sum of A W2D is within 1 % of one)
    assert plain_twice == pytest.approx(2.0 * plain_one, rel=2e-3)  # (the step moves the particle a little)
    assert twice == pytest.approx(one, rel=0.01)
    assert one == pytest.approx(plain_one, rel=0.01)


def _floor_push(device, copies: int, wall_fill: float) -> np.ndarray:
    """Vertical accelerations [m/s^2] after one step of the bottom layer of a still, hydrostatic liquid column
    (dx 2 mm, laterally periodic) on an Adami floor of 3 layers sampled ``copies`` times over (crowded nodes)."""
    dx, n = 2.0e-3, 9
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, -9.81), reference_speed=0.5, wall_fill=wall_fill)
    fluid = b.add_fluid_material(wg.FluidMaterial(density=1000.0, viscosity=1.0e-3))
    b.add_fluid_block((0.5 * dx, 0.5 * dx, dx), (n * dx + 0.5 * dx, n * dx + 0.5 * dx, 7 * dx), fluid, hydrostatic=True)
    for _ in range(copies):
        b.add_wall(wg.sample_plane((-3 * dx, -3 * dx, 0.0), (1, 0, 0), (0, 1, 0), n + 6, n + 6, dx, (0, 0, 1),
                                   layers=3))
    b.set_periodic((0.0, 0.0, -1.0), (n * dx, n * dx, 1.0), (0, 1))
    sim = wg.Simulation(b.finalize(device))
    sim.step()
    low = sim.state.particle_x.numpy()[:, 2] < 1.6 * dx
    return sim.state.particle_v.numpy()[low, 2] / sim.dt


def test_wall_fill_leaves_a_plain_wall_and_bounds_a_crowded_one(device):
    # a floor at its rest spacing: fluid and wall fill each bottom particle's kernel about once, the limit (1.1)
    # is idle, and the rates are those without it to the last bit
    np.testing.assert_array_equal(_floor_push(device, 1, 1.1), _floor_push(device, 1, 0.0))
    # crowded floors: without the limit each copy of the wall adds its pressure (the first step's push grows
    # with the copies); with it the wall fills what the fluid leaves of the kernel, however its nodes crowd
    plain2, plain3 = (float(_floor_push(device, c, 0.0).mean()) for c in (2, 3))
    fill2, fill3 = (float(_floor_push(device, c, 1.1).mean()) for c in (2, 3))
    assert plain3 > 1.6 * plain2 > 0.0
    assert fill3 == pytest.approx(fill2, rel=0.25)
    assert fill3 < 0.6 * plain3


def _rebound_speed(device, damping: float) -> float:
    """Normal speed [m/s] at which one liquid particle thrown at 0.3 m/s onto a penalty wall (dx 1 mm, no gravity)
    leaves it again."""
    dx = 1.0e-3
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, 0.0), reference_speed=0.1, wall_pressure="penalty",
                        wall_damping=damping)
    fluid = b.add_fluid_material(wg.FluidMaterial(density=1000.0, viscosity=1.0e-6))
    b.add_fluid_particles([[0.0, 0.0, 1.05 * dx]], fluid, velocity=[[0.0, 0.0, -0.3]])
    b.add_wall(wg.sample_plane((-6 * dx, -6 * dx, 0.0), (1, 0, 0), (0, 1, 0), 12, 12, dx, (0, 0, 1)))
    sim = wg.Simulation(b.finalize(device))
    for _ in range(400):
        sim.step()
        if sim.state.particle_x.numpy()[0, 2] > 1.05 * dx:
            break
    return float(sim.state.particle_v.numpy()[0, 2])


def test_the_penalty_dashpot_takes_energy_out_of_a_particle_thrown_at_the_wall(device):
    elastic, damped = _rebound_speed(device, 0.0), _rebound_speed(device, 1.0)
    assert elastic == pytest.approx(0.3, rel=0.05)  # the Lennard-Jones penalty alone gives back what it stored
    assert 0.0 <= damped < 0.7 * elastic
