"""Antral geometry: a procedural J-shaped antrum -> pyloric canal -> sphincter -> duodenum, or a user's mesh,
rigged with the paper's 55 evenly spaced rings (paper §2.2.1-2.2.2; REFERENCE §4).

The procedural mesh is a tube swept along a smooth planar centreline (the bend plane is x-z, gravity along
-z): it starts at the proximal cut (a horizontal plane through the origin, where the digesta has its free
surface), runs straight down, turns about 95 degrees through a bend of radius 37.5 mm and runs on through
the terminal antrum, the pyloric canal, the sphincter and the duodenum to a closed end. Cross-sections are
ellipses with one semi-axis in the bend plane and one across it, interpolated (monotone cubic) between the
stations of REFERENCE §4. Flat caps close both ends, so the mesh is watertight.

Every wall point (mesh vertex or sampled wall particle) is *rigged* to the rings: its arc length s along
the centreline, its two nearest rings with a Gaussian weight (paper §2.2.2), and its offset from the
centreline perpendicular to it. warpgut.stomach.motility moves the rigged points.

All lengths are in metres. trimesh and scipy are imported inside the functions that need them.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from warpgut.errors import InputError

RING_COUNT = 55
"""Rings along the antral-pyloric centreline (paper §2.2.2)."""

NODE_SMOOTHING = 0.5
"""Gaussian width of the ring-to-node weighting, as a fraction of the ring spacing (design)."""

ANTRAL_LENGTH = 0.142
"""Centreline length from the proximal cut (where ACWs are born) to the sphincter [m] (paper §2.2.2: 142 mm)."""

DUODENUM_LENGTH = 0.048
"""Centreline length of the duodenum, sphincter to closed end [m] (design: ~19 mL, the paper's 87k duodenal
particles at dx = 0.6 mm, 18.8 mL)."""

SECTIONS = (
    # distance to the pylorus [m], semi-axis in the bend plane [m], semi-axis across it [m]
    (0.142, 0.0323, 0.0257),  # antrum start: scaffoldmaker "Human 1" 25.7 x 32.3 mm (REFERENCE §4)
    (0.095, 0.0221, 0.0206),  # mid antrum 20.6 x 22.1 mm (REFERENCE §4; station placed by design)
    (0.040, 0.0176, 0.0154),  # antrum end 15.4 x 17.6 mm (REFERENCE §4; station placed by design)
    (0.012, 0.0105, 0.0093),  # pyloric canal 9.3 x 10.5 mm (REFERENCE §4 "pylorus"; station by design)
    (0.000, 0.0050, 0.0050),  # sphincter ring, 10 mm diameter fully open (paper §2.2.3)
    (-0.008, 0.0120, 0.0113),  # duodenal bulb 11.3 x 12.0 mm (REFERENCE §4)
    (-0.048, 0.0120, 0.0113),  # duodenum, closed end (paper §2.4)
)
"""Cross-section stations of the procedural antrum (REFERENCE §4)."""


# --------------------------------------------------------------------------------------------------------------
# data


@dataclass
class Centreline:
    """A centreline polyline from the proximal cut through the pylorus (and on into the duodenum)."""

    points: np.ndarray
    """Points [m], shape [n, 3], ordered from the proximal end."""
    tangents: np.ndarray
    """Unit tangents pointing towards the pylorus, shape [n, 3]."""
    s: np.ndarray
    """Arc length from the proximal end [m], shape [n]."""
    pylorus_s: float
    """Arc length of the pyloric sphincter [m]."""

    @property
    def distance(self) -> np.ndarray:
        """Distance to the pylorus along the centreline [m] (negative beyond it, in the duodenum), shape [n]."""
        return self.pylorus_s - self.s

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.s[-1])

    def evaluate(self, s):
        """Position [m], unit tangent and curvature vector dT/ds [1/m] of the cubic Hermite curve through the
        points (with their tangents) at arc lengths s [m]; s is clamped to the curve, shapes [..., 3]."""
        pos, d1, d2 = self._hermite(np.asarray(s, dtype=np.float64))
        speed = np.linalg.norm(d1, axis=-1, keepdims=True)
        t = d1 / speed
        # curvature vector: component of d2 normal to t, over |d1|^2
        k = (d2 - np.sum(d2 * t, axis=-1, keepdims=True) * t) / speed**2
        return pos, t, k

    def _hermite(self, s):
        s = np.clip(s, self.s[0], self.s[-1])
        j = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        h = (self.s[j + 1] - self.s[j])[..., None]
        u = ((s - self.s[j])[..., None]) / h
        p0, p1 = self.points[j], self.points[j + 1]
        m0, m1 = self.tangents[j] * h, self.tangents[j + 1] * h
        u2, u3 = u * u, u * u * u
        pos = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1
        d1 = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1) / h
        d2 = ((12 * u - 6) * p0 + (6 * u - 4) * m0 + (-12 * u + 6) * p1 + (6 * u - 2) * m1) / h**2
        return pos, d1, d2

    def project(self, x, *, chunk: int = 4096):
        """Closest points on the centreline to points x [m], shape [n, 3].

        Returns (s, foot, tangent): arc length [m] shape [n], the foot point [m] and the unit tangent there,
        shapes [n, 3]. The polyline projection is refined by Newton steps on the Hermite curve, so a point on
        a cross-section plane through a centreline point gets that point's s exactly (not the chord's).
        """
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        a = self.points[:-1]
        seg = self.points[1:] - a
        seg_len2 = np.sum(seg * seg, axis=1)
        s_out = np.empty(len(x))
        for lo in range(0, len(x), chunk):
            xc = x[lo : lo + chunk]
            rel = xc[:, None, :] - a[None, :, :]
            tt = np.clip(np.einsum("nmk,mk->nm", rel, seg) / seg_len2, 0.0, 1.0)
            d2 = np.sum((rel - tt[..., None] * seg[None]) ** 2, axis=2)
            m = np.argmin(d2, axis=1)
            s_out[lo : lo + chunk] = self.s[m] + tt[np.arange(len(xc)), m] * np.sqrt(seg_len2[m])
        # Newton on f(s) = (x - C(s)) . C'(s) = 0
        for _ in range(4):
            c, d1, d2 = self._hermite(s_out)
            r = x - c
            f = np.sum(r * d1, axis=1)
            df = -np.sum(d1 * d1, axis=1) + np.sum(r * d2, axis=1)
            ok = df < -1e-12
            step = np.where(ok, f / np.where(ok, df, -1.0), 0.0)
            s_out = np.clip(s_out - step, self.s[0], self.s[-1])
        foot, tangent, _ = self.evaluate(s_out)
        return s_out, foot, tangent


@dataclass
class RadiusProfile:
    """Rest radius of the lumen along the centreline."""

    distance: np.ndarray
    """Distance to the pylorus [m], shape [m] (decreasing: proximal first)."""
    radius: np.ndarray
    """Mean radius of the cross-section [m], shape [m]."""
    semi_axes: np.ndarray | None = None
    """Elliptical semi-axes (in the bend plane, across it) [m], shape [m, 2]; procedural geometry only."""


@dataclass
class Ring:
    """One of the rings that carry the antral contraction waves (paper §2.2.2)."""

    index: int
    """0 at the proximal cut ... RING_COUNT - 1 at the sphincter."""
    centre: np.ndarray
    """Centre on the centreline [m], shape [3]."""
    normal: np.ndarray
    """Unit normal of the ring plane: the centreline tangent, pointing towards the pylorus, shape [3]."""
    s: float
    """Arc length from the proximal cut [m]."""
    distance: float
    """Distance to the pylorus along the centreline [m]."""
    rest_radius: float
    """Mean distance of the ring's wall from its centre at rest [m]."""
    vertices: np.ndarray
    """Indices of the mesh vertices that belong to the ring: those whose nearest ring it is (within half a ring
    spacing along the centreline), shape [k]."""


@dataclass
class NodeRig:
    """Wall points rigged to the rings: what a node-motion kernel needs (paper §2.2.2).

    With the ring contractions extended by a fixed (zero) virtual ring at each end,
    ``ce = [0, c_0, ..., c_{R-1}, 0]``, a point moves to
    ``x = rest - ((1 - weight) * ce[lower] + weight * ce[lower + 1]) * radial``.
    """

    rest: np.ndarray
    """Rest positions [m], shape [n, 3]."""
    s: np.ndarray
    """Arc length of the closest centreline point [m], shape [n]."""
    lower: np.ndarray
    """Index of the lower of the two nearest rings in the extended numbering (0 and R + 1 are the fixed virtual
    rings one spacing beyond the ends), int32, shape [n]."""
    weight: np.ndarray
    """Weight of ring lower + 1 (extended numbering) [-], shape [n]; 1 - weight goes to ring lower."""
    radial: np.ndarray
    """Offset of the rest point from the centreline, perpendicular to it [m], shape [n, 3]."""

    def __len__(self):
        return len(self.rest)


@dataclass
class AntrumGeometry:
    """The antral-pyloric wall mesh with its centreline, radius profile and rings (paper §2.2)."""

    mesh: object
    """The closed wall, a trimesh.Trimesh with outward normals [m]."""
    centreline: Centreline
    """Centreline from the proximal cut to the duodenum."""
    radius: RadiusProfile
    """Rest radius along the centreline."""
    rings: list[Ring]
    """RING_COUNT rings evenly spaced from the proximal cut (index 0) to the sphincter (last)."""
    antral_volume: float
    """Volume of the lumen between the proximal cut and the sphincter plane [m^3]."""
    total_volume: float
    """Volume enclosed by the whole mesh, duodenum included [m^3]."""
    vertex_rig: NodeRig = field(repr=False)
    """The mesh vertices rigged to the rings."""
    smoothing: float = NODE_SMOOTHING
    """Gaussian width of the node weighting, as a fraction of the ring spacing."""

    # vectorised ring views ------------------------------------------------------------------------------------
    @property
    def ring_count(self) -> int:
        return len(self.rings)

    @property
    def ring_spacing(self) -> float:
        """Arc length between neighbouring rings [m]."""
        return float(self.rings[1].s - self.rings[0].s)

    @property
    def ring_s(self) -> np.ndarray:
        """Arc length of each ring [m], shape [R]."""
        return np.array([r.s for r in self.rings])

    @property
    def ring_distance(self) -> np.ndarray:
        """Distance of each ring to the pylorus [m], shape [R]."""
        return np.array([r.distance for r in self.rings])

    @property
    def ring_rest_radius(self) -> np.ndarray:
        """Rest radius of each ring [m], shape [R]."""
        return np.array([r.rest_radius for r in self.rings])

    @property
    def ring_centres(self) -> np.ndarray:
        """Ring centres [m], shape [R, 3]."""
        return np.array([r.centre for r in self.rings])

    @property
    def sphincter_ring(self) -> int:
        """Index of the ring at the pyloric sphincter (the last)."""
        return len(self.rings) - 1

    def rig(self, points, *, surface_points=None) -> NodeRig:
        """Rig arbitrary rest points (e.g. wall particles sampled from the mesh) to the rings.

        surface_points [m], shape [n, 3]: where given, each point moves with this point of the wall surface
        (same displacement), so that layers of wall particles behind the surface keep their spacing.
        """
        return rig_points(self.centreline, self.ring_s, points, smoothing=self.smoothing,
                          surface_points=surface_points)

    def rig_samples(self, samples) -> NodeRig:
        """Rig warpgut.walls.WallSamples: every layer moves with its surface point
        (points + depths * normals, the normals pointing into the lumen)."""
        surface = samples.points + samples.depths[:, None] * samples.normals
        return self.rig(samples.points, surface_points=surface)

    def summary(self) -> dict:
        """Key dimensions [mm] and volumes [mL] (JSON-friendly)."""
        lo, hi = self.mesh.bounds
        r = self.radius
        out = {
            "rings": self.ring_count,
            "ring_spacing_mm": 1e3 * self.ring_spacing,
            "antral_length_mm": 1e3 * self.centreline.pylorus_s,
            "duodenum_length_mm": 1e3 * (self.centreline.length - self.centreline.pylorus_s),
            "sphincter_rest_diameter_mm": 2e3 * self.rings[-1].rest_radius,
            "proximal_ring_radius_mm": 1e3 * self.rings[0].rest_radius,
            "max_radius_mm": 1e3 * float(np.max(r.radius)),
            "bounding_box_mm": (1e3 * (hi - lo)).round(2).tolist(),
            "antral_volume_mL": 1e6 * self.antral_volume,
            "duodenal_volume_mL": 1e6 * (self.total_volume - self.antral_volume),
            "total_volume_mL": 1e6 * self.total_volume,
            "vertices": len(self.mesh.vertices),
            "faces": len(self.mesh.faces),
        }
        t0 = self.centreline.tangents[0]
        t1 = self.centreline.tangents[-1]
        out["centreline_turn_deg"] = math.degrees(math.acos(float(np.clip(np.dot(t0, t1), -1.0, 1.0))))
        if r.semi_axes is not None:
            out["proximal_semi_axes_mm"] = (1e3 * r.semi_axes[0]).round(2).tolist()
        return out

    # constructors ---------------------------------------------------------------------------------------------
    @classmethod
    def procedural(cls, **kwargs) -> AntrumGeometry:
        """See make_antrum."""
        return make_antrum(**kwargs)

    @classmethod
    def from_mesh(cls, mesh, centreline_points, **kwargs) -> AntrumGeometry:
        """See from_mesh."""
        return from_mesh(mesh, centreline_points, **kwargs)


# --------------------------------------------------------------------------------------------------------------
# rigging


def gaussian_ring_weight(u, smoothing: float = NODE_SMOOTHING):
    """Weight of the upper of two neighbouring rings for a point a fraction u in [0, 1] of the way to it.

    Each ring pulls with a Gaussian of width sigma = smoothing * spacing centred on it (paper §2.2.2); the two
    weights normalised give logistic(a (u - 1/2)) with a = 1 / smoothing^2. Design: that is rescaled affinely
    to run exactly from 0 at u = 0 to 1 at u = 1, so that a point on a ring follows that ring alone and the
    blend is continuous from one ring interval to the next.
    """
    if not smoothing > 0.0:
        raise InputError(f"node smoothing must be positive, got {smoothing!r}")
    a = 1.0 / float(smoothing) ** 2
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    lo = 1.0 / (1.0 + math.exp(0.5 * a))
    hi = 1.0 - lo
    w = (1.0 / (1.0 + np.exp(-a * (u - 0.5))) - lo) / (hi - lo)
    return np.where(u <= 0.0, 0.0, np.where(u >= 1.0, 1.0, w))  # exact at the rings


def rig_points(centreline: Centreline, ring_s, points, *, smoothing: float = NODE_SMOOTHING,
               surface_points=None) -> NodeRig:
    """Rig rest points [m] to evenly spaced rings at arc lengths ring_s [m] (paper §2.2.2).

    Points beyond the first or last ring blend over one spacing into a fixed virtual ring; farther out they
    do not move. surface_points (shape of points): rig each point as that surface point instead (a layer
    behind the wall then moves with the wall surface).
    """
    ring_s = np.asarray(ring_s, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    src = pts if surface_points is None else np.asarray(surface_points, dtype=np.float64).reshape(-1, 3)
    if src.shape != pts.shape:
        raise InputError(f"surface_points must match points: {src.shape} vs {pts.shape}")
    spacing = float(ring_s[1] - ring_s[0])
    s, foot, tangent = centreline.project(src)
    offset = src - foot
    radial = offset - np.sum(offset * tangent, axis=1, keepdims=True) * tangent
    n_ext = len(ring_s) + 2  # extended numbering: 0 virtual, 1..R rings, R+1 virtual
    u_ext = (s - (ring_s[0] - spacing)) / spacing
    lower = np.clip(np.floor(u_ext), 0, n_ext - 2)
    frac = np.clip(u_ext - lower, 0.0, 1.0)
    weight = gaussian_ring_weight(frac, smoothing)
    return NodeRig(rest=pts, s=s, lower=lower.astype(np.int32), weight=weight, radial=radial)


# --------------------------------------------------------------------------------------------------------------
# procedural geometry


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _planar_centreline(s, bend_start, bend_radius, bend_angle, ramp):
    """Points and tangents of a planar curve in x-z that starts at the origin heading -z and turns towards +x:
    zero curvature, a smoothstep ramp up to 1 / bend_radius, a constant-curvature arc, a ramp down, straight."""
    arc = bend_radius * bend_angle  # length at full curvature that gives the total turn (each ramp adds half)
    bend_end = bend_start + arc + ramp
    fine = np.linspace(0.0, float(s[-1]), max(2001, int(s[-1] / 2e-5) + 1))
    kappa = (_smoothstep((fine - bend_start) / ramp) - _smoothstep((fine - (bend_end - ramp)) / ramp)) / bend_radius
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(fine))])
    tx, tz = np.sin(theta), -np.cos(theta)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (tx[1:] + tx[:-1]) * np.diff(fine))])
    z = np.concatenate([[0.0], np.cumsum(0.5 * (tz[1:] + tz[:-1]) * np.diff(fine))])
    th = np.interp(s, fine, theta)
    pts = np.stack([np.interp(s, fine, x), np.zeros_like(s), np.interp(s, fine, z)], axis=1)
    tan = np.stack([np.sin(th), np.zeros_like(s), -np.cos(th)], axis=1)
    nrm = np.stack([np.cos(th), np.zeros_like(s), np.sin(th)], axis=1)  # in-plane normal (towards +x at s=0)
    kap = np.interp(s, fine, kappa)
    return pts, tan, nrm, kap


def _cap(centre, ring_idx, a, b, nrm, binrm, outward, n_levels, vertices, faces):
    """Flat elliptical cap of concentric rings sharing the outer ring ring_idx; appends to vertices and faces.
    Returns True when the cap's faces must be reversed to face along outward."""
    n = len(ring_idx)
    phi = 2.0 * math.pi * np.arange(n) / n
    prev = ring_idx
    for lvl in range(n_levels - 1, 0, -1):
        f = lvl / n_levels
        pts = centre + f * (a * np.cos(phi)[:, None] * nrm + b * np.sin(phi)[:, None] * binrm)
        start = sum(len(v) for v in vertices)
        vertices.append(pts)
        idx = np.arange(start, start + n)
        j = np.arange(n)
        jn = (j + 1) % n
        faces.append(np.stack([prev[j], prev[jn], idx[jn]], axis=1))
        faces.append(np.stack([prev[j], idx[jn], idx[j]], axis=1))
        prev = idx
    start = sum(len(v) for v in vertices)
    vertices.append(centre[None, :])
    j = np.arange(n)
    faces.append(np.stack([prev[j], prev[(j + 1) % n], np.full(n, start)], axis=1))
    # orient: the first face's normal along outward
    allv = np.concatenate(vertices)
    f0 = faces[-1][0]
    nrm0 = np.cross(allv[f0[1]] - allv[f0[0]], allv[f0[2]] - allv[f0[0]])
    return np.dot(nrm0, outward) < 0.0  # True: this cap's faces need flipping


def _check_antrum_args(antral_length, duodenum_length, sections, bend_angle_deg, bend_radius, bend_end_distance,
                       bend_ramp, ring_count, sections_per_ring, around):
    """make_antrum's arguments checked (InputError naming the first bad one; lengths [m], angle [degrees]).

    Returns (stations, bend_angle, bend_start): the sections as rows (distance to the pylorus [m], semi-axis in
    the bend plane [m], across it [m]) ordered proximal first, shape [m, 3], the bend's total turn [rad] and the
    arc length where its curvature begins to ramp up [m].
    """
    for name, value in (("antral_length", antral_length), ("duodenum_length", duodenum_length),
                        ("bend_radius", bend_radius), ("bend_ramp", bend_ramp)):
        if not (math.isfinite(float(value)) and float(value) > 0.0):
            raise InputError(f"antrum: {name} must be a positive length in metres, got {value!r}")
    if int(ring_count) < 2 or int(sections_per_ring) < 1 or int(around) < 8:
        raise InputError("antrum: ring_count >= 2, sections_per_ring >= 1 and around >= 8 are needed")
    st = np.asarray(sections, dtype=np.float64)
    if st.ndim != 2 or st.shape[1] != 3 or len(st) < 2:
        raise InputError("antrum: sections must be rows (distance to pylorus, semi-axis in plane, across) [m]")
    if np.any(st[:, 1:] <= 0.0) or not np.all(np.isfinite(st)):
        raise InputError("antrum: section semi-axes must be positive and finite")
    st = st[np.argsort(-st[:, 0])]
    if np.any(np.diff(st[:, 0]) >= 0.0):
        raise InputError("antrum: section distances must be distinct")
    if st[0, 0] < antral_length - 1e-9 or st[-1, 0] > -duodenum_length + 1e-9:
        raise InputError(
            f"antrum: sections must cover distances {antral_length} m (proximal cut) to {-duodenum_length} m "
            f"(duodenal end), got {st[0, 0]} .. {st[-1, 0]}"
        )
    bend_angle = math.radians(float(bend_angle_deg))
    bend_len = bend_radius * bend_angle + bend_ramp
    bend_start = antral_length - bend_end_distance - bend_len
    if bend_start < 0.0 or bend_angle <= 0.0:
        raise InputError(
            f"antrum: a {bend_angle_deg} degree bend of radius {bend_radius} m needs {bend_len:.4f} m of centreline "
            f"before {bend_end_distance} m from the pylorus; only {antral_length - bend_end_distance:.4f} m are there"
        )
    return st, bend_angle, bend_start


def _antrum_sections(st, antral_length, duodenum_length, bend_start, bend_radius, bend_angle, bend_ramp, ring_count,
                     sections_per_ring):
    """The mesh sections of the procedural antrum along its centreline: one on every ring, sections_per_ring per
    ring spacing, the same spacing in the duodenum; semi-axes interpolated (monotone cubic) between the stations
    st (rows of _check_antrum_args) [m]; the bend as _planar_centreline.

    Returns (s, pts, tan, nrm, a, b): arc lengths [m] shape [n], centreline points [m], unit tangents and
    in-plane normals, shapes [n, 3], and the semi-axes in the bend plane and across it [m], shapes [n].
    InputError where the bend is too tight for the lumen (the inner wall would fold).
    """
    from scipy.interpolate import PchipInterpolator

    spacing = antral_length / (ring_count - 1)
    h = spacing / sections_per_ring
    n_ap = (ring_count - 1) * sections_per_ring
    n_du = max(1, int(np.rint(duodenum_length / h)))
    s = np.concatenate([np.arange(n_ap + 1) * h, antral_length + np.arange(1, n_du + 1) * (duodenum_length / n_du)])
    s[n_ap] = antral_length
    pts, tan, nrm, kap = _planar_centreline(s, bend_start, bend_radius, bend_angle, bend_ramp)
    x_st = antral_length - st[:, 0]
    a = PchipInterpolator(x_st, st[:, 1])(s)
    b = PchipInterpolator(x_st, st[:, 2])(s)
    if np.max(a * kap) >= 0.9:
        raise InputError(
            f"antrum: the bend radius {bend_radius} m is too tight for the lumen (in-plane radius up to "
            f"{np.max(a[kap > 0]) if np.any(kap > 0) else 0:.4f} m): the inner wall would fold"
        )
    return s, pts, tan, nrm, a, b


def _section_angles(around):
    """cos and sin of the angles of a section's ``around`` vertices, evenly spaced from 0, shapes [around]."""
    phi = 2.0 * math.pi * np.arange(around) / around
    return np.cos(phi), np.sin(phi)


def _tube_mesh(pts, tan, nrm, a, b, around):
    """The closed wall of elliptical sections: at each centreline point pts [m] (shape [n, 3], unit tangents tan
    and in-plane normals nrm) an ellipse of semi-axes a (along nrm) and b (across the bend plane, along +y) [m]
    of ``around`` vertices, neighbouring sections joined by triangles, and both ends closed by flat caps (_cap).

    Returns the watertight trimesh.Trimesh with outward normals (_check_closed).
    """
    cph, sph = _section_angles(around)
    binrm = np.array([0.0, 1.0, 0.0])
    tube = (pts[:, None, :] + (a[:, None] * cph[None, :])[..., None] * nrm[:, None, :]
            + (b[:, None] * sph[None, :])[..., None] * binrm[None, None, :])
    n_sec = len(pts)
    vertices = [tube.reshape(-1, 3)]
    idx = np.arange(n_sec * around).reshape(n_sec, around)
    i0, j0 = np.meshgrid(np.arange(n_sec - 1), np.arange(around), indexing="ij")
    j1 = (j0 + 1) % around
    # (i, j), (i+1, j), (i, j+1): outward for the frame (N, B, T) with N x B = -T
    tri = [np.stack([idx[i0, j0], idx[i0 + 1, j0], idx[i0, j1]], -1).reshape(-1, 3),
           np.stack([idx[i0, j1], idx[i0 + 1, j0], idx[i0 + 1, j1]], -1).reshape(-1, 3)]
    faces = list(tri)
    levels = max(2, math.ceil(around / (2.0 * math.pi)))
    for end, outward in ((0, -tan[0]), (n_sec - 1, tan[-1])):
        cap_faces: list[np.ndarray] = []
        flip = _cap(pts[end], idx[end], a[end], b[end], nrm[end], binrm, outward, levels, vertices, cap_faces)
        faces.extend([f[:, ::-1] if flip else f for f in cap_faces])

    import trimesh

    mesh = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
    if mesh.volume < 0.0:
        mesh.invert()
    _check_closed(mesh, "procedural antrum")
    return mesh


def make_antrum(
    *,
    antral_length: float = ANTRAL_LENGTH,
    duodenum_length: float = DUODENUM_LENGTH,
    sections=SECTIONS,
    bend_angle_deg: float = 95.0,
    bend_radius: float = 0.0375,
    bend_end_distance: float = 0.040,
    bend_ramp: float = 0.016,
    ring_count: int = RING_COUNT,
    sections_per_ring: int = 3,
    around: int = 72,
    smoothing: float = NODE_SMOOTHING,
) -> AntrumGeometry:
    """The procedural J-shaped antrum -> pyloric canal -> sphincter -> duodenum (REFERENCE §4).

    antral_length: centreline length from the proximal cut to the sphincter [m] (paper: 142 mm).
    duodenum_length: centreline length beyond the sphincter to the closed end [m] (design: 45 mm).
    sections: stations (distance to the pylorus [m], semi-axis in the bend plane [m], across it [m]).
    bend_angle_deg, bend_radius [m]: total turn of the centreline and its tightest radius (REFERENCE §4:
    ~95 degrees, 35-40 mm); bend_end_distance [m]: distance to the pylorus where the bend ends (design);
    bend_ramp [m]: length over which the curvature ramps up and down (design).
    ring_count rings evenly spaced from the proximal cut to the sphincter; sections_per_ring mesh sections
    per ring spacing (one lies on each ring); around: vertices per section.
    """
    st, bend_angle, bend_start = _check_antrum_args(antral_length, duodenum_length, sections, bend_angle_deg,
                                                    bend_radius, bend_end_distance, bend_ramp, ring_count,
                                                    sections_per_ring, around)
    s, pts, tan, nrm, a, b = _antrum_sections(st, antral_length, duodenum_length, bend_start, bend_radius,
                                              bend_angle, bend_ramp, ring_count, sections_per_ring)
    dist = antral_length - s
    mesh = _tube_mesh(pts, tan, nrm, a, b, around)

    centreline = Centreline(points=pts, tangents=tan, s=s, pylorus_s=float(antral_length))
    ring_sec = np.arange(ring_count) * sections_per_ring
    cph, sph = _section_angles(around)
    radius_mean = np.mean(np.hypot(a[:, None] * cph[None, :], b[:, None] * sph[None, :]), axis=1)
    profile = RadiusProfile(distance=dist, radius=radius_mean, semi_axes=np.stack([a, b], axis=1))
    ring_s = s[ring_sec]
    rig = rig_points(centreline, ring_s, mesh.vertices, smoothing=smoothing)
    rings = _rings(centreline, ring_s, rig, radius_mean[ring_sec])
    v_antral, v_total = _split_volume(mesh, rig.s, centreline)
    return AntrumGeometry(mesh=mesh, centreline=centreline, radius=profile, rings=rings, antral_volume=v_antral,
                          total_volume=v_total, vertex_rig=rig, smoothing=smoothing)


# --------------------------------------------------------------------------------------------------------------
# a user's mesh


def from_mesh(mesh, centreline_points, *, pylorus_s: float | None = None, ring_count: int = RING_COUNT,
              smoothing: float = NODE_SMOOTHING) -> AntrumGeometry:
    """Rig a user's closed antral mesh (a trimesh.Trimesh, or a path to an STL/OBJ/PLY file) [m].

    centreline_points [m], shape [n, 3]: the centreline from the proximal end (where ACWs are born) through
    the pylorus, optionally on into the duodenum. pylorus_s [m]: arc length of the sphincter along it
    (default: the last point). Rings are evenly spaced from the first point to the sphincter.
    """
    from warpgut.walls import load_mesh

    if isinstance(mesh, (str, os.PathLike)) and not os.path.exists(os.fspath(mesh)):
        raise InputError(f"antrum mesh file not found: {os.fspath(mesh)}")
    mesh = load_mesh(mesh)
    _check_closed(mesh, "antrum mesh")
    p = np.asarray(centreline_points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise InputError(f"centreline_points must have shape [n >= 2, 3], got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError("centreline_points must be finite")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if np.any(seg <= 1e-9):
        raise InputError(f"centreline_points repeat a point (segment {int(np.argmin(seg))} has zero length)")
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if pylorus_s is None:
        pylorus_s = float(s[-1])
    if not (0.0 < float(pylorus_s) <= s[-1] + 1e-12):
        raise InputError(f"pylorus_s must lie on the centreline (0, {s[-1]:.6g}] m, got {pylorus_s!r}")
    if int(ring_count) < 2:
        raise InputError(f"ring_count must be >= 2, got {ring_count}")
    tan = np.gradient(p, s, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    # the ends may lie on the caps: test them a little way in
    probe = np.concatenate([p[:1] + 0.01 * (p[1] - p[0]), p[1:-1], p[-1:] + 0.01 * (p[-2] - p[-1])])
    inside = _contains(mesh, probe)
    if inside is not None and not np.all(inside):
        bad = np.flatnonzero(~inside)
        raise InputError(
            f"centreline point(s) {bad[:5].tolist()} lie outside the antrum mesh: the centreline must run inside "
            "the lumen (check units: both in metres)"
        )
    centreline = Centreline(points=p, tangents=tan, s=s, pylorus_s=float(pylorus_s))
    ring_s = np.linspace(0.0, float(pylorus_s), int(ring_count))
    rig = rig_points(centreline, ring_s, mesh.vertices, smoothing=smoothing)
    rest = _ring_rest_radii(mesh, centreline, ring_s, rig)
    rings = _rings(centreline, ring_s, rig, rest)
    v_antral, v_total = _split_volume(mesh, rig.s, centreline)
    profile = RadiusProfile(distance=float(pylorus_s) - ring_s, radius=rest)
    return AntrumGeometry(mesh=mesh, centreline=centreline, radius=profile, rings=rings, antral_volume=v_antral,
                          total_volume=v_total, vertex_rig=rig, smoothing=smoothing)


def _ring_rest_radii(mesh, centreline, ring_s, rig):
    """Rest radius of each ring of a user's mesh [m], shape [R]: the mean distance from the centreline of the
    side-wall vertices (rig: the mesh's vertices rigged, NodeRig) whose nearest ring it is, within half a ring
    spacing of it, at evenly spaced arc lengths ring_s [m]. InputError for a ring with fewer than 3 of them."""
    spacing = ring_s[1] - ring_s[0]
    near = np.rint((rig.s - ring_s[0]) / spacing).astype(np.int64)
    rad = np.linalg.norm(rig.radial, axis=1)
    # side-wall vertices (normals across the centreline, not along it as on a cap) set the rest radius
    _, tan_v, _ = centreline.evaluate(rig.s)
    side = np.abs(np.sum(np.asarray(mesh.vertex_normals) * tan_v, axis=1)) < 0.7
    rest = np.empty(len(ring_s))
    for k in range(len(ring_s)):
        sel = (near == k) & (np.abs(rig.s - ring_s[k]) <= 0.5 * spacing + 1e-12) & side
        if np.count_nonzero(sel) < 3:
            raise InputError(
                f"ring {k} (arc length {ring_s[k]:.4g} m) has {np.count_nonzero(sel)} side-wall vertices within half "
                f"a ring spacing ({0.5 * spacing:.3g} m): refine the mesh along the centreline "
                "(e.g. trimesh.remesh.subdivide_to_size)"
            )
        rest[k] = float(np.mean(rad[sel]))
    return rest


# --------------------------------------------------------------------------------------------------------------
# helpers


def _check_closed(mesh, what):
    import trimesh

    if not mesh.is_watertight:
        open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        raise InputError(
            f"{what} is not watertight ({open_edges} open edges): the antrum must be a closed surface, capped at "
            "the proximal cut and at the duodenal end"
        )
    if not mesh.is_winding_consistent:
        raise InputError(f"{what} has inconsistent face winding: repair it (e.g. trimesh.repair.fix_winding)")
    if not mesh.volume > 0.0:
        raise InputError(
            f"{what} encloses a non-positive volume ({mesh.volume:.3g} m^3): its faces point inwards "
            "(mesh.invert() fixes that) or it is degenerate"
        )
    if not mesh.is_volume:
        raise InputError(f"{what} is not a valid volume (trimesh is_volume is False)")


def _contains(mesh, points):
    try:
        return np.asarray(mesh.contains(points), dtype=bool)
    except Exception:  # noqa: BLE001 -- ray tests need optional packages (rtree / embree); skip without them
        return None


def _rings(centreline, ring_s, rig, rest_radius):
    centre, normal, _ = centreline.evaluate(ring_s)
    spacing = ring_s[1] - ring_s[0]
    near = np.rint((rig.s - ring_s[0]) / spacing).astype(np.int64)
    within = np.abs(rig.s - (ring_s[0] + near * spacing)) <= 0.5 * spacing + 1e-12
    rings = []
    for k in range(len(ring_s)):
        rings.append(Ring(index=k, centre=centre[k], normal=normal[k], s=float(ring_s[k]),
                          distance=float(centreline.pylorus_s - ring_s[k]), rest_radius=float(rest_radius[k]),
                          vertices=np.flatnonzero((near == k) & within)))
    return rings


def _split_volume(mesh, vertex_s, centreline):
    """(volume proximal of the sphincter plane, total volume) [m^3] of a closed mesh.

    Faces are classified by the arc length of their vertices; those that straddle the sphincter are clipped by
    the plane through it normal to the centreline. Signed tetrahedra from an apex on that plane make the
    (planar) cut contribute nothing, so no cap has to be built.
    """
    origin, normal, _ = centreline.evaluate(np.array([centreline.pylorus_s]))
    origin, normal = origin[0], normal[0]
    v = np.asarray(mesh.vertices, dtype=np.float64) - origin
    f = np.asarray(mesh.faces)
    side = vertex_s[f] <= centreline.pylorus_s
    keep = np.all(side, axis=1)
    mixed = np.any(side, axis=1) & ~keep

    def tet(p0, p1, p2):
        return np.sum(p0 * np.cross(p1, p2), axis=-1) / 6.0

    vol = float(np.sum(tet(v[f[keep, 0]], v[f[keep, 1]], v[f[keep, 2]])))
    dist = v @ normal
    for face in f[mixed]:
        p = v[face]
        d = dist[face]
        poly = []
        for i in range(3):
            j = (i + 1) % 3
            if d[i] <= 0.0:
                poly.append(p[i])
            if (d[i] <= 0.0) != (d[j] <= 0.0):
                t = d[i] / (d[i] - d[j])
                poly.append(p[i] + t * (p[j] - p[i]))
        for k in range(1, len(poly) - 1):
            vol += float(tet(poly[0], poly[k], poly[k + 1]))
    return vol, float(mesh.volume)
