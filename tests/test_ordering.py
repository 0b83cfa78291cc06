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


def test_the_devices_morton_keys_are_the_hosts_and_its_radix_sort_their_stable_order():
    """kernels/ordering.py morton_cell_keys against warpgut.ordering.morton_keys (points at cell centres, so that
    float32 and float64 agree on every cell), and Warp's radix sort of the (key, row) pairs against numpy's stable
    argsort; ordering.gather permutes by the sorted rows."""
    import warp as wp

    from warpgut.kernels import ordering as kord
    from warpgut.ordering import morton_keys

    side, lo = 2.0e-3, np.array([-0.03, 0.01, -0.02])
    rng = np.random.default_rng(11)
    cells = rng.integers(0, 40, size=(3000, 3))
    cells[:5] = [[-3, 0, 0], [0, 1100, 2], [1023, 1023, 1023], [0, 0, 0], [0, 0, 0]]  # clamped, the last cell, ties
    pts = lo + (cells + 0.5) * side
    want = morton_keys(pts, lo, side)
    n = len(pts)
    x = wp.array(pts.astype(np.float32), dtype=wp.vec3, device="cpu")
    keys, rows = wp.zeros(2 * n, dtype=wp.int32, device="cpu"), wp.zeros(2 * n, dtype=wp.int32, device="cpu")
    wp.launch(kord.morton_cell_keys, dim=n, inputs=[x, wp.vec3(*lo.tolist()), 1.0 / side], outputs=[keys, rows],
              device="cpu")
    assert np.array_equal(keys.numpy()[:n], want)
    assert want[0] == morton_keys(lo + 0.5 * side, lo, side)[0] == 0  # below the corner: cell 0
    wp.utils.radix_sort_pairs(keys, rows, n)
    order = rows.numpy()[:n]
    assert np.array_equal(order, np.argsort(want, kind="stable"))
    out = wp.zeros(n, dtype=wp.vec3, device="cpu")
    wp.launch(kord.gather, dim=n, inputs=[x, rows[:n]], outputs=[out], device="cpu")
    assert np.array_equal(out.numpy(), pts.astype(np.float32)[order])


def test_a_liquid_sorted_at_its_rebuilds_is_the_same_liquid_moving_the_same_way():
    """SolverWCSPH.sort_liquid on the tank of tools/bench.py built in the order added: the forced rebuild's sort is
    a permutation of every liquid row (the state, the model's masses and materials, read by particle id, bitwise
    as before; the rows in key order), and 30 steps later the sorted tank's particles, by id, are where the unsorted
    tank's are (to 1e-4 dx: float32 sums in another order)."""
    from warpgut.ordering import by_id, morton_cell_side, morton_keys

    bench = load_tool("bench")
    dx = 1.0e-3
    sims = [wg.Simulation(bench.build(1500, dx, "cpu", sort_particles=False), check_interval=0) for _ in range(2)]
    for s in sims:
        s.run(steps=2)
    sim = sims[1]
    m, solver = sim.model, sim.solver
    nf = m.fluid_count
    before = {k: v.copy() for k, v in sim.state.numpy().items()  # copies: on the CPU numpy() is a view
              if isinstance(v, np.ndarray) and len(v) == m.particle_count}
    mass0, mat0 = m.particle_mass.numpy().copy(), m.particle_material.numpy().copy()
    solver.sort_liquid = True
    assert solver.update_neighbors(sim.state, force=True) and solver.sorts == 1
    ids = sim.state.particle_id.numpy()
    assert sorted(ids[:nf]) == list(range(nf)) and np.array_equal(ids[nf:], np.arange(nf, m.particle_count))
    assert not np.array_equal(ids, np.arange(m.particle_count))
    after = sim.state.numpy()
    for k, v in before.items():
        if k != "particle_id":
            assert np.array_equal(by_id(after[k], ids), v), k
    assert np.array_equal(by_id(m.particle_mass.numpy(), ids), mass0)
    assert np.array_equal(by_id(m.particle_material.numpy(), ids), mat0)
    lo = np.asarray(m.bounds_lo)
    side = morton_cell_side(m.h, float(np.max(np.asarray(m.bounds_hi) - lo)))
    assert np.all(np.diff(morton_keys(after["particle_x"][:nf].astype(np.float64), lo, side)) >= 0)
    for s in sims:
        s.run(steps=30)
    x = [by_id(s.state.particle_x.numpy(), s.state.particle_id.numpy()) for s in sims]
    assert np.max(np.abs(x[1] - x[0])) < 1e-4 * dx
    assert np.max(np.abs(x[0] - sims[0].model.particle_q0)) > 1e-3 * dx  # they moved (settling in the tank)
    assert np.array_equal(sims[0].state.particle_id.numpy(), np.arange(m.particle_count))  # unsorted: in order


def test_a_sorted_run_writes_its_outputs_in_id_order_and_resumes_bitwise(tmp_path, eb_scene):
    """`--particle-order sorted` on the tiny EB scene: its snapshots hold the particles in id order (the rows of
    the "cells" run, to 1e-4 dx), its checkpoint the sorted rows with their ids, and a run stopped at its first
    checkpoint and resumed ends bitwise where the unbroken run does."""
    import h5py
    from conftest import TINY_DX

    from warpgut.stomach.run import run_meal

    kw = {"device": "cpu", "output_interval": 0.002, "settle": False, "progress": False, "density_tolerance": 0.2,
          "log": lambda *a: None}
    cells = run_meal(eb_scene, out=str(tmp_path / "cells"), end_time=0.004, **kw)["outputs"]["hdf5"]
    full = run_meal(eb_scene, out=str(tmp_path / "full"), end_time=0.004, particle_order="sorted",
                    **kw)["outputs"]["hdf5"]
    run_meal(eb_scene, out=str(tmp_path / "cut"), end_time=0.002, particle_order="sorted", **kw)
    cut = run_meal(eb_scene, out=str(tmp_path / "cut"), end_time=0.004, resume=True, **kw)["outputs"]["hdf5"]
    with h5py.File(cells, "r") as c, h5py.File(full, "r") as a, h5py.File(cut, "r") as b:
        assert a.attrs["particle_order"] == b.attrs["particle_order"] == "sorted"
        ids = a["checkpoint/particle_id"][()]
        assert not np.array_equal(ids, np.arange(len(ids)))  # sorted away from the build's order
        for k in a["checkpoint"]:
            assert np.array_equal(a["checkpoint"][k][()], b["checkpoint"][k][()]), k
        last = sorted(a["snapshots"], key=float)[-1]
        assert last == sorted(c["snapshots"], key=float)[-1]
        np.testing.assert_allclose(a["snapshots"][last]["x"][()], c["snapshots"][last]["x"][()], rtol=0,
                                   atol=1e-4 * TINY_DX)
        assert np.array_equal(a["snapshots"][last]["body"][()], c["snapshots"][last]["body"][()])
