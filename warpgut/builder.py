"""ModelBuilder: collects particles, materials and walls, checks them, and finalizes a Model on a device."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import warp as wp

from warpgut.errors import InputError
from warpgut.materials import ContactParams, FluidMaterial, SolidMaterial
from warpgut.model import Model, kernel_id
from warpgut.ordering import morton_order
from warpgut.walls import (RingMotion, SampledMeshMotion, StaticMotion, WallMotion, WallSamples, load_mesh, sample_mesh,
                           surface_normals_areas, surface_sums)

SEARCH_SKIN = 0.3
WALL_PRESSURE_MODELS = ("adami", "penalty")
"""Wall pressure models: "adami" (wall particles carry the pressure of Adami et al. 2012, plus the penalty)
and "penalty" (the paper's §2.1.6: the penalty alone keeps the fluid off the wall)."""
"""Extra search radius of the Verlet neighbour lists, as a fraction of h."""


@lru_cache(maxsize=32)
def cleary_xi(smoothing_ratio: float, kernel: str = "cubic") -> float:
    """Normalisation constant xi of Cleary's viscous term (eq 2) for the kernel at h = ratio * dx.

    xi makes the lattice sum of the term equal the Laplacian of a shear field u = (y^2, 0, 0) on a
    cubic lattice; its continuum limit is d + 2 = 5 (at h = 1.2 dx the lattice gives about 5.85).
    """
    p, r, dwdr = _lattice(smoothing_ratio, kernel)
    r_ab = -p  # particle a at the origin, b at p
    v_ab_x = -(p[:, 1] ** 2)
    s = np.sum((v_ab_x * r_ab[:, 0]) / r**2 * r_ab[:, 0] * dwdr / r)
    # xi * 2 * s = laplacian (= 2)
    return float(1.0 / s)


def cleary_time_step(h: float, wave_speed: float, mu: float = 0.0, rho: float = 1.0, smoothing_ratio: float = 1.3,
                     kernel: str = "cubic") -> float:
    """The eq-4 step of one material at rest density, 0.5 h / (c + 2 xi mu / (h rho)) [s] (the host twin of the
    kernel fluid.cleary_time_step, for the step a scene will take before it is built)."""
    return 0.5 * h / (wave_speed + 2.0 * cleary_xi(smoothing_ratio, kernel) * mu / (h * rho))


def _lattice(smoothing_ratio: float, kernel: str = "cubic"):
    """Offsets (in units of dx) of the cubic-lattice neighbours inside the support, with r and dW/dr (h = ratio;
    the twins of kernels/smoothing.py cubic_spline_dwdr, wendland_c2_dwdr and thomas_couchman1992_dwdr at dx = 1)."""
    h = float(smoothing_ratio)
    n = int(math.ceil(2.0 * h)) + 1
    g = np.arange(-n, n + 1, dtype=np.float64)
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    r = np.linalg.norm(p, axis=1)
    keep = (r > 0) & (r < 2.0 * h)
    p, r = p[keep], r[keep]
    q = r / h
    kernel_id(kernel)  # an unknown name is an InputError
    if kernel == "wendland_c2":
        dwdr = -5.0 * q * 21.0 / (16.0 * math.pi * h**4) * (1.0 - 0.5 * q) ** 3
    else:
        dwdr = np.where(q < 1, -3 * q + 2.25 * q * q, -0.75 * (2 - q) ** 2) / (math.pi * h**4)
        if kernel == "cubic_tc":
            dwdr = np.where(q < 2.0 / 3.0, -1.0 / (math.pi * h**4), dwdr)
    return p, r, dwdr


@lru_cache(maxsize=32)
def gradient_normalisation(smoothing_ratio: float, kernel: str = "cubic") -> float:
    """1 / kappa, where kappa = -sum_b V_b z_ab dW/dz_a on a cubic lattice: the factor that makes the SPH
    gradient of a linear field exact on the initial lattice (kappa = 0.982 at h = 1.2 dx, 1 in the continuum).
    Design: applied to the pressure and continuity sums, as xi normalises the viscous sum."""
    p, r, dwdr = _lattice(smoothing_ratio, kernel)
    kappa = float(np.sum(p[:, 2] * (-p[:, 2]) * dwdr / r))
    return 1.0 / kappa


def tait_density(pressure, rho0, c):
    """Density [kg/m^3] whose Tait pressure (eq 3, gamma = 7; kernels/fluid.py tait_pressure) is ``pressure``
    [Pa], for rest density rho0 [kg/m^3] and sound speed c [m/s]; numpy arrays broadcast."""
    return rho0 * (1.0 + 7.0 * pressure / (rho0 * c * c)) ** (1.0 / 7.0)


def _vec3(name, value):
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be three finite numbers, got {value!r}")
    return a


def _moving_surface(samples):
    """(faces, rest surface points [m], rest node areas [m^2], sign) of a moving mesh wall, whose surface nodes are
    the surface points (points + depths * normals) of its first len(areas) samples (walls.sample_mesh); every
    layer's normals are set to the surface node's area-weighted normal (walls.surface_normals_areas, the rule
    kernels/walls.py applies as the wall moves), so that the wall at rest has the normals it will have in motion.
    Call after rigging or embedding (they read the sampled normals)."""
    if samples.faces is None:
        raise InputError("a moving mesh wall needs samples taken from a mesh (walls.sample_mesh)")
    n_surf = int(samples.faces.max()) + 1
    if len(samples) % n_surf:
        raise InputError("moving mesh wall: the samples are not whole layers of the surface nodes")
    surface = samples.points[:n_surf] + samples.depths[:n_surf, None] * samples.normals[:n_surf]
    normals, area, sign = surface_normals_areas(surface, samples.faces, samples.normals[:n_surf])
    samples.normals = np.tile(normals, (len(samples) // n_surf, 1))
    return samples.faces, surface, area, sign


REACH_TOLERANCE = 1.0e-3
"""ModelBuilder.in_penalty_reach counts a point at 0.999 r0 or farther from a node's patch as out of its reach: the
penalty there is at most 0.002 D / r0, and points placed at r0 by construction (the closed duodenum's outer
lattice points, moved onto the surface offset by dx/2) lie there to rounding."""


def check_wall_spacing(value, name: str = "wall_spacing") -> float:
    """A sampled mesh wall's longest refined edge over dx (walls.sample_mesh spacing), checked to lie in [1, 2];
    InputError naming ``name`` otherwise. Returns it as a float."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not 1.0 <= v <= 2.0:
        raise InputError(f"{name} must lie in [1, 2] (a sampled mesh wall's longest edge in dx), got {value!r}")
    return v


def check_wall_layers(value, name: str = "mesh_wall_layers") -> int:
    """Layers of a sampled mesh wall, checked to be a whole number from 1 to 4; InputError naming ``name``
    otherwise. Returns it as an int."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= 4:
        raise InputError(f"{name} must be a whole number from 1 to 4, got {value!r}")
    return int(value)


class ModelBuilder:
    """Builds a Model of WCSPH fluid particles and moving walls (paper §2.1.1, §2.1.6).

    Args:
        dx: initial particle spacing [m].
        smoothing_ratio: h / dx. Default 1.3: at 1.2 a still column under gravity on the cubic lattice
            grows a slow mode at mu = 0.2 Pa s (docs/validation.md); 1.3 holds it for 10^4 steps.
        gravity: body acceleration [m/s^2].
        reference_speed: largest flow speed expected [m/s]; the sound speed is reference_speed / mach.
        mach: Mach number of the reference speed (paper: 0.1).
        wall_strength: penalty strength D as a multiple of c^2 [-].
        wall_exponents: exponents (p1, p2) of the Lennard-Jones-style penalty.
        density_diffusion: delta of the density diffusion term (Fourtakas et al. 2019); 0 turns it off.
        wall_pressure: "adami" (default: wall particles enter the continuity and pressure sums with the
            pressure extrapolated from the fluid, Adami et al. 2012, and the penalty stays as a guard) or
            "penalty" (paper §2.1.6: the penalty alone replaces the pressure of wall pairs). "adami" needs
            wall layers covering the kernel support (3 layers up to h = 1.5 dx).
        wall_stretch: a deforming wall's particles carry their rest area and volume times the local stretch of
            the surface (Model.wall_stretch); False keeps the rest values (the material rings of a contraction
            then overstate the wall where they bunch).
        wall_crowding: the penalty of each wall node is divided by the summed surface weight of the nodes with
            like normals (within 60 degrees) where that exceeds one, so a wall pushes as one wall however its
            nodes crowd (a contracted ring on its rest areas); False sums the nodes as they stand (the paper).
        kernel: "cubic" (the cubic spline, Monaghan 1992, as the paper), "cubic_tc" (its value with the gradient
            of Thomas & Couchman 1992, flat inside 2h/3: no pairing of a disordered liquid) or "wendland_c2"
            (Wendland 1995: no pairing at ~74 neighbours, Dehnen & Aly 2012; docs/model.md).
        wall_damping: a dashpot on the wall penalty, in units of c / r0 (kernels/fluid.py wall_pair_terms): a particle
            within a node's reach also takes -A_w W2D gamma ((v_a - v_w) . n) n, gamma = wall_damping c / r0, so that
            liquid squeezed into the penalty of a neck is not thrown out with the energy it stored there
            (docs/model.md, "Penalty"). 0: the penalty alone (the paper).
        wall_fill: the largest share of a fluid particle's kernel support that the fluid and the wall particles
            fill together; beyond it (crowded nodes, a neck narrower than the support) the wall's volumes in that
            particle's sums are scaled down (kernels/fluid.py wall_fill_factor; docs/model.md). 0: no limit.
        wall_spacing: a sampled mesh wall's longest refined edge over dx, in [1, 2] (walls.sample_mesh): 1 (default)
            puts the nodes a median ~0.5 dx apart, 2 about dx apart, as a plane's lattice, with ~4 times fewer
            particles (docs/model.md, "The wall's spacing").
        mesh_wall_layers: layers of a sampled mesh wall where its call gives none (wall_layers); None: 3 with the
            "adami" wall pressure and 1 with "penalty".
        sort_particles: order the fluid particles, and the nodes of each wall sampled from a mesh, along a Morton
            curve of cells of side h (ordering.morton_order), so that neighbours lie near in memory; False keeps
            the order added (fluid first, then the solids, each as added; walls as sampled).
    """

    def __init__(
        self,
        dx: float,
        *,
        smoothing_ratio: float = 1.3,
        gravity=(0.0, 0.0, -9.81),
        reference_speed: float | None = None,
        mach: float = 0.1,
        wall_strength: float = 1.0,
        wall_exponents=(4.0, 2.0),
        density_diffusion: float = 0.1,
        wall_pressure: str = "adami",
        wall_stretch: bool = True,
        wall_crowding: bool = True,
        kernel: str = "cubic",
        wall_fill: float = 1.1,
        wall_damping: float = 1.0,
        wall_spacing: float = 1.0,
        mesh_wall_layers: int | None = None,
        sort_particles: bool = False,
    ):
        dx = float(dx)
        kernel_id(kernel)
        if not math.isfinite(dx) or dx <= 0.0:
            raise InputError(f"dx must be a positive length in metres, got {dx!r}")
        if not 1.0 <= float(smoothing_ratio) <= 2.0:
            raise InputError(f"smoothing_ratio h/dx must lie in [1, 2], got {smoothing_ratio!r}")
        if not 0.0 < float(mach) <= 0.3:
            raise InputError(f"mach must lie in (0, 0.3] for a weakly compressible fluid, got {mach!r}")
        if reference_speed is not None and not float(reference_speed) > 0.0:
            raise InputError(f"reference_speed must be positive, got {reference_speed!r}")
        if not float(wall_strength) > 0.0:
            raise InputError(f"wall_strength must be positive, got {wall_strength!r}")
        p1, p2 = map(float, wall_exponents)
        if not p1 > p2 > 0.0:
            raise InputError(f"wall exponents must satisfy p1 > p2 > 0, got {wall_exponents!r}")
        self.dx = dx
        self.smoothing_ratio = float(smoothing_ratio)
        self.kernel = kernel
        self.gravity = _vec3("gravity", gravity)
        self.reference_speed = None if reference_speed is None else float(reference_speed)
        self.mach = float(mach)
        self.wall_strength = float(wall_strength)
        self.wall_exponents = (p1, p2)
        if not 0.0 <= float(density_diffusion) <= 1.0:
            raise InputError(f"density_diffusion must lie in [0, 1], got {density_diffusion!r}")
        self.density_diffusion = float(density_diffusion)
        if wall_pressure not in WALL_PRESSURE_MODELS:
            raise InputError(f"wall_pressure must be one of {WALL_PRESSURE_MODELS}, got {wall_pressure!r}")
        self.wall_pressure = wall_pressure
        self.wall_stretch = bool(wall_stretch)
        self.wall_crowding = bool(wall_crowding)
        if not (math.isfinite(wall_fill) and wall_fill >= 0.0):
            raise InputError(f"wall_fill must be a finite number >= 0 (0: no limit), got {wall_fill!r}")
        self.wall_fill = float(wall_fill)
        if not (math.isfinite(wall_damping) and 0.0 <= wall_damping <= 2.0):
            raise InputError(f"wall_damping must lie in [0, 2] (in units of c / r0; 0: none), got {wall_damping!r}")
        self.wall_damping = float(wall_damping)
        self.wall_spacing = check_wall_spacing(wall_spacing)
        self.mesh_wall_layers = None if mesh_wall_layers is None else check_wall_layers(mesh_wall_layers)
        self.sort_particles = bool(sort_particles)

        self.materials: list = []
        self._x: list[np.ndarray] = []
        self._v: list[np.ndarray] = []
        self._rho: list[np.ndarray] = []
        self._mat: list[np.ndarray] = []
        self._mass: list[np.ndarray] = []
        self._body: list[np.ndarray] = []
        self._body_count = 0
        self.contact: ContactParams = ContactParams()
        self._walls: list[tuple[WallSamples, int]] = []
        self._motions: list[WallMotion] = []
        self._period = np.zeros(3)
        self._period_lo = np.zeros(3)
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._antrum: tuple[int, RingMotion] | None = None
        """(index in self._walls, RingMotion) of the ring-rigged antral wall, if any (its rig: RingMotion.rig)."""

    # materials and particles ---------------------------------------------------------------
    def add_fluid_material(self, material: FluidMaterial) -> int:
        """Register a fluid material; returns its material id."""
        if not isinstance(material, FluidMaterial):
            raise InputError(f"expected a FluidMaterial, got {type(material).__name__}")
        self.materials.append(material)
        return len(self.materials) - 1

    def add_solid_material(self, material: SolidMaterial) -> int:
        """Register a solid material (elastic, elastic-plastic or elastic-brittle); returns its material id."""
        if not isinstance(material, SolidMaterial):
            raise InputError(f"expected a SolidMaterial, got {type(material).__name__}")
        self.materials.append(material)
        return len(self.materials) - 1

    def _material(self, material: int, kind=FluidMaterial):
        if not 0 <= int(material) < len(self.materials):
            raise InputError(f"unknown material id {material}; add it with add_fluid_material or add_solid_material")
        mat = self.materials[int(material)]
        if not isinstance(mat, kind):
            raise InputError(f"material {material} ({mat.name!r}) is a {type(mat).__name__}, expected a {kind.__name__}")
        return mat

    # solids --------------------------------------------------------------------------------
    def add_solid_particles(self, points, material: int, velocity=None, density=None) -> int:
        """One solid body (a bead) of particles of volume dx^3 at points [m], with initial velocity [m/s] and
        density [kg/m^3] (default the material's rho0: unstressed); returns its body id."""
        mat = self._material(material, SolidMaterial)
        x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(x) == 0:
            raise InputError("a solid body needs at least one particle")
        if not np.all(np.isfinite(x)):
            raise InputError("solid particle positions must be finite")
        n = len(x)
        v = np.zeros((n, 3)) if velocity is None else np.broadcast_to(np.asarray(velocity, np.float64), (n, 3))
        rho = np.full(n, mat.density) if density is None else np.broadcast_to(np.asarray(density, np.float64), (n,))
        if not np.all(np.isfinite(rho) & (rho > 0.0)):
            raise InputError("solid particle densities must be finite and positive")
        body = self._body_count
        self._body_count += 1
        self._x.append(x)
        self._v.append(np.array(v))
        self._rho.append(np.array(rho))
        self._mat.append(np.full(n, int(material), dtype=np.int32))
        self._mass.append(np.full(n, mat.density * self.dx**3))
        self._body.append(np.full(n, body, dtype=np.int32))
        return body

    def add_solid_sphere(self, center, diameter: float, material: int, velocity=None, density=None) -> int:
        """A spherical bead: the points of a cubic lattice at spacing dx (centred on ``center``) within
        diameter / 2 of it [m]; density [kg/m^3] is a value, an array or a function of the points (default
        rho0); returns its body id."""
        c = _vec3("center", center)
        d = float(diameter)
        if not (math.isfinite(d) and d > self.dx):
            raise InputError(f"sphere diameter must exceed dx = {self.dx}, got {diameter!r}")
        k = int(math.ceil(0.5 * d / self.dx)) + 1
        g = np.arange(-k, k + 1) * self.dx
        pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        pts = c + pts[np.linalg.norm(pts, axis=1) < 0.5 * d]
        if callable(density):
            density = density(pts)
        return self.add_solid_particles(pts, material, velocity, density)

    def add_solid_box(self, lo, hi, material: int, velocity=None) -> int:
        """A box-shaped body filling [lo, hi] [m] with a cubic lattice (centres dx/2 from the faces)."""
        lo, hi = _vec3("lo", lo), _vec3("hi", hi)
        counts = np.floor((hi - lo) / self.dx + 1e-6).astype(int)
        if np.any(counts < 1):
            raise InputError(f"solid box {lo.tolist()} .. {hi.tolist()} holds no particle at dx = {self.dx}")
        axes = [lo[k] + (np.arange(counts[k]) + 0.5) * self.dx for k in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        return self.add_solid_particles(pts, material, velocity)

    def set_contact(self, contact: ContactParams) -> None:
        """Spring-dashpot contact between bodies and with walls (paper §2.1.5): normal spring-dashpot, tangential
        spring-dashpot capped by Coulomb friction."""
        if not isinstance(contact, ContactParams):
            raise InputError(f"expected ContactParams, got {type(contact).__name__}")
        self.contact = contact

    def add_fluid_particles(self, points, material: int, velocity=None, density=None) -> int:
        """Fluid particles of volume dx^3 at points [m] (shape [n, 3]); returns how many were added."""
        mat = self._material(material)
        x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(x)):
            raise InputError("fluid particle positions must be finite")
        n = len(x)
        v = np.zeros((n, 3)) if velocity is None else np.broadcast_to(np.asarray(velocity, np.float64), (n, 3))
        rho = np.full(n, mat.density) if density is None else np.broadcast_to(np.asarray(density, np.float64), (n,))
        self._x.append(x)
        self._v.append(np.array(v))
        self._rho.append(np.array(rho))
        self._mat.append(np.full(n, int(material), dtype=np.int32))
        self._mass.append(np.full(n, mat.density * self.dx**3))
        self._body.append(np.full(n, -1, dtype=np.int32))
        return n

    def hydrostatic_density(self, points, surface_point, material: int) -> np.ndarray:
        """Densities [kg/m^3] that make the Tait pressure (eq 3) hydrostatic, p = rho0 g . (x - x_s), below a
        free surface through surface_point [m] normal to gravity (p = 0 above it)."""
        mat = self._material(material)
        if self.reference_speed is None:
            raise InputError("reference_speed is needed for a hydrostatic initial density")
        c = self.reference_speed / self.mach
        x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        p = mat.density * np.maximum(0.0, (x - _vec3("surface_point", surface_point)) @ self.gravity)
        return tait_density(p, mat.density, c)

    def add_fluid_block(self, lo, hi, material: int, velocity=None, hydrostatic: bool = False) -> int:
        """Fill the box [lo, hi] [m] with a cubic lattice of fluid particles at spacing dx (centres at dx/2
        from the faces); hydrostatic=True starts them at the hydrostatic density below the block's upper face
        (the face that gravity points away from). Returns how many were added."""
        lo, hi = _vec3("lo", lo), _vec3("hi", hi)
        counts = np.floor((hi - lo) / self.dx + 1e-6).astype(int)
        if np.any(counts < 1):
            raise InputError(f"fluid block {lo.tolist()} .. {hi.tolist()} holds no particle at dx = {self.dx}")
        axes = [lo[k] + (np.arange(counts[k]) + 0.5) * self.dx for k in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        density = None
        if hydrostatic:
            top = np.where(self.gravity <= 0.0, lo + counts * self.dx, lo)
            density = self.hydrostatic_density(pts, top, material)
        return self.add_fluid_particles(pts, material, velocity=velocity, density=density)

    # walls ---------------------------------------------------------------------------------
    def add_wall(self, samples: WallSamples, motion: WallMotion | None = None) -> int:
        """Add wall particles moving with ``motion`` (static by default); returns the wall group id."""
        motion = motion or StaticMotion()
        if not isinstance(motion, WallMotion):
            raise InputError(f"wall motion must be a WallMotion, got {type(motion).__name__}")
        if len(motion.params()) > 8:
            raise InputError("a wall motion takes at most 8 parameters")
        if len(samples) == 0:
            raise InputError("wall has no particles")
        self._motions.append(motion)
        self._walls.append((samples, len(self._motions) - 1))
        return len(self._motions) - 1

    def add_wall_mesh(self, mesh, *, motion=None, fluid_side="inside", layers=None, closed=True) -> int:
        """Add a triangle mesh (path or trimesh.Trimesh) as a wall, sampled at the builder's wall_spacing; see
        walls.sample_mesh. layers: as wall_layers (default 3 with the "adami" wall pressure, 1 otherwise)."""
        samples = sample_mesh(mesh, self.dx, fluid_side=fluid_side, layers=self.wall_layers(layers), closed=closed,
                              spacing=self.wall_spacing, sort_nodes=self.sort_particles)
        return self.add_wall(samples, motion)

    def check_no_moving_wall(self) -> None:
        """Refuse (InputError) a second moving mesh wall: a model has at most one (add_wall_moving_mesh). Callers
        that sample a mesh for one call it first, so that the refusal costs no sampling."""
        if self._antrum is not None:
            raise InputError("the model already has an antral wall (a moving mesh wall, ring-rigged or sampled): "
                             "one per model")

    def add_wall_moving_mesh(self, samples: WallSamples, motion) -> int:
        """Add a closed mesh wall, sampled as samples (walls.sample_mesh: its first layer under the nodes of the
        refined mesh, whose faces it carries), moved by motion: a walls.RingMotion with its rig (the antrum of
        warpgut.stomach.add_antrum_wall) or a walls.SampledMeshMotion embedded in the samples
        (add_wall_sampled_mesh). The wall's normals and areas then follow the moved surface at every stage
        (kernels/walls.py surface_gather). One moving mesh wall per model. Returns the wall group id."""
        self.check_no_moving_wall()
        if not isinstance(motion, (RingMotion, SampledMeshMotion)):
            raise InputError(f"add_wall_moving_mesh needs a RingMotion or a SampledMeshMotion, got "
                             f"{type(motion).__name__}")
        group = self.add_wall(samples, motion)
        self._antrum = (len(self._walls) - 1, motion, _moving_surface(samples))
        return group

    def add_wall_sampled_mesh(self, mesh, times, points, *, layers=None) -> int:
        """Add a closed wall mesh (a trimesh, its rest shape) driven by vertex positions at sample times (times [s],
        shape [K]; points [m], shape [K, V, 3]): walls.SampledMeshMotion, e.g. a scene's time-sampled stomach.
        The mesh is sampled at dx (fluid inside, closed) and each particle embedded in its rest triangle; one
        sampled or antral wall per model. Returns the wall group id."""
        self.check_no_moving_wall()  # before the sampling
        motion = SampledMeshMotion(load_mesh(mesh), times, points)
        samples = sample_mesh(motion.rest_mesh, self.dx, fluid_side="inside", layers=self.wall_layers(layers),
                              closed=True, depth0=0.5 * self.dx, spacing=self.wall_spacing,
                              sort_nodes=self.sort_particles)
        motion.embed(samples)
        return self.add_wall_moving_mesh(samples, motion)

    def wall_layers(self, layers: int | None = None) -> int:
        """Layers of a sampled wall: layers if given, else mesh_wall_layers if set, else 3 with the "adami" wall
        pressure (its kernel support behind the surface) and 1 with "penalty"."""
        if layers is None:
            if self.mesh_wall_layers is not None:
                return self.mesh_wall_layers
            return 3 if self.wall_pressure == "adami" else 1
        return int(layers)

    def moving_wall_positions(self, t: float) -> np.ndarray:
        """Host positions [m] at time t [s] of the particles of the model's moving mesh wall (add_wall_moving_mesh or
        add_wall_sampled_mesh), shape [n, 3]: e.g. to keep a fill clear of a wall that is not at rest at t."""
        if self._antrum is None:
            raise InputError("moving_wall_positions: the model has no antral or sampled-mesh wall")
        index, motion, _ = self._antrum
        return motion.positions(self._walls[index][0], t)

    def moving_wall_frame(self, t: float) -> tuple:
        """Host positions [m], unit normals into the fluid [-] and surface areas [m^2] at time t [s] of the particles
        of the model's moving mesh wall, shapes [n, 3], [n, 3], [n]: the host twin of SolverWCSPH.update_walls
        (kernels/walls.py surface_gather, surface_normals_stretch: each node's area-weighted normal over the
        moved surface, a collapsed node keeping its rest normal; areas times the stretch with wall_stretch)."""
        if self._antrum is None:
            raise InputError("moving_wall_frame: the model has no antral or sampled-mesh wall")
        index, motion, (faces, surface, vertex_area, sign) = self._antrum
        samples = self._walls[index][0]
        x = motion.positions(samples, t)
        n_surf = len(vertex_area)
        # the moved surface points (kernels/walls.py moved_surface_point) and their sums
        acc, area = surface_sums(surface + (x[:n_surf] - samples.points[:n_surf]), faces)
        length = np.linalg.norm(acc, axis=1)
        layers = len(samples) // n_surf
        normals = samples.normals.copy()
        moved = np.tile(length > 6.0e-3 * vertex_area, layers)
        normals[moved] = np.tile(sign * acc / np.maximum(length, 1e-300)[:, None], (layers, 1))[moved]
        areas = samples.areas.copy()
        if self.wall_stretch:
            areas = areas * np.tile(np.where(vertex_area > 0.0, area / np.maximum(vertex_area, 1e-300), 1.0), layers)
        return x, normals, areas

    def in_penalty_reach(self, points, t: float = 0.0) -> np.ndarray:
        """Which points [m], shape [n, 3], a fluid particle there would feel the wall penalty of the moving mesh wall
        at time t [s] from (bool [n]): some wall node with area within the normal distance r0 = dx of it whose
        patch (a disc of radius dx/2) lies nearer than r0, less REACH_TOLERANCE (kernels/fluid.py
        wall_penalty_weight, evaluated on moving_wall_frame). A fill kept out of it starts with at most the penalty
        at its edge, at any dx; the penalty is D ((r0/d)^4 - (r0/d)^2) / d with D = c^2, so a particle started at
        0.9 dx from a node felt ~4e4 m/s^2 at dx 0.75 mm (and more over a node's tilted patch), 1/dx times more as
        dx shrinks."""
        from scipy.spatial import cKDTree

        pts = np.asarray(points, np.float64).reshape(-1, 3)
        out = np.zeros(len(pts), bool)
        wx, wn, wa = self.moving_wall_frame(t)
        keep = wa > 0.0
        wx, wn = wx[keep], wn[keep]
        if len(pts) == 0 or len(wx) == 0:
            return out
        r0, half, h = self.dx, 0.5 * self.dx, self.smoothing_ratio * self.dx  # Model.wall_r0 = dx (finalize)
        pairs = cKDTree(pts).sparse_distance_matrix(cKDTree(wx), math.hypot(r0, r0 + half), output_type="ndarray")
        i, j = pairs["i"], pairs["j"]
        r = pts[i] - wx[j]
        d = np.einsum("ij,ij->i", r, wn[j])
        s = np.linalg.norm(r - d[:, None] * wn[j], axis=1)
        dd = np.hypot(d, np.maximum(s - half, 0.0))
        edge = (1.0 - REACH_TOLERANCE) * r0  # a point placed at r0 (the duodenum's, on the offset surface) is out
        hit = (np.abs(d) < edge) & (s < 2.0 * h) & (dd < edge) & ((d > 0.0) | (s < half))
        out[i[hit]] = True
        return out

    # domain --------------------------------------------------------------------------------
    def set_periodic(self, lo, hi, axes) -> None:
        """Make the given axes (0, 1, 2) periodic over [lo[k], hi[k]) [m]."""
        lo, hi = _vec3("periodic lo", lo), _vec3("periodic hi", hi)
        for k in axes:
            if not hi[k] > lo[k]:
                raise InputError(f"periodic axis {k}: hi must exceed lo")
            self._period[k] = hi[k] - lo[k]
            self._period_lo[k] = lo[k]

    def set_bounds(self, lo, hi) -> None:
        """Domain box [m]: a particle leaving it stops the run with an InstabilityError."""
        lo, hi = _vec3("bounds lo", lo), _vec3("bounds hi", hi)
        if np.any(hi <= lo):
            raise InputError("bounds: hi must exceed lo on every axis")
        self._bounds = (lo, hi)

    # finalize ------------------------------------------------------------------------------
    def _grid(self, radius: float, lo: np.ndarray, hi: np.ndarray):
        periodic = [k for k in range(3) if self._period[k] > 0.0]
        cell = radius
        if periodic:
            first = periodic[0]
            length = self._period[first]
            for count in range(int(length // radius), 2, -1):
                cell = length / count
                if all(abs(self._period[k] / cell - round(self._period[k] / cell)) < 1e-6 for k in periodic):
                    break
            else:
                raise InputError(
                    f"periodic lengths {self._period[periodic].tolist()} must each hold at least 3 cells of "
                    f"size >= {radius:.4g} m and share one cell size"
                )
        dims = []
        for k in range(3):
            if self._period[k] > 0.0:
                dims.append(int(round(self._period[k] / cell)))
            else:
                dims.append(int(min(256, max(1, math.ceil((hi[k] - lo[k]) / cell) + 1))))
        return cell, tuple(dims)

    def _particle_order(self):
        """Check that the model has particles and, where it has fluid, a reference speed; returns (order, n_fluid,
        body_all): the permutation [n] of the concatenated particles that puts the fluid (body -1) first and the
        solids after it, each in the order added (the fluid along a Morton curve with sort_particles), the fluid
        count, and the body ids [n] in the order added."""
        if not self._x:
            raise InputError("the model has no particles")
        body_all = np.concatenate(self._body)
        fluid = np.flatnonzero(body_all < 0)
        if self.sort_particles:
            fluid = fluid[morton_order(np.concatenate(self._x)[fluid], self.smoothing_ratio * self.dx)]
        order = np.concatenate([fluid, np.flatnonzero(body_all >= 0)])
        n_fluid = int(np.sum(body_all < 0))
        has_fluid_material = any(isinstance(mt, FluidMaterial) for mt in self.materials)
        if self.reference_speed is None and (n_fluid > 0 or has_fluid_material):
            raise InputError("reference_speed is needed to set the sound speed (c = reference_speed / mach)")
        return order, n_fluid, body_all

    def _domain_box(self, x: np.ndarray, wall_x: np.ndarray, h: float):
        """Domain box (lo, hi) [m], shapes [3]: set_bounds's box, else the particles' x [n, 3] and wall particles'
        wall_x [n_w, 3] bounding box grown by 10 % of its size, 4 h [m] and the walls' largest motion (capped at the
        box's size); a periodic axis spans its period and 2 h beyond each end. A particle outside the box is an
        InputError."""
        if self._bounds is None:
            pts = np.concatenate([x, wall_x])
            lo, hi = pts.min(0), pts.max(0)
            reach = max([m.max_displacement(1.0e3) for m in self._motions] + [0.0])
            margin = 0.1 * (hi - lo) + 4.0 * h + min(reach, float(np.max(hi - lo)))
            lo, hi = lo - margin, hi + margin
        else:
            lo, hi = self._bounds
        for k in range(3):
            if self._period[k] > 0.0:
                lo[k] = self._period_lo[k] - 2.0 * h
                hi[k] = self._period_lo[k] + self._period[k] + 2.0 * h
        outside = np.any((x < lo) | (x > hi), axis=1)
        if np.any(outside):
            raise InputError(f"{int(outside.sum())} particles lie outside the domain bounds")
        return lo, hi

    def _set_numerics(self, m: Model, h: float, c: float) -> None:
        """Set the Model m's numerical constants: dx and the smoothing length h [m], the kernel, Cleary's xi (eq 2),
        the gradient normalisation, the regulariser eta^2 = 0.01 h^2 [m^2], gravity [m/s^2], and the Mach number,
        reference speed and sound speed c [m/s] (eq 3)."""
        m.dx, m.h = self.dx, h
        m.kernel = self.kernel
        m.xi = cleary_xi(self.smoothing_ratio, self.kernel)
        m.grad_norm = gradient_normalisation(self.smoothing_ratio, self.kernel)
        m.eta2 = 0.01 * h * h
        m.gravity = tuple(self.gravity.tolist())
        m.mach, m.reference_speed, m.sound_speed = self.mach, (self.reference_speed or 0.0), c

    def _set_particles(self, m: Model, x: np.ndarray, order: np.ndarray, n_fluid: int, body_all: np.ndarray):
        """Set the Model m's particles, fluid first (_particle_order's order [n]): their counts, positions x [m]
        [n, 3], velocities [m/s], densities [kg/m^3], and the device arrays of their masses [kg], material ids and
        body ids (-1 for fluid); returns the host (mass, mats, body), each [n] in the Model's order."""
        m.particle_count = len(x)
        m.fluid_count = n_fluid
        m.solid_count = len(x) - n_fluid
        m.particle_q0 = x
        m.particle_v0 = np.concatenate(self._v)[order]
        m.particle_rho0 = np.concatenate(self._rho)[order]
        dev = m.device
        mass = np.concatenate(self._mass)[order]
        mats = np.concatenate(self._mat)[order]
        body = body_all[order]
        m.particle_mass = wp.array(mass, dtype=float, device=dev)
        m.particle_material = wp.array(mats, dtype=wp.int32, device=dev)
        m.particle_body = wp.array(body, dtype=wp.int32, device=dev)
        m.particle_body_np = body
        return mass, mats, body

    def _set_materials(self, m: Model, c: float, mats: np.ndarray, n_fluid: int) -> None:
        """Set the Model m's material tables, one entry per material id: a fluid's rest density, sound speed c [m/s]
        and viscosity, a solid's density, wave speeds, moduli, plasticity, fracture (Weibull), tensile and
        artificial-viscosity constants (zero where they do not apply); and each solid particle's initial yield
        stress [Pa], from the material ids mats [n] of the particles, fluid (the first n_fluid) first."""
        dev = m.device
        m.materials = list(self.materials)
        solid = [isinstance(mt, SolidMaterial) for mt in self.materials]

        def table(fluid_value, solid_value, dtype=float):
            vals = [solid_value(mt) if sd else fluid_value(mt) for mt, sd in zip(self.materials, solid)]
            return wp.array(vals, dtype=dtype, device=dev)

        kinds = {"elastic": 1, "plastic": 2, "brittle": 3}
        m.material_rho0 = table(lambda mt: mt.density, lambda mt: mt.density)
        m.material_c = table(lambda mt: c, lambda mt: mt.sound_speed)
        m.material_mu = table(lambda mt: mt.viscosity, lambda mt: 0.0)
        m.material_kind = table(lambda mt: 0, lambda mt: kinds[mt.kind], wp.int32)
        m.material_wave_speed = table(lambda mt: c, lambda mt: mt.p_wave_speed)
        m.material_G = table(lambda mt: 0.0, lambda mt: mt.shear_modulus)
        m.material_modulus = table(lambda mt: 0.0, lambda mt: mt.bulk_modulus + 4.0 * mt.shear_modulus / 3.0)
        m.material_yield = table(lambda mt: 0.0, lambda mt: mt.yield_stress)
        m.material_hardening = table(lambda mt: 0.0, lambda mt: mt.hardening)
        m.material_threshold = table(lambda mt: 0.0, lambda mt: mt.threshold_strain)
        m.material_weibull = table(lambda mt: 0.0, lambda mt: mt.weibull_modulus)
        m.material_alpha13 = table(lambda mt: 0.0, lambda mt: mt.alpha_cbrt)
        m.material_tensile = table(lambda mt: 0.0, lambda mt: mt.tensile_correction)
        m.material_correction = table(lambda mt: 0, lambda mt: int(bool(mt.gradient_correction)), wp.int32)
        m.gradient_correction = any(bool(getattr(mt, "gradient_correction", False)) for mt in self.materials)
        m.material_av_alpha = table(lambda mt: 0.0, lambda mt: mt.av_alpha)
        m.material_av_beta = table(lambda mt: 0.0, lambda mt: mt.av_beta)
        m.solid_yield0 = np.array([self.materials[k].yield_stress for k in mats[n_fluid:]], dtype=np.float64)

    def _set_solids(self, m: Model, mass: np.ndarray, mats: np.ndarray, body: np.ndarray, n_fluid: int) -> None:
        """Set the Model m's solid bodies from the particles' masses [kg], material ids and body ids, each [n] with
        the fluid (the first n_fluid) first: the body count, each body's mass [kg] and material id, and where there
        are solids the contact parameters (paper §2.1.5), the contact step 0.2 sqrt(m_min / k_max) [s] and the
        contact history slots."""
        m.body_count = self._body_count
        bmass = np.zeros(max(1, self._body_count))
        np.add.at(bmass, body[n_fluid:], mass[n_fluid:])
        m.body_mass = wp.array(bmass, dtype=float, device=m.device)
        m.body_material = [int(mats[n_fluid:][np.flatnonzero(body[n_fluid:] == b)[0]]) for b in range(self._body_count)]
        if m.solid_count:
            m.contact = self.contact
            k_max = max(self.contact.stiffness, self.contact.effective_tangential_stiffness)
            m.contact_time_step = 0.2 * math.sqrt(float(mass[n_fluid:].min()) / k_max)
            m.contact_history_slots = 1 + int(self.contact.history_slots)

    def _set_walls(self, m: Model, walls: list, wall_x: np.ndarray) -> None:
        """Set the Model m's wall particles from the WallSamples walls (rest positions wall_x [m], [n_w, 3], in the
        order added): their rest positions, normals, areas [m^2], volumes [m^3], depths [m] and motion groups, the
        groups' motions (a StaticMotion where none was added) with their kinds and parameters, and the moving mesh
        wall's arrays (_set_moving_wall). A RingMotion or SampledMeshMotion not added with its surface is an
        InputError."""
        dev = m.device
        m.wall_count = len(wall_x)
        groups = np.concatenate([np.full(len(w), g, np.int32) for w, g in self._walls]) if walls else np.zeros(0, np.int32)
        cat = (lambda attr: np.concatenate([getattr(w, attr) for w in walls])) if walls else (lambda attr: np.zeros(0))
        m.wall_rest_x = wp.array(wall_x, dtype=wp.vec3, device=dev)
        m.wall_normal = wp.array(cat("normals").reshape(-1, 3), dtype=wp.vec3, device=dev)
        m.wall_area = wp.array(cat("areas"), dtype=float, device=dev)
        m.wall_volume = wp.array(cat("volumes"), dtype=float, device=dev)
        m.wall_depth = wp.array(cat("depths"), dtype=float, device=dev)
        m.wall_group = wp.array(groups, dtype=wp.int32, device=dev)
        m.wall_motions = list(self._motions) or [StaticMotion()]
        params = np.zeros((len(m.wall_motions), 8))
        for g, motion in enumerate(m.wall_motions):
            row = motion.params()
            params[g, : len(row)] = row
        m.wall_group_kind = wp.array([mo.kind for mo in m.wall_motions], dtype=wp.int32, device=dev)
        m.wall_group_params = wp.array(params, dtype=float, device=dev)
        rigged = self._antrum[1] if self._antrum is not None else None
        if any(isinstance(mo, RingMotion) and mo is not rigged for mo in self._motions):
            raise InputError("a RingMotion wall needs its rig and surface: add it with add_wall_moving_mesh "
                             "(warpgut.stomach.add_antrum_wall), not add_wall")
        if any(isinstance(mo, SampledMeshMotion) and mo is not rigged for mo in self._motions):
            raise InputError("a SampledMeshMotion wall needs its embedding: add it with add_wall_sampled_mesh")
        if self._antrum is not None:
            self._set_moving_wall(m)

    def _set_moving_wall(self, m: Model) -> None:
        """Set the Model m's arrays of the moving mesh wall (one per model, self._antrum): its range of wall
        particles, its surface (faces, rest surface points [m], rest node areas [m^2], sign: _moving_surface), and
        its motion's arrays: a SampledMeshMotion's embedding (faces, barycentric weights) and rest mesh [m], or a
        RingMotion's rig (lower ring, weights, radial directions)."""
        dev = m.device
        index, motion, (faces, surface, vertex_area, sign) = self._antrum
        start, count = int(sum(len(w) for w, _ in self._walls[:index])), len(self._walls[index][0])
        m.wall_surface_start, m.wall_surface_count = start, count
        m.wall_surface_nodes = len(vertex_area)
        m.wall_surface_faces = wp.array(faces, dtype=wp.vec3i, device=dev)
        corners = np.asarray(faces, np.int64).reshape(-1)
        by_node = np.argsort(corners, kind="stable")  # each node's faces in increasing order
        face_start = np.zeros(len(vertex_area) + 1, np.int32)
        face_start[1:] = np.cumsum(np.bincount(corners, minlength=len(vertex_area)))
        m.wall_surface_node_face_start = wp.array(face_start, dtype=wp.int32, device=dev)
        m.wall_surface_node_faces = wp.array((by_node // 3).astype(np.int32), dtype=wp.int32, device=dev)
        m.wall_surface_rest_points = wp.array(surface, dtype=wp.vec3, device=dev)
        m.wall_surface_rest_area = wp.array(vertex_area, dtype=float, device=dev)
        m.wall_surface_sign = float(sign)
        if isinstance(motion, SampledMeshMotion):
            tri, bary, _ = motion.embedding
            m.wall_sampled_start, m.wall_sampled_count = start, count
            m.wall_sampled_face = wp.array(tri, dtype=wp.vec3i, device=dev)
            m.wall_sampled_bary = wp.array(bary, dtype=wp.vec3, device=dev)
            m.wall_sampled_rest = wp.array(motion.rest_mesh.vertices, dtype=wp.vec3, device=dev)
            m.wall_sampled_motion = motion
        else:
            rig = motion.rig
            m.wall_rig_start, m.wall_rig_count = start, count
            m.wall_rig_lower = wp.array(rig.lower.astype(np.int32), dtype=wp.int32, device=dev)
            m.wall_rig_weight = wp.array(rig.weight, dtype=float, device=dev)
            m.wall_rig_radial = wp.array(rig.radial, dtype=wp.vec3, device=dev)
            m.wall_ring_motion = motion

    def _set_wall_penalty(self, m: Model, c: float) -> None:
        """Set the Model m's wall interaction constants (paper §2.1.6) for the sound speed c [m/s]: the penalty
        strength D = wall_strength c^2 [m^2/s^2], its range r0 = dx [m] and exponents, the density diffusion delta,
        the pressure model, the stretch, crowding and fill options, and the dashpot rate wall_damping c / r0 [1/s]."""
        m.wall_strength = self.wall_strength * c * c
        m.wall_r0 = self.dx
        m.wall_exponents = self.wall_exponents
        m.density_diffusion = self.density_diffusion
        m.wall_adami = self.wall_pressure == "adami"
        m.wall_stretch = self.wall_stretch
        m.wall_crowding = self.wall_crowding
        m.wall_fill = self.wall_fill
        m.wall_damping = self.wall_damping * c / self.dx  # gamma = wall_damping c / r0, r0 = dx

    def finalize(self, device=None) -> Model:
        """Check everything and build the Model on ``device`` (default: Warp's default device)."""
        order, n_fluid, body_all = self._particle_order()
        x = np.concatenate(self._x)[order]
        h = self.smoothing_ratio * self.dx
        c = (self.reference_speed or 0.0) / self.mach
        walls = [w for w, _ in self._walls]
        wall_x = np.concatenate([w.points for w in walls]) if walls else np.zeros((0, 3))
        lo, hi = self._domain_box(x, wall_x, h)

        radius = (2.0 + SEARCH_SKIN) * h
        cell, dims = self._grid(radius, lo, hi)

        m = Model(device)
        self._set_numerics(m, h, c)
        mass, mats, body = self._set_particles(m, x, order, n_fluid, body_all)
        self._set_materials(m, c, mats, n_fluid)
        self._set_solids(m, mass, mats, body, n_fluid)
        self._set_walls(m, walls, wall_x)
        self._set_wall_penalty(m, c)

        m.period = tuple(self._period.tolist())
        m.period_lo = tuple(self._period_lo.tolist())
        m.bounds_lo, m.bounds_hi = tuple(lo.tolist()), tuple(hi.tolist())
        m.grid_cell, m.grid_dims = cell, dims
        m.search_radius = radius
        return m
