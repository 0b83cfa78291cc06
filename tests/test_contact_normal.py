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
