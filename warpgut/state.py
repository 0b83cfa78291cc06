"""State: the dynamic arrays of a simulation at one time."""

from __future__ import annotations

import numpy as np
import warp as wp


class State:
    """Dynamic particle and wall data at time ``time`` [s]."""

    def __init__(self):
        self.time: float = 0.0
        """Simulated time [s]."""
        self.particle_x: wp.array | None = None
        """Particle positions [m], shape [particle_count, 3]."""
        self.particle_v: wp.array | None = None
        """Particle velocities [m/s], shape [particle_count, 3]."""
        self.particle_rho: wp.array | None = None
        """Particle densities [kg/m^3], shape [particle_count]."""
        self.particle_rho_residual: wp.array | None = None
        """What float32 rounded off the density's sum over the steps so far [kg/m^3] (below one unit in the last
        place of particle_rho; kernels/integrate.py kahan1965_compensated_sum), shape [particle_count]."""
        self.particle_id: wp.array | None = None
        """Stable id of each particle [-], shape [particle_count]: its index when the model was built, which the
        liquid's rows keep while SolverWCSPH.sort_liquid reorders them (fluid rows stay in [0, fluid_count), solid
        rows never move); outputs and analysis read the rows in id order (warpgut.ordering.by_id)."""
        self.particle_pressure: wp.array | None = None
        """Particle pressures [Pa] (eq 3), shape [particle_count]: with the "epec" integrator as evaluated at the start
        of the step that made this state, with "pec" at this state's densities."""
        self.solid_stress: wp.array | None = None
        """Deviatoric stress S of each solid particle (eq 8-9) [Pa], shape [solid_count, 3, 3]."""
        self.solid_plastic_strain: wp.array | None = None
        """Accumulated plastic strain eps_p (eq 13) [-], shape [solid_count]."""
        self.solid_damage: wp.array | None = None
        """Damage D in [0, 1] (eq 17) [-], shape [solid_count]."""
        self.solid_yield_stress: wp.array | None = None
        """Current yield stress sigma_y (eq 14) [Pa], shape [solid_count]."""
        self.contact_partner: wp.array | None = None
        """Contact history partners of each solid particle (kernels/contact.py): row 0 the wall slot (-2 while
        touching a wall), rows 1.. the indices of the other-body particles it touches, -1 for a free slot;
        shape [contact_history_slots, solid_count]."""
        self.contact_xi: wp.array | None = None
        """Tangential spring displacement of each contact in contact_partner [m],
        shape [contact_history_slots, solid_count, 3]."""
        self.wall_x: wp.array | None = None
        """Wall particle positions [m], shape [wall_count, 3]."""
        self.wall_v: wp.array | None = None
        """Wall particle velocities [m/s], shape [wall_count, 3]."""
        self.wall_normal: wp.array | None = None
        """Wall particle unit normals into the fluid [-], shape [wall_count, 3]: the model's, or a moving mesh wall's
        (antral, sampled) from its surface as it stands (kernels/walls.py surface_normals_stretch)."""
        self.wall_area: wp.array | None = None
        """Surface area each wall particle represents [m^2], shape [wall_count]: the model's rest area times the
        local stretch of a deforming wall's surface (Model.wall_stretch)."""
        self.wall_volume: wp.array | None = None
        """Volume each wall particle represents [m^3], shape [wall_count]: the rest volume times the same stretch."""

    def numpy(self) -> dict[str, np.ndarray | float]:
        """Host copies of every array, keyed by attribute name."""
        out: dict[str, np.ndarray | float] = {"time": self.time}
        for k, val in vars(self).items():
            if isinstance(val, wp.array):
                out[k] = val.numpy()
        return out
