"""Meal scenes as USD stages (paper §2.3-2.5): the antral wall with its motility, the digesta, the beads and
their materials, gravity and the run settings; read, checked and written here (pxr and trimesh are imported
inside the functions).

Stage layout (SI units, Z up, metersPerUnit 1):

- ``/World``: run settings ``warpgut:dx`` [m], ``warpgut:endTime`` [s], ``warpgut:outputInterval`` [s],
  ``warpgut:contactStiffness`` [N/m], ``warpgut:schema`` (2).
- ``/World/PhysicsScene``: ``UsdPhysics.Scene`` (gravity direction and magnitude).
- ``/World/Stomach``: ``UsdGeom.Mesh`` of the closed antral wall at rest; ``warpgut:centreline`` (points from
  the proximal cut through the pylorus into the duodenum), ``warpgut:pylorusArcLength`` [m],
  the motility table (MOTILITY_ATTRS: ``warpgut:motility:distance`` [m], ``...:speed`` [m/s], ``...:amplitude``,
  ``...:width`` [m] rows, ``warpgut:motility:birthPeriod`` [s], ``warpgut:sphincter:*`` ...; a schema-1 scene's
  ``warpgut:motility``, JSON of MotilityTable.to_dict, is read too), ``warpgut:procedural`` (JSON of the make_antrum
  arguments, when the mesh is the procedural one: the builder then rebuilds it exactly). Time-sampled points,
  where present, drive the wall instead of the motility model (walls.SampledMeshMotion; the default value,
  or else the first sample, is the rest shape).
- ``/World/Digesta``: ``warpgut:fillLevel`` [m] (height of the free surface), ``warpgut:density``
  [kg/m^3], ``warpgut:viscosity`` [Pa s].
- ``/World/Materials/<name>``: ``UsdShade.Material`` with ``UsdPhysics.MaterialAPI`` (density, static and
  dynamic friction, restitution) and ``warpgut:`` attributes for the solid law (SOLID_ATTRS).
- ``/World/Beads/<name>``: ``UsdGeom.Sphere`` (radius, translate), bound to its material with the
  "physics" purpose.

The ``warpgut:`` attributes are declared by the codeless USD schema of warpgut.schema (applied API schemas
WarpgutSceneAPI, WarpgutStomachAPI, WarpgutDigestaAPI, WarpgutSolidMaterialAPI). Any ``warpgut:`` attribute a
prim does not know is an error naming it, as is a bead outside the wall, above
the fill level, or overlapping another (check_scene), before any compute.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field, replace

import numpy as np

from warpgut import schema
from warpgut.errors import InputError
from warpgut.materials import ContactParams, FluidMaterial, SolidMaterial

SCHEMA = 2
"""Version of the stage layout written (2: the motility table as typed attributes; 1, still read: as JSON)."""

SOLID_ATTRS = {
    "warpgut:kind": ("kind", str),
    "warpgut:bulkModulus": ("bulk_modulus", float),
    "warpgut:poissonRatio": ("poisson_ratio", float),
    "warpgut:yieldStress": ("yield_stress", float),
    "warpgut:hardening": ("hardening", float),
    "warpgut:thresholdStrain": ("threshold_strain", float),
    "warpgut:weibullModulus": ("weibull_modulus", float),
    "warpgut:flawDensity": ("flaw_density", float),
    "warpgut:crackSpeed": ("crack_speed", float),
    "warpgut:tensileCorrection": ("tensile_correction", float),
    "warpgut:gradientCorrection": ("gradient_correction", bool),
}
"""``warpgut:`` attribute of a bead material -> (SolidMaterial field, type)."""

WORLD_ATTRS = {"warpgut:dx", "warpgut:endTime", "warpgut:outputInterval", "warpgut:contactStiffness",
               "warpgut:schema"}
MOTILITY_ATTRS = {
    "warpgut:motility:name": ("name",),
    "warpgut:motility:distance": ("rows", "distance_m"),
    "warpgut:motility:speed": ("rows", "speed_m_s"),
    "warpgut:motility:amplitude": ("rows", "amplitude"),
    "warpgut:motility:width": ("rows", "width_m"),
    "warpgut:motility:birthPeriod": ("birth_period_s",),
    "warpgut:motility:birthPhase": ("birth_phase_s",),
    "warpgut:sphincter:openDiameter": ("sphincter", "open_diameter_m"),
    "warpgut:sphincter:closedDiameter": ("sphincter", "closed_diameter_m"),
    "warpgut:sphincter:closingStartDistance": ("sphincter", "closing_start_m"),
    "warpgut:sphincter:closedDistance": ("sphincter", "closed_m"),
    "warpgut:sphincter:openingStartDistance": ("sphincter", "opening_start_m"),
    "warpgut:sphincter:openDistance": ("sphincter", "open_m"),
}
"""``warpgut:`` attribute of the stomach -> its key path in MotilityTable.to_dict (SI units, as the keys say)."""
STOMACH_ATTRS = {"warpgut:centreline", "warpgut:pylorusArcLength", "warpgut:motility", "warpgut:procedural",
                 *MOTILITY_ATTRS}
DIGESTA_ATTRS = {"warpgut:fillLevel", "warpgut:density", "warpgut:viscosity"}
BEAD_ATTRS: set = set()


@dataclass(frozen=True)
class BeadSpec:
    """One bead: a sphere of a named material."""

    name: str
    center: tuple
    """Centre [m]."""
    diameter: float
    """Diameter [m]."""
    material: str
    """Key into MealScene.materials."""
    color: tuple | None = field(default=None, compare=False)
    """Display colour, RGB in [0, 1] (the sphere's displayColor; None: the writer's palette); a look, not part of
    the bead's equality."""


@dataclass
class MealScene:
    """A meal configuration: everything a run needs, as read from (or written to) a USD stage."""

    name: str
    procedural: dict | None = field(default_factory=dict)
    """make_antrum keyword arguments (procedural geometry), or None for a user mesh (mesh_points etc.)."""
    mesh_points: np.ndarray | None = None
    """Rest vertices of a user's wall mesh [m] (procedural None)."""
    mesh_faces: np.ndarray | None = None
    centreline: np.ndarray | None = None
    """Centreline points of a user's mesh [m], proximal first."""
    pylorus_s: float | None = None
    """Arc length of the sphincter along a user's centreline [m] (None: its last point)."""
    wall_samples: tuple | None = None
    """(times [s] shape [K], vertex positions [m] shape [K, V, 3]) that drive the wall instead of the motility."""
    motility: dict = field(default_factory=dict)
    """MotilityTable.to_dict() (empty: the default pattern)."""
    fluid: FluidMaterial = field(default_factory=lambda: FluidMaterial(1000.0, 0.2, name="digesta"))
    fill_level: float = 0.0
    """Height z of the digesta's free surface [m] (the procedural antrum's proximal cut is z = 0)."""
    materials: dict = field(default_factory=dict)
    """name -> SolidMaterial."""
    friction: float = 0.25
    restitution: float = 0.6
    contact_stiffness: float = 10.0
    beads: list = field(default_factory=list)
    """BeadSpec list."""
    gravity: tuple = (0.0, 0.0, -9.81)
    dx: float = 1.0e-3
    """Particle spacing of the run [m] (a run may override it)."""
    end_time: float = 12.0
    """Simulated time [s]."""
    output_interval: float = 0.05
    """Time between outputs [s]."""
    wall_opacity: float = 0.3
    """The stomach's displayOpacity in [0, 1] (in the scene and in a run's USD)."""
    _geometry: object = field(default=None, init=False, repr=False, compare=False)

    # derived ---------------------------------------------------------------------------------------------
    def geometry(self):
        """The AntrumGeometry (built once)."""
        if self._geometry is None:
            from warpgut.stomach.geometry import from_mesh, make_antrum

            if self.procedural is not None:
                self._geometry = make_antrum(**self.procedural)
            else:
                import trimesh

                mesh = trimesh.Trimesh(self.mesh_points, self.mesh_faces, process=False)
                self._geometry = from_mesh(mesh, self.centreline, pylorus_s=self.pylorus_s)
        return self._geometry

    def wall_driver(self):
        """What moves the wall: a SampledMeshMotion of the time-sampled points, or the AntralMotility of the table
        (both give node_positions(t) of the mesh vertices)."""
        from warpgut.stomach.motility import AntralMotility
        from warpgut.walls import SampledMeshMotion

        if self.wall_samples is not None:
            return SampledMeshMotion(self.geometry().mesh, *self.wall_samples)
        return AntralMotility(self.geometry(), self.motility_table())

    def motility_table(self):
        from warpgut.stomach.motility import MotilityTable

        return MotilityTable.from_dict(self.motility) if self.motility else MotilityTable()

    @property
    def contact(self) -> ContactParams:
        return ContactParams(stiffness=self.contact_stiffness, restitution=self.restitution, friction=self.friction)


# ----------------------------------------------------------------------------------------------------------
# checks


def _finite_positive(value, what):
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise InputError(f"{what} must be a positive finite number, got {value!r}")
    return v


def check_scene(scene: MealScene, *, dx: float | None = None, device=None) -> dict:
    """Refuse a scene that cannot run, before any compute (InputError naming the problem): settings, gravity,
    materials, the fill level (within the wall at t = 0), the wall mesh (closed and outward-facing where it is the
    user's), bead placement (inside the wall at t = 0 with a clearance of one particle spacing, below the fill
    level, not overlapping). Returns facts about it (per-bead clearance [m])."""
    from warpgut.walls import signed_distances

    dx = _finite_positive(dx if dx is not None else scene.dx, f"scene {scene.name!r}: dx [m]")
    _finite_positive(scene.end_time, f"scene {scene.name!r}: end time [s]")
    _finite_positive(scene.output_interval, f"scene {scene.name!r}: output interval [s]")
    if not 0.0 <= float(scene.wall_opacity) <= 1.0:
        raise InputError(f"scene {scene.name!r}: the stomach's opacity must lie in [0, 1], got {scene.wall_opacity!r}")
    _ = scene.contact  # validates friction, restitution, stiffness
    g = np.asarray(scene.gravity, dtype=np.float64)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise InputError(f"scene {scene.name!r}: gravity must be a finite vector [m/s^2], got {scene.gravity!r}")
    if not math.isfinite(float(scene.fill_level)):
        raise InputError(f"scene {scene.name!r}: fill level must be finite, got {scene.fill_level!r}")
    geom = scene.geometry()
    # the digesta's free surface within the wall at t = 0: above it the liquid would start pressurised by a column
    # that is not there, below it there is no liquid
    z = np.asarray(scene.wall_driver().node_positions(0.0), dtype=np.float64)[:, 2]
    if not float(z.min()) < float(scene.fill_level) <= float(z.max()) + 1e-9:
        raise InputError(f"scene {scene.name!r}: fill level z = {scene.fill_level * 1e3:.4g} mm lies outside the "
                         f"stomach wall, which spans z = {z.min() * 1e3:.4g} to {z.max() * 1e3:.4g} mm: give a height "
                         f"in that range (in metres; the full antrum is z = {z.max():.4g})")
    names = set()
    for b in scene.beads:
        if b.name in names:
            raise InputError(f"scene {scene.name!r}: two beads are named {b.name!r}")
        names.add(b.name)
        if b.material not in scene.materials:
            raise InputError(f"bead {b.name!r}: material {b.material!r} is not defined (known: {sorted(scene.materials)})")
        _finite_positive(b.diameter, f"bead {b.name!r}: diameter [m]")
        if b.diameter < 3.0 * dx:
            raise InputError(f"bead {b.name!r}: diameter {b.diameter * 1e3:.2f} mm is under 3 particle spacings "
                             f"(dx {dx * 1e3:.2f} mm)")
    # wall at t = 0 (the default wave train is already under way)
    centres = np.array([b.center for b in scene.beads], dtype=np.float64).reshape(-1, 3)
    clearance = {}
    if len(centres):
        d = signed_distances(scene.wall_driver().node_positions(0.0), geom.mesh.faces, centres, max_dist=1.0,
                             device=device)
        for b, di in zip(scene.beads, d):
            r = 0.5 * b.diameter
            if di >= 0.0:
                raise InputError(f"bead {b.name!r} at {np.round(np.array(b.center) * 1e3, 2).tolist()} mm lies outside "
                                 f"the stomach wall (its centre is {di * 1e3:.2f} mm outside)")
            if -di < r + dx:
                raise InputError(f"bead {b.name!r}: its surface comes within {(-di - r) * 1e3:.2f} mm of the wall at t = 0 "
                                 f"(needs one particle spacing, {dx * 1e3:.2f} mm, of liquid between)")
            if b.center[2] + r > scene.fill_level - 0.5 * dx:
                raise InputError(f"bead {b.name!r}: its top (z = {(b.center[2] + r) * 1e3:.2f} mm) is above the fill level "
                                 f"(z = {scene.fill_level * 1e3:.2f} mm)")
            clearance[b.name] = float(-di - r)
        for i, a in enumerate(scene.beads):
            for b in scene.beads[i + 1:]:
                gap = float(np.linalg.norm(np.subtract(a.center, b.center))) - 0.5 * (a.diameter + b.diameter)
                if gap < dx:
                    raise InputError(f"beads {a.name!r} and {b.name!r} overlap or touch (gap {gap * 1e3:.2f} mm; "
                                     f"needs one particle spacing, {dx * 1e3:.2f} mm)")
    return {"clearance_m": clearance}


# ----------------------------------------------------------------------------------------------------------
# USD


def _attr(prim, name, default=None):
    a = prim.GetAttribute(name)
    if not a or not a.HasAuthoredValue():
        return default
    return a.Get()


def _f32(v):
    """A UsdPhysics float attribute (32-bit) as the decimal it was written from (7 significant digits)."""
    return None if v is None else float(f"{float(v):.7g}")


def _bool(v) -> bool:
    """A USD value meant as a bool (bool, 0 / 1); ValueError otherwise."""
    if v in (0, 1):
        return bool(v)
    raise ValueError(v)


def _check_attrs(prim, known: set):
    for a in prim.GetAttributes():
        n = a.GetName()
        if n.startswith("warpgut:") and n not in known:
            raise InputError(f"{prim.GetPath()}: unknown attribute {n!r} (known: {sorted(known)})")


def _number(prim, name, default=None):
    """An authored numeric attribute as a float (default if not authored); InputError naming it otherwise."""
    v = _attr(prim, name)
    if v is None:
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"{prim.GetPath()}: {name} must be a number, got {v!r}") from None


def read_scene(path) -> MealScene:
    """Read a meal scene from a USD stage (see the module docstring); InputError for a missing file, a folder, a
    file that is not a USD stage (empty, text, truncated), a stage in other units than metres or not Z up, a missing
    prim, an unknown warpgut attribute or a bad value. Unauthored values take the defaults of MealScene and the
    materials (UsdPhysics' own: an unauthored gravity magnitude is Earth's, 9.81 m/s^2, and an unauthored
    direction is down the Z axis); authored ones are used as they are, or refused."""
    path = os.fspath(path)
    stage = _open_stage(path)
    kw = {"name": os.path.splitext(os.path.basename(path))[0], **_read_world(stage, path)}
    kw.update(_read_stomach(stage, path))
    kw.update(_read_digesta(stage, path))
    kw.update(_read_materials(stage, path))
    kw["beads"] = _read_beads(stage)
    return MealScene(**kw)


def _open_stage(path: str):
    """The Usd.Stage of a scene file, in metres and Z up; InputError for a missing file, a folder, a file that is not
    a USD stage, or other units or up axis."""
    from pxr import Usd, UsdGeom

    schema.register()
    if not os.path.exists(path):
        raise InputError(f"scene file not found: {path}")
    if os.path.isdir(path):
        raise InputError(f"scene {path}: is a folder, not a USD file: give the scene's .usda or .usd file")
    try:
        stage = Usd.Stage.Open(path)
    except RuntimeError as exc:  # pxr's Tf.ErrorException: no such format, a syntax error, a truncated crate
        first = next((re.sub(r"^Error in '.*?' at line \d+ in file \S+ : ", "", ln.strip()).strip("'")
                      for ln in str(exc).splitlines() if ln.strip()), "")
        raise InputError(f"scene {path}: not a readable USD stage (empty, truncated or not USD: {first}); give a "
                         f"scene written by 'warpgut author' or tools/make_scenes.py") from None
    if stage is None:
        raise InputError(f"scene {path}: not a USD stage")
    if stage.HasAuthoredMetadata("metersPerUnit") and UsdGeom.GetStageMetersPerUnit(stage) != 1.0:
        raise InputError(f"scene {path}: metersPerUnit is {UsdGeom.GetStageMetersPerUnit(stage)!r}; warpgut scenes "
                         f"are in metres (metersPerUnit = 1): scale the stage")
    if stage.HasAuthoredMetadata("upAxis") and UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.z:
        raise InputError(f"scene {path}: upAxis is {UsdGeom.GetStageUpAxis(stage)!r}; warpgut scenes are Z up")
    return stage


def _read_world(stage, path: str) -> dict:
    """MealScene fields of /World (the run settings) and of the UsdPhysics.Scene (gravity [m/s^2])."""
    world = stage.GetPrimAtPath("/World")
    if not world:
        raise InputError(f"scene {path}: no /World prim")
    _check_attrs(world, WORLD_ATTRS)
    kw = {}
    for attr, key in (("warpgut:dx", "dx"), ("warpgut:endTime", "end_time"), ("warpgut:outputInterval", "output_interval"),
                      ("warpgut:contactStiffness", "contact_stiffness")):
        v = _number(world, attr)
        if v is not None:
            kw[key] = v
    gravity = _read_gravity(stage)
    if gravity is not None:
        kw["gravity"] = gravity
    return kw


def _read_gravity(stage):
    """The gravity vector [m/s^2] of the stage's first UsdPhysics.Scene, or None without one (UsdPhysics: magnitude
    -inf, its fallback, is Earth's gravity; direction (0, 0, 0), its fallback, is down the up axis, Z here)."""
    from pxr import UsdPhysics

    for prim in stage.Traverse():
        if prim.IsA(UsdPhysics.Scene):
            ps = UsdPhysics.Scene(prim)
            g_dir = np.array(ps.GetGravityDirectionAttr().Get() or (0, 0, 0), dtype=np.float64)
            g_mag = ps.GetGravityMagnitudeAttr().Get()
            if g_mag is None or g_mag == -math.inf:
                g_mag = 9.81
            elif not (math.isfinite(g_mag) and g_mag >= 0.0):
                raise InputError(f"{prim.GetPath()}: gravity magnitude must be a finite number >= 0 [m/s^2], got "
                                 f"{g_mag!r} (leave it unauthored for Earth's 9.81)")
            if not np.all(np.isfinite(g_dir)):
                raise InputError(f"{prim.GetPath()}: gravity direction must be finite, got {g_dir.tolist()}")
            if np.linalg.norm(g_dir) == 0.0:
                g_dir = np.array([0.0, 0.0, -1.0])
            return tuple((float(g_mag) * g_dir / np.linalg.norm(g_dir)).tolist())
    return None


def _read_stomach(stage, path: str) -> dict:
    """MealScene fields of /World/Stomach: its opacity, time-sampled points, the motility table, and the procedural
    arguments (where the mesh is still the procedural one) or the user's mesh, centreline and pylorus."""
    from pxr import UsdGeom

    st = stage.GetPrimAtPath("/World/Stomach")
    if not st or not st.IsA(UsdGeom.Mesh):
        raise InputError(f"scene {path}: no stomach mesh (a UsdGeom.Mesh at /World/Stomach)")
    _check_attrs(st, STOMACH_ATTRS)
    refs = st.GetMetadata("references")
    for ref in (list(refs.prependedItems) + list(refs.appendedItems) + list(refs.explicitItems)) if refs else []:
        asset = ref.assetPath
        if asset and not os.path.exists(os.path.join(os.path.dirname(os.path.abspath(path)), asset)):
            raise InputError(f"scene {path}: /World/Stomach references a missing file {asset!r}")
    mesh = UsdGeom.Mesh(st)
    kw = {}
    opacity = mesh.GetDisplayOpacityAttr().Get()
    if opacity is not None and len(opacity):
        if not 0.0 <= float(opacity[0]) <= 1.0:
            raise InputError(f"scene {path}: /World/Stomach displayOpacity must lie in [0, 1], got {opacity[0]}")
        kw["wall_opacity"] = float(opacity[0])
    pts, faces, samples = _read_wall_mesh(stage, mesh, path)
    if samples is not None:
        kw["wall_samples"] = samples
    proc = _attr(st, "warpgut:procedural")
    mot = _attr(st, "warpgut:motility")
    typed = _read_motility(st)
    if mot and typed:
        raise InputError(f"scene {path}: /World/Stomach gives its motility both as warpgut:motility (JSON) and as "
                         f"typed attributes ({', '.join(sorted(a for a in MOTILITY_ATTRS if _attr(st, a) is not None))})"
                         f"; keep one")
    try:
        kw["motility"] = json.loads(mot) if mot else typed
        procedural = json.loads(proc) if proc else None
    except json.JSONDecodeError as exc:
        raise InputError(f"scene {path}: /World/Stomach JSON attribute is not valid JSON: {exc}") from exc
    if procedural is not None:
        from warpgut.stomach.geometry import make_antrum

        try:
            geom = make_antrum(**procedural)
        except TypeError as exc:
            raise InputError(f"scene {path}: warpgut:procedural: {exc}") from exc
        same = (geom.mesh.vertices.shape == pts.shape and np.allclose(geom.mesh.vertices, pts, atol=1e-6)
                and np.array_equal(np.asarray(geom.mesh.faces), faces))
        if not same:
            procedural = None  # the user moved the vertices or changed the faces: rig (and check) the authored mesh
    if procedural is not None:
        return {**kw, "procedural": procedural}
    centre = _attr(st, "warpgut:centreline")
    if centre is None:
        raise InputError(f"scene {path}: a user mesh needs warpgut:centreline on /World/Stomach")
    return {**kw, "procedural": None, "mesh_points": pts, "mesh_faces": faces,
            "centreline": np.array(centre, dtype=np.float64), "pylorus_s": _attr(st, "warpgut:pylorusArcLength")}


def _read_motility(prim) -> dict:
    """The MotilityTable.to_dict form of the typed motility attributes authored on prim (MOTILITY_ATTRS; {} where
    none is): arrays as lists, numbers as floats, the name as a string."""
    out: dict = {}
    for attr, keys in MOTILITY_ATTRS.items():
        v = _attr(prim, attr)
        if v is None:
            continue
        try:
            if keys == ("name",):
                value = str(v)
            elif keys[0] == "rows":
                value = [float(x) for x in v]
            elif isinstance(v, (bool, str)):
                raise TypeError
            else:
                value = float(v)
        except (TypeError, ValueError):
            want = "an array of numbers (double[])" if keys[0] == "rows" else "a number (double)"
            raise InputError(f"{prim.GetPath()}: {attr} must be {want}, got {v!r}") from None
        node = out
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    return out


def _write_motility(prim, table: dict) -> None:
    """Author MotilityTable.to_dict's table on prim as the typed MOTILITY_ATTRS (double, double[], string)."""
    from pxr import Sdf, Vt

    for attr, keys in MOTILITY_ATTRS.items():
        v = table
        for k in keys:
            v = v[k]
        if keys == ("name",):
            prim.CreateAttribute(attr, Sdf.ValueTypeNames.String, False).Set(str(v))
        elif keys[0] == "rows":
            prim.CreateAttribute(attr, Sdf.ValueTypeNames.DoubleArray, False).Set(Vt.DoubleArray([float(x)
                                                                                                   for x in v]))
        else:
            prim.CreateAttribute(attr, Sdf.ValueTypeNames.Double, False).Set(float(v))


def _read_wall_mesh(stage, mesh, path: str) -> tuple:
    """(rest vertices [m] shape [V, 3], triangles shape [F, 3], (times [s], vertices [m] shape [K, V, 3]) of
    time-sampled points or None) of the stomach's UsdGeom.Mesh; InputError for an empty or non-triangle mesh."""
    from pxr import Usd

    pa = mesh.GetPointsAttr()
    codes = pa.GetTimeSamples()
    pts = pa.Get(Usd.TimeCode.Default())
    samples = None
    if codes:
        tps = stage.GetTimeCodesPerSecond()
        points = np.array([np.array(pa.Get(c), dtype=np.float64) for c in codes])
        if pts is None:
            pts = points[0]
        if points.shape[1:] != np.asarray(pts).shape:
            raise InputError(f"scene {path}: the stomach's time-sampled points change the vertex count")
        samples = (np.array(codes, dtype=np.float64) / tps, points)
    pts = np.array(pts if pts is not None else [], dtype=np.float64)
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get())
    idx = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    if len(pts) == 0 or len(counts) == 0 or np.any(counts != 3):
        raise InputError(f"scene {path}: the stomach mesh must be a non-empty triangle mesh")
    return pts, idx.reshape(-1, 3), samples


def _read_digesta(stage, path: str) -> dict:
    """MealScene fields of /World/Digesta: the liquid (density [kg/m^3], viscosity [Pa s]) and its fill level [m]."""
    dg = stage.GetPrimAtPath("/World/Digesta")
    if not dg:
        raise InputError(f"scene {path}: no /World/Digesta prim")
    _check_attrs(dg, DIGESTA_ATTRS)
    return {"fluid": FluidMaterial(_number(dg, "warpgut:density", 1000.0), _number(dg, "warpgut:viscosity", 0.2),
                                   name="digesta"),
            "fill_level": _number(dg, "warpgut:fillLevel", 0.0)}


def _read_materials(stage, path: str) -> dict:
    """MealScene fields of /World/Materials: the SolidMaterial of each child and the scene's one friction and
    restitution (InputError where the materials disagree on them)."""
    materials, frictions, restitutions = {}, set(), set()
    mats = stage.GetPrimAtPath("/World/Materials")
    for prim in (mats.GetChildren() if mats else []):
        fields, mu, e = _read_material(prim)
        if mu is not None:
            frictions.add(mu)
        if e is not None:
            restitutions.add(e)
        try:
            materials[prim.GetName()] = SolidMaterial(**fields)
        except TypeError as exc:
            raise InputError(f"{prim.GetPath()}: {exc}") from exc
    if len(frictions) > 1 or len(restitutions) > 1:
        raise InputError(f"scene {path}: bead materials disagree on friction {sorted(frictions)} or restitution "
                         f"{sorted(restitutions)}; warpgut uses one contact law per scene")
    kw = {"materials": materials}
    if frictions:
        kw["friction"] = frictions.pop()
    if restitutions:
        kw["restitution"] = restitutions.pop()
    return kw


def _read_material(prim) -> tuple:
    """(SolidMaterial keyword arguments, dynamic friction or None, restitution or None) of one material prim: its
    warpgut: attributes (SOLID_ATTRS) and its UsdPhysics.MaterialAPI values where authored."""
    from pxr import UsdPhysics

    _check_attrs(prim, set(SOLID_ATTRS))
    fields = {"name": prim.GetName()}
    for attr, (fname, kind) in SOLID_ATTRS.items():
        v = _attr(prim, attr)
        if v is not None:
            try:
                fields[fname] = kind(v) if kind is not bool or isinstance(v, bool) else _bool(v)
            except (TypeError, ValueError):
                raise InputError(f"{prim.GetPath()}: {attr} must be a {kind.__name__}, got {v!r}") from None
    if not prim.HasAPI(UsdPhysics.MaterialAPI):
        return fields, None, None
    pm = UsdPhysics.MaterialAPI(prim)

    def authored(a):  # UsdPhysics' fallbacks (density 0: none given) are not values of the scene
        return _f32(a.Get()) if a and a.HasAuthoredValue() else None

    dens = authored(pm.GetDensityAttr())
    if dens is not None:
        fields["density"] = dens  # SolidMaterial refuses 0 or less
    return fields, authored(pm.GetDynamicFrictionAttr()), authored(pm.GetRestitutionAttr())


def _read_beads(stage) -> list:
    """BeadSpec of each UsdGeom.Sphere under /World/Beads (centre and diameter [m] in world space, the material of
    its physics binding, its displayColor)."""
    from pxr import Usd, UsdGeom, UsdShade

    beads = []
    bp = stage.GetPrimAtPath("/World/Beads")
    for prim in (bp.GetChildren() if bp else []):
        if not prim.IsA(UsdGeom.Sphere):
            raise InputError(f"{prim.GetPath()}: beads must be UsdGeom.Sphere prims, got {prim.GetTypeName()!r}")
        _check_attrs(prim, BEAD_ATTRS)
        sph = UsdGeom.Sphere(prim)
        xf = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
        centre_ = xf.ExtractTranslation()
        scale = (xf.GetRow3(0).GetLength() + xf.GetRow3(1).GetLength() + xf.GetRow3(2).GetLength()) / 3.0
        rel = UsdShade.MaterialBindingAPI(prim).GetDirectBinding(materialPurpose="physics").GetMaterialPath()
        if not rel:
            raise InputError(f"{prim.GetPath()}: no physics material bound (UsdShade.MaterialBindingAPI, purpose physics)")
        radius = sph.GetRadiusAttr().Get()
        if radius is None or not math.isfinite(float(radius)):
            raise InputError(f"{prim.GetPath()}: the sphere's radius must be a finite number [m], got {radius!r}")
        if not all(math.isfinite(float(c)) for c in centre_):
            raise InputError(f"{prim.GetPath()}: the bead's position must be finite, got {tuple(centre_)}")
        colour = sph.GetDisplayColorAttr().Get()
        colour = tuple(float(c) for c in colour[0]) if colour is not None and len(colour) else None
        if colour is not None and not all(0.0 <= c <= 1.0 for c in colour):
            raise InputError(f"{prim.GetPath()}: displayColor must lie in [0, 1], got {colour}")
        beads.append(BeadSpec(prim.GetName(), tuple(float(c) for c in centre_), 2.0 * float(radius) * scale, rel.name,
                              colour))
    return beads


def _write_stomach(stage, prim_path, scene):
    from pxr import Gf, Sdf, UsdGeom, Vt

    geom = scene.geometry()
    mesh = UsdGeom.Mesh.Define(stage, prim_path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(geom.mesh.vertices, np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(geom.mesh.faces), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(geom.mesh.faces, np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDisplayColorAttr([Gf.Vec3f(0.85, 0.55, 0.55)])
    mesh.CreateDisplayOpacityAttr([0.3])
    sp = mesh.GetPrim()
    sp.ApplyAPI("WarpgutStomachAPI")
    sp.CreateAttribute("warpgut:centreline", Sdf.ValueTypeNames.Point3fArray, False).Set(
        Vt.Vec3fArray.FromNumpy(np.asarray(geom.centreline.points, np.float32)))
    sp.CreateAttribute("warpgut:pylorusArcLength", Sdf.ValueTypeNames.Double, False).Set(float(geom.centreline.pylorus_s))
    if scene.procedural is not None:
        sp.CreateAttribute("warpgut:procedural", Sdf.ValueTypeNames.String, False).Set(json.dumps(scene.procedural))
    return sp


def write_scene(scene: MealScene, path, *, stomach_file=None) -> str:
    """Write a meal scene as a USD stage (see the module docstring); returns the path.

    stomach_file: write the wall mesh into this USD file instead (once; an existing one is reused when it holds the
    same mesh) and reference it from /World/Stomach, so that scenes sharing one antrum share one file; the path is
    stored relative to the scene."""
    from pxr import Usd, UsdGeom

    schema.register()
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if os.path.exists(path):
        os.remove(path)
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    _write_world(stage, scene)
    _write_scene_stomach(stage, scene, path, stomach_file)
    _write_digesta(stage, scene)
    _write_beads(stage, scene, _write_materials(stage, scene))
    stage.GetRootLayer().Save()
    return path


def _write_world(stage, scene: MealScene) -> None:
    """/World (the default prim) with the run settings, and /World/PhysicsScene with the gravity [m/s^2]."""
    from pxr import Gf, Sdf, UsdGeom, UsdPhysics

    world = UsdGeom.Xform.Define(stage, "/World").GetPrim()
    stage.SetDefaultPrim(world)
    world.SetDocumentation(f"warpgut meal scene {scene.name!r}")
    world.ApplyAPI("WarpgutSceneAPI")
    for attr, val, typ in (("warpgut:dx", scene.dx, Sdf.ValueTypeNames.Double),
                           ("warpgut:endTime", scene.end_time, Sdf.ValueTypeNames.Double),
                           ("warpgut:outputInterval", scene.output_interval, Sdf.ValueTypeNames.Double),
                           ("warpgut:contactStiffness", scene.contact_stiffness, Sdf.ValueTypeNames.Double),
                           ("warpgut:schema", SCHEMA, Sdf.ValueTypeNames.Int)):
        world.CreateAttribute(attr, typ, False).Set(val)
    g = np.asarray(scene.gravity, dtype=np.float64)
    ps = UsdPhysics.Scene.Define(stage, "/World/PhysicsScene")
    gm = float(np.linalg.norm(g))
    ps.CreateGravityDirectionAttr(Gf.Vec3f(*(g / gm if gm > 0 else np.array([0.0, 0.0, -1.0])).tolist()))
    ps.CreateGravityMagnitudeAttr(gm)


def _write_scene_stomach(stage, scene: MealScene, path: str, stomach_file) -> None:
    """/World/Stomach: the wall mesh (here, or a reference to the shared stomach_file, written where it is missing or
    holds another mesh), its opacity, the motility table and any time-sampled points (1000 time codes a second)."""
    from pxr import Usd, UsdGeom, Vt

    if stomach_file is None:
        sp = _write_stomach(stage, "/World/Stomach", scene)
    else:
        stomach_file = os.path.abspath(os.fspath(stomach_file))
        shared = Usd.Stage.Open(stomach_file) if os.path.exists(stomach_file) else None
        if shared is None or not np.allclose(np.array(UsdGeom.Mesh(shared.GetPrimAtPath("/Stomach")).GetPointsAttr().Get()),
                                             scene.geometry().mesh.vertices, atol=1e-6):
            shared = Usd.Stage.CreateNew(stomach_file) if shared is None else shared
            UsdGeom.SetStageUpAxis(shared, UsdGeom.Tokens.z)
            UsdGeom.SetStageMetersPerUnit(shared, 1.0)
            shared.SetDefaultPrim(_write_stomach(shared, "/Stomach", scene))
            shared.GetRootLayer().Save()
        sp = UsdGeom.Mesh.Define(stage, "/World/Stomach").GetPrim()
        rel = os.path.relpath(stomach_file, os.path.dirname(os.path.abspath(path)))
        sp.GetReferences().AddReference(rel if rel.startswith(".") else "./" + rel, "/Stomach")
    UsdGeom.Mesh(sp).CreateDisplayOpacityAttr([float(scene.wall_opacity)])
    sp.ApplyAPI("WarpgutStomachAPI")
    _write_motility(sp, scene.motility_table().to_dict())
    if scene.wall_samples is not None:
        times, samples = scene.wall_samples
        tps = 1000.0  # time codes per second: samples may be ms apart
        stage.SetTimeCodesPerSecond(tps)
        stage.SetStartTimeCode(float(times[0]) * tps)
        stage.SetEndTimeCode(float(times[-1]) * tps)
        pa = UsdGeom.Mesh(sp).GetPointsAttr()
        pa.Set(Vt.Vec3fArray.FromNumpy(np.asarray(scene.geometry().mesh.vertices, np.float32)))  # the rest shape
        for t, p in zip(times, samples):
            pa.Set(Vt.Vec3fArray.FromNumpy(np.asarray(p, np.float32)), float(t) * tps)


def _write_digesta(stage, scene: MealScene) -> None:
    """/World/Digesta: fill level [m], density [kg/m^3] and viscosity [Pa s] of the liquid."""
    from pxr import Sdf, UsdGeom

    dg = UsdGeom.Scope.Define(stage, "/World/Digesta").GetPrim()
    dg.ApplyAPI("WarpgutDigestaAPI")
    for attr, val in (("warpgut:fillLevel", scene.fill_level), ("warpgut:density", scene.fluid.density),
                      ("warpgut:viscosity", scene.fluid.viscosity)):
        dg.CreateAttribute(attr, Sdf.ValueTypeNames.Double, False).Set(float(val))


def _write_materials(stage, scene: MealScene) -> dict:
    """/World/Materials: a UsdShade.Material a solid, with UsdPhysics.MaterialAPI (density, the scene's friction and
    restitution) and its warpgut: attributes; returns {material key: UsdShade.Material}."""
    from pxr import Sdf, UsdGeom, UsdPhysics, UsdShade

    UsdGeom.Scope.Define(stage, "/World/Materials")
    mat_prims = {}
    for key, mt in scene.materials.items():
        m = UsdShade.Material.Define(stage, f"/World/Materials/{key}")
        pm = UsdPhysics.MaterialAPI.Apply(m.GetPrim())
        m.GetPrim().ApplyAPI("WarpgutSolidMaterialAPI")
        pm.CreateDensityAttr(float(mt.density))
        pm.CreateDynamicFrictionAttr(float(scene.friction))
        pm.CreateStaticFrictionAttr(float(scene.friction))
        pm.CreateRestitutionAttr(float(scene.restitution))
        for attr, (fname, kind) in SOLID_ATTRS.items():
            v = getattr(mt, fname)
            if v is None:
                continue
            typ = {str: Sdf.ValueTypeNames.Token, float: Sdf.ValueTypeNames.Double, bool: Sdf.ValueTypeNames.Bool}[kind]
            m.GetPrim().CreateAttribute(attr, typ, False).Set(kind(v))
        mat_prims[key] = m
    return mat_prims


def _write_beads(stage, scene: MealScene, mat_prims: dict) -> None:
    """/World/Beads: a UsdGeom.Sphere a bead (radius [m], translate [m], displayColor), bound to its material for the
    physics purpose; InputError for a bead whose material is not among mat_prims."""
    from pxr import Gf, UsdGeom, UsdShade

    UsdGeom.Scope.Define(stage, "/World/Beads")
    colours = [(0.5, 0.2, 0.7), (0.2, 0.6, 0.3), (0.9, 0.5, 0.1), (0.1, 0.2, 0.6), (0.8, 0.2, 0.3), (0.9, 0.8, 0.1)]
    for k, b in enumerate(scene.beads):
        s = UsdGeom.Sphere.Define(stage, f"/World/Beads/{b.name}")
        s.CreateRadiusAttr(0.5 * float(b.diameter))
        s.AddTranslateOp().Set(Gf.Vec3d(*[float(c) for c in b.center]))
        s.CreateDisplayColorAttr([Gf.Vec3f(*(b.color or colours[k % len(colours)]))])
        if b.material not in mat_prims:
            raise InputError(f"bead {b.name!r}: material {b.material!r} is not defined (known: {sorted(mat_prims)})")
        UsdShade.MaterialBindingAPI.Apply(s.GetPrim()).Bind(mat_prims[b.material], UsdShade.Tokens.weakerThanDescendants,
                                                            "physics")


def with_overrides(scene: MealScene, **kw) -> MealScene:
    """A copy of the scene with some fields replaced (dx, end_time, output_interval ...)."""
    out = replace(scene, **{k: v for k, v in kw.items() if v is not None})
    out._geometry = scene._geometry
    return out
