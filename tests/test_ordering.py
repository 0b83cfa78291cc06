"""Particle orderings (warpgut.ordering, ModelBuilder sort_particles): a Morton order puts neighbours near in
memory and changes nothing but the order: the same particles, the same wall, the same motion."""

import numpy as np
import pytest
from _tools import load_tool

import warpgut as wg
from warpgut.ordering import morton_order


def _rows(a):
    """The rows of a [n, k] in lexicographic order (to compare two orderings of one set)."""
    a = np.asarray(a)
    return a[np.lexsort(a.T[::-1])]


def test_morton_order_is_a_stable_permutation_that_puts_neighbours_next_to_each_other():
    g = np.stack(np.meshgrid(*[np.arange(24)] * 3, indexing="ij"), -1).reshape(-1, 3) * 1.0e-3
    perm = np.random.default_rng(3).permutation(len(g))
    pts = g[perm]
    order = morton_order(pts, 1.0e-3)
    assert np.array_equal(np.sort(order), np.arange(len(pts)))
    step = np.linalg.norm(np.diff(pts[order], axis=0), axis=1)
    assert np.median(step) == pytest.approx(1.0e-3)  # a lattice neighbour, where the shuffled order jumps ~12 mm
    assert np.median(np.linalg.norm(np.diff(pts, axis=0), axis=1)) > 8.0e-3
    # one cell for all: the order kept (stable)
    assert np.array_equal(morton_order(pts[:100] * 1e-6, 1.0), np.arange(100))
    assert len(morton_order(np.zeros((0, 3)), 1.0)) == 0


def test_order_locality_counts_the_index_gaps_of_neighbour_pairs():
    """tools/order_locality.py: a row of points 1 mm apart, pairs within 1.5 mm: every gap 1 in order; reversed
    the same; in a shuffled order the gaps of the same pairs."""
    tool = load_tool("order_locality")
    row = np.stack([np.arange(1000) * 1.0e-3, np.zeros(1000), np.zeros(1000)], -1)
    got = tool.locality(row, 1.5e-3)
    assert got == {"pairs": 999, "median_gap": 1.0, "within_32": 1.0, "within_256": 1.0}
    assert tool.locality(row[::-1], 1.5e-3) == got
    perm = np.random.default_rng(5).permutation(1000)
    shuffled = tool.locality(row[perm], 1.5e-3)
    inv = np.argsort(perm)  # the index of point k in the shuffled order
    gaps = np.abs(inv[1:] - inv[:-1])
    assert shuffled == {"pairs": 999, "median_gap": float(np.median(gaps)), "within_32": float(np.mean(gaps < 32)),
                        "within_256": float(np.mean(gaps < 256))}
    assert shuffled["median_gap"] > 200


def test_a_mesh_wall_sampled_in_morton_order_is_the_same_wall():
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    dx = 1.0e-3
    plain = wg.sample_mesh(mesh, dx, fluid_side="inside", layers=2)
    tidy = wg.sample_mesh(mesh, dx, fluid_side="inside", layers=2, sort_nodes=True)
    cols = lambda s: np.column_stack([s.points, s.normals, s.areas, s.volumes, s.depths])
    np.testing.assert_allclose(_rows(cols(tidy)), _rows(cols(plain)), rtol=0, atol=1e-15)
    # the faces are the same triangles of the same points, and the layers follow their surface node
    tri = lambda s: _rows(np.sort(s.points[s.faces].reshape(len(s.faces), 9), axis=1))
    np.testing.assert_allclose(tri(tidy), tri(plain), rtol=0, atol=1e-15)
    n = len(tidy.faces) and tidy.faces.max() + 1
    np.testing.assert_allclose(tidy.points[n:] - tidy.points[:n], -dx * tidy.normals[:n], atol=1e-12)
    step = lambda s: np.median(np.linalg.norm(np.diff(s.points[:n], axis=0), axis=1))
    assert step(tidy) <= dx  # the next node a neighbour (0.78 dx here; trimesh's order 1.6 dx)


def test_a_tank_built_in_morton_order_moves_as_the_one_in_the_order_added():
    """The same tank (tools/bench.py build: a hydrostatic block in five walls) with and without sort_particles,
    30 steps on the CPU: the same particles end at the same places (to 1e-4 dx: float32 sums in another order)."""
    bench = load_tool("bench")
    dx = 1.0e-3
    sims = [wg.Simulation(bench.build(1500, dx, "cpu", sort_particles=s), check_interval=0) for s in (False, True)]
    q0 = [s.model.particle_q0 for s in sims]
    idx = [np.lexsort(q.T[::-1]) for q in q0]  # each model's rows in one (lexicographic) order
    assert not np.array_equal(q0[0], q0[1]) and np.array_equal(q0[0][idx[0]], q0[1][idx[1]])
    for s in sims:
        s.run(steps=30)
    x = [s.state.particle_x.numpy()[i] for s, i in zip(sims, idx)]
    assert np.max(np.abs(x[1] - x[0])) < 1e-4 * dx
    assert np.max(np.abs(x[0] - q0[0][idx[0]])) > 1e-3 * dx  # they moved (settling in the tank)


def test_a_run_is_in_morton_order_and_its_resume_keeps_its_order(tmp_path):
    """`warpgut run --particle-order`: cells for a new run, the run's for a resume (another refused), and a run
    written before the setting existed (its checkpoint does not name it) resumes in the order built."""
    import json

    import h5py
    from conftest import TINY_DX

    from warpgut.errors import InputError
    from warpgut.stomach.author import paper_scene
    from warpgut.stomach.run import RunConfig, run_meal

    scene = paper_scene("liquid_only", dx=TINY_DX)
    kw = {"device": "cpu", "output_interval": 0.002, "settle": False, "progress": False, "density_tolerance": 0.2,
          "log": lambda *a: None}
    new = run_meal(scene, out=str(tmp_path / "new"), end_time=0.002, **kw)["outputs"]["hdf5"]
    old = run_meal(scene, out=str(tmp_path / "old"), end_time=0.002, particle_order="added", **kw)["outputs"]["hdf5"]
    with h5py.File(new, "r") as f, h5py.File(old, "r") as g:
        assert f.attrs["particle_order"] == "cells" and g.attrs["particle_order"] == "added"
        xn, xo = f["checkpoint/particle_x"][()], g["checkpoint/particle_x"][()]
        assert xn.shape == xo.shape and not np.array_equal(xn, xo)
        # the same particles, in another order (after one output's motion: to float32 sums in another order)
        key = lambda x: x[np.lexsort(np.round(x / (0.01 * TINY_DX)).T[::-1])]
        np.testing.assert_allclose(key(xn), key(xo), rtol=0, atol=1e-4 * TINY_DX)
    with pytest.raises(InputError, match="particle_order 'cells' and the resume asks for 'added'"):
        run_meal(scene, out=str(tmp_path / "new"), end_time=0.004, resume=True, particle_order="added", **kw)
    again = run_meal(scene, out=str(tmp_path / "new"), end_time=0.004, resume=True, **kw)["outputs"]["hdf5"]
    with h5py.File(again, "r") as f:
        assert f.attrs["particle_order"] == "cells" and f["checkpoint"].attrs["time"] >= 0.004 - 1e-9
    # the old run, as one written before the setting: its checkpoint without it
    with h5py.File(old, "r+") as g:
        extra = json.loads(g["checkpoint"].attrs["extra"])
        del extra["particle_order"]
        g["checkpoint"].attrs["extra"] = json.dumps(extra)
    resumed = run_meal(scene, out=str(tmp_path / "old"), end_time=0.004, resume=True, **kw)["outputs"]["hdf5"]
    with h5py.File(resumed, "r") as g:
        assert g.attrs["particle_order"] == "added" and g["checkpoint"].attrs["time"] >= 0.004 - 1e-9
    with pytest.raises(InputError, match="--particle-order"):
        RunConfig(particle_order="morton").check()
