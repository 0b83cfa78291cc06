"""A wall mesh driven by time-sampled vertex positions (walls.SampledMeshMotion, kernels/walls.py
sampled_mesh_wall_motion): wall particles follow the interpolated triangles exactly for a uniform scaling (with
the scaling's velocity); under a rotation the normals turn with the triangles and the layers behind the surface
move with their surface point (as the ring rig moves them)."""

import math

import numpy as np
import pytest
import warp as wp

import warpgut as wg

DX = 2.0e-3


def _model(device, points, times=(0.0, 1.0), builder=False):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    b = wg.ModelBuilder(DX, gravity=(0.0, 0.0, 0.0), reference_speed=0.1)
    fluid = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.01))
    b.add_fluid_block((-0.005, -0.005, -0.005), (0.005, 0.005, 0.005), fluid)
    b.add_wall_sampled_mesh(mesh, times, points(mesh.vertices))
    model = b.finalize(device)
    return (mesh, model, wg.SolverWCSPH(model)) + ((b,) if builder else ())


def _surface(model):
    """The surface point of each wall particle (its embedding in the rest mesh) and its depth behind it [m]."""
    faces, bary, depth = model.wall_sampled_motion.embedding
    rest = model.wall_sampled_motion.rest_mesh.vertices
    return np.einsum("nk,nkd->nd", bary, rest[faces]), depth


def _walls(model, solver, t):
    x = wp.zeros(model.wall_count, dtype=wp.vec3, device=model.device)
    v = wp.zeros(model.wall_count, dtype=wp.vec3, device=model.device)
    n = wp.clone(model.wall_normal)
    solver.update_walls(t, x, v, n, wp.clone(model.wall_area), wp.clone(model.wall_volume))
    return x.numpy().astype(np.float64), v.numpy().astype(np.float64), n.numpy().astype(np.float64)


def test_uniform_scaling_moves_the_particles_with_the_surface(device):
    _, model, solver = _model(device, lambda v: np.stack([v, 0.9 * v]))
    surface, _ = _surface(model)
    rest = model.wall_rest_x.numpy().astype(np.float64)
    n0 = model.wall_normal.numpy().astype(np.float64)
    x, v, n = _walls(model, solver, 0.5)
    assert np.abs(x - (rest - 0.05 * surface)).max() < 2e-7  # the surface point scaled, the layers with it
    assert np.abs(v - (-0.1 * surface)).max() < 2e-6  # d/dt of (1 - 0.1 t) x_surface [m/s]
    assert np.all(np.sum(n * n0, axis=1) > 0.999)  # the nodes shift alike: the normals stay (to the layers' offset)
    # before the first sample and after the last the wall holds still
    x_end, v_end, _ = _walls(model, solver, 2.0)
    assert np.abs(x_end - (rest - 0.1 * surface)).max() < 2e-7 and np.abs(v_end).max() == 0.0


def test_rotation_turns_the_normals_and_carries_the_layers(device):
    a = math.radians(30.0)
    R = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    _, model, solver, builder = _model(device, lambda v: np.stack([v, v @ R.T]), builder=True)
    surface, _ = _surface(model)
    n0 = model.wall_normal.numpy().astype(np.float64)
    x, _, n = _walls(model, solver, 1.0)
    assert np.abs(n - n0 @ R.T).max() < 1e-4
    rest = model.wall_rest_x.numpy().astype(np.float64)
    assert np.abs(x - (rest + surface @ R.T - surface)).max() < 1e-6
    # the builder's host positions (moved triangles' normals) are the device's under a rigid turn, to float32
    assert np.abs(builder.moving_wall_positions(1.0) - x).max() < 1e-6
    assert np.abs(builder.moving_wall_positions(0.0) - rest).max() < 1e-6


def test_bad_samples_are_refused(device):
    with pytest.raises(wg.InputError, match="increasing"):
        _model(device, lambda v: np.stack([v, v]), times=(1.0, 1.0))
    with pytest.raises(wg.InputError, match="shape"):
        _model(device, lambda v: np.stack([v[:-1], v[:-1]]))
