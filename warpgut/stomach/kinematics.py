"""The flow the wall motion alone forces through the antrum's sections (no SPH): an incompressible liquid filling
the lumen between a section and the closed sphincter must leave through that section as fast as the wall shrinks
the lumen, so the section's mean axial speed is -dV/dt / A.

    from warpgut.stomach.kinematics import antrum_section_flow
    flow = antrum_section_flow(motility, np.arange(9.0, 12.5, 0.02), within=0.03)
    flow.speed            # [T, K] section-mean axial speed [m/s], retrograde (away from the pylorus) positive

This is what any model of the liquid owes the wall motion by mass conservation alone, whatever the resolution:
a TAC that empties the terminal antrum through a narrow neck demands a fast jet there (docs/model.md, "The flow the
wall forces"). It holds while the sphincter is closed (its lumen beyond is then shut), as from 9 s to the next
wave's opening in the default table; the SPH liquid's fastest particles may exceed the section mean (a profile
peaks on its axis) and its compressibility lets it lag the wall by a little.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SectionFlow:
    """Flow through K sections at T times, forced by the wall on the lumen between each section and a closed end."""

    times: np.ndarray
    """Times [s], shape [T]."""
    flow: np.ndarray
    """Volume flow through each section [m^3/s], shape [T, K]; positive away from the closed end (retrograde)."""
    area: np.ndarray
    """Cross-section area of the lumen at each section [m^2], shape [T, K]."""
    distance: np.ndarray | None = None
    """Each section's distance to the pylorus along the centreline [m], shape [K] (where known)."""

    @property
    def speed(self) -> np.ndarray:
        """Section-mean axial speed [m/s], shape [T, K]; positive away from the closed end (retrograde)."""
        return self.flow / self.area


def forced_section_flow(node_positions, faces, times, centres, normals, closed_centre, closed_normal, *,
                        dt: float = 1.0e-3, ds: float = 2.0e-4) -> SectionFlow:
    """Flow through each section (plane through centres[k] [m] with unit normal normals[k], pointing towards the
    closed end) of a closed, watertight mesh moved by node_positions(t) -> [n, 3] [m], when nothing passes the plane
    through closed_centre with closed_normal (pointing beyond it). At each time t [s]: V_k = the lumen between
    section k and the closed plane, flow -dV_k/dt by a central difference over +-dt [s], area -dV/ds of the lumen
    beyond the section over +-ds [m] along its normal (each volume: meal.duodenal_lumen, the lumen beyond a plane).
    Each plane must cut the lumen in one section only."""
    from warpgut.stomach.meal import duodenal_lumen as lumen_beyond

    faces = np.asarray(faces)
    c = np.asarray(centres, np.float64).reshape(-1, 3)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    c_end, n_end = np.asarray(closed_centre, np.float64), np.asarray(closed_normal, np.float64)
    times = np.asarray(times, np.float64).ravel()

    def enclosed(v):
        end = lumen_beyond(v, faces, c_end, n_end)
        return np.array([lumen_beyond(v, faces, c[k], n[k]) - end for k in range(len(c))])

    flow = np.empty((len(times), len(c)))
    area = np.empty_like(flow)
    for i, t in enumerate(times):
        flow[i] = -(enclosed(node_positions(t + dt)) - enclosed(node_positions(t - dt))) / (2.0 * dt)
        v = node_positions(t)
        area[i] = [(lumen_beyond(v, faces, c[k] - ds * n[k], n[k])
                    - lumen_beyond(v, faces, c[k] + ds * n[k], n[k])) / (2.0 * ds) for k in range(len(c))]
    return SectionFlow(times=times, flow=flow, area=area)


def antrum_section_flow(motility, times, *, within: float = 0.03) -> SectionFlow:
    """forced_section_flow through the ring planes of an AntralMotility's antrum within ``within`` [m] of the
    pylorus (the sphincter's ring excluded), the sphincter's ring plane taken as the closed end."""
    geom = motility.geometry
    rings = [r for r in geom.rings[:-1] if r.distance <= within]
    end = geom.rings[geom.sphincter_ring]
    out = forced_section_flow(motility.node_positions, geom.mesh.faces, times, [r.centre for r in rings],
                              [r.normal for r in rings], end.centre, end.normal)
    out.distance = np.array([r.distance for r in rings])
    return out
