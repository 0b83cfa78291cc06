"""The direction of the contact between bodies (contact.contact_normal): along the bodies' surface normals, so that a
particle that meets another body between its particles is pushed out of it, where pushes along the pair
directions cancel (the merging of beads six particles across in the stomach at dx 2 mm, docs/results.md)."""

import math

import numpy as np
import pytest

import warpgut as wg

DX = 2.0e-3
K_N = 10.0
RHO = 1005.0


def _probe(device, offset):
    """A lone particle (a body of its own) at ``offset`` [dx] from the middle of the top face of a 4 x 4 x 2 block,
    everything at rest, no gravity: returns its acceleration after one step [m/s^2], and the model."""
    b = wg.ModelBuilder(DX, smoothing_ratio=1.3, gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=RHO, bulk_modulus=2.1e4, poisson_ratio=0.45))
    g = (np.arange(4) - 1.5) * DX
    block = np.stack(np.meshgrid(g, g, [-DX, 0.0], indexing="ij"), -1).reshape(-1, 3)
    b.add_solid_particles(block, mat)
    b.add_solid_particles(np.asarray(offset, dtype=float)[None, :] * DX, mat)
    b.set_contact(wg.ContactParams(stiffness=K_N, friction=0.0))
    m = b.finalize(device)
    sim = wg.Simulation(m)
    sim.run(steps=1)
    return sim.state.particle_v.numpy()[-1] / sim.dt, m


def test_a_particle_over_a_face_particle_is_pushed_along_the_pair(device):
    # straight above the face particle at (0.5, 0.5) dx, 0.9 dx away: one pair, overlap 0.1 dx, along +z
    a, m = _probe(device, (0.5, 0.5, 0.9))
    mass = RHO * DX**3
    expect = K_N * 0.1 * DX / mass
    # the face particle's surface normal leans off z (it is not at the face's middle), and over the step the dashpot
    # and the pair's parting take a few per cent off the spring
    assert a[2] == pytest.approx(expect, rel=0.1), (a, expect)
    assert np.hypot(a[0], a[1]) < 0.35 * a[2]


@pytest.mark.parametrize("height", [0.0, 0.1])
def test_a_particle_between_four_face_particles_is_pushed_out_of_the_body(device, height):
    # over the middle of the face's middle square: four pairs at r = sqrt(1/2 + height^2) dx, which along their own
    # directions would push with 4 k (dx - r) height / r along z (nothing in the plane of the face); along the
    # surface normal each pushes with k (dx - r) out of the body
    a, m = _probe(device, (0.0, 0.0, height))
    mass = RHO * DX**3
    r = math.sqrt(0.5 + height**2) * DX
    full = 4.0 * K_N * (DX - r) / mass
    along_pairs = full * height * DX / r
    assert 0.9 * full < a[2] <= 1.0001 * full, (a, full)
    assert a[2] > 5.0 * along_pairs
    assert np.hypot(a[0], a[1]) < 1e-3 * a[2]  # the square is the block's middle: the pushes in the plane cancel


def test_the_contact_loop_is_taken_by_exactly_the_particles_that_list_another_body(device):
    # contact.other_body_neighbours at a list build: 1 where a bead particle's list holds a particle of another body
    # (the blocks' facing layers, within the 2.3 h list radius of each other), 0 elsewhere (the far faces and the
    # lone particle far away); the contact kernels skip the neighbour loop where it is 0
    b = wg.ModelBuilder(DX, smoothing_ratio=1.3, gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=RHO, bulk_modulus=2.1e4, poisson_ratio=0.45))
    g = (np.arange(4) - 1.5) * DX
    block = np.stack(np.meshgrid(g, g, np.arange(6) * DX, indexing="ij"), -1).reshape(-1, 3)
    b.add_solid_particles(block, mat)
    b.add_solid_particles(block + (0.0, 0.0, 7.0 * DX), mat)
    b.add_solid_particles(np.array([[20.0 * DX, 0.0, 0.0]]), mat)
    b.set_contact(wg.ContactParams(stiffness=K_N, friction=0.0))
    m = b.finalize(device)
    sim = wg.Simulation(m)
    s = sim.solver
    s.update_neighbors(sim.state, force=True)
    count, nbr, body = s._nbr_count.numpy(), s._nbr.numpy(), m.particle_body.numpy()
    nf = m.fluid_count
    want = np.array([any(nbr[k, i] >= nf and body[nbr[k, i]] != body[i] for k in range(count[i]))
                     for i in range(nf, nf + m.solid_count)], dtype=np.int32)
    assert 0 < want.sum() < m.solid_count - 1
    assert want[-1] == 0
    assert np.array_equal(s._near_other.numpy(), want)
