"""A meal scene into a Model (paper §2.3-2.5): the antral wall with its motility, the digesta up to its fill
level, the beads."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from warpgut.stomach.scene import MealScene, check_scene

FLOW_SPEED = 0.1
"""Reference flow speed of the stomach scenes [m/s]: above the TAC's retrograde jet (~70 mm/s) and the wall's
fastest motion (~15 mm/s)."""


def reference_speed(gravity, depth: float) -> float:
    """The speed whose Mach 0.1 sets the digesta's sound speed (paper §2.1.1) [m/s]: max(FLOW_SPEED, sqrt(g H))
    for a column of depth H [m], so that the hydrostatic pressure compresses the liquid by ~1 % only (c = 10
    sqrt(g H), the usual WCSPH choice; with c = 1 m/s the 9 cm column would be compressed by a third)."""
    g = float(np.linalg.norm(gravity))
    return max(FLOW_SPEED, math.sqrt(g * max(depth, 0.0)))


@dataclass
class MealInfo:
    """What the run needs to know of a built meal beside the Model."""

    scene: MealScene
    geometry: object
    """AntrumGeometry."""
    motility: object
    """What moves the wall: AntralMotility, or SampledMeshMotion for time-sampled stomach points (node_positions)."""
    bead_names: list
    bead_bodies: list
    """Body id of each bead in the Model."""
    bead_diameters: list
    """[m]"""
    fluid_count: int
    wall_group: int
    pylorus_point: np.ndarray
    """Centre of the sphincter [m]."""
    pylorus_tangent: np.ndarray
    """Unit centreline tangent at the sphincter, pointing into the duodenum."""


def lattice(mesh_vertices, faces, dx: float, *, below: float | None = None, origin_z: float | None = None,
            device=None):
    """The points of a cubic lattice at spacing dx [m] over a closed mesh's bounding box (at or below z = ``below``
    [m] if given; z levels at origin_z - (k + 1/2) dx) and their signed distances to the mesh [m] (negative
    inside; walls.signed_distances)."""
    from warpgut.walls import signed_distances

    v = np.asarray(mesh_vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    if below is not None:
        hi[2] = min(hi[2], below)
    z0 = hi[2] if origin_z is None else origin_z
    axes = [np.arange(lo[k] + 0.5 * dx, hi[k], dx) for k in (0, 1)]
    axes.append(z0 - (np.arange(int(np.ceil((z0 - lo[2]) / dx))) + 0.5) * dx)
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if below is not None:
        pts = pts[pts[:, 2] <= below + 1e-9]
    return pts, signed_distances(v, faces, pts, device=device)


def lattice_inside(mesh_vertices, faces, dx: float, *, margin: float, **kw) -> np.ndarray:
    """The points of lattice() at least ``margin`` [m] inside the mesh."""
    pts, d = lattice(mesh_vertices, faces, dx, **kw)
    return pts[d <= -margin]


def build_meal(scene: MealScene, *, dx: float | None = None, device=None):
    """The Model of a meal scene and its MealInfo. The scene is checked first (check_scene); the fluid fills the
    lumen of the wall at t = 0 (the default wave train is already under way) up to the fill level, at least dx
    from every wall particle (the penalty's reach r0, where it is idle; they lie dx/2 behind the mesh surface, so
    the liquid fills the lumen to dx/2 from its surface, and stays clear of the closed sphincter's crowded nodes), at hydrostatic density; each bead is the lattice
    points within its sphere (one lattice for both, so no gap or overlap where they meet), compressed by the
    liquid's hydrostatic pressure. The liquid still has to close its lattice gap of up to dx at the wall:
    settle_meal does that before t = 0. A scene without beads builds a liquid-only model (no solid kernels, the fluid's time
    step)."""
    import warp as wp

    import warpgut as wg
    dx = float(dx if dx is not None else scene.dx)
    dev = wp.get_device(device) if device is not None else wp.get_preferred_device()
    check_scene(scene, dx=dx, device=dev)
    geom = scene.geometry()
    mot = scene.wall_driver()

    rest0 = mot.node_positions(0.0)
    depth = scene.fill_level - float(np.min(rest0[:, 2]))
    # the wall's areas keep their rest values (wall_stretch=False): with the stretch the closed sphincter's neck,
    # one or two spacings long at coarse dx, lets liquid in during the settle and shoots it through (docs/stomach.md)
    b = wg.ModelBuilder(dx, gravity=scene.gravity, reference_speed=reference_speed(scene.gravity, depth),
                        wall_stretch=False)
    fluid = b.add_fluid_material(scene.fluid)
    if scene.wall_samples is not None:
        wall_group = b.add_wall_sampled_mesh(geom.mesh, *scene.wall_samples)
    else:
        wall_group = b.add_wall_antrum(geom, mot)
    # one lattice for the liquid and the beads, so that they meet with no gap or overlap (as in the rest case)
    pts, dist = lattice(rest0, geom.mesh.faces, dx, below=scene.fill_level, origin_z=scene.fill_level, device=dev)
    bead_pts, free = [], np.ones(len(pts), bool)
    for bead in scene.beads:
        inside = np.linalg.norm(pts - np.asarray(bead.center), axis=1) < 0.5 * bead.diameter
        bead_pts.append(pts[inside])
        free &= ~inside
    # at least the penalty's reach r0 = dx from every wall particle: where the wall's nodes crowd (the closed
    # sphincter's ring pulled onto the centreline) the distance to the degenerate mesh does not hold them off
    from scipy.spatial import cKDTree

    near_wall, _ = cKDTree(b.moving_wall_positions(0.0)).query(pts, distance_upper_bound=dx)
    pts = pts[free & (dist <= -0.5 * dx) & (near_wall >= dx * (1.0 - 1e-6))]
    rho = b.hydrostatic_density(pts, (0.0, 0.0, scene.fill_level), fluid)
    n_fluid = b.add_fluid_particles(pts, fluid, density=rho)
    mats = {name: b.add_solid_material(m) for name, m in scene.materials.items() if any(x.material == name for x in scene.beads)}
    g = float(np.linalg.norm(scene.gravity))
    g_dir = np.asarray(scene.gravity, np.float64) / g if g > 0 else np.zeros(3)

    def prestressed(material):
        # a bead starts compressed by the liquid's hydrostatic pressure P: rho = rho0 + P / c^2 (eq 6), in balance
        def density(points):
            depth = np.maximum(0.0, (points - np.array([0.0, 0.0, scene.fill_level])) @ g_dir)
            return material.density + scene.fluid.density * g * depth / material.sound_speed**2
        return density

    bodies = [b.add_solid_particles(bp, mats[bead.material], density=prestressed(scene.materials[bead.material])(bp))
              for bead, bp in zip(scene.beads, bead_pts)]
    if scene.beads:
        b.set_contact(scene.contact)
    v = geom.mesh.vertices
    pad = 8.0 * dx
    b.set_bounds(v.min(0) - pad, v.max(0) + pad)
    model = b.finalize(dev)
    cl = geom.centreline
    p_pt, p_t, _ = cl.evaluate(cl.pylorus_s)
    info = MealInfo(scene, geom, mot, [x.name for x in scene.beads], bodies, [x.diameter for x in scene.beads], n_fluid,
                    wall_group, np.asarray(p_pt, np.float64), np.asarray(p_t, np.float64))
    return model, info


def settle_time(dx: float, gravity) -> float:
    """How long settle_meal damps the start [s]: four times the free fall over one spacing, sqrt(2 dx / g)."""
    g = float(np.linalg.norm(gravity))
    return 4.0 * math.sqrt(2.0 * dx / g) if g > 0 else 0.0


def settle_meal(sim, dx: float, gravity) -> float:
    """Let the liquid and beads come to rest in the wall at t = 0 (Simulation.settle over settle_time, velocities
    damped with a quarter of it as relaxation time); the clock then restarts at 0 and the wall is put back at its
    t = 0 place (it moved on during the settling by < 0.1 dx at the default pattern's ~2 mm/s). Returns the
    settling time [s]."""
    t = settle_time(dx, gravity)
    if t > 0:
        sim.settle(t)
        sim.solver.update_walls(0.0, *sim.solver.wall_arrays(sim.state))
    return t
