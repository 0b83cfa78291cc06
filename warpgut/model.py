"""Model: the static arrays and parameters of a simulation (Newton-style), made by ModelBuilder.finalize."""

from __future__ import annotations

import numpy as np
import warp as wp

from warpgut.kernels.walls import MOTION_STATIC
from warpgut.state import State

KERNELS = ("cubic", "wendland_c2", "cubic_tc")
"""Smoothing kernels (kernels/smoothing.py), in the order of their ids KERNEL_CUBIC, KERNEL_WENDLAND_C2,
KERNEL_CUBIC_TC (the cubic spline with the Thomas & Couchman 1992 gradient)."""


def kernel_id(kernel: str) -> int:
    """The kernels/smoothing.py id of a kernel name; InputError for an unknown one."""
    from warpgut.errors import InputError

    if kernel not in KERNELS:
        raise InputError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    return KERNELS.index(kernel)


class Model:
    """Static description of a particle system: particles' masses and materials, material tables,
    wall particles at rest with their motion groups, and numerical parameters.

    Every array lives on ``device``; shapes are given as [count] or [count, 3].
    """

    def __init__(self, device):
        self.device = wp.get_device(device)

        self._init_numerics()
        self._init_particles()
        self._init_materials()
        self._init_solids()
        self._init_wall_particles()
        self._init_wall_motions()
        self._init_wall_surface()
        self._init_wall_penalty()
        self._init_domain()

    def _init_numerics(self):
        """Declare the numerical parameters: particle spacing, smoothing length and kernel, the normalisations of the
        viscous and pressure sums, gravity, the sound speed of eq 3 and the density diffusion coefficient;
        defaults until ModelBuilder.finalize sets them."""
        self.dx: float = 0.0
        """Initial particle spacing [m]."""
        self.h: float = 0.0
        """Smoothing length [m]."""
        self.kernel: str = "cubic"
        """Smoothing kernel, one of KERNELS."""
        self.xi: float = 0.0
        """Normalisation constant of Cleary's viscous term (eq 2) for this h / dx [-]."""
        self.grad_norm: float = 1.0
        """1 / kappa: lattice normalisation of the pressure and continuity sums [-]."""
        self.eta2: float = 0.0
        """Regulariser of the viscous term [m^2]."""
        self.gravity = (0.0, 0.0, 0.0)
        """Body acceleration [m/s^2]."""
        self.mach: float = 0.1
        """Mach number of the reference speed that sets the sound speed (eq 3)."""
        self.reference_speed: float = 0.0
        """Largest flow speed expected [m/s]; c = reference_speed / mach."""
        self.sound_speed: float = 0.0
        """Sound speed of the fluid [m/s]."""

        self.density_diffusion: float = 0.1
        """Coefficient delta of the density diffusion term (0 = the paper's plain continuity)."""

    def _init_particles(self):
        """Declare the per-particle arrays: masses and material ids on the device and the host copies of the initial
        positions, velocities, densities and solid yield stresses; empty (None) until ModelBuilder.finalize."""
        self.particle_count: int = 0
        self.particle_mass: wp.array | None = None
        """Particle masses [kg], shape [particle_count]."""
        self.particle_material: wp.array | None = None
        """Material index of each particle, shape [particle_count]."""
        self.particle_q0: np.ndarray | None = None
        """Initial positions [m] (host copy), shape [particle_count, 3]."""
        self.particle_v0: np.ndarray | None = None
        """Initial velocities [m/s] (host copy), shape [particle_count, 3]."""
        self.particle_rho0: np.ndarray | None = None
        """Initial densities [kg/m^3] (host copy), shape [particle_count]."""
        self.solid_yield0: np.ndarray | None = None
        """Initial yield stress of each solid particle [Pa] (host copy), shape [solid_count]."""

    def _init_materials(self):
        """Declare the material tables, one entry per material id: reference density, sound speed, viscosity, rheology
        and the solid parameters of eqs 18-19 (moduli, yield, hardening, fracture, artificial stress and viscosity,
        kernel-gradient correction); empty (None) until ModelBuilder.finalize."""
        self.materials: list = []
        """Material descriptions (warpgut.materials), indexed by material id."""
        self.material_rho0: wp.array | None = None
        """Reference density of each material [kg/m^3]."""
        self.material_c: wp.array | None = None
        """Sound speed of each material [m/s]."""
        self.material_mu: wp.array | None = None
        """Dynamic viscosity of each material [Pa s] (0 for solids)."""
        self.material_kind: wp.array | None = None
        """Rheology of each material: 0 fluid, 1 elastic, 2 elastic-plastic, 3 elastic-brittle."""
        self.material_wave_speed: wp.array | None = None
        """Speed in the eq-4 time step [m/s]: c for fluids, sqrt((K + 4G/3) / rho0) for solids."""
        self.material_G: wp.array | None = None
        """Shear modulus G [Pa] (solids)."""
        self.material_modulus: wp.array | None = None
        """K + 4G/3 of eq 19 [Pa] (solids)."""
        self.material_yield: wp.array | None = None
        """Initial yield stress [Pa] (solids)."""
        self.material_hardening: wp.array | None = None
        """Hardening modulus H [Pa] (solids)."""
        self.material_threshold: wp.array | None = None
        """Threshold strain TS [-] (solids)."""
        self.material_weibull: wp.array | None = None
        """Weibull modulus m [-] (solids)."""
        self.material_alpha13: wp.array | None = None
        """alpha^(1/3) of eq 18 (solids)."""
        self.material_tensile: wp.array | None = None
        """Coefficient of Gray et al.'s artificial stress [-] (solids)."""
        self.material_correction: wp.array | None = None
        """1 where the solid material uses the Bonet & Lok (1999) kernel-gradient correction (solids)."""
        self.gradient_correction: bool = False
        """True when some material uses the kernel-gradient correction (the solver then computes it)."""
        self.material_av_alpha: wp.array | None = None
        """Artificial viscosity alpha [-] (solids)."""
        self.material_av_beta: wp.array | None = None
        """Artificial viscosity beta [-] (solids)."""

    def _init_solids(self):
        """Declare the fluid / solid particle ranges, the solid bodies (beads) with their masses and materials, and the
        spring-dashpot contact parameters, stable step and history size; none until ModelBuilder.finalize."""
        self.fluid_count: int = 0
        """Fluid particles come first: indices [0, fluid_count)."""
        self.solid_count: int = 0
        """Solid particles follow: indices [fluid_count, particle_count); solid index s = i - fluid_count."""
        self.particle_body: wp.array | None = None
        """Body of each particle (-1 for fluid), shape [particle_count]."""
        self.particle_body_np: np.ndarray | None = None
        """Host copy of particle_body."""
        self.body_count: int = 0
        """Number of solid bodies (beads)."""
        self.body_mass: wp.array | None = None
        """Mass of each body [kg], shape [body_count]."""
        self.body_material: list = []
        """Material id of each body."""
        self.contact = None
        """warpgut.materials.ContactParams of the spring-dashpot contact (None without bodies)."""
        self.contact_time_step: float = float("inf")
        """Stable step of the contact springs on the lightest solid particle, 0.2 sqrt(m / max(k_n, k_t)) [s]."""
        self.contact_history_slots: int = 0
        """Rows of the contact history arrays of a State: one wall slot and ContactParams.history_slots
        particle slots per solid particle (0 without solids)."""

    def _init_wall_particles(self):
        """Declare the wall particles at rest: positions, normals, areas, volumes, depths and motion groups, with the
        switches and coefficients of the wall sums (stretch, damping, fill, crowding); defaults until
        ModelBuilder.finalize."""
        self.wall_count: int = 0
        self.wall_rest_x: wp.array | None = None
        """Wall particle rest positions [m], shape [wall_count, 3]."""
        self.wall_normal: wp.array | None = None
        """Wall normals into the fluid, shape [wall_count, 3]."""
        self.wall_area: wp.array | None = None
        """Surface area per wall node at rest [m^2] (0 behind the surface), shape [wall_count]."""
        self.wall_volume: wp.array | None = None
        """Volume per wall particle at rest (viscous term, Adami wall sums) [m^3], shape [wall_count]."""
        self.wall_stretch: bool = True
        """A deforming wall's particles (antral rings, sampled meshes, the peristaltic material wall) carry their
        rest area and volume times the local area stretch of the surface (State.wall_area, wall_volume), so that
        particles bunched by a contraction represent the surface they share; False keeps the rest values."""
        self.wall_damping: float = 0.0
        """Dashpot rate of the wall penalty [1/s]: a fluid particle within a node's reach also takes -A_w W2D gamma
        ((v_a - v_w) . n) n (kernels/fluid.py wall_pair_terms; ModelBuilder.wall_damping x c / r0)."""
        self.wall_fill: float = 1.1
        """Largest share of a fluid particle's kernel support that the fluid and the wall particles fill together:
        the wall's volumes in its sums are scaled down beyond it (kernels/fluid.py wall_fill_factor); 0: no limit."""
        self.wall_crowding: bool = True
        """The penalty of each wall node is divided by the summed surface weight of the nodes with like normals
        where that exceeds one (kernels/fluid.py like_normal_surface_weight): a wall pushes once however its nodes
        crowd."""
        self.wall_depth: wp.array | None = None
        """Distance of each wall particle behind the wall surface [m], shape [wall_count]."""
        self.wall_group: wp.array | None = None
        """Motion group of each wall particle, shape [wall_count]."""

    def _init_wall_motions(self):
        """Declare the wall motions: the motion of each group with its parameter rows, and the particle ranges, faces,
        barycentric coordinates and ring weights of the sampled-mesh and ring-rigged (antral) groups; none until
        ModelBuilder.finalize."""
        self.wall_motions: list = []
        """Motion of each wall group (warpgut.walls.WallMotion)."""
        self.wall_group_kind: wp.array | None = None
        self.wall_group_params: wp.array | None = None
        """Motion parameter rows, shape [group_count, 8]."""
        self.wall_ring_motion = None
        """warpgut.walls.RingMotion of the ring-rigged (antral) wall group, or None."""
        self.wall_sampled_motion = None
        """warpgut.walls.SampledMeshMotion of the wall group driven by sampled vertices, or None."""
        self.wall_sampled_start: int = 0
        """First wall particle of the sampled group: it holds [wall_sampled_start, + wall_sampled_count)."""
        self.wall_sampled_count: int = 0
        self.wall_sampled_face: wp.array | None = None
        """Triangle (vertex ids) holding each sampled-group particle's surface point, shape [wall_sampled_count]."""
        self.wall_sampled_bary: wp.array | None = None
        """Barycentric coordinates of that point [-], shape [wall_sampled_count, 3]."""
        self.wall_sampled_rest: wp.array | None = None
        """Rest vertices of the sampled mesh [m], shape [V, 3]."""
        self.wall_rig_start: int = 0
        """First wall particle of the ring-rigged group: it holds [wall_rig_start, wall_rig_start + wall_rig_count)."""
        self.wall_rig_count: int = 0
        """Number of ring-rigged wall particles (0 without an antral wall)."""
        self.wall_rig_lower: wp.array | None = None
        """Lower of the two nearest rings of each rigged particle, extended numbering (0 and R + 1 are fixed
        virtual rings), shape [wall_rig_count]."""
        self.wall_rig_weight: wp.array | None = None
        """Weight of ring lower + 1 [-], shape [wall_rig_count]."""
        self.wall_rig_radial: wp.array | None = None
        """Offset of each rigged particle's surface point from the centreline, perpendicular to it [m],
        shape [wall_rig_count, 3]."""

    def _init_wall_surface(self):
        """Declare the moving mesh wall whose normals and areas follow its surface: its particle range, node count,
        triangles, rest points and areas of the surface nodes, and the orientation sign; none until
        ModelBuilder.finalize."""
        self.wall_surface_start: int = 0
        """First particle of the moving mesh wall (antral or sampled) whose normals and areas follow its moving
        surface: it holds [wall_surface_start, + wall_surface_count), its first wall_surface_nodes particles under
        the nodes of the triangles wall_surface_faces and each later layer in the same order (0 particles: none)."""
        self.wall_surface_count: int = 0
        self.wall_surface_nodes: int = 0
        self.wall_surface_faces: wp.array | None = None
        """Triangles over the surface nodes (ids local to the group), shape [F, 3]."""
        self.wall_surface_node_face_start: wp.array | None = None
        self.wall_surface_node_faces: wp.array | None = None
        """The triangles at each surface node (CSR): node k's are wall_surface_node_faces[start[k] : start[k + 1]] in
        increasing order, start of shape [wall_surface_nodes + 1], the faces [3 F] (kernels/walls.py
        surface_gather)."""
        self.wall_surface_rest_points: wp.array | None = None
        """Rest surface point of each surface node (the first-layer particle's, on the mesh) [m], shape
        [wall_surface_nodes, 3]."""
        self.wall_surface_rest_area: wp.array | None = None
        """Rest area of each surface node (a third of its triangles') [m^2], shape [wall_surface_nodes]."""
        self.wall_surface_sign: float = 1.0
        """+1 or -1: the orientation that turns the triangles' area vectors to the fluid's side."""

    def _init_wall_penalty(self):
        """Declare the wall penalty parameters: strength D [m^2/s^2], cut-off r0 [m], exponents (p1, p2), and whether
        wall particles also enter the continuity and pressure sums (Adami et al. 2012)."""
        self.wall_strength: float = 0.0
        """Penalty strength D [m^2/s^2]."""
        self.wall_r0: float = 0.0
        """Penalty cut-off distance [m]."""
        self.wall_adami: bool = False
        """Wall particles also enter the continuity and pressure sums with the wall pressure of Adami et al.
        (2012) (design, beyond the paper's penalty-only walls)."""
        self.wall_exponents = (4.0, 2.0)
        """Exponents (p1, p2) of the penalty."""

    def _init_domain(self):
        """Declare the domain: the periodic box (period per axis and lower corner) [m], the bounds that stop the run
        [m], and the hash grid's cell size [m] and dimensions."""
        self.period = (0.0, 0.0, 0.0)
        """Period length per axis [m], 0 where not periodic."""
        self.period_lo = (0.0, 0.0, 0.0)
        """Lower corner of the periodic box [m]."""
        self.bounds_lo = (0.0, 0.0, 0.0)
        """Lower corner of the domain [m]: a particle outside it stops the run."""
        self.bounds_hi = (0.0, 0.0, 0.0)
        """Upper corner of the domain [m]."""
        self.grid_cell: float = 0.0
        """Hash grid cell size [m] (at least the search radius)."""
        self.grid_dims = (1, 1, 1)
        """Hash grid dimensions; along periodic axes dims * cell equals the period."""

    @property
    def walls_static(self) -> bool:
        """True where the model has wall particles and every wall group is at rest (walls.MOTION_STATIC, no ring-rigged
        or sampled group): their positions, velocities, normals, areas and volumes are those of t = 0 at every
        stage."""
        return bool(self.wall_count) and all(mo.kind == MOTION_STATIC for mo in self.wall_motions) and \
            self.wall_ring_motion is None and self.wall_sampled_motion is None

    def state(self) -> State:
        """A new State at t = 0 from the initial particle data."""
        s = State()
        s.time = 0.0
        s.particle_x = wp.array(self.particle_q0, dtype=wp.vec3, device=self.device)
        s.particle_v = wp.array(self.particle_v0, dtype=wp.vec3, device=self.device)
        s.particle_rho = wp.array(self.particle_rho0, dtype=float, device=self.device)
        s.particle_rho_residual = wp.zeros(self.particle_count, dtype=float, device=self.device)
        s.particle_pressure = wp.zeros(self.particle_count, dtype=float, device=self.device)
        s.particle_id = wp.array(np.arange(self.particle_count, dtype=np.int32), dtype=wp.int32, device=self.device)
        ns = self.solid_count
        s.solid_stress = wp.zeros(ns, dtype=wp.mat33, device=self.device)
        s.solid_plastic_strain = wp.zeros(ns, dtype=float, device=self.device)
        s.solid_damage = wp.zeros(ns, dtype=float, device=self.device)
        ys = self.solid_yield0 if ns else np.zeros(0)
        s.solid_yield_stress = wp.array(ys, dtype=float, device=self.device)
        # contact history (kernels/contact.py): every slot empty, CONTACT_FREE = -1
        s.contact_partner = wp.full((self.contact_history_slots, ns), -1, dtype=wp.int32, device=self.device)
        s.contact_xi = wp.zeros((self.contact_history_slots, ns), dtype=wp.vec3, device=self.device)
        s.wall_x = wp.clone(self.wall_rest_x)
        s.wall_v = wp.zeros(self.wall_count, dtype=wp.vec3, device=self.device)
        s.wall_normal = wp.clone(self.wall_normal)
        s.wall_area = wp.clone(self.wall_area)
        s.wall_volume = wp.clone(self.wall_volume)
        return s
