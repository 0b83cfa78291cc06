"""What a meal run measures at each output: the flow (speeds through the pylorus, jets, duodenal volume, leaks
through the moving wall) and the beads (warpgut.analysis.bead_metrics), as the HDF5 metrics row, the particle
snapshot and the USD frame's bead data (warpgut.stomach.recorder writes them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from warpgut.ordering import by_id

LEAK_TOLERANCE = 0.5
"""A fluid particle farther than this many dx outside the moving wall surface has gone through it."""


def flow_metrics(model, info, x, v, dx, prev) -> dict:
    """Peak speed, sphincter speeds (mean and largest axial velocity in the throat, + toward the duodenum) and
    volume flux, terminal-antrum jet speeds (the fastest, the median and the 95th percentile each way), duodenal
    volume and transpyloric flux [SI] of the fluid particles x, v [m, m/s; (n, 3)] (the first model.fluid_count
    rows); prev: the last output's "t", "t_prev" [s] and "duo" [m^3] (the flux is the change of duodenal volume
    between outputs)."""
    nf = model.fluid_count
    xf, vf = x[:nf], v[:nf]
    speed = np.linalg.norm(vf, axis=1)
    rel = xf - info.pylorus_point
    along = rel @ info.pylorus_tangent
    radial = np.linalg.norm(rel - along[:, None] * info.pylorus_tangent, axis=1)
    vt = vf @ info.pylorus_tangent
    vol = dx**3  # fluid particle volume at rho0
    duo = float(np.count_nonzero(along > 0.0)) * vol
    throat = (np.abs(along) < 1.5 * dx) & (radial < info.geometry.rings[-1].rest_radius)
    terminal = (along < 0.0) & (along > -0.030) & (radial < 0.02)
    retro, fwd = -vt[terminal & (vt < 0.0)], vt[terminal & (vt > 0.0)]
    out = {
        "flow/peak_speed": float(speed.max()) if nf else 0.0,
        "flow/duodenal_volume": duo,
        "flow/sphincter_speed": float(vt[throat].mean()) if np.any(throat) else 0.0,
        # volume rate through the pylorus section: the throat slab's volume flux over its length 3 dx
        "flow/sphincter_flux": float(vt[throat].sum()) * vol / (3.0 * dx),
        "flow/sphincter_peak_speed": float(vt[throat][np.argmax(np.abs(vt[throat]))]) if np.any(throat) else 0.0,
        "flow/peak_retrograde_speed": float(retro.max()) if retro.size else 0.0,
        "flow/peak_forward_speed": float(fwd.max()) if fwd.size else 0.0,
        # the jets as distributions: the median and 95th percentile of the axial speed of the terminal liquid
        # moving each way (0 where none does)
        "flow/retrograde_speed_median": float(np.median(retro)) if retro.size else 0.0,
        "flow/retrograde_speed_p95": float(np.percentile(retro, 95.0)) if retro.size else 0.0,
        "flow/forward_speed_median": float(np.median(fwd)) if fwd.size else 0.0,
        "flow/forward_speed_p95": float(np.percentile(fwd, 95.0)) if fwd.size else 0.0,
        # the table's opening, held at min_gap or wider as the run's wall is (AntralMotility.min_gap)
        "flow/sphincter_diameter": (max(float(info.motility.sphincter_diameter(prev["t"])), info.min_gap)
                                    if hasattr(info.motility, "sphincter_diameter") else math.nan),
    }
    out["flow/transpyloric_flux"] = (duo - prev["duo"]) / (prev["t"] - prev["t_prev"]) if prev["t"] > prev["t_prev"] else 0.0
    return out


class LeakMeter:
    """Fluid particles outside the moving wall (wp.Mesh of the wall at the output time, signed distance)."""

    def __init__(self, model, info):
        import warp as wp

        from warpgut.walls import warp_mesh

        self.wp = wp
        self.info = info
        self.dev = model.device
        self.nf = model.fluid_count
        self.mesh, _ = warp_mesh(info.geometry.mesh.vertices, info.geometry.mesh.faces, self.dev)
        self.d = wp.zeros(self.nf, dtype=float, device=self.dev)

    def __call__(self, t, particle_x, dx, vertices=None):
        """(fluid particles more than LEAK_TOLERANCE dx outside the wall at time t [s], the farthest one's depth
        outside [m]) of the positions particle_x (wp.array of vec3, fluid first); vertices: the wall mesh's vertices
        [m] at t where the caller has them (default: the motility's)."""
        from warpgut.kernels import geometry as gk

        wp = self.wp
        if vertices is None:
            vertices = self.info.motility.node_positions(t)
        self.mesh.points.assign(np.asarray(vertices, np.float32))
        self.mesh.refit()
        if self.nf == 0:
            return 0, 0.0
        wp.launch(gk.mesh_signed_distance, dim=self.nf, inputs=[self.mesh.id, particle_x[: self.nf], 0.05],
                  outputs=[self.d], device=self.dev)
        d = self.d.numpy()
        return int(np.count_nonzero(d > LEAK_TOLERANCE * dx)), float(d.max())


def _or_nan(value) -> float:
    """A metric that analysis.bead_metrics may leave None (nothing to measure) as NaN."""
    return math.nan if value is None else float(value)


@dataclass
class Measurement:
    """One output's measures: the HDF5 metrics row, the particle snapshot, the USD frame's bead data (per bead
    name: points, damage, plastic_strain, fragment, centroid, surface), the wall's vertices [m] and the leaks."""

    time: float
    metrics: dict
    snapshot: dict
    beads: dict = field(default_factory=dict)
    wall_vertices: np.ndarray | None = None
    leaks: int = 0
    farthest_leak: float = 0.0


class MealProbes:
    """The measures of a meal run at each output (flow, leaks, beads), kept between outputs where a measure needs
    the last one (the transpyloric flux). model, info: build_meal's; surface: measure the beads' surface areas
    (marching cubes, as the paper's area); ids: State.particle_id of the order the model's rows are in now (None:
    the build's). Every per-particle measure and snapshot is in id order (warpgut.ordering.by_id)."""

    def __init__(self, model, info, dx: float, *, surface: bool = True, prev: dict | None = None, ids=None):
        self.model, self.info, self.dx, self.surface = model, info, float(dx), surface
        nf = model.fluid_count
        ids = np.arange(model.particle_count) if ids is None else np.asarray(ids)
        mass, mat = by_id(model.particle_mass.numpy(), ids), by_id(model.particle_material.numpy(), ids)
        self.body = model.particle_body_np[nf:]
        self.diameters = dict(zip(info.bead_bodies, info.bead_diameters))
        self.solid_volume = mass[nf:] / model.particle_rho0[nf:]
        self.rho0 = model.material_rho0.numpy()[mat]  # each particle's reference density
        self.leak = LeakMeter(model, info)
        self.prev = prev if prev is not None else {"t": 0.0, "t_prev": 0.0, "duo": 0.0}
        self.fluid_mass = float(mass[:nf].astype(np.float64).sum())

    def measure(self, t: float, state) -> Measurement:
        """The measures of ``state`` (a warpgut State) at time t [s]."""
        nf = self.model.fluid_count
        ids = state.particle_id.numpy()
        x, v = by_id(state.particle_x.numpy(), ids), by_id(state.particle_v.numpy(), ids)
        self.prev["t_prev"], self.prev["t"] = self.prev["t"], t
        metrics = flow_metrics(self.model, self.info, x, v, self.dx, self.prev)
        self.prev["duo"] = metrics["flow/duodenal_volume"]
        wall_t = self.info.motility.node_positions(t)  # the wall mesh's vertices now (leaks, USD frame, snapshot)
        leaks, worst = self.leak(t, state.particle_x, self.dx, vertices=wall_t)
        metrics.update({"flow/fluid_mass": self.fluid_mass, "flow/leaked_particles": leaks,
                        "flow/max_outside_m": worst})
        snap = {"x": x, "v": v, "rho": by_id(state.particle_rho.numpy(), ids), "wall_vertices": wall_t}
        ratio = snap["rho"] / self.rho0  # how far the health check's density bound is (trapped liquid, a squeezed bead)
        metrics["flow/peak_density_ratio"] = float(ratio[:nf].max()) if nf else math.nan
        m = Measurement(t, metrics, snap, wall_vertices=wall_t, leaks=leaks, farthest_leak=worst)
        if self.model.solid_count:
            self._beads(m, x[nf:], state, ratio[nf:])
        return m

    def _beads(self, m: Measurement, xs, state, ratio) -> None:
        """The beads' rows of m.metrics, their USD data (m.beads) and snapshot fields, from the solid particles'
        positions xs [m] and density ratios rho / rho0."""
        from warpgut import analysis

        dmg, eps = state.solid_damage.numpy(), state.solid_plastic_strain.numpy()
        body, dev = self.body, str(self.model.device)
        frags = analysis.fragments(xs, body, self.dx, damage=dmg, volume=self.solid_volume)
        bm = analysis.bead_metrics(xs, body, self.dx, damage=dmg, plastic_strain=eps,
                                   initial_diameter=self.diameters, volume=self.solid_volume,
                                   reference=self.model.particle_q0[self.model.fluid_count:], surface=self.surface,
                                   device=dev, precomputed_fragments=frags, meshes=self.surface)
        for name, b in zip(self.info.bead_names, self.info.bead_bodies):
            e, sel = bm[b], body == b
            m.metrics.update(_bead_row(name, e, self.surface, float(ratio[sel].max())))
            m.beads[name] = {"points": xs[sel], "damage": dmg[sel], "plastic_strain": eps[sel],
                             "fragment": frags.labels[sel].astype(np.int32), "centroid": np.asarray(e["centroid"]),
                             "surface": e["surface_mesh"]}
        m.snapshot.update({"body": body.astype(np.int32), "damage": dmg, "plastic_strain": eps,
                           "fragment": frags.labels.astype(np.int32)})


def _bead_row(name: str, e: dict, surface: bool, peak_density_ratio: float) -> dict:
    """One bead's metrics (HDF5 names beads/<name>/...) from its bead_metrics entry e."""
    key = f"beads/{name}/"
    return {key + "centroid": np.asarray(e["centroid"]), key + "elongation": e["elongation"],
            key + "fragments": e["fragment_count"], key + "volume": e["volume"],
            key + "surface_area": e["surface_area"] if surface else math.nan,
            key + "average_damage": e["average_damage"],
            key + "peak_plastic_strain": e["peak_plastic_strain"],
            key + "plastic_strain_p95": _or_nan(e["plastic_strain_p95"]),
            key + "debris_particles": e["debris_particles"],
            # the paper's counts: the pieces off the bead, a fully damaged particle one of them
            key + "detached_fragments": e["detached_fragments"],
            key + "detached_volume_fraction": _or_nan(e["detached_volume_fraction"]),
            key + "surface_area_with_debris": _or_nan(e["surface_area_with_debris"]),
            key + "peak_density_ratio": peak_density_ratio,
            # the largest fragment's: a loose particle or two stretch the whole body's elongation
            key + "largest_fragment_elongation": _or_nan(e["largest_fragment_elongation"])}
