"""Walls: prescribed motions, and wall particles sampled from triangle meshes or lattices (paper §2.1.6).

Wall particles sit on the mesh nodes (remeshed so that no edge is longer than dx); each carries the
normal pointing into the fluid, the area it represents on the surface and, for extra layers
behind the surface, a volume for the no-slip viscous term. trimesh is imported inside the functions
that need it, so the solver runs with warp and numpy alone.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from warpgut.errors import InputError
from warpgut.ordering import morton_order


class WallMotion:
    """Base of the prescribed wall motions evaluated on the device (kernels/walls.py)."""

    kind: int = 0

    def params(self) -> list[float]:
        """The motion's parameter row (at most 8 values)."""
        return []

    def max_displacement(self, end_time: float) -> float:
        """Upper bound of the displacement [m] of any node up to end_time [s]."""
        return 0.0

    def max_speed(self) -> float:
        """Upper bound of the wall speed [m/s]."""
        return 0.0

    def positions(self, samples: WallSamples, t: float) -> np.ndarray:
        """Host positions [m] at time t [s] of the wall particles ``samples`` this motion moves, shape [n, 3]."""
        raise InputError(f"{type(self).__name__}: no host positions (the device moves this wall)")


class StaticMotion(WallMotion):
    """A wall that does not move."""

    kind = 0


@dataclass
class LinearMotion(WallMotion):
    """Translation at constant velocity [m/s] between start and stop times [s]."""

    velocity: tuple[float, float, float]
    start: float = 0.0
    stop: float = math.inf
    kind: int = field(default=1, init=False)

    def params(self):
        stop = self.stop if math.isfinite(self.stop) else 3.0e38
        return [*map(float, self.velocity), float(self.start), float(stop)]

    def max_displacement(self, end_time):
        return float(np.linalg.norm(self.velocity)) * max(0.0, min(self.stop, end_time) - self.start)

    def max_speed(self):
        return float(np.linalg.norm(self.velocity))


@dataclass
class OscillatingMotion(WallMotion):
    """x = x0 + a (sin(2 pi f t + phase) - sin(phase)): amplitude vector a [m], frequency f [Hz]."""

    amplitude: tuple[float, float, float]
    frequency: float
    phase: float = 0.0
    kind: int = field(default=2, init=False)

    def params(self):
        return [*map(float, self.amplitude), 2.0 * math.pi * float(self.frequency), float(self.phase)]

    def max_displacement(self, end_time):
        return 2.0 * float(np.linalg.norm(self.amplitude))

    def max_speed(self):
        return 2.0 * math.pi * self.frequency * float(np.linalg.norm(self.amplitude))


@dataclass
class PeristalticMotion(WallMotion):
    """A tube along x about (y0, z0) whose surface radius carries a travelling sine wave,
    h = a (1 + phi sin(2 pi (x - c t) / wavelength)) (Shapiro, Jaffrin & Weinberg 1969): mean radius a [m], occlusion
    ratio phi [-], wavelength [m], wave speed c [m/s].

    travelling=False: each particle keeps its rest x, direction about the axis and depth behind the surface and
    moves radially (the wall's material points; rings laid at radius a stretch to (1 + phi) a and bunch at the
    throat). travelling=True: the particles ride with the wave (x advances at c, wrapped into the period
    [x_lo, x_lo + wavelength)), so a wall sampled evenly on the surface at t = 0 (wave_frame_tube_wall) stays even,
    and each carries the velocity of the wall material where it is, dh/dt e_r. The particles' rest positions must
    not lie on the axis."""

    radius: float
    occlusion: float
    wavelength: float
    speed: float
    axis_yz: tuple[float, float] = (0.0, 0.0)
    travelling: bool = False
    x_lo: float = 0.0
    kind: int = field(default=5, init=False)

    def __post_init__(self):
        if not (self.radius > 0 and self.wavelength > 0 and 0.0 <= self.occlusion < 1.0):
            raise InputError(f"peristaltic wall: radius and wavelength must be positive and 0 <= occlusion < 1, got "
                             f"{self.radius}, {self.wavelength}, {self.occlusion}")
        if self.travelling:
            self.kind = 6

    def params(self):
        base = [float(self.radius), float(self.occlusion), 2.0 * math.pi / float(self.wavelength), float(self.speed),
                *map(float, self.axis_yz)]
        return base + [float(self.x_lo)] if self.travelling else base

    def max_displacement(self, end_time):
        return 2.0 * self.radius * self.occlusion + (float(self.wavelength) if self.travelling else 0.0)

    def max_speed(self):
        return self.radius * self.occlusion * 2.0 * math.pi / self.wavelength * abs(self.speed)


class RingMotion(WallMotion):
    """A wall rigged to the antral rings and moved by an AntralMotility (paper §2.2.2-2.2.3).

    The device's prescribed_wall_motion leaves the group at rest (kind MOTION_RING); the solver then launches
    kernels/walls.py ring_rigged_wall_motion with the ring contractions and rates from ring_state(t).

    motility: warpgut.stomach.AntralMotility; rig: the warpgut.stomach.NodeRig of the wall particles (default the
    motility's own rig). The bounds are those of the motility applied to this rig.
    rate_dt: half-width [s] of the central difference that gives the contraction rates.
    table_step: ring_state interpolates linearly in a table of states at this spacing [s], filled
    ``TABLE_ROWS`` times at a time in one vectorised evaluation (0: evaluate the motility at every call; the
    table differs from it by ~(table_step^2 / 8) |c''|, at the default 1e-5 s below 1e-6 in c and, at the
    few instants where a rate changes sharply, up to ~0.5 % of the peak rate; it saves ~0.3 ms of host
    time per step).
    """

    kind = 3
    TABLE_ROWS = 2048

    def __init__(self, motility, rig=None, *, rate_dt: float = 1.0e-4, table_step: float = 1.0e-5):
        if not (hasattr(motility, "extended_contraction") and hasattr(motility, "geometry")):
            raise InputError(f"RingMotion needs an AntralMotility, got {type(motility).__name__}")
        if not float(rate_dt) > 0.0:
            raise InputError(f"rate_dt must be positive, got {rate_dt!r}")
        if not float(table_step) >= 0.0:
            raise InputError(f"table_step must be >= 0, got {table_step!r}")
        if rig is not None and rig is not motility.rig:
            # the same wave pattern, bounded over this rig's points
            motility = type(motility)(motility.geometry, motility.table, rig=rig, min_gap=motility.min_gap,
                                      neck_gap=motility.neck_gap)
        self.motility = motility
        self.rig = motility.rig
        self.rate_dt = float(rate_dt)
        self.table_step = float(table_step)
        self._table = None  # (first row index, c rows, rate rows, serial)
        self._serial = -1
        self._max_speed: float | None = None

    def set_motility(self, motility) -> None:
        """Move the wall by another AntralMotility of the same geometry and rig from now on (e.g. one with a
        min_gap: stomach.meal.open_to_min_gap); the next ring_table is refilled under a new serial."""
        if motility.geometry is not self.motility.geometry or motility.rig is not self.rig:
            raise InputError("set_motility needs a motility of the same geometry and rig")
        self.motility = motility
        self._table = None
        self._max_speed = None

    @property
    def ring_count(self) -> int:
        """Length of the extended ring arrays: the R rings and a fixed virtual ring at each end."""
        return int(self.motility.geometry.ring_count) + 2

    def _exact_states(self, times):
        dt = self.rate_dt
        c = self.motility.extended_contraction(np.concatenate([times, times - dt, times + dt]))
        n = len(times)
        return c[:n], (c[2 * n:] - c[n:2 * n]) / (2.0 * dt)

    def ring_table(self, t: float):
        """The table of ring states that holds time t [s] and where t lies in it: (row k, weight w, c rows, rate
        rows, serial). Rows of shape [TABLE_ROWS, R + 2] sit at whole multiples of table_step, so the state at t
        is (1 - w) row k + w row k + 1 whichever table holds t (a resumed run interpolates exactly as the
        uninterrupted one did); serial changes whenever the table is refilled (the solver then uploads it once
        and interpolates on the device). Needs table_step > 0."""
        h, rows = self.table_step, self.TABLE_ROWS
        g = float(t) / h
        kg = math.floor(g)
        if self._table is None or not (self._table[0] <= kg <= self._table[0] + rows - 2):
            base = kg - 4  # a few rows behind, for a stage time that steps back (a restart)
            self._serial += 1
            self._table = (base, *self._exact_states(h * (base + np.arange(rows))), self._serial)
        base, c, rate, serial = self._table
        return kg - base, g - kg, c, rate, serial

    def ring_state(self, t: float):
        """(c, dc/dt) at time t [s]: extended ring contraction fractions [-] and their rates [1/s] (central
        difference over +-rate_dt), float64 numpy arrays of shape [R + 2] (NodeRig numbering)."""
        t = float(t)
        if self.table_step <= 0.0:
            c, rate = self._exact_states(np.array([t]))
            return c[0], rate[0]
        k, w, c, rate, _ = self.ring_table(t)
        return (1.0 - w) * c[k] + w * c[k + 1], (1.0 - w) * rate[k] + w * rate[k + 1]

    def positions(self, samples: WallSamples, t: float) -> np.ndarray:
        """Host positions [m] of the rigged wall particles (the rig's, made from ``samples``) at time t [s], shape
        [n, 3] (the device's ring_rigged_wall_motion, evaluated in float64 without the ring table)."""
        return self.motility.node_positions(float(t))

    def max_displacement(self, end_time):
        return self.motility.max_displacement(end_time)

    def max_speed(self):
        if self._max_speed is None:
            self._max_speed = self.motility.max_speed()
        return self._max_speed


class SampledMeshMotion(WallMotion):
    """A wall mesh driven by vertex positions given at sample times (a scene's time-sampled stomach points):
    between samples the vertices move linearly; before the first and after the last they hold still.

    times [s], shape [K >= 2], increasing; points [m], shape [K, V, 3], the vertices of ``rest_mesh`` (a trimesh,
    the rest shape, whose wall particles the builder embeds in its triangles). The device's
    prescribed_wall_motion leaves the group at rest (kind MOTION_SAMPLED); the solver launches
    kernels/walls.py sampled_mesh_wall_motion with the bracketing samples.
    """

    kind = 4

    def __init__(self, rest_mesh, times, points):
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        p = np.asarray(points, dtype=np.float64)
        nv = len(rest_mesh.vertices)
        if len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise InputError(f"sampled wall: need >= 2 increasing finite sample times, got {t.tolist()[:6]}")
        if p.shape != (len(t), nv, 3) or not np.all(np.isfinite(p)):
            raise InputError(f"sampled wall: points must have shape [{len(t)}, {nv}, 3] and be finite, got {p.shape}")
        self.rest_mesh = rest_mesh
        self.times, self.points = t, p
        self.embedding = None
        """(face vertex ids [n, 3], barycentric [n, 3], depth [n]) of the wall particles, set by the builder."""

    def bracket(self, t: float):
        """(k, alpha, inv_dt): samples k and k + 1 bracket t [s], alpha of the way [-], 1 / (t_k+1 - t_k) [1/s]
        (0 before the first or after the last sample, where the wall holds still)."""
        ts = self.times
        if t <= ts[0]:
            return 0, 0.0, 0.0
        if t >= ts[-1]:
            return len(ts) - 2, 1.0, 0.0
        k = int(np.searchsorted(ts, t, side="right") - 1)
        return k, float((t - ts[k]) / (ts[k + 1] - ts[k])), float(1.0 / (ts[k + 1] - ts[k]))

    def node_positions(self, t: float) -> np.ndarray:
        """The mesh vertices at time t [s], shape [V, 3] [m]."""
        k, a, _ = self.bracket(float(t))
        return (1.0 - a) * self.points[k] + a * self.points[k + 1]

    def positions(self, samples: WallSamples, t: float) -> np.ndarray:
        """Host positions [m] at time t [s] of the embedded wall particles (shape [n, 3]): each one moved by the
        displacement of its surface point in its triangle, as the device's sampled_mesh_wall_motion moves it."""
        if self.embedding is None:
            raise InputError("sampled wall: positions() needs the embedding (the builder's embed) first")
        tri, bary, _ = self.embedding
        moved = self.node_positions(t)[tri] - self.rest_mesh.vertices[tri]
        return samples.points + np.einsum("ij,ijk->ik", bary, moved)

    def embed(self, samples: WallSamples):
        """Embed wall particles sampled from rest_mesh (embed_in_mesh); kept in self.embedding."""
        self.embedding = embed_in_mesh(self.rest_mesh, samples)
        return self.embedding

    def max_displacement(self, end_time):
        return float(np.max(np.linalg.norm(self.points - self.rest_mesh.vertices[None], axis=2)))

    def max_speed(self):
        v = np.diff(self.points, axis=0) / np.diff(self.times)[:, None, None]
        return float(np.max(np.linalg.norm(v, axis=2)))


def warp_mesh(vertices, faces, device=None):
    """(wp.Mesh of the triangles faces [F, 3] over vertices [V, 3] [m], its device; default the preferred one)."""
    import warp as wp

    dev = wp.get_device(device) if device is not None else wp.get_preferred_device()
    mesh = wp.Mesh(points=wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3, device=dev),
                   indices=wp.array(np.asarray(faces, np.int32).ravel(), dtype=wp.int32, device=dev))
    return mesh, dev


def signed_distances(vertices, faces, points, *, max_dist: float | None = None, device=None) -> np.ndarray:
    """Signed distance [m] of each point to the closed mesh (faces over vertices): negative inside
    (kernels/geometry.py mesh_signed_distance); +max_dist beyond max_dist [m] (default: the mesh's extent)."""
    import warp as wp

    from warpgut.kernels import geometry as gk

    mesh, dev = warp_mesh(vertices, faces, device)
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    if max_dist is None:
        max_dist = float(np.ptp(np.asarray(vertices, np.float64), 0).max())
    d = wp.zeros(len(pts), dtype=float, device=dev)
    if len(pts):
        wp.launch(gk.mesh_signed_distance, dim=len(pts), inputs=[mesh.id, wp.array(pts, dtype=wp.vec3, device=dev),
                  float(max_dist)], outputs=[d], device=dev)
    return d.numpy()


def mesh_closest_faces(vertices, faces, points, device=None) -> tuple:
    """(face id [n] int32, barycentric coordinates [n, 3] float64) of the triangle of the mesh (faces over vertices
    [m]) nearest each point, by Warp's mesh query (kernels/geometry.py mesh_closest_point) within the mesh's
    extent; face -1 where none was found."""
    import warp as wp

    from warpgut.kernels import geometry as gk

    v = np.asarray(vertices, np.float64)
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    wm, dev = warp_mesh(v, faces, device)
    face = wp.zeros(len(pts), dtype=wp.int32, device=dev)
    bary = wp.zeros(len(pts), dtype=wp.vec3, device=dev)
    if len(pts):
        wp.launch(gk.mesh_closest_point, dim=len(pts), inputs=[wm.id, wp.array(pts, dtype=wp.vec3, device=dev),
                  float(np.ptp(v, 0).max())], outputs=[face, bary], device=dev)
    return face.numpy(), bary.numpy().astype(np.float64)


def embed_in_mesh(mesh, samples, device=None) -> tuple:
    """(face vertex ids [n, 3] int32, barycentric coordinates [n, 3], depths [n] [m]) of wall particles sampled
    from a mesh: the triangle of the mesh nearest each particle's surface point (points + depths * normals), by
    Warp's mesh query on ``device`` (default: the preferred one)."""
    surface = samples.points + samples.depths[:, None] * samples.normals
    tri, bary = mesh_closest_faces(mesh.vertices, mesh.faces, surface, device)
    if np.any(tri < 0):
        raise InputError("wall mesh: some wall particles found no triangle to embed in")
    return np.asarray(mesh.faces, np.int32)[tri], bary, np.asarray(samples.depths, np.float64)


@dataclass
class WallSamples:
    """Wall particles before they join a model."""

    points: np.ndarray
    """Positions [m], shape [n, 3]."""
    normals: np.ndarray
    """Unit normals pointing into the fluid, shape [n, 3]."""
    areas: np.ndarray
    """Surface area represented by each node [m^2] (0 for layers behind the surface), shape [n]."""
    volumes: np.ndarray
    """Volume represented by each particle for the viscous term [m^3], shape [n]."""
    depths: np.ndarray
    """Distance of each particle behind the wall surface [m] (Morris et al. 1997 no-slip), shape [n]."""
    faces: np.ndarray | None = None
    """Triangles [F, 3] over the first layer's particles (the refined mesh whose nodes they are; layers are stored
    one after the other), or None for samples not taken from a mesh."""

    def __len__(self):
        return len(self.points)


def load_mesh(source):
    """A trimesh.Trimesh from a path (STL, OBJ, PLY, ...) or an existing mesh; clear errors for bad input."""
    import trimesh

    if isinstance(source, trimesh.Trimesh):
        return source
    path = os.fspath(source)
    if not os.path.exists(path):
        raise InputError(f"wall mesh file not found: {path}")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds of errors for unreadable files
        raise InputError(f"wall mesh file {path} could not be read as a triangle mesh: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"wall mesh file {path} holds no triangles")
    return mesh


def _layers(points, normals, areas, dx, layers, depth0=0.0, faces=None):
    if int(layers) < 1:
        raise InputError(f"wall layers must be >= 1, got {layers}")
    pts, nrm, ar, vol, dep = [], [], [], [], []
    for k in range(int(layers)):
        pts.append(points - k * dx * normals)
        nrm.append(normals)
        ar.append(areas if k == 0 else np.zeros_like(areas))
        vol.append(areas * dx)
        dep.append(np.full(len(points), depth0 + k * dx))
    return WallSamples(*(np.concatenate(a) for a in (pts, nrm, ar, vol, dep)), faces=faces)


def sample_mesh(mesh, dx: float, *, fluid_side: str = "inside", layers: int = 1, closed: bool = True,
                depth0: float = 0.0, spacing: float = 1.0, sort_nodes: bool = False) -> WallSamples:
    """Wall particles at the nodes of a triangle mesh refined until no edge exceeds spacing dx [m].

    fluid_side: "inside" (a closed vessel; normals point against the outward vertex normals),
    "front" (along the vertex normals) or "back". closed=True refuses a mesh that is not watertight.
    layers > 1 adds copies of the nodes behind the surface at spacing dx (no-slip support only).
    depth0 [m]: the first layer lies this far behind the mesh surface (dx/2: the surface half-way to liquid
    resting at the penalty's reach dx, as sample_plane's depth0).
    spacing [-]: the refined mesh's longest edge over dx. Halving edges leaves them between spacing/2 and spacing dx:
    spacing 1 puts the nodes a median ~0.5 dx apart (the stomach's mesh), spacing 2 about dx, as sample_plane's
    lattice (docs/model.md, "The wall's spacing").
    sort_nodes: number the refined mesh's nodes along a Morton curve of cells of side dx (ordering.morton_order),
    each layer in that order, so that nodes near in space lie near in memory; False keeps trimesh's order.
    """
    import trimesh

    mesh = load_mesh(mesh)
    if dx <= 0.0:
        raise InputError(f"dx must be positive, got {dx}")
    if closed and not mesh.is_watertight:
        open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        raise InputError(
            f"wall mesh is not watertight ({open_edges} open edges): a closed mesh is needed here; "
            "pass closed=False for an open wall"
        )
    if fluid_side not in ("inside", "front", "back"):
        raise InputError(f"fluid_side must be 'inside', 'front' or 'back', got {fluid_side!r}")
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=spacing * dx, max_iter=30)
    fine = trimesh.Trimesh(v, f, process=True)
    if sort_nodes:
        perm = morton_order(fine.vertices, dx)
        rank = np.empty_like(perm)
        rank[perm] = np.arange(len(perm))
        fine = trimesh.Trimesh(np.asarray(fine.vertices)[perm], rank[np.asarray(fine.faces)], process=False)
    vertex_area = np.zeros(len(fine.vertices))
    np.add.at(vertex_area, fine.faces.ravel(), np.repeat(fine.area_faces / 3.0, 3))
    normals = np.asarray(fine.vertex_normals, dtype=np.float64)
    if fluid_side in ("inside", "back"):
        normals = -normals
    points = np.asarray(fine.vertices, dtype=np.float64) - float(depth0) * normals
    return _layers(points, normals, vertex_area, dx, layers, float(depth0), np.asarray(fine.faces, np.int32))


def surface_sums(points, faces) -> tuple:
    """Per-vertex sums over the triangles faces [F, 3] over points [V, 3] [m]: the incident faces' area vectors
    cross(p1 - p0, p2 - p0) [m^2], shape [V, 3], and a third of their areas [m^2], shape [V]; the host twin of
    kernels/walls.py surface_gather."""
    p = np.asarray(points, np.float64)
    f = np.asarray(faces, np.int64)
    cr = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    acc = np.zeros_like(p)
    area = np.zeros(len(p))
    for k in range(3):
        np.add.at(acc, f[:, k], cr)
        np.add.at(area, f[:, k], np.linalg.norm(cr, axis=1) / 6.0)
    return acc, area


def surface_normals_areas(points, faces, reference_normals=None):
    """Unit normals (sums of the incident faces' area vectors) and areas (a third of each incident face) of the
    vertices of the triangles faces [F, 3] over points [V, 3] [m], the host twin of kernels/walls.py
    surface_gather and surface_normals_stretch; with reference_normals [V, 3] the normals are turned to their side
    (the fluid's). Returns (normals [V, 3], areas [V] [m^2], sign: +1 or -1, the orientation taken)."""
    acc, area = surface_sums(points, faces)
    n = acc / np.maximum(np.linalg.norm(acc, axis=1), 1e-300)[:, None]
    sign = 1.0
    if reference_normals is not None and np.sum(n * reference_normals) < 0.0:
        sign = -1.0
    return sign * n, area, sign


def sample_plane(origin, u, v, nu: int, nv: int, dx: float, normal, *, layers: int = 1,
                 depth0: float = 0.0) -> WallSamples:
    """Wall particles on a regular nu x nv lattice origin + (i + 1/2) dx u + (j + 1/2) dx v (u, v unit axes),
    normal pointing into the fluid; fits periodic validation boxes exactly. depth0 [m]: how far the lattice
    lies behind the wall surface (dx/2 puts the surface half-way to fluid particles resting at dx)."""
    if dx <= 0.0:
        raise InputError(f"dx must be positive, got {dx}")
    origin, u, v, normal = (np.asarray(a, dtype=np.float64) for a in (origin, u, v, normal))
    normal = normal / np.linalg.norm(normal)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    pts = origin + ((i.ravel() + 0.5) * dx)[:, None] * u + ((j.ravel() + 0.5) * dx)[:, None] * v
    n = np.tile(normal, (len(pts), 1))
    return _layers(pts, n, np.full(len(pts), dx * dx), dx, layers, depth0)
