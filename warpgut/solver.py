"""SolverWCSPH: one predictor-corrector step of the weakly compressible SPH fluid with moving walls, and of the
SPH solids (elastic, elastic-plastic, elastic-brittle beads with contact) when the model has any."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields, replace

import numpy as np
import warp as wp

from warpgut.kernels import contact, fluid, integrate, neighbors, ordering, reduce, solid, walls
from warpgut.model import Model, kernel_id
from warpgut.ordering import morton_cell_side
from warpgut.state import State

INTEGRATORS = ("epec", "pec")
"""The step's schemes (SolverWCSPH integrator): "epec" evaluates the rates at t and at t + dt/2 (the paper's
predictor-corrector, Monaghan 1989); "pec" takes the predictor's rates from the previous step's corrector, one
evaluation a step (PySPH's PECIntegrator; docs/model.md, "One evaluation a step")."""


@dataclass(frozen=True)
class SolverConfig:
    """The step's choices that are the solver's, in one object (``SolverWCSPH(model, config)``, ``solver.config``);
    the model's own (the kernel, the wall pressure, the density diffusion, the walls' sampling) are the builder's
    (Model.kernel, wall_adami, density_diffusion). ValueError for a value out of range."""

    integrator: str = "epec"
    """The scheme, one of INTEGRATORS: "epec" the paper's two rate evaluations a step, "pec" one."""
    cfl: float = 1.0
    """Factor on the time step of eq 4 (1: the paper's step)."""
    neighbor_reuse: bool = True
    """False rebuilds the neighbour lists at every step (for comparison)."""
    sort_liquid: bool = False
    """True sorts the liquid's rows along a Morton curve of cells of side h (kernels/ordering.py) at every
    neighbour-list build after the first, so that neighbours stay near in memory as the flow mixes them: the state's
    per-particle arrays (particle_id with them), the lagged rates and the model's particle_mass and
    particle_material are permuted in place, the solids' rows never move. Not with rate_hooks (they name particles
    by row)."""

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator {self.integrator!r}: one of {', '.join(INTEGRATORS)}")
        if not (math.isfinite(float(self.cfl)) and float(self.cfl) > 0.0):
            raise ValueError(f"cfl must be a finite factor > 0, got {self.cfl!r}")
        object.__setattr__(self, "cfl", float(self.cfl))
        object.__setattr__(self, "neighbor_reuse", bool(self.neighbor_reuse))
        object.__setattr__(self, "sort_liquid", bool(self.sort_liquid))


def _config_field(name: str) -> property:
    """A SolverWCSPH attribute that reads SolverConfig's field ``name`` and, set, replaces the config by one with the
    new value (checked as the config checks it)."""
    if name not in {f.name for f in fields(SolverConfig)}:
        raise AttributeError(f"SolverConfig has no field {name!r}")

    def get(self):
        return getattr(self.config, name)

    def set_(self, value):
        self.config = replace(self.config, **{name: value})

    return property(get, set_, doc=f"SolverConfig.{name} of self.config (settable).")


class SolverWCSPH:
    """Monaghan's second-order predictor-corrector (paper §2.1.1) over continuity (eq 1), momentum with
    Cleary's viscous term (eq 2), the Tait EOS (eq 3) and the wall penalty of §2.1.6.

    Neighbours come from Verlet lists (fluid-fluid and fluid-wall) built through wp.HashGrid with a
    search radius of 2h plus a skin, and rebuilt only once some particle or wall node has moved more than
    a fraction of the skin since the last build; both rate evaluations of every step use them.

    Args:
        model: the Model to simulate.
        config: the step's choices (SolverConfig; the defaults if None).
        **choices: SolverConfig fields that replace the config's (``integrator="pec"``, ``cfl=0.5``, ...);
            TypeError for a name that is not one.
    """

    integrator = _config_field("integrator")
    cfl = _config_field("cfl")
    neighbor_reuse = _config_field("neighbor_reuse")
    sort_liquid = _config_field("sort_liquid")

    REBUILD_FRACTION = 0.8
    """Rebuild once twice the largest bound on a point's displacement (LEAD_STEPS) exceeds this fraction of the skin:
    two points approaching each other close the gap by at most the sum of their displacements, so a pair within
    the support 2h was within the search radius at the last build while twice the largest displacement is under
    the skin; the fifth left over is for what the velocity does not tell over the lead steps (an acceleration
    a moves a point a (LEAD_STEPS dt)^2 / 2 further: 23 um, a tenth of the skin at dx 0.6 mm, takes 1.3e4 m/s^2)."""
    LEAD_STEPS = 2.0
    """The check's bound on a point's displacement is its displacement since the last build plus this many steps
    of its motion at its velocity: the rest of the step being taken (its midpoint stage included) and, where the
    check is lagged (lagged_check), the step that reads it."""

    def __init__(self, model: Model, config: SolverConfig | None = None, **choices):
        self.config = replace(config or SolverConfig(), **choices)
        """The step's choices (SolverConfig); integrator, cfl, neighbor_reuse and sort_liquid read and set it."""
        self.model = model
        self._rates_ready = False  # "pec": self._acc, _drho, _dS hold the last corrector's rates
        self.generation = 0
        """Changes whenever an array that a captured advance holds is allocated anew (a list or the per-pair arrays
        grown): a graph captured before is stale then."""
        self.capturing = False
        """True while advance is being captured as a graph (Simulation): its host parts then change nothing that the
        graph would keep (prepare_stages did them)."""
        self._init_neighbor_lists()
        self.rate_hooks: list = []
        """Kinematic constraints on particles (held or driven ones), applied around every rate evaluation, the
        predictor's and the corrector's: objects with ``before_rates(solver, x, v)`` and ``after_rates(solver, x,
        v, acc, drho)`` (either may be absent), called with the stage's positions [m] and velocities [m/s] and,
        after, the rates into which they may write: accelerations [m/s^2] and density rates [kg/(m^3 s)], shape
        [particle_count]. A held particle has its acceleration zeroed after; a driven one, its acceleration
        replaced by the prescribed one, so that the motion holds at the midpoint too (overwriting x and v after
        the step leaves v(t + dt/2) = v + dt/2 a of the unconstrained forces). The validation cases plate and yield
        use it (warpgut/validate)."""
        self.material_failure = True
        """False holds the solids' damage (eq 17-19) and plastic flow (eq 12-16) where they are, so that the solids
        stay elastic: Simulation.settle, whose start-up transient is numerical, not a load the meal feels."""
        self.lagged_check = wp.get_device(model.device).is_cuda and os.environ.get("WARPGUT_SYNC_CHECK", "") != "1"
        """On a GPU the neighbour-list displacement check reads the previous step's figure (a pinned copy waited on
        through an event), so that the host never waits for the device inside a step; False (on the CPU, or with
        the environment variable WARPGUT_SYNC_CHECK=1) reads the current one."""
        if self.lagged_check:
            self._disp_host = wp.zeros(1, dtype=float, device="cpu", pinned=True)
            self._disp_event = wp.Event(model.device)
            self._stream = wp.get_stream(model.device)
        self._disp_pending = False
        self._built = False
        self.rebuilds = 0
        """Number of neighbour-list builds so far."""
        self.sorts = 0
        """Number of liquid sorts so far (sort_liquid)."""
        self.static_walls = model.walls_static
        """True (Model.walls_static) steps the walls by copying them: the midpoint's rates read the step's own wall
        arrays and the new state's are copies of them, with no wall-motion launch (what prescribed_wall_motion
        would write for walls at rest, bit for bit)."""
        self._carry_ids = False  # a sort's ids still to be copied into the next step's output state (carry_order)
        self._init_stage_arrays()
        self._init_wall_motion_arrays()
        self.params = self._sph_params()
        self._init_solid_arrays()

    def _init_neighbor_lists(self) -> None:
        """The hash grids, the Verlet lists (fluid-fluid and fluid-wall, and wall-fluid for the wall pressure of
        Adami et al. (2012)) with their starting capacities, shapes (capacity, particle_count) and (capacity,
        wall_count), the wall list's compact pair numbering, and the positions [m] of the last build that the
        displacement check compares against; all empty until update_neighbors builds them."""
        model = self.model
        dev = model.device
        n, nw = model.particle_count, model.wall_count
        self.grid = wp.HashGrid(*model.grid_dims, device=dev)
        self.wall_grid = wp.HashGrid(*model.grid_dims, device=dev)
        self.skin = model.search_radius - 2.0 * model.h
        self._capacity = 96
        self._wall_capacity = 64
        self._nbr_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self._wall_nbr_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self._nbr = wp.zeros((self._capacity, n), dtype=wp.int32, device=dev)
        self._wall_nbr = wp.zeros((self._wall_capacity, n), dtype=wp.int32, device=dev)
        # the wall list's real pairs in a compact numbering (neighbors.pair_owners) and their terms
        self._wall_start = wp.zeros(n, dtype=wp.int32, device=dev)
        self._wall_pairs = 0  # the real pairs' count as of the last build (wall_pair_count)
        self._allocate_wall_pairs(1)
        self._pair_total = wp.zeros(1, dtype=wp.int32, device=dev)
        # wall -> fluid lists and the wall pressure of Adami et al. (2012)
        self._wf_capacity = 96
        self._wf_count = wp.zeros(nw, dtype=wp.int32, device=dev)
        self._wf_nbr = wp.zeros((self._wf_capacity, nw), dtype=wp.int32, device=dev)
        self._wall_p = wp.zeros(nw, dtype=float, device=dev)
        self._wall_rho = wp.zeros(nw, dtype=float, device=dev)  # 0: dry (no fluid mirrored), until the Adami pass
        # what the wall pair kernels gather of each wall particle, packed (fluid.pack_wall_state)
        self._wall_xa = wp.zeros(nw, dtype=wp.vec4, device=dev)
        self._wall_nv = wp.zeros(nw, dtype=wp.vec4, device=dev)
        self._wall_vd = wp.zeros(nw, dtype=wp.vec4, device=dev)
        self._wall_pr = wp.zeros(nw, dtype=wp.vec2, device=dev)
        self._max_count = wp.zeros(1, dtype=wp.int32, device=dev)
        self._x_built = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._wall_x_built = wp.zeros(nw, dtype=wp.vec3, device=dev)
        self._disp = wp.zeros(1, dtype=float, device=dev)
        self._disp_partial = wp.zeros(reduce.partial_threads(n + nw), dtype=float, device=dev)

    def _init_stage_arrays(self) -> None:
        """Scratch of one step: the rates (accelerations [m/s^2], density rates [kg/(m^3 s)]), p / rho^2, the
        predictor's midpoint particle state (positions [m], velocities [m/s], densities [kg/m^3], pressures [Pa]), shape
        [particle_count], its wall arrays in update_walls' order, shape [wall_count] (the normals, areas and volumes
        starting as the model's), the time step's device minimum [s] (and its per-thread partial minima), the step's
        clock (t, dt) [s] and the time of the wall's stage [s] (float64; kernels/integrate.py step_clock,
        stage_time)."""
        model = self.model
        dev = model.device
        n, nw = model.particle_count, model.wall_count
        self._acc = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._drho = wp.zeros(n, dtype=float, device=dev)
        self._p_over_rho2 = wp.zeros(n, dtype=float, device=dev)
        # what the fluid's rates gather of each neighbour, packed (fluid.pack_neighbor_state)
        self._xm = wp.zeros(n, dtype=wp.vec4, device=dev)
        self._vrho = wp.zeros(n, dtype=wp.vec4, device=dev)
        self._pmu = wp.zeros(n, dtype=wp.vec2, device=dev)
        self._x_half = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._v_half = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._rho_half = wp.zeros(n, dtype=float, device=dev)
        self._p_half = wp.zeros(n, dtype=float, device=dev)
        self._wall_x_half = wp.zeros(nw, dtype=wp.vec3, device=dev)
        self._wall_v_half = wp.zeros(nw, dtype=wp.vec3, device=dev)
        self._wall_n_half = wp.clone(model.wall_normal)
        self._wall_area_half = wp.clone(model.wall_area)
        self._wall_volume_half = wp.clone(model.wall_volume)
        self._dt = wp.zeros(1, dtype=float, device=dev)
        self._dt_partial = wp.zeros(reduce.partial_threads(n), dtype=float, device=dev)  # fluid.cleary_time_step
        self._clock = wp.zeros(2, dtype=wp.float64, device=dev)
        self._stage_t = wp.zeros(1, dtype=wp.float64, device=dev)

    def _init_wall_motion_arrays(self) -> None:
        """Device arrays of the prescribed wall motions that update_walls fills, each only where the model has that
        motion: the two samples of a sampled mesh motion bracketing the stage time (vertex positions [m]), the ring
        contraction fractions [-] and their rates [1/s] of a ring motion (and its table of ring states, shape
        (TABLE_ROWS, ring_count), where it has one), and the per-node sums (normals, areas [m^2]) of a moving
        surface."""
        model = self.model
        dev = model.device
        if model.wall_sampled_motion is not None:
            # the two samples bracketing the current stage time (host -> device when the bracket changes)
            nv = len(model.wall_sampled_motion.rest_mesh.vertices)
            self._sm_p0 = wp.zeros(nv, dtype=wp.vec3, device=dev)
            self._sm_p1 = wp.zeros(nv, dtype=wp.vec3, device=dev)
            self._sm_k = -1
        if model.wall_ring_motion is not None:
            # ring contractions and their rates at the current stage time (host -> device each update)
            rings = model.wall_ring_motion.ring_count
            self._ring_c = wp.zeros(rings, dtype=float, device=dev)
            self._ring_c_rate = wp.zeros(rings, dtype=float, device=dev)
            if model.wall_ring_motion.table_step > 0.0:
                # the motion's table of ring states, uploaded when it is refilled, interpolated on the device: one
                # copy for the predictor's stage and one for the corrector's, so that a step whose second stage
                # refills the table reads the table each stage read eagerly, captured or not (prepare_stages)
                shape = (model.wall_ring_motion.TABLE_ROWS, rings)
                self._ring_tabs = [{"c": wp.zeros(shape, dtype=float, device=dev),
                                    "rate": wp.zeros(shape, dtype=float, device=dev),
                                    "base": wp.zeros(1, dtype=wp.int32, device=dev), "serial": -1} for _ in range(2)]
        if model.wall_surface_count:
            # per-node sums of the moving surface's triangles (kernels/walls.py surface_gather)
            self._surf_n = wp.zeros(model.wall_surface_nodes, dtype=wp.vec3, device=dev)
            self._surf_area = wp.zeros(model.wall_surface_nodes, dtype=float, device=dev)

    def _sph_params(self) -> fluid.SPHParams:
        """The kernels' fluid.SPHParams from the model: smoothing length and search radius [m], Cleary's xi and
        eta^2 (eq 2), gravity [m/s^2], the periodic box [m], the wall penalty of §2.1.6, the density diffusion, the
        wall options, the fluid particle count, the spacing dx [m] and the kernel's id."""
        model = self.model
        p = fluid.SPHParams()
        p.h = model.h
        p.radius = model.search_radius
        p.xi = model.xi
        p.grad_norm = model.grad_norm
        p.eta2 = model.eta2
        p.gravity = wp.vec3(*model.gravity)
        p.period = wp.vec3(*model.period)
        p.period_lo = wp.vec3(*model.period_lo)
        p.wall_strength = model.wall_strength
        p.wall_r0 = model.wall_r0
        p.wall_p1, p.wall_p2 = model.wall_exponents
        p.delta = model.density_diffusion
        p.beta_floor = 0.5 * model.dx
        p.wall_adami = int(model.wall_adami)
        p.wall_crowding = int(model.wall_crowding)
        p.wall_fill = float(model.wall_fill)
        p.wall_damping = float(model.wall_damping)
        p.n_fluid = int(model.fluid_count)
        p.spacing = float(model.dx)
        p.kernel = kernel_id(model.kernel)
        return p

    def _init_solid_arrays(self) -> None:
        """The solids' scratch arrays, shape [solid_count]: sigma / rho^2 and the artificial stress, the
        kernel-gradient correction (grad_norm I until a material asks for Bonet and Lok's), and, only when the model
        has solid particles, the stress rates, the predictor's midpoint stress, yield stress [Pa] and plastic
        strain, the bodies' contact counts, the colour gradients, the per-lane pair sums (solid_pair_terms),
        the solid.SolidParams of the contact, the tangential spring's stiffness and damping ratio, and the
        predictor's contact history, shape (history slots, solid_count). Needs self.params (_sph_params)."""
        model = self.model
        dev = model.device
        # solids: scratch arrays and parameters, only when the model has solid particles
        ns = model.solid_count
        self._sigma_rho2 = wp.zeros(ns, dtype=wp.mat33, device=dev)
        self._art = wp.zeros(ns, dtype=wp.mat33, device=dev)
        # kernel-gradient correction per solid particle: the plain grad_norm I unless a material asks for it
        gn = float(self.params.grad_norm)
        self._corr = wp.array(np.tile(gn * np.eye(3, dtype=np.float32), (ns, 1, 1)), dtype=wp.mat33, device=dev)
        if not ns:
            return
        self._dS = wp.zeros(ns, dtype=wp.mat33, device=dev)
        self._S_half = wp.zeros(ns, dtype=wp.mat33, device=dev)
        self._yield_half = wp.zeros(ns, dtype=float, device=dev)
        self._eps_half = wp.zeros(ns, dtype=float, device=dev)
        self._body_contacts = wp.zeros(model.body_count, dtype=float, device=dev)
        self._colour_grad = wp.zeros(ns, dtype=wp.vec3, device=dev)
        self._near_other = wp.zeros(ns, dtype=wp.int32, device=dev)  # contact.other_body_neighbours, at list builds
        self._allocate_solid_pairs((solid.SOLID_PAIR_LANES, ns))
        sp = solid.SolidParams()
        sp.n_fluid = int(model.fluid_count)
        sp.spacing = model.dx
        sp.contact_stiffness = model.contact.stiffness
        sp.contact_zeta = model.contact.damping_ratio
        sp.friction = model.contact.friction
        self.solid_params = sp
        self._k_t = float(model.contact.effective_tangential_stiffness)
        self._zeta_t = float(model.contact.effective_tangential_damping_ratio)
        # contact history of the predictor evaluation (the State holds the step's in and out)
        slots = model.contact_history_slots
        self._contact_partner_half = wp.full((slots, ns), -1, dtype=wp.int32, device=dev)
        self._contact_xi_half = wp.zeros((slots, ns), dtype=wp.vec3, device=dev)
        self._contact_overflow = wp.zeros(1, dtype=wp.int32, device=dev)

    @property
    def body_contacts(self) -> np.ndarray:
        """Contacts each body counted at the last rate evaluation (contact.count_contacts), shape [body_count] (a
        device read)."""
        return self._body_contacts.numpy()

    @property
    def list_capacities(self) -> tuple[int, int, int]:
        """The slots per particle of the padded neighbour lists now: fluid-fluid, particle-wall and wall-fluid (a host
        figure; each grows at a rebuild that finds more neighbours)."""
        return self._capacity, self._wall_capacity, self._wf_capacity

    @property
    def wall_pair_count(self) -> int:
        """Particle-wall pairs in the wall neighbour list as of its last build (a host figure, no device read)."""
        return self._wall_pairs

    @property
    def contact_history_overflow(self) -> int:
        """Contact evaluations (two per step) that found no free history slot since the start: their force
        acted, their tangential spring restarted from zero. Nonzero means ContactParams.history_slots is too
        small for the scene (one device read)."""
        if not self.model.solid_count:
            return 0
        return int(self._contact_overflow.numpy()[0])

    # ------------------------------------------------------------------------------------------
    def time_step(self, state: State) -> float:
        """The step of eq 4, min over particles of 0.5 h / (c + 2 xi mu / (h rho)), times the CFL factor [s]."""
        m = self.model
        self._dt.fill_(1.0e30)
        wp.launch(
            fluid.cleary_time_step,
            dim=len(self._dt_partial),
            inputs=[state.particle_rho, m.particle_material, m.material_wave_speed, m.material_mu, m.h, m.xi],
            outputs=[self._dt_partial],
            device=m.device,
        )
        reduce.launch_min(self._dt_partial, self._dt, m.device)
        return self.cfl * min(float(self._dt.numpy()[0]), m.contact_time_step)

    def time_step_limits(self, state: State) -> dict:
        """Each limit of the step [s], times the CFL factor, as time_step combines them (host arrays, one read of
        the densities): "fluid_sound" 0.5 h / c and "fluid_viscous" h^2 rho / (4 xi mu) over the liquid (eq 4 takes
        0.5 h / (c + 2 xi mu / (h rho)) per particle, "fluid" below), "solid_sound" 0.5 h / sqrt((K + 4G/3) /
        rho0) over the solids, "contact" Model.contact_time_step; absent where the model has no such particle, and
        "step" the one time_step takes. For the record of a run or a bench: what sets the step."""
        m = self.model
        rho = state.particle_rho.numpy()
        mat = m.particle_material.numpy()
        kind = m.material_kind.numpy()[mat]
        c = m.material_wave_speed.numpy()[mat].astype(np.float64)
        mu = m.material_mu.numpy()[mat].astype(np.float64)
        h, xi = float(m.h), float(m.xi)
        out = {}
        fluid_ = kind == solid.KIND_FLUID
        if fluid_.any():
            out["fluid_sound"] = float(np.min(0.5 * h / c[fluid_]))
            visc = 2.0 * xi * mu[fluid_] / (h * rho[fluid_].astype(np.float64))
            if np.any(visc > 0.0):
                out["fluid_viscous"] = float(np.min(0.5 * h / visc[visc > 0.0]))
            out["fluid"] = float(np.min(0.5 * h / (c[fluid_] + visc)))
        if (~fluid_).any():
            out["solid_sound"] = float(np.min(0.5 * h / c[~fluid_]))
        if math.isfinite(m.contact_time_step):
            out["contact"] = float(m.contact_time_step)
        out = {k: self.cfl * v for k, v in out.items()}
        out["step"] = min(out.get("fluid", math.inf), out.get("solid_sound", math.inf), out.get("contact", math.inf))
        return out

    def update_walls(self, t: float, wall_x: wp.array, wall_v: wp.array, wall_n: wp.array, wall_area: wp.array,
                     wall_volume: wp.array) -> None:
        """Wall particle positions, velocities, normals, surface areas and volumes at time t [s] from the prescribed
        motions (the areas and volumes following the wall surface's stretch where Model.wall_stretch is set)."""
        if self.model.wall_count == 0:
            return
        self._stage_t.fill_(float(t))
        self._move_walls(float(t), 1, wall_x, wall_v, wall_n, wall_area, wall_volume)

    def _stage_walls(self, fraction: float, t: float, walls_out: tuple) -> None:
        """The walls at the stage time t + fraction dt of the step's clock (update_walls' arrays walls_out); t: the
        same time [s] on the host, for the motions' host parts (the ring table's rows, prepare_stages)."""
        if self.model.wall_count == 0:
            return
        wp.launch(integrate.stage_time, dim=1, inputs=[self._clock, float(fraction)], outputs=[self._stage_t],
                  device=self.model.device)
        self._move_walls(t, 0 if fraction < 1.0 else 1, *walls_out)

    def _move_walls(self, t: float, stage: int, wall_x: wp.array, wall_v: wp.array, wall_n: wp.array,
                    wall_area: wp.array, wall_volume: wp.array) -> None:
        """update_walls at the time self._stage_t holds on the device, t [s] on the host; stage: the ring table copy
        (0: the predictor's, 1: the corrector's and update_walls')."""
        m = self.model
        stretch = int(m.wall_stretch)
        wp.launch(
            walls.prescribed_wall_motion,
            dim=m.wall_count,
            inputs=[m.wall_rest_x, m.wall_group, m.wall_group_kind, m.wall_group_params, m.wall_normal, m.wall_depth,
                    m.wall_area, m.wall_volume, stretch, self._stage_t],
            outputs=[wall_x, wall_v, wall_n, wall_area, wall_volume],
            device=m.device,
        )
        if m.wall_sampled_motion is not None and m.wall_sampled_count:
            self._sampled_wall_motion(t, wall_x, wall_v)
        if m.wall_ring_motion is not None and m.wall_rig_count:
            self._ring_wall_motion(t, stage, wall_x, wall_v)
        if m.wall_surface_count:
            self._surface_normals(stretch, wall_x, wall_n, wall_area, wall_volume)

    def _sampled_wall_motion(self, t: float, wall_x: wp.array, wall_v: wp.array) -> None:
        """The sampled mesh wall's particles at time t [s]: the two samples of Model.wall_sampled_motion bracketing t
        uploaded when the bracket changes, then walls.sampled_mesh_wall_motion writing their positions [m] and
        velocities [m/s] into the sampled rows of wall_x, wall_v (shape [wall_count])."""
        m = self.model
        mo = m.wall_sampled_motion
        k, alpha, inv_dt = mo.bracket(float(t))
        if k != self._sm_k:
            self._sm_p0.assign(mo.points[k])
            self._sm_p1.assign(mo.points[k + 1])
            self._sm_k = k
        a, b = m.wall_sampled_start, m.wall_sampled_start + m.wall_sampled_count
        wp.launch(
            walls.sampled_mesh_wall_motion,
            dim=m.wall_sampled_count,
            inputs=[m.wall_sampled_face, m.wall_sampled_bary, m.wall_rest_x[a:b], m.wall_sampled_rest, self._sm_p0,
                    self._sm_p1, alpha, inv_dt],
            outputs=[wall_x[a:b], wall_v[a:b]],
            device=m.device,
        )

    def _ring_wall_motion(self, t: float, stage: int, wall_x: wp.array, wall_v: wp.array) -> None:
        """The antral wall (paper §2.2.2) at time t [s]: the ring contractions [-] and rates [1/s] of
        Model.wall_ring_motion (its table, the stage's copy, interpolated on the device, or the host evaluation), then
        walls.ring_rigged_wall_motion writing the rigged particles' positions [m] and velocities [m/s] into their
        rows of wall_x, wall_v (shape [wall_count])."""
        m = self.model
        mo = m.wall_ring_motion
        if mo.table_step > 0.0:
            tab = self._ring_table_holding(t, stage)
            wp.launch(walls.interpolate_ring_table, dim=mo.ring_count,
                      inputs=[tab["c"], tab["rate"], tab["base"], float(mo.table_step), self._stage_t],
                      outputs=[self._ring_c, self._ring_c_rate], device=m.device)
        else:
            c, rate = mo.ring_state(t)
            self._ring_c.assign(c)  # float64 host -> float32 device
            self._ring_c_rate.assign(rate)
        a, b = m.wall_rig_start, m.wall_rig_start + m.wall_rig_count
        wp.launch(
            walls.ring_rigged_wall_motion,
            dim=m.wall_rig_count,
            inputs=[m.wall_rest_x[a:b], m.wall_rig_lower, m.wall_rig_weight, m.wall_rig_radial, self._ring_c,
                    self._ring_c_rate],
            outputs=[wall_x[a:b], wall_v[a:b]],
            device=m.device,
        )

    def _ring_table_holding(self, t: float, stage: int) -> dict:
        """The stage's device copy of the ring motion's table of ring states that holds time t [s] (its rows and its
        first row's index, uploaded when the motion has refilled it; RingMotion.ring_table). While advance is being
        captured (self.capturing), the copy as prepare_stages left it: no table is refilled or uploaded, since the
        graph would replay the upload of that moment at every launch."""
        tab = self._ring_tabs[stage]
        if self.capturing:
            return tab
        mo = self.model.wall_ring_motion
        row, _, c, rate, serial = mo.ring_table(t)
        if serial != tab["serial"]:
            tab["c"].assign(c)  # float64 host -> float32 device, once per table
            tab["rate"].assign(rate)
            tab["base"].fill_(int(math.floor(float(t) / mo.table_step)) - int(row))
            tab["serial"] = serial
        return tab

    def _surface_normals(self, stretch: int, wall_x: wp.array, wall_n: wp.array, wall_area: wp.array,
                         wall_volume: wp.array) -> None:
        """The moving mesh wall's normals, areas [m^2] and volumes [m^3] from its surface particles as they now stand
        in wall_x [m]: walls.surface_gather's per-node sums over the surface's triangles, then
        walls.surface_normals_stretch into the surface rows of wall_n, wall_area, wall_volume (shape [wall_count]);
        stretch: int(Model.wall_stretch)."""
        m = self.model
        a, b = m.wall_surface_start, m.wall_surface_start + m.wall_surface_count
        wp.launch(walls.surface_gather, dim=m.wall_surface_nodes,
                  inputs=[m.wall_surface_node_face_start, m.wall_surface_node_faces, m.wall_surface_faces, wall_x[a:b],
                          m.wall_rest_x[a:b], m.wall_surface_rest_points],
                  outputs=[self._surf_n, self._surf_area], device=m.device)
        wp.launch(
            walls.surface_normals_stretch,
            dim=m.wall_surface_count,
            inputs=[self._surf_n, self._surf_area, m.wall_surface_rest_area, m.wall_surface_nodes,
                    m.wall_surface_sign, m.wall_normal[a:b], m.wall_area[a:b], m.wall_volume[a:b], stretch],
            outputs=[wall_n[a:b], wall_area[a:b], wall_volume[a:b]],
            device=m.device,
        )

    def _build_list(self, grid, points, query, count, exclude_self, capacity_attr, list_attr):
        m = self.model
        nq = len(query)
        while True:
            self._max_count.zero_()
            wp.launch(
                neighbors.build_neighbor_list,
                dim=nq,
                inputs=[grid.id, points, query, m.search_radius, wp.vec3(*m.period), exclude_self],
                outputs=[count, getattr(self, list_attr), self._max_count],
                device=m.device,
            )
            need = int(self._max_count.numpy()[0])
            cap = getattr(self, capacity_attr)
            if need <= cap:
                return
            cap = int(need * 1.25) + 8
            setattr(self, capacity_attr, cap)
            setattr(self, list_attr, wp.zeros((cap, nq), dtype=wp.int32, device=m.device))
            self.generation += 1

    def _allocate_wall_pairs(self, capacity: int) -> None:
        """Per-pair arrays of the wall list's compact numbering (fluid.wall_pair_terms), for capacity pairs."""
        dev = self.model.device
        self.generation += 1
        self._wall_pair_owner = wp.zeros(capacity, dtype=wp.int32, device=dev)
        self._wall_pair_node = wp.zeros(capacity, dtype=wp.int32, device=dev)
        self._pair_surface = wp.zeros(capacity, dtype=wp.vec4, device=dev)
        self._wall_like = wp.ones(capacity, dtype=float, device=dev)
        self._pair_volume_acc = wp.zeros(capacity, dtype=wp.vec3, device=dev)
        self._pair_volume_drho = wp.zeros(capacity, dtype=float, device=dev)
        self._pair_fill = wp.zeros(capacity, dtype=float, device=dev)
        self._pair_penalty = wp.zeros(capacity, dtype=wp.vec3, device=dev)

    def _allocate_solid_pairs(self, shape: tuple) -> None:
        """Per-lane sums of solid.solid_pair_terms, shape (lanes, solid count)."""
        dev = self.model.device
        self.generation += 1
        self._solid_pair_drho = wp.zeros(shape, dtype=float, device=dev)
        self._solid_pair_acc = wp.zeros(shape, dtype=wp.vec3, device=dev)
        self._solid_pair_L = wp.zeros(shape, dtype=wp.mat33, device=dev)
        self._solid_pair_colour = wp.zeros(shape, dtype=wp.vec3, device=dev)

    def _number_wall_pairs(self) -> None:
        """The wall list's real pairs numbered compactly (wall_start: the exclusive scan of the counts; pair owners),
        their count on the device (self._pair_total, which fluid.wall_pair_terms reads) and into self._wall_pairs
        (one device read, at a rebuild), the per-pair arrays grown to it."""
        m = self.model
        n = m.particle_count
        if n == 0:
            self._wall_pairs = 0
            return
        wp.utils.array_scan(self._wall_nbr_count, self._wall_start, inclusive=False)
        # the total first, so that the owners' array can grow before it is filled
        wp.launch(neighbors.pair_total, dim=1, inputs=[self._wall_nbr_count, self._wall_start],
                  outputs=[self._pair_total], device=m.device)
        total = int(self._pair_total.numpy()[0])
        if total > len(self._wall_pair_owner):
            self._allocate_wall_pairs(int(total * 1.25) + 64)
        if total:
            wp.launch(neighbors.pair_owners, dim=total, inputs=[self._wall_start, self._wall_nbr],
                      outputs=[self._wall_pair_owner, self._wall_pair_node], device=m.device)
        self._wall_pairs = total

    def _launch_displacement(self, state: State) -> None:
        """self._disp[0] = the largest bound [m] on the displacement of any particle or wall node since the last
        build, LEAD_STEPS steps of the clock's dt ahead, on the device (neighbors.max_displacement, then
        reduce.max_reduce)."""
        m = self.model
        self._disp.zero_()
        wp.launch(neighbors.max_displacement, dim=len(self._disp_partial),
                  inputs=[state.particle_x, state.particle_v, self._x_built, state.wall_x, state.wall_v,
                          self._wall_x_built, wp.vec3(*m.period), self._clock, self.LEAD_STEPS],
                  outputs=[self._disp_partial], device=m.device)
        reduce.launch_max(self._disp_partial, self._disp, m.device)

    def _displacement(self, state: State) -> float:
        """Largest bound [m] on the displacement of any particle or wall node since the last build
        (_launch_displacement; one device read)."""
        self._launch_displacement(state)
        return float(self._disp.numpy()[0])

    def _lagged_displacement(self, state: State) -> float:
        """The largest bound [m] on a displacement since the last build as of the previous call (0 on the first call
        after a build), and this state's queued for the next call: a pinned copy waited on through an event
        recorded a step ago, so the host keeps launching while the device works. The rebuild then comes at most
        one step late, which the bound's LEAD_STEPS steps of motion ahead cover."""
        moved = 0.0
        if self._disp_pending:
            wp.synchronize_event(self._disp_event)
            moved = float(self._disp_host.numpy()[0])
        self._launch_displacement(state)
        wp.copy(self._disp_host, self._disp, stream=self._stream)
        self._stream.record_event(self._disp_event)
        self._disp_pending = True
        return moved

    def update_neighbors(self, state: State, force: bool = False) -> bool:
        """Rebuild the neighbour lists if needed (or if force); returns True when rebuilt. With sort_liquid, every
        build but the first sorts the liquid's rows of state first (_sort_liquid)."""
        m = self.model
        if self._built and self.neighbor_reuse and not force:
            moved = self._lagged_displacement(state) if self.lagged_check else self._displacement(state)
            if 2.0 * moved <= self.REBUILD_FRACTION * self.skin:
                return False
        if self.sort_liquid and self._built:
            self._sort_liquid(state)
        self.grid.build(state.particle_x, m.grid_cell)
        self._build_list(self.grid, state.particle_x, state.particle_x, self._nbr_count, 1, "_capacity", "_nbr")
        if m.solid_count:
            wp.launch(contact.other_body_neighbours, dim=m.solid_count,
                      inputs=[self._nbr_count, self._nbr, m.particle_body, m.fluid_count], outputs=[self._near_other],
                      device=m.device)
        if m.wall_count:
            self.wall_grid.build(state.wall_x, m.grid_cell)
            self._build_list(self.wall_grid, state.wall_x, state.particle_x, self._wall_nbr_count, 0,
                             "_wall_capacity", "_wall_nbr")
            self._number_wall_pairs()
            if m.wall_adami:
                self._build_list(self.grid, state.particle_x, state.wall_x, self._wf_count, 0, "_wf_capacity",
                                 "_wf_nbr")
            wp.copy(self._wall_x_built, state.wall_x)
        wp.copy(self._x_built, state.particle_x)
        self._built = True
        self._disp_pending = False
        self.rebuilds += 1
        return True

    # --- the liquid's order ------------------------------------------------------------------------------------

    def _init_sort_arrays(self) -> None:
        """The sort's keys and row indices (2 fluid_count each, as wp.utils.radix_sort_pairs needs), a scratch row
        of each element type it permutes, and the Morton cells' corner [m] and inverse side [1/m]: side h, coarsened
        where the domain spans more than 1024 cells an axis (warpgut.ordering.morton_order's rule)."""
        m = self.model
        nf, dev = m.fluid_count, m.device
        self._sort_keys = wp.zeros(2 * nf, dtype=wp.int32, device=dev)
        self._sort_rows = wp.zeros(2 * nf, dtype=wp.int32, device=dev)
        self._sort_scratch = {wp.vec3: wp.zeros(nf, dtype=wp.vec3, device=dev),
                              wp.float32: wp.zeros(nf, dtype=float, device=dev),
                              wp.int32: wp.zeros(nf, dtype=wp.int32, device=dev)}
        lo, hi = np.asarray(m.bounds_lo, np.float64), np.asarray(m.bounds_hi, np.float64)
        side = morton_cell_side(m.h, float(np.max(hi - lo)))
        self._sort_lo, self._sort_inv_side = wp.vec3(*lo.tolist()), 1.0 / side

    def _permuted_rows(self, state: State) -> list:
        """The arrays whose liquid rows (the first fluid_count) a sort permutes: every particle_* array of the state
        (particle_id with them), the lagged rates and the model's particle masses and materials (the liquid's
        bodies are all -1)."""
        m = self.model
        rows = [a for k, a in vars(state).items() if k.startswith("particle_") and isinstance(a, wp.array)]
        return rows + [self._acc, self._drho, m.particle_mass, m.particle_material]

    def _permute_liquid(self, rows: wp.array, arrays: list) -> None:
        """Row i of the liquid in each of arrays (shape [particle_count]) becomes its row rows[i], in place."""
        m = self.model
        nf = m.fluid_count
        for a in arrays:
            tmp = self._sort_scratch[a.dtype]
            wp.launch(ordering.gather, dim=nf, inputs=[a[:nf], rows], outputs=[tmp], device=m.device)
            wp.copy(a, tmp, count=nf)

    def _sort_liquid(self, state: State) -> None:
        """The liquid's rows of state (and of the lagged rates and the model's masses and materials) in the Morton
        order of their cells, stable (rows of one cell keep their order; kernels/ordering.py, then Warp's radix
        sort)."""
        m = self.model
        nf = m.fluid_count
        if nf < 2:
            return
        if self.rate_hooks:
            raise RuntimeError("sort_liquid with rate_hooks: the hooks name particles by row")
        if not hasattr(self, "_sort_keys"):
            self._init_sort_arrays()
        wp.launch(ordering.morton_cell_keys, dim=nf, inputs=[state.particle_x, self._sort_lo, self._sort_inv_side],
                  outputs=[self._sort_keys, self._sort_rows], device=m.device)
        wp.utils.radix_sort_pairs(self._sort_keys, self._sort_rows, nf)
        self._permute_liquid(self._sort_rows[:nf], self._permuted_rows(state))
        self.sorts += 1
        self._carry_ids = True

    def carry_order(self, state_in: State, state_out: State) -> None:
        """After update_neighbors sorted state_in: its particle ids into state_out, which the step then fills in the
        new order (the step writes every other permuted array); nothing otherwise."""
        if self._carry_ids:
            wp.copy(state_out.particle_id, state_in.particle_id)
            self._carry_ids = False

    def adopt_order(self, state: State) -> None:
        """The model's liquid masses and materials, in the order they were built, put in the order of state's
        particle ids (a restored sorted state); only before this solver has sorted (RuntimeError otherwise)."""
        m = self.model
        nf = m.fluid_count
        ids = state.particle_id.numpy()[:nf]
        if np.array_equal(ids, np.arange(nf)):
            return
        if self.sorts:
            raise RuntimeError("adopt_order after a sort: the model's rows are no longer in build order")
        if not hasattr(self, "_sort_keys"):
            self._init_sort_arrays()
        self._permute_liquid(state.particle_id[:nf], [m.particle_mass, m.particle_material])

    # --- the step as a graph -----------------------------------------------------------------------------------

    def capture_refusal(self) -> str | None:
        """Why advance cannot be captured as a graph, or None where it can: kinematic rate hooks and the sampled mesh
        motion run host code in every stage, and so does a ring motion without its table."""
        m = self.model
        if self.rate_hooks:
            return "the solver has kinematic rate hooks (host code at every rate evaluation)"
        if m.wall_sampled_motion is not None and m.wall_sampled_count:
            return "the wall moves by time samples (their bracket is chosen on the host)"
        if m.wall_ring_motion is not None and m.wall_rig_count and m.wall_ring_motion.table_step <= 0.0:
            return "the ring motion has no table of ring states (its states are evaluated on the host)"
        return None

    def capture_ready(self) -> bool:
        """Whether the next step's advance can be captured: no capture_refusal, and with "pec" the lagged rates in
        place (the step that makes them evaluates twice)."""
        return (self.integrator != "pec" or self._rates_ready) and self.capture_refusal() is None

    def capture_key(self) -> tuple:
        """What a captured advance depends on besides its two states: the arrays' generation, the step's choices
        (config, static_walls) and the host switches (material_failure; with "pec", whether the rates are ready)."""
        return self.generation, self.config, self.static_walls, self.material_failure, self._rates_ready

    def set_clock(self, t: float, dt: float) -> None:
        """The step's clock on the device: t, dt [s] (kernels/integrate.py step_clock), as step sets it."""
        wp.launch(integrate.step_clock, dim=1, inputs=[float(t), float(dt)], outputs=[self._clock],
                  device=self.model.device)

    def prepare_stages(self, t: float, dt: float) -> None:
        """The host part of advance from t over dt [s] where its graph is launched (or captured) instead: the ring
        motion's table holding both stage times uploaded, as advance's stages upload it eagerly."""
        m = self.model
        if m.wall_count and m.wall_ring_motion is not None and m.wall_rig_count and m.wall_ring_motion.table_step > 0:
            self._ring_table_holding(t + 0.5 * dt, 0)
            self._ring_table_holding(t + dt, 1)

    def _solid_rates(self, x, v, rho, S, wall_x, wall_v, wall_volume, wall_rho) -> None:
        """solid.solid_pair_terms, then solid.solid_rates into self._drho, self._acc, self._dS (the solid rows) and the
        bodies' colour gradients self._colour_grad, with the stresses, corrections and wall pressures of this stage
        already in place (_rates); wall_rho: the wall nodes' mirrored density, 0 where dry."""
        m = self.model
        wp.launch(
            solid.solid_pair_terms,
            dim=self._solid_pair_acc.shape,
            inputs=[
                self._nbr_count, self._nbr, x, v, rho, self._p_over_rho2, m.particle_mass, m.particle_material,
                m.particle_body, m.material_c, m.material_mu, m.material_av_alpha, m.material_av_beta,
                self._sigma_rho2, self._art, self._corr, self.params, self.solid_params,
            ],
            outputs=[self._solid_pair_drho, self._solid_pair_acc, self._solid_pair_L, self._solid_pair_colour],
            device=m.device,
        )
        wp.launch(
            solid.solid_rates,
            dim=m.solid_count,
            inputs=[
                self._solid_pair_drho, self._solid_pair_acc, self._solid_pair_L, self._solid_pair_colour, x, v,
                m.particle_material, m.material_G, S, self._sigma_rho2, self._wall_nbr_count, self._wall_nbr, wall_x,
                wall_v, wall_volume, self._wall_p, wall_rho, self.params, self.solid_params,
            ],
            outputs=[self._drho, self._acc, self._dS, self._colour_grad],
            device=m.device,
        )

    def _rates(self, x, v, rho, pressure, walls_now, S=None, damage=None, *, contact_in=None, contact_out=None,
               fraction=0.0):
        """Rates at (x, v, rho, walls) into self._acc, self._drho (and self._dS); walls_now: the wall particles'
        (positions, velocities, normals, areas, volumes) at the stage time; contact_in / contact_out are (partner,
        xi) history arrays, read and written by the contact over fraction dt of the step's clock (solids only)."""
        m = self.model
        wall_x, wall_v, _, _, wall_volume = walls_now
        self._stresses(rho, pressure, S, damage)
        self._wall_terms(x, v, rho, pressure, walls_now)
        if m.fluid_count:
            self._fluid_rates(x, v, rho)
        if m.solid_count:
            if m.gradient_correction:
                self._gradient_correction(x, rho)
            self._solid_rates(x, v, rho, S, wall_x, wall_v, wall_volume, self._wall_rho)
            self._contact_rates(x, v, walls_now, contact_in, contact_out, fraction)

    def _stresses(self, rho, pressure, S, damage) -> None:
        """The pressures [Pa] of this stage into pressure from the densities rho [kg/m^3], shape [particle_count]:
        the Tait EOS (eq 3) over the fluid rows (with p / rho^2 into self._p_over_rho2), and solid.solid_stress over
        the solid rows from the deviatoric stress S [Pa] and damage, shape [solid_count] (with sigma / rho^2 and the
        artificial stress into self._sigma_rho2, self._art)."""
        m = self.model
        nf, ns = m.fluid_count, m.solid_count
        if nf:
            wp.launch(
                fluid.tait_eos,
                dim=nf,
                inputs=[rho, m.particle_material, m.material_rho0, m.material_c],
                outputs=[pressure, self._p_over_rho2],
                device=m.device,
            )
        if ns:
            wp.launch(
                solid.solid_stress,
                dim=ns,
                inputs=[rho, m.particle_material, m.material_rho0, m.material_c, m.material_tensile, S, damage, nf],
                outputs=[pressure, self._sigma_rho2, self._art],
                device=m.device,
            )

    def _wall_terms(self, x, v, rho, pressure, walls_now) -> None:
        """The wall's part of this stage, with the pressures already in place (_stresses): the wall pressure of Adami et
        al. (2012) into self._wall_p [Pa] and self._wall_rho [kg/m^3] (with Model.wall_adami and some fluid), then
        fluid.wall_pair_surface_terms (where the like-normal weights are needed) and
        fluid.wall_pair_terms over the wall list's compact pairs into the per-pair arrays (the like-normal surface
        weights, the volume terms, the Shepard fill and the penalty of §2.1.6); x, v, rho, pressure: the particles'
        positions [m], velocities [m/s], densities [kg/m^3] and pressures [Pa]; walls_now as in _rates."""
        m = self.model
        nf, ns = m.fluid_count, m.solid_count
        wall_x, wall_v, wall_n, wall_area, wall_volume = walls_now
        if m.wall_adami and m.wall_count and nf:
            wp.launch(
                fluid.adami2012_wall_pressure,
                dim=m.wall_count,
                inputs=[self._wf_count, self._wf_nbr, wall_x, x, rho, pressure, m.particle_material, m.material_rho0,
                        m.material_c, self.params],
                outputs=[self._wall_p, self._wall_rho],
                device=m.device,
            )
        if m.wall_count and m.particle_count:
            wp.launch(
                fluid.pack_wall_state,
                dim=m.wall_count,
                inputs=[wall_x, wall_v, wall_n, wall_area, wall_volume, m.wall_depth, self._wall_p, self._wall_rho],
                outputs=[self._wall_xa, self._wall_nv, self._wall_vd, self._wall_pr],
                device=m.device,
            )
            # the pair kernels run over the per-pair arrays' length, the pairs past the device's count idle, so that a
            # captured advance holds no launch size of the last rebuild
            if self.params.wall_crowding or ns:  # the like-normal weights' inputs (like_normal_surface_weight)
                wp.launch(
                    fluid.wall_pair_surface_terms,
                    dim=len(self._wall_pair_owner),
                    inputs=[self._wall_pair_owner, self._wall_pair_node, self._pair_total, x, self._wall_xa,
                            self._wall_nv, self.params],
                    outputs=[self._pair_surface],
                    device=m.device,
                )
            wp.launch(
                fluid.wall_pair_terms,
                dim=len(self._wall_pair_owner),
                inputs=[self._wall_nbr_count, self._wall_start, self._wall_pair_owner, self._wall_pair_node,
                        self._pair_total, self._pair_surface, x, v, rho,
                        self._p_over_rho2, m.particle_material, m.material_mu, self._wall_xa, self._wall_nv,
                        self._wall_vd, self._wall_pr, self.solid_params.spacing if ns else 0.0, self.params],
                outputs=[self._wall_like, self._pair_volume_acc, self._pair_volume_drho, self._pair_fill,
                         self._pair_penalty],
                device=m.device,
            )

    def _fluid_rates(self, x, v, rho) -> None:
        """fluid.wcsph_rates: continuity (eq 1) and momentum with Cleary's viscous term (eq 2) over the fluid rows
        into self._drho [kg/(m^3 s)] and self._acc [m/s^2], with the pressures and the wall's per-pair terms of this
        stage already in place (_stresses, _wall_terms); x, v, rho: positions [m], velocities [m/s], densities
        [kg/m^3], shape [particle_count]."""
        m = self.model
        wp.launch(
            fluid.pack_neighbor_state,
            dim=m.particle_count,
            inputs=[x, v, rho, self._p_over_rho2, m.particle_mass, m.particle_material, m.material_mu],
            outputs=[self._xm, self._vrho, self._pmu],
            device=m.device,
        )
        wp.launch(
            fluid.wcsph_rates,
            dim=m.fluid_count,
            inputs=[
                self._nbr_count, self._nbr, self._xm, self._vrho, self._pmu, m.particle_material,
                m.material_rho0, m.material_c, self._wall_nbr_count, self._wall_start,
                self._pair_volume_acc, self._pair_volume_drho, self._pair_fill, self._pair_penalty,
                self._sigma_rho2, self._art, self.params,
            ],
            outputs=[self._drho, self._acc],
            device=m.device,
        )

    def _gradient_correction(self, x, rho) -> None:
        """solid.bonet_lok1999_correction: the kernel-gradient correction of each solid particle into self._corr,
        shape [solid_count], from the positions x [m] and densities rho [kg/m^3] of this stage, for the materials
        that ask for it (Model.gradient_correction)."""
        m = self.model
        wp.launch(
            solid.bonet_lok1999_correction,
            dim=m.solid_count,
            inputs=[self._nbr_count, self._nbr, x, rho, m.particle_mass, m.particle_material, m.particle_body,
                    m.material_correction, self.params, self.solid_params],
            outputs=[self._corr],
            device=m.device,
        )

    def _contact_rates(self, x, v, walls_now, contact_in, contact_out, fraction) -> None:
        """The contact of the solid bodies with each other and with the walls: contact.count_contacts into
        self._body_contacts, then contact.linear_spring_dashpot_contact adding its accelerations [m/s^2] into
        self._acc, with the solid rates of this stage already in place (_solid_rates: the colour gradients); x, v:
        positions [m] and velocities [m/s]; walls_now as in _rates; contact_in / contact_out: (partner, xi) history
        arrays, read and written over fraction dt of the step's clock. Raises ValueError where either is None."""
        m = self.model
        ns = m.solid_count
        sp = self.solid_params
        walls = self._contact_walls(walls_now)
        self._body_contacts.zero_()
        wp.launch(
            contact.count_contacts,
            dim=ns,
            inputs=[self._nbr_count, self._nbr, self._near_other, x, m.particle_body, walls, self.params, sp],
            outputs=[self._body_contacts],
            device=m.device,
        )
        if contact_in is None or contact_out is None:
            raise ValueError("_rates: a model with solids needs the contact history in and out")
        wp.launch(
            contact.linear_spring_dashpot_contact,
            dim=ns,
            inputs=[self._nbr_count, self._nbr, self._near_other, x, v, m.particle_mass, m.particle_body, m.body_mass,
                    self._body_contacts, walls, self._colour_grad, *contact_in, self.params, sp, self._k_t,
                    self._zeta_t, self._clock, float(fraction)],
            outputs=[self._acc, *contact_out, self._contact_overflow],
            device=m.device,
        )

    def _contact_walls(self, walls_now) -> contact.ContactWalls:
        """The wall of this stage as the contact kernels read it (contact.ContactWalls): the particle-wall list, its
        pairs' numbering and like-normal weights, and walls_now's positions, velocities, normals and areas (as in
        _rates) with the model's depths."""
        w = contact.ContactWalls()
        w.count, w.nbr, w.start, w.like = self._wall_nbr_count, self._wall_nbr, self._wall_start, self._wall_like
        w.x, w.v, w.n, w.area, _ = walls_now
        w.depth = self.model.wall_depth
        return w

    def _constrained_rates(self, x, v, *args, **kwargs) -> None:
        """_rates with the rate_hooks around it."""
        for hook in self.rate_hooks:
            if hasattr(hook, "before_rates"):
                hook.before_rates(self, x, v)
        self._rates(x, v, *args, **kwargs)
        for hook in self.rate_hooks:
            if hasattr(hook, "after_rates"):
                hook.after_rates(self, x, v, self._acc, self._drho)

    def _solid_update(self, S_in, S_out, fraction, yield_stress, plastic_strain):
        """S_out = S_in + fraction dt dS (dt the step's clock's), then the radial return (eq 12-16) on it."""
        m = self.model
        wp.launch(solid.stress_advance, dim=m.solid_count, inputs=[S_in, self._dS, self._clock, float(fraction)],
                  outputs=[S_out], device=m.device)
        if not self.material_failure:
            return
        wp.launch(solid.radial_return, dim=m.solid_count,
                  inputs=[m.particle_material, m.material_kind, m.material_G, m.material_hardening, m.fluid_count],
                  outputs=[S_out, yield_stress, plastic_strain], device=m.device)

    def step(self, state_in: State, state_out: State, dt: float) -> None:
        """Advance state_in by dt [s] into state_out (the two must be distinct): rates at t (with "pec" the last
        step's corrector's), predictor to t + dt/2, rates there, corrector to t + dt (kernels/integrate.py)."""
        t = state_in.time
        self.set_clock(t, dt)
        self.update_neighbors(state_in)
        self.carry_order(state_in, state_out)
        self.advance(state_in, state_out, t, float(dt))
        state_out.time = t + dt

    def advance(self, state_in: State, state_out: State, t: float, dt: float) -> None:
        """step's work after the neighbour lists, over the step of the clock (set_clock: the kernels read t and dt
        there, so that a captured advance replays at any time and step size); t, dt [s]: the same on the host, for
        the wall motions' host parts (prepare_stages). Sets no state_out.time."""
        m = self.model
        ns = m.solid_count
        S_in = state_in.solid_stress
        # contact history: both evaluations advance state_in's (over dt/2, then dt); the corrector's is the step's
        hist_in = (state_in.contact_partner, state_in.contact_xi)
        # rates at t ("pec": the last corrector's, at t - dt/2), predictor to t + dt/2
        if not (self.integrator == "pec" and self._rates_ready):
            self._constrained_rates(state_in.particle_x, state_in.particle_v, state_in.particle_rho,
                                    state_in.particle_pressure, self.wall_arrays(state_in), S_in,
                                    state_in.solid_damage, contact_in=hist_in,
                                    contact_out=(self._contact_partner_half, self._contact_xi_half) if ns else None,
                                    fraction=0.5)
        wp.launch(
            integrate.midpoint_predict,
            dim=m.particle_count,
            inputs=[state_in.particle_x, state_in.particle_v, state_in.particle_rho, self._acc, self._drho,
                    self._clock],
            outputs=[self._x_half, self._v_half, self._rho_half],
            device=m.device,
        )
        if ns:
            wp.copy(self._yield_half, state_in.solid_yield_stress)
            wp.copy(self._eps_half, state_in.solid_plastic_strain)
            self._solid_update(S_in, self._S_half, 0.5, self._yield_half, self._eps_half)
        if self.static_walls:
            walls_half = self.wall_arrays(state_in)
        else:
            walls_half = (self._wall_x_half, self._wall_v_half, self._wall_n_half, self._wall_area_half,
                          self._wall_volume_half)
            self._stage_walls(0.5, t + 0.5 * dt, walls_half)

        # rates at t + dt/2, corrector to t + dt
        self._constrained_rates(self._x_half, self._v_half, self._rho_half, self._p_half, walls_half,
                                self._S_half if ns else S_in, state_in.solid_damage, contact_in=hist_in,
                                contact_out=(state_out.contact_partner, state_out.contact_xi), fraction=1.0)
        wp.launch(
            integrate.midpoint_correct,
            dim=m.particle_count,
            inputs=[
                state_in.particle_x, state_in.particle_v, state_in.particle_rho, self._acc, self._drho,
                state_in.particle_rho_residual, self._clock, self.params.period_lo, self.params.period,
            ],
            outputs=[state_out.particle_x, state_out.particle_v, state_out.particle_rho,
                     state_out.particle_rho_residual],
            device=m.device,
        )
        if ns:
            wp.copy(state_out.solid_yield_stress, state_in.solid_yield_stress)
            wp.copy(state_out.solid_plastic_strain, state_in.solid_plastic_strain)
            self._solid_update(S_in, state_out.solid_stress, 1.0, state_out.solid_yield_stress,
                               state_out.solid_plastic_strain)
            wp.copy(state_out.solid_damage, state_in.solid_damage)
        if ns and self.material_failure:
            wp.launch(
                solid.benz_asphaug_damage,
                dim=ns,
                inputs=[state_out.particle_rho, m.particle_material, m.material_kind, m.material_rho0, m.material_c,
                        m.material_modulus, m.material_threshold, m.material_weibull, m.material_alpha13,
                        state_out.solid_stress, m.fluid_count, self._clock],
                outputs=[state_out.solid_damage],
                device=m.device,
            )
        if self.integrator == "pec":  # the pressures of the new state (no evaluation at t + dt will make them)
            self._stresses(state_out.particle_rho, state_out.particle_pressure, state_out.solid_stress,
                           state_out.solid_damage)
            self._rates_ready = True
        else:
            wp.copy(state_out.particle_pressure, state_in.particle_pressure)
        if self.static_walls:
            for a_out, a_in in zip(self.wall_arrays(state_out), self.wall_arrays(state_in)):
                wp.copy(a_out, a_in)
        else:
            self._stage_walls(1.0, t + dt, self.wall_arrays(state_out))

    LAGGED_RATES = {"rate_acc": "_acc", "rate_drho": "_drho", "rate_dS": "_dS"}
    """The rates a "pec" step takes from the last one, by checkpoint key: accelerations [m/s^2] and density rates
    [kg/(m^3 s)], shape [particle_count], and the solids' deviatoric stress rates [Pa/s], shape [solid_count]."""

    def reset_rates(self) -> None:
        """With integrator "pec": the next step evaluates its predictor's rates at its start, as "epec" does, instead
        of taking the last corrector's (after the state was changed from outside the steps: a restore, the end of a
        settle, a meal's duodenum equalised)."""
        self._rates_ready = False

    def _lagged_keys(self) -> dict:
        """LAGGED_RATES without the solids' stress rates in a model without solids."""
        return {k: a for k, a in self.LAGGED_RATES.items() if k != "rate_dS" or self.model.solid_count}

    def lagged_rates(self) -> dict:
        """With integrator "pec", once a step has made them: host copies of the rates the next step will take
        (LAGGED_RATES' keys; rate_dS only with solids), for a checkpoint to hold so that a resume goes on bitwise;
        else {}."""
        if not (self.integrator == "pec" and self._rates_ready):
            return {}
        return {key: getattr(self, attr).numpy() for key, attr in self._lagged_keys().items()}

    def restore_lagged_rates(self, arrays: dict) -> None:
        """Take the rates of lagged_rates (its keys, with "pec"), so that the next step uses them; ValueError for a
        missing key."""
        if self.integrator != "pec":
            return
        keys = self._lagged_keys()
        missing = [k for k in keys if k not in arrays]
        if missing:
            raise ValueError(f"restore_lagged_rates: missing {', '.join(missing)}")
        for key, attr in keys.items():
            getattr(self, attr).assign(arrays[key])
        self._rates_ready = True

    @staticmethod
    def wall_arrays(state: State) -> tuple:
        """A state's wall arrays in update_walls' order: positions, velocities, normals, areas, volumes."""
        return state.wall_x, state.wall_v, state.wall_normal, state.wall_area, state.wall_volume
