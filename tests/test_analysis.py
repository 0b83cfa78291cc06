"""Tests of warpgut.analysis against analytic references (CPU)."""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warpgut import analysis as an

MM = 1e-3


def lattice_sphere(d, dx, offset=0.0, centre=(0.0, 0.0, 0.0)):
    """Points of the cubic lattice (spacing dx, shifted by offset*dx) inside the sphere of diameter d."""
    r = d / 2
    m = int(r / dx) + 2
    g = (np.arange(-m, m + 1) + offset) * dx
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    return p[np.linalg.norm(p, axis=1) <= r] + np.asarray(centre)


def lattice_box(counts, dx, origin=(0.0, 0.0, 0.0)):
    """counts[0] x counts[1] x counts[2] lattice points of spacing dx starting at origin."""
    axes = [np.arange(c) * dx for c in counts]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + np.asarray(origin)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


# ------------------------------------------------------------------------------------------------
# surface area and volume
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "d, dx",
    [(12.7 * MM, 0.6 * MM), (8.0 * MM, 0.6 * MM), (20.0 * MM, 0.6 * MM), (12.7 * MM, 0.4 * MM)],
)
def test_sphere_area_and_volume(d, dx):
    x = lattice_sphere(d, dx)
    area, volume = an.surface_area(x, dx)
    assert area == pytest.approx(math.pi * d**2, rel=0.03)
    assert volume == pytest.approx(math.pi * d**3 / 6, rel=0.02)
    # calibration: the surface encloses the particle volume N dx^3
    assert volume == pytest.approx(len(x) * dx**3, rel=0.005)
    if d == 12.7 * MM and dx == 0.6 * MM:
        assert 4000 < len(x) < 6000


@pytest.mark.parametrize("offset", [0.5, 0.25])
def test_sphere_off_lattice(offset):
    """Lattice shifted against the sphere centre: area still within 3 %, volume = particle volume."""
    d, dx = 12.7 * MM, 0.6 * MM
    x = lattice_sphere(d, dx, offset=offset, centre=(0.01, -0.02, 0.003))
    area, volume = an.surface_area(x, dx)
    assert area == pytest.approx(math.pi * d**2, rel=0.03)
    assert volume == pytest.approx(len(x) * dx**3, rel=0.005)


def test_sphere_jittered_particles():
    """Disordered particles (random displacements of 0.1 dx): area within 3 %, volume within 1 %."""
    d, dx = 12.7 * MM, 0.6 * MM
    rng = np.random.default_rng(7)
    x = lattice_sphere(d, dx)
    x = x + rng.normal(scale=0.1 * dx, size=x.shape)
    area, volume = an.surface_area(x, dx)
    assert area == pytest.approx(math.pi * d**2, rel=0.03)
    assert volume == pytest.approx(math.pi * d**3 / 6, rel=0.01)


def test_cube_area_and_volume():
    """A lattice cube of side a = 20 dx: area 6 a^2 within 5 % (edges are rounded), volume a^3 within 1 %."""
    dx, m = 0.6 * MM, 20
    a = m * dx
    mesh = an.surface_mesh(lattice_box((m, m, m), dx), dx)
    assert mesh.is_watertight
    assert mesh.volume > 0  # outward normals
    assert mesh.area == pytest.approx(6 * a**2, rel=0.05)
    assert mesh.area < 6 * a**2  # rounding of edges only removes area
    assert mesh.volume == pytest.approx(a**3, rel=0.01)


def test_flat_face_lies_half_a_spacing_outside_the_particles():
    dx = 0.6 * MM
    nz = 6
    x = lattice_box((40, 40, nz), dx)
    v = an.surface_mesh(x, dx).vertices
    mid = (np.abs(v[:, 0] - 19.5 * dx) < 5 * dx) & (np.abs(v[:, 1] - 19.5 * dx) < 5 * dx)
    top = v[mid, 2].max() - (nz - 1) * dx
    bottom = -v[mid, 2].min()
    assert top == pytest.approx(dx / 2, abs=0.02 * dx)
    assert bottom == pytest.approx(dx / 2, abs=0.02 * dx)


def test_surface_of_per_particle_volumes_matches_uniform():
    """Passing volume = dx^3 per particle gives the same surface as the default."""
    dx = 0.6 * MM
    x = lattice_sphere(6 * MM, dx)
    a0, v0 = an.surface_area(x, dx)
    a1, v1 = an.surface_area(x, dx, volume=np.full(len(x), dx**3))
    assert a1 == pytest.approx(a0, rel=1e-6)
    assert v1 == pytest.approx(v0, rel=1e-6)


def test_surface_of_nothing_and_bad_input():
    assert an.surface_area(np.zeros((0, 3)), 1e-3) == (0.0, 0.0)
    with pytest.raises(ValueError):
        an.surface_area(np.zeros((4, 2)), 1e-3)
    with pytest.raises(ValueError):
        an.surface_area(np.zeros((4, 3)), -1e-3)
    with pytest.raises(ValueError):
        an.surface_area(np.zeros((4, 3)), 1e-3, level=1.5)


def test_indicator_kernel_sum_is_the_direct_sum():
    """Step 1 of the indicator field (Warp's hash-grid gather) equals sum_j V_j W(|g - x_j|, h) summed over every
    particle in float64, at every node, to float32's rounding; and it is 1 in the bulk of a lattice."""
    dx = 0.6 * MM
    rng = np.random.default_rng(3)
    x = lattice_sphere(4 * MM, dx, centre=(0.1, -0.05, 0.02)) + rng.normal(scale=0.05 * dx, size=(1, 3))
    h, gs = 1.2 * dx, 0.5 * dx
    lower, shape = an._indicator_grid(x, 2 * h + 2 * gs, gs)
    c = an._kernel_sum(x, np.full(len(x), dx**3), h, lower, shape, gs)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    nodes = lower + idx * gs
    pick = rng.choice(len(nodes), 400, replace=False)
    pick = np.concatenate([pick, [np.argmin(np.linalg.norm(nodes - x.mean(axis=0), axis=1))]])
    r = np.linalg.norm(nodes[pick, None, :] - x[None, :, :], axis=2)
    direct = (an.cubic_spline_kernel(r, h) * dx**3).sum(axis=1)
    assert np.abs(c.reshape(-1)[pick] - direct).max() < 1e-6
    assert np.count_nonzero(direct > 0.1) > 20  # the nodes picked include the body, not only empty space
    assert c.reshape(-1)[pick[-1]] == pytest.approx(1.0, abs=0.01)  # the centre node: the bulk value 1


def test_smoothing_stencils_equal_the_rolled_ones_where_the_faces_are_empty():
    """The binomial pass and the Laplacian of indicator_field sum each node's two neighbours along an axis; on a
    grid whose outer nodes hold 0 (the margin's), bit for bit what np.roll's periodic sums give."""
    from warpgut.analysis import _binomial_smooth, _laplacian

    rng = np.random.default_rng(5)
    f = np.zeros((23, 19, 27))
    f[6:-6, 6:-6, 6:-6] = rng.random((11, 7, 15))

    def rolled(g, passes):
        for _ in range(passes):
            for ax in range(3):
                g = 0.5 * g + 0.25 * (np.roll(g, 1, ax) + np.roll(g, -1, ax))
        return g

    s = rolled(f, 4)
    lap = -6.0 * s
    for ax in range(3):
        lap += np.roll(s, 1, ax) + np.roll(s, -1, ax)
    assert np.array_equal(_binomial_smooth(f, 4), s)
    assert np.array_equal(_laplacian(s, 0.3), lap / 0.09)


def test_kernel_normalisation():
    """The cubic spline integrates to 1 over 3D space."""
    h = 1.3e-3
    r = np.linspace(0.0, 2 * h, 20001)
    w = an.cubic_spline_kernel(r, h)
    integral = np.sum(0.5 * (w[1:] * r[1:] ** 2 + w[:-1] * r[:-1] ** 2) * np.diff(r)) * 4 * math.pi
    assert integral == pytest.approx(1.0, rel=1e-6)


# ------------------------------------------------------------------------------------------------
# fragments
# ------------------------------------------------------------------------------------------------


def test_three_separated_blocks_are_three_fragments():
    dx = 0.5 * MM
    counts = [(4, 4, 4), (3, 5, 2), (6, 2, 2)]
    origins = [(0, 0, 0), (10 * MM, 0, 0), (0, 10 * MM, 5 * MM)]
    x = np.concatenate([lattice_box(c, dx, o) for c, o in zip(counts, origins)])
    body = np.zeros(len(x), dtype=int)
    fr = an.fragments(x, body, dx)
    assert fr.count(0) == 3
    assert an.fragment_count(x, body, dx) == {0: 3}
    sizes = sorted((int(np.prod(c)) for c in counts), reverse=True)
    assert [f.count for f in fr.of_body(0)] == sizes
    assert fr.volumes(0) == pytest.approx([s * dx**3 for s in sizes], rel=1e-12)
    # centroid of each block is the centre of its lattice
    for c, o in zip(counts, origins):
        f = next(f for f in fr.of_body(0) if f.count == int(np.prod(c)))
        assert f.centroid == pytest.approx(np.asarray(o) + (np.asarray(c) - 1) * dx / 2, abs=1e-12)
        assert np.all(fr.labels[f.indices] == f.label)
    assert np.all(fr.labels >= 0)


def test_touching_bodies_are_counted_separately():
    """Two blocks of different bodies in contact (one spacing apart) are one fragment each."""
    dx = 0.5 * MM
    a = lattice_box((5, 5, 5), dx)
    b = lattice_box((5, 5, 5), dx, origin=(5 * dx, 0, 0))  # next lattice plane: touching
    x = np.concatenate([a, b])
    body = np.concatenate([np.full(len(a), 3), np.full(len(b), 8)])
    assert an.fragment_count(x, body, dx) == {3: 1, 8: 1}
    # the same particles as one body form one fragment
    assert an.fragment_count(x, np.zeros(len(x), dtype=int), dx) == {0: 1}


def test_chain_broken_by_damaged_particles():
    dx = 1.0 * MM
    n = 21
    x = np.zeros((n, 3))
    x[:, 0] = np.arange(n) * dx
    damage = np.zeros(n)
    damage[10] = 1.0  # fully damaged: bonds to nothing
    damage[5] = 0.99  # partly damaged: still bonds
    fr = an.fragments(x, np.zeros(n, dtype=int), dx, damage=damage)
    assert fr.count(0) == 2
    assert fr.labels[10] == -1
    assert fr.debris[0] == 1
    assert sorted(f.count for f in fr.of_body(0)) == [10, 10]
    # without damage it is one chain
    assert an.fragment_count(x, np.zeros(n, dtype=int), dx) == {0: 1}
    # a lower threshold makes particle 5 debris too: three pieces (5, 4, 10 particles)
    fr2 = an.fragments(x, np.zeros(n, dtype=int), dx, damage=damage, damage_threshold=0.9)
    assert sorted(f.count for f in fr2.of_body(0)) == [4, 5, 10]


def test_bond_distance():
    """Particles 1.4 dx apart bond with the default 1.5 dx but not with 1.2 dx."""
    dx = 1.0 * MM
    x = np.array([[0.0, 0, 0], [1.4 * dx, 0, 0], [2.8 * dx, 0, 0]])
    body = np.zeros(3, dtype=int)
    assert an.fragment_count(x, body, dx) == {0: 1}
    assert an.fragment_count(x, body, dx, bond_distance=1.2) == {0: 3}


@pytest.mark.parametrize("k", [1, 4, 9])
def test_random_clusters(k):
    rng = np.random.default_rng(100 + k)
    dx = 0.5 * MM
    centres = np.array([[i * 20 * MM, (i % 3) * 15 * MM, (i % 2) * 12 * MM] for i in range(k)])
    pts, sizes = [], []
    for c in centres:
        m = int(rng.integers(30, 200))
        # dense random cloud in a ball of radius 2 mm: every point has neighbours within 1.5 dx
        dirs = rng.normal(size=(m, 3))
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        r = 2 * MM * rng.random(m) ** (1 / 3)
        cloud = c + dirs * r[:, None]
        cloud = np.concatenate([cloud, lattice_sphere(4 * MM, dx, centre=c)])
        pts.append(cloud)
        sizes.append(len(cloud))
    x = np.concatenate(pts)
    order = rng.permutation(len(x))
    x = x[order]
    fr = an.fragments(x, np.full(len(x), 2), dx)
    assert fr.count(2) == k
    assert sorted(f.count for f in fr.of_body(2)) == sorted(sizes)


def test_min_particles_and_volume_array():
    dx = 1.0 * MM
    big = lattice_box((3, 3, 3), dx)
    lone = np.array([[20 * dx, 0, 0], [40 * dx, 0, 0]])
    x = np.concatenate([big, lone])
    body = np.zeros(len(x), dtype=int)
    assert an.fragment_count(x, body, dx) == {0: 3}
    fr = an.fragments(x, body, dx, min_particles=2)
    assert fr.count(0) == 1
    assert fr.small[0] == 2
    assert np.all(fr.labels[-2:] == -1)
    vol = np.linspace(1.0, 2.0, len(x)) * dx**3
    fr_v = an.fragments(x, body, dx, volume=vol)
    assert fr_v.of_body(0)[0].volume == pytest.approx(vol[:27].sum(), rel=1e-12)
    expected_centroid = (vol[:27, None] * big).sum(axis=0) / vol[:27].sum()
    assert fr_v.of_body(0)[0].centroid == pytest.approx(expected_centroid, abs=1e-12)


def test_fully_damaged_body_has_no_fragments():
    dx = 1.0 * MM
    x = lattice_box((3, 3, 3), dx)
    fr = an.fragments(x, np.ones(len(x), dtype=int), dx, damage=np.ones(len(x)))
    assert fr.count() == {1: 0}
    assert fr.debris[1] == len(x)
    assert np.all(fr.labels == -1)


# ------------------------------------------------------------------------------------------------
# elongation, centroid, damage, plastic strain
# ------------------------------------------------------------------------------------------------


def test_elongation_of_rotated_rod_is_its_aspect_ratio():
    dx = 0.5 * MM
    m, w = 30, 4
    rod = lattice_box((m, w, w), dx)
    rot = random_rotation(np.random.default_rng(3))
    x = (rod - rod.mean(axis=0)) @ rot.T + np.array([0.01, 0.02, -0.03])
    assert an.elongation(x, w * dx, dx=dx) == pytest.approx(m / w, rel=1e-9)
    assert an.elongation(x, w * dx) == pytest.approx((m - 1) / w, rel=1e-9)
    extent, axis = an.principal_extent(x, dx)
    assert extent == pytest.approx(m * dx, rel=1e-9)
    assert abs(axis @ rot[:, 0]) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("a_over_b", [1.0, 2.5])
def test_elongation_of_ellipsoid(a_over_b):
    """Lattice ellipsoid with semi-axes (a, b, b), initial diameter 2b: elongation = a/b within dx/(2a)."""
    dx = 0.4 * MM
    b = 4 * MM
    a = a_over_b * b
    m = int(a / dx) + 2
    g = np.arange(-m, m + 1) * dx
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = p[(p[:, 0] / a) ** 2 + (p[:, 1] / b) ** 2 + (p[:, 2] / b) ** 2 <= 1.0]
    rot = random_rotation(np.random.default_rng(11))
    x = x @ rot.T
    assert an.elongation(x, 2 * b, dx=dx) == pytest.approx(a / b, rel=dx / (2 * a) + 1e-9)


def test_elongation_against_the_reference_positions_is_exact_for_rigid_and_affine_motion():
    """A lattice ball 8 particles across (a 12.7 mm bead at dx 1.5 mm) reads 0.95-1.11 against its nominal
    diameter, by direction (faceting); measured against its own initial positions along the same material
    direction it reads 1 after any rotation and translation, and |F^T e| (the stretch) after an affine stretch."""
    dx, d = 1.5 * MM, 12.7 * MM
    g = np.arange(-6, 7) * dx
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(5)
    nominal = []
    for _ in range(12):  # balls cut from the lattice at random offsets (the beads of a scene), moved at random
        q = p + rng.uniform(-0.5, 0.5, 3) * dx
        ball = q[np.linalg.norm(q, axis=1) <= d / 2]
        rot = random_rotation(rng)
        x = ball @ rot.T + rng.normal(size=3) * 0.01
        nominal.append(an.elongation(x, d, dx=dx))
        assert an.elongation(x, d, dx=dx, reference=ball) == pytest.approx(1.0, abs=1e-9)
        stretch = 1.4
        U = np.diag([stretch, stretch ** -0.5, stretch ** -0.5])
        F = rot @ U
        y = ball @ F.T
        _, e = an.principal_extent(y)
        got = an.elongation(y, d, dx=None, reference=ball)
        assert got == pytest.approx(np.linalg.norm(F.T @ e), rel=1e-9)  # |F^T e|, exactly
        assert got == pytest.approx(stretch, rel=5e-3)  # e lies near the stretch axis
    assert max(nominal) - min(nominal) > 0.03  # what the reference removes
    # too few particles to span a volume: the nominal diameter
    three = ball[:3]
    assert an.elongation(three, d, reference=three) == pytest.approx(an.elongation(three, d))
    plane = ball[np.abs(ball[:, 2] - ball[0, 2]) < 1e-12]  # one lattice layer: a reference with no volume
    assert len(plane) >= 4
    assert an.elongation(plane, d, reference=plane) == pytest.approx(an.elongation(plane, d))
    with pytest.raises(ValueError, match="reference"):
        an.elongation(ball, d, reference=ball[:-1])


def test_centroid():
    x = np.array([[0.0, 0, 0], [1.0, 2.0, 3.0]])
    assert an.centroid(x) == pytest.approx([0.5, 1.0, 1.5])
    assert an.centroid(x, mass=[1.0, 3.0]) == pytest.approx([0.75, 1.5, 2.25])
    with pytest.raises(ValueError):
        an.centroid(np.zeros((0, 3)))


def test_average_damage_and_peak_plastic_strain_per_body():
    n_per = 101
    bodies = [0, 1, 4]
    body = np.repeat(bodies, n_per)
    rng = np.random.default_rng(5)
    perm = rng.permutation(len(body))
    body = body[perm]
    # body b: damage uniform on [0, (b+1)/5] (mean (b+1)/10), plastic strain on [0, 0.1 (b+1)] (peak 0.1 (b+1))
    damage = np.empty(len(body))
    eps = np.empty(len(body))
    for b in bodies:
        sel = body == b
        damage[sel] = np.linspace(0.0, (b + 1) / 5, n_per)
        eps[sel] = rng.permutation(np.linspace(0.0, 0.1 * (b + 1), n_per))
    mean = an.average_damage(damage, body)
    peak = an.peak_plastic_strain(eps, body)
    assert set(mean) == set(bodies) and set(peak) == set(bodies)
    for b in bodies:
        assert mean[b] == pytest.approx((b + 1) / 10, rel=1e-12)
        assert peak[b] == pytest.approx(0.1 * (b + 1), rel=1e-12)
    assert an.average_damage(damage) == pytest.approx(np.mean([(b + 1) / 10 for b in bodies]), rel=1e-12)
    assert an.peak_plastic_strain(eps) == pytest.approx(0.1 * (max(bodies) + 1), rel=1e-12)


# ------------------------------------------------------------------------------------------------
# bead_metrics
# ------------------------------------------------------------------------------------------------


def test_bead_metrics():
    dx = 0.6 * MM
    d = 12.7 * MM
    bead = lattice_sphere(d, dx)
    blocks = [lattice_box((8, 8, 8), dx, (30 * MM, 0, 0)), lattice_box((6, 6, 6), dx, (45 * MM, 0, 0))]
    lone = np.array([[60 * MM, 0.0, 0.0]])  # a single particle: too small for the field, sphere fallback
    debris = np.array([[70 * MM, 0.0, 0.0]])
    x = np.concatenate([bead, *blocks, lone, debris])
    body = np.concatenate([np.zeros(len(bead), dtype=int), np.ones(len(x) - len(bead), dtype=int)])
    damage = np.zeros(len(x))
    damage[-1] = 1.0
    damage[: len(bead)] = 0.25
    eps = np.zeros(len(x))
    eps[len(bead) + 3] = 0.7
    m = an.bead_metrics(x, body, dx, damage=damage, plastic_strain=eps, initial_diameter=d)
    json.dumps(m)  # serialisable

    b0, b1 = m[0], m[1]
    assert b0["fragment_count"] == 1
    assert b0["surface_area"] == pytest.approx(math.pi * d**2, rel=0.03)
    assert b0["surface_volume"] == pytest.approx(math.pi * d**3 / 6, rel=0.02)
    assert b0["volume"] == pytest.approx(len(bead) * dx**3, rel=1e-12)
    assert b0["elongation"] == pytest.approx(1.0, abs=dx / d)
    assert b0["centroid"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert b0["average_damage"] == pytest.approx(0.25)
    assert b0["peak_plastic_strain"] == 0.0

    assert b1["fragment_count"] == 3
    assert b1["debris_particles"] == 1
    assert b1["particles"] == len(x) - len(bead)
    assert b1["fragment_volumes"] == pytest.approx([512 * dx**3, 216 * dx**3, dx**3], rel=1e-12)
    # areas per fragment: each block on its own; the single particle gets its equivalent sphere
    expected = [an.surface_area(blk, dx)[0] for blk in blocks] + [an.equivalent_sphere_area(dx**3)]
    assert b1["fragment_areas"] == pytest.approx(expected, rel=1e-9)
    assert b1["surface_area"] == pytest.approx(sum(expected), rel=1e-9)
    assert b1["sphere_fallback_fragments"] == 1
    for side, area in ((8, expected[0]), (6, expected[1])):
        # rounded cube: between the sphere of the same volume (isoperimetric bound) and the sharp cube
        assert an.equivalent_sphere_area((side * dx) ** 3) < area < 6 * (side * dx) ** 2
    assert b1["average_damage"] == pytest.approx(1.0 / b1["particles"])
    assert b1["peak_plastic_strain"] == pytest.approx(0.7)
    assert b1["plastic_strain_p95"] == 0.0 and b0["plastic_strain_p95"] == 0.0  # one strained particle in 729
    eps[len(bead):] = np.linspace(0.0, 1.0, len(x) - len(bead))
    b1 = an.bead_metrics(x, body, dx, plastic_strain=eps, initial_diameter=d, surface=False)[1]
    assert b1["plastic_strain_p95"] == pytest.approx(0.95, abs=1e-12)  # of an even spread over 0-1


def test_bead_metrics_without_surface_or_optional_arrays():
    dx = 1.0 * MM
    x = lattice_box((4, 4, 4), dx)
    m = an.bead_metrics(x, np.zeros(len(x), dtype=int), dx, surface=False)
    assert m[0]["fragment_count"] == 1
    assert m[0]["surface_area"] is None
    assert m[0]["average_damage"] is None
    assert m[0]["elongation"] is None
    # the principal extent of a cube is at least its side: elongation >= 1 relative to the side
    m2 = an.bead_metrics(x, np.zeros(len(x), dtype=int), dx, surface=False, initial_diameter={0: 4 * dx})
    assert m2[0]["elongation"] >= 1.0 - 1e-12


def test_module_imports_with_numpy_alone():
    """warpgut/analysis.py imports without warp, scipy or trimesh."""
    path = Path(an.__file__)
    code = (
        "import importlib.abc, importlib.util, sys\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('warp', 'scipy', 'trimesh'):\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        f"spec = importlib.util.spec_from_file_location('analysis_alone', {str(path)!r})\n"
        "mod = importlib.util.module_from_spec(spec)\n"
        "sys.modules[spec.name] = mod\n"
        "spec.loader.exec_module(mod)\n"
        "import numpy as np\n"
        "print(mod.elongation(np.array([[0.0, 0, 0], [2.0, 0, 0]]), 1.0))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.strip()) == pytest.approx(2.0)
    assert importlib.util.find_spec("warpgut.analysis") is not None


def test_the_papers_counts_pieces_off_the_bead_each_fully_damaged_particle_one():
    """A 4 x 4 x 4 block with a 2-particle piece 5 dx off it and two fully damaged particles inside: three pieces
    separated from the largest fragment, 4 / 66 of the volume, and the area plus two particle spheres."""
    from warpgut import analysis as an

    dx = 1.0e-3
    g = np.arange(4) * dx
    block = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    piece = np.array([[9 * dx, 0.0, 0.0], [10 * dx, 0.0, 0.0]])
    x = np.concatenate([block, piece])
    damage = np.zeros(len(x))
    damage[[21, 42]] = 1.0  # inside the block: the rest stays one fragment
    m = an.bead_metrics(x, np.zeros(len(x), int), dx, damage=damage, surface=True)[0]
    assert m["fragment_count"] == 2 and m["debris_particles"] == 2
    assert m["detached_fragments"] == 3
    assert m["detached_volume_fraction"] == pytest.approx(4.0 / 66.0)
    assert m["surface_area_with_debris"] == pytest.approx(m["surface_area"] + 2 * an.equivalent_sphere_area(dx**3))
    whole = an.bead_metrics(block, np.zeros(len(block), int), dx, surface=False)[0]
    assert whole["detached_fragments"] == 0 and whole["detached_volume_fraction"] == 0.0
    assert whole["surface_area_with_debris"] is None
