"""Authoring meal scenes: the paper's three simulation sets (Table 1; Fig. 5 placement) and new configurations
from arguments (`warpgut author`), checked before they are written."""

from __future__ import annotations

import math

import numpy as np

from warpgut.errors import InputError
from warpgut.materials import FluidMaterial, SolidMaterial
from warpgut.stomach.scene import BeadSpec, MealScene, check_scene

SCENE_MESH = {"around": 36, "sections_per_ring": 1}
"""make_antrum arguments of the shipped scenes: a coarse wall mesh (2990 vertices, 10 degree facets, 0.4 % less
antral volume than the default 72 x 3 mesh) that the builder refines to dx; the scene files stay small."""

PAPER_BEADS = (
    # name, distance to the pylorus along the centreline [m], offset in the bend plane (towards the greater
    # curvature, +) [m], offset across it (+y) [m]: bead 1 in the terminal antrum near the pylorus, the others
    # spread through the antrum (paper Fig. 5; positions design: clear of the waves' occlusions at t = 0)
    ("bead1", 0.022, 0.0, 0.0),
    ("bead2", 0.044, 0.003, -0.002),
    ("bead3", 0.076, -0.004, 0.003),
    ("bead4", 0.096, 0.004, -0.004),
    ("bead5", 0.130, 0.004, 0.003),
    ("bead6", 0.112, -0.003, -0.002),
)
BEAD_DIAMETER = 0.0127
"""Table 1: 12.7 mm."""

PAPER_SCENES = {
    "liquid_only": None,
    "ep_ys100": {"kind": "plastic", "yield_stress": 100.0},
    "ep_ys250": {"kind": "plastic", "yield_stress": 250.0},
    "ep_ys500": {"kind": "plastic", "yield_stress": 500.0},
    "eb_ts0025": {"kind": "brittle", "threshold_strain": 0.025},
    "eb_ts001": {"kind": "brittle", "threshold_strain": 0.01},
    "eb_ts005": {"kind": "brittle", "threshold_strain": 0.05},
}
"""The paper's simulation sets (Table 1): liquid only, elastic-plastic beads of three yield stresses (baseline 100
Pa), elastic-brittle beads of three threshold strains (baseline 0.025)."""


def bead_centre(geometry, distance: float, in_plane: float = 0.0, across: float = 0.0) -> np.ndarray:
    """A point [m] at ``distance`` to the pylorus along the centreline, offset by ``in_plane`` [m] along the
    section's normal in the bend plane (x-z) and ``across`` [m] along y."""
    cl = geometry.centreline
    p, t, _ = cl.evaluate(cl.pylorus_s - float(distance))
    n = np.cross(np.array([0.0, 1.0, 0.0]), t)
    n /= np.linalg.norm(n)
    return p + in_plane * n + across * np.array([0.0, 1.0, 0.0])


def table1_material(name: str, **kw) -> SolidMaterial:
    """A Table-1 bead material (rho 1005, K 21 kPa, nu 0.45) with the given overrides."""
    return SolidMaterial(**{"density": 1005.0, "bulk_modulus": 21000.0, "poisson_ratio": 0.45, "name": name, **kw})


def paper_scene(name: str, **settings) -> MealScene:
    """One of PAPER_SCENES: Table 1's liquid (rho 1000, mu 0.2) filling the antrum up to the proximal cut, and
    (except liquid_only) six 12.7 mm beads of the set's material placed as PAPER_BEADS; friction 0.25,
    restitution 0.6. settings: MealScene fields (dx, end_time, output_interval)."""
    if name not in PAPER_SCENES:
        raise InputError(f"unknown paper scene {name!r}; known: {sorted(PAPER_SCENES)}")
    scene = MealScene(name=name, procedural=dict(SCENE_MESH), fluid=FluidMaterial(1000.0, 0.2, name="digesta"),
                      fill_level=0.0, friction=0.25, restitution=0.6, **settings)
    mat = PAPER_SCENES[name]
    if mat is not None:
        scene.materials = {name: table1_material(name, **mat)}
        geom = scene.geometry()
        scene.beads = [BeadSpec(b, tuple(bead_centre(geom, d, a, c).tolist()), BEAD_DIAMETER, name)
                       for b, d, a, c in PAPER_BEADS]
    return scene


def fill_level_for_volume(scene: MealScene, volume: float, *, dx: float = 1.0e-3) -> float:
    """Height z [m] of the free surface that holds ``volume`` [m^3] of digesta (beads included) in the wall at
    t = 0, from a lattice at spacing dx."""
    from warpgut.stomach.meal import lattice_inside

    geom = scene.geometry()
    pts = lattice_inside(scene.wall_driver().node_positions(0.0), geom.mesh.faces, dx, margin=0.0)
    n = round(volume / dx**3)
    if not 0 < n <= len(pts):
        raise InputError(f"fluid volume {volume * 1e6:.1f} mL does not fit the lumen ({len(pts) * dx**3 * 1e6:.1f} mL)")
    z = np.sort(pts[:, 2])
    return float(z[n - 1] + 0.5 * dx)


def random_beads(scene: MealScene, count: int, diameter: float, material: str, *, seed: int = 0,
                 dx: float | None = None, attempts: int = 20000) -> list[BeadSpec]:
    """``count`` non-overlapping beads placed uniformly at random in the digesta (below the fill level, clear of
    the wall at t = 0 by one particle spacing): rejection sampling from lattice points of the lumen."""
    from warpgut.stomach.meal import lattice_inside

    dx = float(dx or scene.dx)
    r = 0.5 * float(diameter)
    geom = scene.geometry()
    cand = lattice_inside(scene.wall_driver().node_positions(0.0), geom.mesh.faces, 0.5 * dx, margin=r + 1.5 * dx,
                          below=scene.fill_level - r - dx)
    if len(cand) == 0:
        raise InputError(f"no room for a {diameter * 1e3:.1f} mm bead below the fill level")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(attempts):
        if len(out) == count:
            break
        c = cand[rng.integers(len(cand))]
        if all(np.linalg.norm(c - np.asarray(b.center)) >= 2 * r + 2 * dx for b in out):
            out.append(BeadSpec(f"bead{len(out) + 1}", tuple(float(v) for v in c), float(diameter), material))
    if len(out) < count:
        raise InputError(f"could place only {len(out)} of {count} non-overlapping {diameter * 1e3:.1f} mm beads")
    return out


def author_scene(name: str, *, beads: int = 6, diameter: float = BEAD_DIAMETER, material: dict | None = None,
                 placement: str = "paper", positions=None, seed: int = 0, fluid_volume: float | None = None,
                 fill_level: float | None = None, density: float = 1000.0, viscosity: float = 0.2,
                 friction: float = 0.25, restitution: float = 0.6, motility: dict | None = None,
                 **settings) -> MealScene:
    """A new meal configuration, checked (check_scene).

    Every argument is checked (InputError naming it): no value is replaced by a default.
    beads, diameter [m]: how many beads (>= 0) and their diameter; material: SolidMaterial fields (kind, yield_stress,
    threshold_strain ...; Table 1 moduli unless given); placement: "paper" (PAPER_BEADS, beads <= 6), "random"
    (random_beads with seed) or "explicit" (positions: list of centres [m]); fluid_volume [m^3] or fill_level
    [m] (default: up to the proximal cut, z = 0); motility: MotilityTable.to_dict() overrides (merged into the
    default table's dict); settings: dx, end_time, output_interval, contact_stiffness.
    """
    from warpgut.stomach.motility import MotilityTable

    if isinstance(beads, bool) or not isinstance(beads, (int, np.integer)) or beads < 0:
        raise InputError(f"beads must be a whole number >= 0 (0: liquid only), got {beads!r} (--beads)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a whole number >= 0, got {seed!r} (--seed)")
    for value, what, flag in ((fluid_volume, "fluid volume [m^3]", "--fluid-volume"),
                              (fill_level, "fill level [m]", "--fill-level")):
        if value is not None and not math.isfinite(float(value)):
            raise InputError(f"{what} must be finite, got {value!r} ({flag})")
    if fluid_volume is not None and not float(fluid_volume) > 0.0:
        raise InputError(f"fluid volume must be positive [m^3], got {fluid_volume!r} (--fluid-volume)")
    mot = MotilityTable().to_dict()
    for k, v in (motility or {}).items():
        if isinstance(v, dict) and isinstance(mot.get(k), dict):
            mot[k] = {**mot[k], **v}
        else:
            mot[k] = v
    MotilityTable.from_dict(mot)  # refuse bad overrides now
    scene = MealScene(name=name, procedural=dict(SCENE_MESH), motility=mot,
                      fluid=FluidMaterial(density, viscosity, name="digesta"), friction=friction,
                      restitution=restitution, **settings)
    if fluid_volume is not None and fill_level is not None:
        raise InputError("give the fluid volume or the fill level, not both")
    if fluid_volume is not None:
        scene.fill_level = fill_level_for_volume(scene, float(fluid_volume))
    elif fill_level is not None:
        scene.fill_level = float(fill_level)
    if beads > 0:
        mname = (material or {}).get("name", "bead")
        scene.materials = {mname: table1_material(mname, **{k: v for k, v in (material or {}).items() if k != "name"})}
        if placement == "paper":
            if beads > len(PAPER_BEADS):
                raise InputError(f"paper placement holds {len(PAPER_BEADS)} beads, asked for {beads}; use random")
            geom = scene.geometry()
            scene.beads = [BeadSpec(b, tuple(bead_centre(geom, d, a, c).tolist()), float(diameter), mname)
                           for b, d, a, c in PAPER_BEADS[:beads]]
        elif placement == "random":
            scene.beads = random_beads(scene, beads, diameter, mname, seed=seed)
        elif placement == "explicit":
            pos = [] if positions is None else list(positions)
            for p in pos:
                if np.shape(p) != (3,) or not np.all(np.isfinite(np.asarray(p, dtype=np.float64))):
                    raise InputError(f"a bead position must be three finite numbers x, y, z [m], got {p!r}")
            if len(pos) != beads:
                raise InputError(f"explicit placement needs {beads} positions (--beads), got {len(pos)} (--position)")
            pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
            scene.beads = [BeadSpec(f"bead{k + 1}", tuple(p.tolist()), float(diameter), mname) for k, p in enumerate(pos)]
        else:
            raise InputError(f"placement must be paper, random or explicit, got {placement!r}")
    check_scene(scene)
    if not math.isfinite(scene.fill_level):
        raise InputError("fill level must be finite")
    return scene
