"""A meal scene into a Model (paper §2.3-2.5): the antral wall with its motility, the digesta up to its fill
level, the beads."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from warpgut.stomach.motility import check_min_gap
from warpgut.stomach.wall import add_antrum_wall
from warpgut.stomach.scene import MealScene, check_scene

FLOW_SPEED = 0.1
"""Reference flow speed of the stomach scenes [m/s]: above the TAC's retrograde jet (~70 mm/s) and the wall's
fastest motion (10 mm/s with the default table)."""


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
    min_gap: float = 0.0
    """The narrowest the run's wall closes [m] (AntralMotility.min_gap; open_to_min_gap)."""
    neck_gap: float = 0.0
    """The narrowest the run's antral rings close [m] (AntralMotility.neck_gap; open_to_min_gap)."""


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


DUODENUM_OVERFILL = 1.02
"""How much more than its lumen the duodenum's liquid starts to fill, compressed (build_meal), so that no void
survives the settle; equalize_duodenum then sets its pressure. With 1.005 the settled duodenum (dx 3 mm) still
drained its pressure within 0.3 s (density 1006.8 -> 1001.7 kg/m^3, its top liquid sinking 0.3 dx); with 1.02 it
holds 1002.2 at 2.5 s (docs/stomach.md §3)."""

KERNEL = "cubic_tc"
"""The smoothing kernel of meal runs (ModelBuilder): the cubic spline with the Thomas & Couchman (1992) gradient. The
plain spline's pairing instability paired 58 % of the stirred liquid in the stomach (dx 3 mm: 1 347 pairs within
dx/2 of 4 609 particles at 2 s), this one 0-6 over the first 3.9 s, at the same cost and, where no pair comes
within 2h/3, with the same results to the last digit (docs/model.md)."""

MIN_GAP = 1.5
"""The narrowest a meal scene's wall closes, in spacings dx (AntralMotility.min_gap). Its wall nodes lie dx/2
behind the mesh surface, so a neck of mesh diameter g holds a particle on its axis (g + dx) / 2 from the nodes all
around, against the penalty's reach r0 = dx: at g = 1 dx exactly at the reach, so that the least jitter puts it
in the penalty of the nodes on a converging cone, whose normals add up along the axis and shoot it through (the
sphincter opened to 1 dx at t = 0 threw its first particles at 8-15 m/s by 0.015 s at dx 4 mm, every scene);
at 1.5 dx it has dx/4 of room all around (that run held). Closed to less, the neck squeezed its liquid between the
walls' penalty until it shot out (dx 3 mm, D 2.6 mm at 7.67 s; docs/stomach.md §3)."""

SOLID_DENSITY_TOLERANCE = 0.25
"""The health check's largest |rho / rho0 - 1| for a bead particle in meal runs (Simulation.solid_density_tolerance;
the liquid keeps 0.1). A plastic bead (yield stress 100 Pa) flows: two of its particles came within 0.1 dx, and when
the pair turned tensile Gray's artificial stress, (W / W(dx))^4 = 23 times its weight at dx there, parted it at
0.26 m/s, one particle's density dipping to 0.86 rho0 and back to 0.98 within 5 ms, the same at half the time step
(EP baseline, dx 2 mm, 5.18 s). The 10 % bound stopped that run there; beyond 25 % a bead is breaking up or blowing
up."""

DUODENUM_MAX_COMPRESSION = 1.05
"""Bound on that start compression (at dx 4 mm the duodenum, ~3 spacings across, would need ~1.4)."""


def duodenal_lumen(mesh_vertices, faces, point, normal) -> float:
    """Volume [m^3] of a closed mesh's lumen beyond the plane through point [m] with normal (toward the part), by
    the divergence theorem over the faces trimesh's slice_faces_plane keeps (the cut adds nothing about a point
    on it)."""
    import trimesh.intersections as ti

    p = np.asarray(point, np.float64)
    v, f = ti.slice_faces_plane(np.asarray(mesh_vertices, np.float64), np.asarray(faces), np.asarray(normal, np.float64), p)[:2]
    a, b, c = (v[f[:, k]] - p for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def onto_offset_surface(mesh_vertices, faces, points, depth: float, device=None) -> np.ndarray:
    """Each point moved along the line from its closest point on the mesh (Warp's mesh query) to ``depth`` [m]
    from that point, on the point's side; a point on the surface (within 1e-3 depth) is returned as NaN."""
    from warpgut.walls import mesh_closest_faces

    v = np.asarray(mesh_vertices, np.float64)
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return pts.copy()
    face, bary = mesh_closest_faces(v, faces, pts, device)
    closest = np.einsum("ij,ijk->ik", bary, v[np.asarray(faces)[face]])
    u = pts - closest
    ln = np.linalg.norm(u, axis=1)
    out = closest + depth * u / np.maximum(ln, 1e-300)[:, None]
    out[ln < 1e-3 * depth] = np.nan
    return out


def lattice_inside(mesh_vertices, faces, dx: float, *, margin: float, **kw) -> np.ndarray:
    """The points of lattice() at least ``margin`` [m] inside the mesh."""
    pts, d = lattice(mesh_vertices, faces, dx, **kw)
    return pts[d <= -margin]


BUILD_STAGES = ("the wall", "the lattice", "the liquid", "the beads", "the model")
"""build_meal's stages, in order, as its ``stage`` callback names them when each begins."""


def _meal_builder(scene: MealScene, rest0, dx: float, kernel: str, wall_spacing: float = 1.0,
                  wall_layers: int | None = None, sort_particles: bool = False):
    """The ModelBuilder of a meal at spacing dx [m] with the scene's gravity [m/s^2], the given smoothing kernel
    and wall sampling (ModelBuilder wall_spacing, mesh_wall_layers) and particle order (sort_particles), its sound
    speed set by reference_speed over the depth from the fill level down to the lowest rest wall node (rest0 [m],
    shape [n, 3]), and the scene's fluid added as its material. Returns (builder, fluid material id)."""
    import warpgut as wg

    depth = scene.fill_level - float(np.min(rest0[:, 2]))
    # the wall's areas keep their rest values (wall_stretch=False): with the stretch the closed sphincter's neck,
    # one or two spacings long at coarse dx, lets liquid in during the settle and shoots it through (docs/stomach.md)
    b = wg.ModelBuilder(dx, gravity=scene.gravity, reference_speed=reference_speed(scene.gravity, depth),
                        wall_stretch=False, kernel=kernel, wall_spacing=wall_spacing, mesh_wall_layers=wall_layers,
                        sort_particles=sort_particles)
    return b, b.add_fluid_material(scene.fluid)


def _meal_lattice(scene: MealScene, geom, rest0, dx: float, device):
    """The lattice of a meal's liquid and beads (lattice() at or below the fill level, z levels from it) in the
    wall mesh geom.mesh at its rest vertices rest0 [m] (shape [n, 3]), with the duodenum's outer points moved
    onto the surface offset by dx/2 [m].

    Returns (pts, dist, p_pt, p_t): the points [m] shape [m, 3], their signed distances to the mesh [m] shape [m]
    (-dx/2 for a moved point; inf for one that could not be moved, its point NaN), the centre of the sphincter
    [m] and the unit centreline tangent there (into the duodenum), shapes [3].
    """
    pts, dist = lattice(rest0, geom.mesh.faces, dx, below=scene.fill_level, origin_z=scene.fill_level, device=device)
    cl = geom.centreline
    p_pt, p_t = (np.asarray(a, np.float64) for a in cl.evaluate(cl.pylorus_s)[:2])
    # the duodenum is full (paper §2.4; it is closed while the sphincter is): its lattice points within dx/2 of the
    # surface (beyond 2 dx of the pylorus section: not into the closed sphincter's neck, where at dx 4 mm they blew the
    # settle up) move onto the surface offset by dx/2, where the liquid rests against the wall, so that its particles
    # fill its lumen (a cubic lattice kept dx/2 inside it leaves ~0.26 dx of the wall's area empty: 26 % of the
    # duodenum at dx 3 mm, 12 % at 1.2 mm, which the opening sphincter filled with a spurious jet)
    shell = ((pts - p_pt) @ p_t > 2.0 * dx) & (dist > -0.5 * dx) & (dist <= 0.0)
    pts[shell] = onto_offset_surface(rest0, geom.mesh.faces, pts[shell], 0.5 * dx, device=device)
    dist[shell] = np.where(np.isfinite(pts[shell, 0]), -0.5 * dx, np.inf)
    return pts, dist, p_pt, p_t


def _bead_points(beads, pts):
    """The lattice points pts [m] (shape [m, 3]) within each bead's sphere (centre [m], diameter [m]) and which
    points no bead holds. Returns (a list of shapes [k, 3], one a bead in order; a bool mask, shape [m])."""
    bead_pts, free = [], np.ones(len(pts), bool)
    for bead in beads:
        inside = np.linalg.norm(pts - np.asarray(bead.center), axis=1) < 0.5 * bead.diameter
        bead_pts.append(pts[inside])
        free &= ~inside
    return bead_pts, free


def _liquid_points(builder, pts, dist, free, dx: float) -> np.ndarray:
    """The lattice points pts [m] (shape [m, 3], signed distances dist [m] to the wall mesh) the liquid fills:
    those ``free`` of the beads at least dx/2 [m] inside the mesh, out of every wall node's penalty reach
    (ModelBuilder.in_penalty_reach of ``builder``), and of any pair closer than dx/2 the one later in the
    lattice's order dropped. Returns their positions [m], shape [k, 3]."""
    # out of every wall node's penalty reach (ModelBuilder.in_penalty_reach), so that no liquid particle starts
    # with a penalty force, at any dx (where the wall's nodes crowd, the closed sphincter's ring pulled onto the
    # centreline, the distance to the degenerate mesh does not hold them off); and no two liquid points closer
    # than dx/2 (the duodenum's moved ones)
    from scipy.spatial import cKDTree

    fill = free & (dist <= -0.5 * dx)
    fill[fill] = ~builder.in_penalty_reach(pts[fill], 0.0)
    ids = np.flatnonzero(fill)
    for i, j in sorted(cKDTree(pts[ids]).query_pairs(0.5 * dx)):
        if fill[ids[i]] and fill[ids[j]]:
            fill[ids[j]] = False
    return pts[fill]


def _liquid_density(builder, fluid: int, scene: MealScene, rest0, faces, pts, p_pt, p_t, dx: float) -> np.ndarray:
    """The start density [kg/m^3] of the liquid particles at pts [m] (shape [k, 3]; material ``fluid`` of
    ``builder``): hydrostatic below the fill level (ModelBuilder.hydrostatic_density), and beyond the pylorus
    section (through p_pt [m] with unit normal p_t) compressed by the closed duodenum's lumen in the wall mesh
    (rest vertices rest0 [m], faces) over its particles' volume dx^3 each, times DUODENUM_OVERFILL and at most
    DUODENUM_MAX_COMPRESSION. Returns the densities, shape [k]."""
    rho = builder.hydrostatic_density(pts, (0.0, 0.0, scene.fill_level), fluid)
    # the closed duodenum starts compressed by the ratio of its lumen to its particles' volume (times
    # DUODENUM_OVERFILL, at most DUODENUM_MAX_COMPRESSION), so that the settle leaves no void in it: a closed lumen
    # of this stiff liquid holds a pressure set by how exactly it is filled; equalize_duodenum then gives it the
    # antrum's hydrostatic pressure
    duo = (pts - p_pt) @ p_t > 0.0
    if np.any(duo):
        fill_ratio = duodenal_lumen(rest0, faces, p_pt, p_t) / (np.count_nonzero(duo) * dx**3)
        rho[duo] *= min(DUODENUM_OVERFILL * fill_ratio, DUODENUM_MAX_COMPRESSION)
    return rho


def _add_beads(builder, scene: MealScene, bead_pts) -> list:
    """Adds the scene's beads to ``builder``: each of scene.beads as the solid particles bead_pts [m] (a list of
    shapes [k, 3], one a bead) of its material, each used material added once, at the density of a bead
    compressed by the liquid's hydrostatic pressure, and the scene's contact where there are beads. Returns the
    body id of each bead."""
    mats = {name: builder.add_solid_material(m) for name, m in scene.materials.items()
            if any(x.material == name for x in scene.beads)}
    g = float(np.linalg.norm(scene.gravity))
    g_dir = np.asarray(scene.gravity, np.float64) / g if g > 0 else np.zeros(3)

    def prestressed(material):
        # a bead starts compressed by the liquid's hydrostatic pressure P: rho = rho0 + P / c^2 (eq 6), in balance
        def density(points):
            depth = np.maximum(0.0, (points - np.array([0.0, 0.0, scene.fill_level])) @ g_dir)
            return material.density + scene.fluid.density * g * depth / material.sound_speed**2
        return density

    bodies = [builder.add_solid_particles(bp, mats[bead.material],
                                          density=prestressed(scene.materials[bead.material])(bp))
              for bead, bp in zip(scene.beads, bead_pts)]
    if scene.beads:
        builder.set_contact(scene.contact)
    return bodies


def build_meal(scene: MealScene, *, dx: float | None = None, device=None, min_gap: float | None = None,
               neck_gap: float | None = None, kernel: str = KERNEL, wall_spacing: float = 1.0,
               wall_layers: int | None = None, sort_particles: bool = True, stage=None):
    """The Model of a meal scene and its MealInfo. The scene is checked first (check_scene); the fluid fills the
    lumen of the wall at t = 0 (the default wave train is already under way) up to the fill level, out of every
    wall node's penalty reach (ModelBuilder.in_penalty_reach: no liquid particle starts with a penalty force; the
    nodes lie dx/2 behind the mesh surface, so the liquid fills the lumen to dx/2 from its surface, and stays clear
    of the closed sphincter's crowded nodes;
    in the closed duodenum the lattice's outer points move onto the surface offset by dx/2, and its liquid starts
    compressed by its lumen over its particles' volume times DUODENUM_OVERFILL, so that it is full), at
    hydrostatic density; each bead is the lattice
    points within its sphere (one lattice for both, so no gap or overlap where they meet), compressed by the
    liquid's hydrostatic pressure. The liquid still has to close its lattice gap of up to dx at the wall:
    settle_meal does that before t = 0. A scene without beads builds a liquid-only model (no solid kernels, the fluid's time
    step). min_gap: the narrowest the run's wall closes [m] (default MIN_GAP dx; 0 closes it as the motility table
    says), kept in the MealInfo: the model is built, filled and settled with the wall as the table has it (the
    sphincter closed at t = 0, so that the duodenum's pressure is held until equalize_duodenum sets it), and
    open_to_min_gap then widens it for the run. neck_gap: the same for every ring but the sphincter's (the TAC's
    neck; default min_gap). kernel: the smoothing kernel (ModelBuilder; default KERNEL). wall_spacing, wall_layers:
    the antral wall's sampling (ModelBuilder wall_spacing and mesh_wall_layers; default: the mesh refined to dx, 3
    layers). sort_particles: the liquid and the wall's nodes in Morton order (ModelBuilder.sort_particles; default,
    as `warpgut run --particle-order cells`), else in the order built.
    stage: called with each of BUILD_STAGES as it begins (a progress bar's hook)."""
    import warp as wp

    def begin(name):
        if stage is not None:
            stage(name)

    dx = float(dx if dx is not None else scene.dx)
    gap = check_min_gap(MIN_GAP * dx if min_gap is None else min_gap)  # before any compute
    neck = gap if neck_gap is None else check_min_gap(neck_gap, "neck_gap")
    dev = wp.get_device(device) if device is not None else wp.get_preferred_device()
    check_scene(scene, dx=dx, device=dev)
    geom = scene.geometry()
    mot = scene.wall_driver()

    rest0 = mot.node_positions(0.0)
    b, fluid = _meal_builder(scene, rest0, dx, kernel, wall_spacing, wall_layers, sort_particles)
    begin("the wall")
    if scene.wall_samples is not None:
        wall_group = b.add_wall_sampled_mesh(geom.mesh, *scene.wall_samples)
    else:
        wall_group = add_antrum_wall(b, geom, mot)
    # one lattice for the liquid and the beads, so that they meet with no gap or overlap (as in the rest case)
    begin("the lattice")
    pts, dist, p_pt, p_t = _meal_lattice(scene, geom, rest0, dx, dev)
    bead_pts, free = _bead_points(scene.beads, pts)
    begin("the liquid")
    pts = _liquid_points(b, pts, dist, free, dx)
    rho = _liquid_density(b, fluid, scene, rest0, geom.mesh.faces, pts, p_pt, p_t, dx)
    n_fluid = b.add_fluid_particles(pts, fluid, density=rho)
    begin("the beads")
    bodies = _add_beads(b, scene, bead_pts)
    v = geom.mesh.vertices
    pad = 8.0 * dx
    b.set_bounds(v.min(0) - pad, v.max(0) + pad)
    begin("the model")
    model = b.finalize(dev)
    info = MealInfo(scene, geom, mot, [x.name for x in scene.beads], bodies, [x.diameter for x in scene.beads], n_fluid,
                    wall_group, p_pt, p_t, gap, neck)
    return model, info


def settle_time(dx: float, gravity) -> float:
    """How long settle_meal damps the start [s]: four times the free fall over one spacing, sqrt(2 dx / g)."""
    g = float(np.linalg.norm(gravity))
    return 4.0 * math.sqrt(2.0 * dx / g) if g > 0 else 0.0


SETTLE_DENSITY_TOLERANCE = 0.3
"""The health check's largest |rho / rho0 - 1| while settle_meal relaxes the start (liquid and beads), where the run
keeps its own bounds: the lattice's start is not a state of the meal. The closed duodenum starts compressed by up
to DUODENUM_MAX_COMPRESSION, as its lumen and the lattice meet, and its first 50 steps went past the liquid's 10 %
at dx 0.7 and 0.65 mm (1.10 rho0; H200, tools/resolution_sweep.py). The settled state is checked against the
run's bounds."""


def settle_meal(sim, dx: float, gravity, info: MealInfo | None = None, *, progress: bool = False) -> float:
    """Let the liquid and beads come to rest in the wall at t = 0 (Simulation.settle over settle_time, velocities
    damped with a quarter of it as relaxation time, the health check's density bounds widened to
    SETTLE_DENSITY_TOLERANCE); the clock then restarts at 0 and the wall is put back at its t = 0 place (it moved
    on during the settling by < 0.1 dx at the default pattern's ~2 mm/s). With the meal's info, the duodenum then
    takes the antrum's hydrostatic pressure (equalize_duodenum). The settled state then passes the simulation's
    own bounds (Simulation.check; InstabilityError otherwise). progress: a bar over the settle (Simulation.settle).
    Returns the settling time [s]."""
    t = settle_time(dx, gravity)
    if t > 0:
        bounds = sim.density_tolerance, sim.solid_density_tolerance
        sim.density_tolerance = max(bounds[0], SETTLE_DENSITY_TOLERANCE)
        sim.solid_density_tolerance = max(sim.solid_tolerance, SETTLE_DENSITY_TOLERANCE)
        try:
            sim.settle(t, progress=progress)
        finally:
            sim.density_tolerance, sim.solid_density_tolerance = bounds
        sim.solver.update_walls(0.0, *sim.solver.wall_arrays(sim.state))
    if info is not None:
        equalize_duodenum(sim, info, dx, gravity)
        sim.solver.reset_rates()  # "pec": the densities changed outside a step
    sim.check()
    return t


def open_to_min_gap(sim, info: MealInfo) -> None:
    """Start the run's wall: the motility from now on closes no ring below info.min_gap and no antral ring below
    info.neck_gap (AntralMotility.min_gap, neck_gap), in the model's ring motion and in info.motility (the output
    mesh and the leak check), and the wall is put at the current time. Call after settle_meal (or a resume): at
    t = 0 it opens the closed sphincter's neck to min_gap, away from the settled liquid, whose pressure
    equalize_duodenum has already balanced across it. Does nothing for gaps of 0 or a wall not moved by the
    motility (time-sampled points are used as authored)."""
    mo = sim.model.wall_ring_motion
    if max(info.min_gap, info.neck_gap) <= 0.0 or mo is None or not hasattr(info.motility, "with_min_gap"):
        return
    if (mo.motility.min_gap, mo.motility.neck_gap) != (info.min_gap, info.neck_gap):
        mo.set_motility(mo.motility.with_min_gap(info.min_gap, info.neck_gap))
        info.motility = info.motility.with_min_gap(info.min_gap, info.neck_gap)
    sim.solver.update_walls(sim.time, *sim.solver.wall_arrays(sim.state))


def equalize_duodenum(sim, info: MealInfo, dx: float, gravity) -> float:
    """Give the liquid beyond the pylorus section (the duodenum, closed while the sphincter is) the hydrostatic
    pressure below the antrum's free surface: each particle's density from the Tait EOS (eq 3) for p = rho0 g
    depth below the highest antral liquid particle + dx/2, its mass scaled to keep its volume m / rho. A closed
    lumen's pressure is set by how exactly it was filled, and this liquid is stiff (rho c^2 = 85 kPa at c = 9.2 m/s:
    0.75 % of volume is 630 Pa, the hydrostatic head across the antrum); the settled duodenum's pressure step shot
    a jet through the opening sphincter. Call before t = 0 (the fluid's mass is then conserved from t = 0).
    Returns the largest relative density change [-]."""
    from warpgut.builder import tait_density

    m = sim.model
    nf = m.fluid_count
    if nf == 0:
        return 0.0
    x = sim.state.particle_x.numpy()[:nf].astype(np.float64)
    duo = (x - info.pylorus_point) @ info.pylorus_tangent > 0.0
    if not np.any(duo) or np.all(duo):
        return 0.0
    g = np.asarray(gravity, np.float64)
    gn = float(np.linalg.norm(g))
    down = g / gn if gn > 0.0 else np.zeros(3)
    level = float(np.min(x[~duo] @ down)) - 0.5 * dx  # the antrum's free surface, along gravity [m]
    mat = m.particle_material.numpy()[:nf]
    rho0, c = m.material_rho0.numpy()[mat], m.material_c.numpy()[mat]
    p = rho0 * gn * np.maximum(0.0, x @ down - level)
    rho_h = tait_density(p, rho0, c)
    rho = sim.state.particle_rho.numpy().copy()
    mass = m.particle_mass.numpy().copy()
    scale = rho_h[duo] / rho[:nf][duo]
    ids = np.flatnonzero(duo)
    rho[ids] = rho_h[duo]
    mass[ids] *= scale
    sim.state.particle_rho.assign(rho.astype(np.float32))
    sim.state.particle_rho_residual.zero_()
    m.particle_mass.assign(mass.astype(np.float32))
    return float(np.max(np.abs(scale - 1.0)))
