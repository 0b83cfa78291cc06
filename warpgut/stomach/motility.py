"""Antral motility: trains of antral contraction waves (ACWs) that turn into a terminal antral contraction (TAC)
near the pylorus, and the pyloric sphincter that opens and closes with them (paper §2.2.2-2.2.3; REFERENCE §3).

The motility is a table over the distance d of a wavefront from the pylorus, d -> (speed, amplitude, pulse
width) (paper Fig. 1B-D), plus the birth period of the waves and the sphincter's response to the distance of
the nearest wave (Fig. 1E). A scene stores it (MotilityTable.to_dict / from_dict) and tools/plot_motility.py
draws it.

Model (all in SI units, vectorised numpy, evaluated on the host):

- A wave is born at the proximal end of the table (d = L, the proximal cut) at times phase + k * period,
  for every integer k: the motility is periodic and already in its steady state at t = 0.
- Its wavefront moves towards the pylorus at the local table speed: dd/dt = -v(d), with v linear between
  rows, integrated exactly (exponential within a row interval). It concludes at d = 0.
- A wave contracts each ring radially by the fraction ``A(d_w) exp(-(d_ring - d_w)^2 / (2 sigma^2))``, a
  Gaussian pulse centred on the wavefront d_w with the local amplitude A(d_w) and the local width
  (full width at half maximum W(d_w), sigma = W / (2 sqrt(2 ln 2))). Overlapping waves: the deepest wins.
- The sphincter's open diameter follows the distance of the nearest live wave: open beyond
  ``sphincter_closing_start``, closing (smoothstep) to ``sphincter_closed``, closed down to
  ``sphincter_opening_start``, reopening (smoothstep) to fully open at ``sphincter_open``.
- The sphincter ring (the last) contracts by the larger of the ACW and ``1 - D / (2 r_rest)``.
- Mesh nodes (or any rigged wall points) follow a Gaussian-weighted average of their two nearest rings
  (paper §2.2.2; weights in warpgut.stomach.geometry.gaussian_ring_weight).

Per step, ``AntralMotility.extended_contraction(t)`` (R + 2 values) or ``ring_radii(t)`` (R values) is what a
node kernel needs with the NodeRig arrays; ``node_positions(t)`` does the same on the host.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from warpgut.errors import InputError

FWHM_TO_SIGMA = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))
"""sigma of a Gaussian per unit full width at half maximum."""

DEFAULT_ROWS = (
    # distance to pylorus [m], wave speed [m/s], amplitude (radial contraction fraction) [-], pulse width FWHM [m]
    (0.1420, 0.00250, 0.00, 0.0300),  # birth at the proximal cut; speed 2.5 mm/s (Berry 2016)
    (0.1300, 0.00256, 0.30, 0.0278),  # the wave has grown (design); width -6 %/cm towards the pylorus (Kwiatek 2006)
    (0.1100, 0.00267, 0.32, 0.0246),
    (0.0900, 0.00278, 0.35, 0.0217),  # depth ~7 mm at ~20 mm radius (Kwiatek 2006)
    (0.0700, 0.00289, 0.40, 0.0192),
    (0.0500, 0.00299, 0.45, 0.0170),
    (0.0335, 0.00308, 0.58, 0.0152),  # TAC onset (t ~ 9.5 s); occlusion 0.58 before the TAC (Kwiatek 2006)
    (0.0280, 0.00330, 0.688, 0.0283),  # fast region starts 28 mm from the pylorus at 3.3 mm/s (Berry 2016)
    (0.0272, 0.00346, 0.72, 0.0300),  # TAC peak (t ~ 11 s); speed +0.2 mm/s per mm (Berry 2016)
    (0.0234, 0.00422, 0.34, 0.0300),  # the TAC relaxing, linearly in d to 20 mm: amplitudes calibrated to the
    (0.0220, 0.00450, 0.20, 0.0300),  # paper's jets (docs/stomach.md, "The jets the TAC demands"); speeds on
    (0.0210, 0.00470, 0.10, 0.0300),  # the line of the rows around them
    (0.0200, 0.00323, 0.00, 0.0300),  # TAC relaxed (t ~ 12.6 s)
    (0.0190, 0.00176, 0.00, 0.0300),  # relaxed front, paced to reach the sphincter 54 s after birth (design)
    (0.0000, 0.00176, 0.00, 0.0300),
)
"""Default ACW/TAC table, proximal first (docs/stomach.md gives each number's source)."""


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class MotilityTable:
    """The motility pattern: a table over the distance of a wavefront to the pylorus, the wave train, and the
    sphincter's response (paper §2.2.2-2.2.3, Fig. 1B-E). Rows may be given in either order; they are kept
    sorted by increasing distance, the first at the pylorus (d = 0), the last at the wave's birth."""

    distance: tuple[float, ...] = tuple(r[0] for r in DEFAULT_ROWS)
    """Distance of the wavefront to the pylorus along the centreline [m]; waves are born at the largest."""
    speed: tuple[float, ...] = tuple(r[1] for r in DEFAULT_ROWS)
    """Wave speed towards the pylorus [m/s], > 0."""
    amplitude: tuple[float, ...] = tuple(r[2] for r in DEFAULT_ROWS)
    """Peak radial contraction as a fraction of the rest radius [-], in [0, 1]."""
    width: tuple[float, ...] = tuple(r[3] for r in DEFAULT_ROWS)
    """Pulse width, full width at half maximum of the Gaussian contraction [m], > 0."""
    birth_period: float = 20.0
    """Time between the births of successive waves [s] (paper §2.2.2: 20 s)."""
    birth_phase: float = 10.0
    """A wave is born at birth_phase + k * birth_period [s] for every integer k (default: births at 10, 30,
    50 s, and the waves born at -10, -30, -50 s already travelling at t = 0; TACs near 10, 30, 50 s)."""
    sphincter_open_diameter: float = 0.010
    """Diameter of the fully open sphincter [m] (paper §2.2.3: 10 mm)."""
    sphincter_closed_diameter: float = 0.0
    """Diameter of the closed sphincter [m]."""
    sphincter_closing_start: float = 0.0458
    """Nearest-wave distance at which the sphincter starts to close [m] (t ~ 5 s)."""
    sphincter_closed: float = 0.0336
    """Nearest-wave distance at which the sphincter is closed [m] (t ~ 9 s)."""
    sphincter_opening_start: float = 0.0035
    """Nearest-wave distance at which the sphincter starts to open again [m] (t ~ 2 s)."""
    sphincter_open: float = 0.0004
    """Nearest-wave distance at which the sphincter is fully open [m] (t ~ 3.8 s)."""
    name: str = "default"
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        cols = {}
        for key in ("distance", "speed", "amplitude", "width"):
            try:
                arr = np.asarray(getattr(self, key), dtype=np.float64).ravel()
            except (TypeError, ValueError) as exc:
                raise InputError(f"motility table {self.name!r}: {key} must be a list of numbers") from exc
            if not np.all(np.isfinite(arr)):
                raise InputError(f"motility table {self.name!r}: {key} must be finite")
            cols[key] = arr
        n = len(cols["distance"])
        if n < 2:
            raise InputError(f"motility table {self.name!r}: at least 2 rows are needed, got {n}")
        for key, arr in cols.items():
            if len(arr) != n:
                raise InputError(f"motility table {self.name!r}: {key} has {len(arr)} rows, distance has {n}")
        order = np.argsort(cols["distance"], kind="stable")
        cols = {k: v[order] for k, v in cols.items()}
        d = cols["distance"]
        if np.any(np.diff(d) <= 0.0):
            raise InputError(f"motility table {self.name!r}: distances must be distinct")
        if abs(d[0]) > 1e-12:
            raise InputError(f"motility table {self.name!r}: the first row must be at the pylorus (distance 0), "
                             f"got {d[0]} m")
        if np.any(cols["speed"] <= 0.0):
            raise InputError(f"motility table {self.name!r}: wave speeds must be positive [m/s]")
        if np.any(cols["amplitude"] < 0.0) or np.any(cols["amplitude"] > 1.0):
            raise InputError(f"motility table {self.name!r}: amplitudes are radial contraction fractions in [0, 1]")
        if np.any(cols["width"] <= 0.0):
            raise InputError(f"motility table {self.name!r}: pulse widths must be positive [m]")
        for key in cols:
            object.__setattr__(self, key, tuple(float(x) for x in cols[key]))
        for key in ("birth_period", "sphincter_open_diameter"):
            v = float(getattr(self, key))
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"motility table {self.name!r}: {key} must be positive, got {v!r}")
        if not math.isfinite(float(self.birth_phase)):
            raise InputError(f"motility table {self.name!r}: birth_phase must be finite")
        dc = float(self.sphincter_closed_diameter)
        if not (0.0 <= dc < float(self.sphincter_open_diameter)):
            raise InputError(f"motility table {self.name!r}: sphincter_closed_diameter must be in [0, open diameter)")
        a, b, c, e = (float(self.sphincter_closing_start), float(self.sphincter_closed),
                      float(self.sphincter_opening_start), float(self.sphincter_open))
        if not (a > b >= c > e >= 0.0):
            raise InputError(
                f"motility table {self.name!r}: sphincter distances must satisfy closing_start > closed >= "
                f"opening_start > open >= 0 [m], got {a}, {b}, {c}, {e}"
            )

    # columns as arrays --------------------------------------------------------------------------------------
    @property
    def rows(self) -> np.ndarray:
        """The table as an array [n, 4]: distance [m], speed [m/s], amplitude [-], width [m]."""
        return np.stack([np.asarray(x) for x in (self.distance, self.speed, self.amplitude, self.width)], axis=1)

    @property
    def birth_distance(self) -> float:
        """Where waves are born: the largest distance of the table [m]."""
        return float(self.distance[-1])

    @property
    def lifetime(self) -> float:
        """Time from a wave's birth to its arrival at the sphincter [s]."""
        return float(self._kinematics()[0][0])

    def amplitude_at(self, d):
        """Amplitude at wavefront distances d [m] (linear between rows)."""
        return np.interp(d, self.distance, self.amplitude)

    def width_at(self, d):
        """Pulse width (FWHM) at wavefront distances d [m]."""
        return np.interp(d, self.distance, self.width)

    def speed_at(self, d):
        """Wave speed at wavefront distances d [m]."""
        return np.interp(d, self.distance, self.speed)

    def _kinematics(self):
        """(arrival age at each row [s], dv/dd of each row interval [1/s])."""
        if "kin" not in self._cache:
            d, v = np.asarray(self.distance), np.asarray(self.speed)
            va, vb, dd = v[1:], v[:-1], np.diff(d)
            g = (va - vb) / dd
            flat = np.abs(g) * dd < 1e-9 * va
            gs = np.where(flat, 1.0, g)
            seg = np.where(flat, dd / va, np.log(va / vb) / gs)
            arrival = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
            self._cache["kin"] = (arrival, g, flat)
        return self._cache["kin"]

    # serialisation -------------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-friendly description (SI units in the keys), as a scene stores it."""
        return {
            "name": self.name,
            "rows": {"distance_m": list(self.distance), "speed_m_s": list(self.speed),
                     "amplitude": list(self.amplitude), "width_m": list(self.width)},
            "birth_period_s": float(self.birth_period),
            "birth_phase_s": float(self.birth_phase),
            "sphincter": {
                "open_diameter_m": float(self.sphincter_open_diameter),
                "closed_diameter_m": float(self.sphincter_closed_diameter),
                "closing_start_m": float(self.sphincter_closing_start),
                "closed_m": float(self.sphincter_closed),
                "opening_start_m": float(self.sphincter_opening_start),
                "open_m": float(self.sphincter_open),
            },
        }

    @classmethod
    def from_dict(cls, data: dict) -> MotilityTable:
        """Inverse of to_dict; missing keys take the defaults, unknown keys are refused."""
        if not isinstance(data, dict):
            raise InputError(f"motility table: expected a dict, got {type(data).__name__}")
        known = {"name", "rows", "birth_period_s", "birth_phase_s", "sphincter"}
        extra = set(data) - known
        if extra:
            raise InputError(f"motility table: unknown keys {sorted(extra)} (known: {sorted(known)})")
        kw = {}
        if "name" in data:
            kw["name"] = str(data["name"])
        rows = data.get("rows", {})
        row_keys = {"distance_m": "distance", "speed_m_s": "speed", "amplitude": "amplitude", "width_m": "width"}
        if rows:
            if set(rows) != set(row_keys):
                raise InputError(f"motility table: rows need exactly the columns {sorted(row_keys)}, got {sorted(rows)}")
            for k, attr in row_keys.items():
                kw[attr] = tuple(rows[k])
        if "birth_period_s" in data:
            kw["birth_period"] = data["birth_period_s"]
        if "birth_phase_s" in data:
            kw["birth_phase"] = data["birth_phase_s"]
        sph_keys = {"open_diameter_m": "sphincter_open_diameter", "closed_diameter_m": "sphincter_closed_diameter",
                    "closing_start_m": "sphincter_closing_start", "closed_m": "sphincter_closed",
                    "opening_start_m": "sphincter_opening_start", "open_m": "sphincter_open"}
        sph = data.get("sphincter", {})
        extra = set(sph) - set(sph_keys)
        if extra:
            raise InputError(f"motility table: unknown sphincter keys {sorted(extra)}")
        for k, attr in sph_keys.items():
            if k in sph:
                kw[attr] = sph[k]
        try:
            return cls(**kw)
        except TypeError as exc:
            raise InputError(f"motility table: {exc}") from exc


# ------------------------------------------------------------------------------------------------------------
# wave kinematics


def front_distance(table: MotilityTable, age):
    """Wavefront distance to the pylorus [m] of a wave of the given age since birth [s] (any shape).

    Integrates dd/dt = -v(d) exactly for v linear in d between rows. Ages past the lifetime give 0.
    """
    arrival, g, flat = table._kinematics()
    d = np.asarray(table.distance)
    v = np.asarray(table.speed)
    age = np.clip(np.asarray(age, dtype=np.float64), 0.0, arrival[0])
    # interval j runs from row j+1 (entered at age arrival[j+1]) down to row j
    j = np.clip(np.searchsorted(-arrival, -age, side="right") - 1, 0, len(d) - 2)
    tl = age - arrival[j + 1]
    va, gj = v[j + 1], g[j]
    gs = np.where(flat[j], 1.0, gj)
    u = np.where(flat[j], va * tl, -va * np.expm1(-gj * tl) / gs)
    return np.maximum(d[j + 1] - u, 0.0)


def front_age(table: MotilityTable, distance):
    """Age [s] at which a wavefront reaches the given distance to the pylorus [m] (inverse of front_distance)."""
    arrival, g, flat = table._kinematics()
    d = np.asarray(table.distance)
    v = np.asarray(table.speed)
    x = np.clip(np.asarray(distance, dtype=np.float64), 0.0, d[-1])
    j = np.clip(np.searchsorted(d, x, side="right") - 1, 0, len(d) - 2)
    va, gj = v[j + 1], g[j]
    vx = va + gj * (x - d[j + 1])
    gs = np.where(flat[j], 1.0, gj)
    dt = np.where(flat[j], (d[j + 1] - x) / va, np.log(va / vx) / gs)
    return arrival[j + 1] + dt


def wave_ages(table: MotilityTable, t):
    """Ages [s] of the waves alive at time t [s]: shape [..., m] with NaN for slots without a live wave.

    A wave is alive from its birth (age 0) until it reaches the sphincter (age < lifetime).
    """
    t = np.asarray(t, dtype=np.float64)
    life, period = table.lifetime, float(table.birth_period)
    m = math.floor(life / period) + 1
    newest = np.floor((t - table.birth_phase) / period)
    k = newest[..., None] - np.arange(m)
    age = t[..., None] - (table.birth_phase + k * period)
    return np.where(age < life, age, np.nan)


def wave_fronts(table: MotilityTable, t):
    """Wavefront distances to the pylorus [m] of the waves alive at time t [s], shape [..., m], NaN where
    a slot holds no live wave (newest wave first)."""
    age = wave_ages(table, t)
    return np.where(np.isnan(age), np.nan, front_distance(table, np.nan_to_num(age)))


def acw_contraction(table: MotilityTable, ring_distance, t):
    """Radial contraction fraction [-] of rings at distances ring_distance [m] (shape [R]) at times t [s]
    (any shape): shape [..., R]. The deepest of the live waves' Gaussian pulses."""
    dr = np.asarray(ring_distance, dtype=np.float64)
    fronts = wave_fronts(table, t)  # [..., m]
    alive = ~np.isnan(fronts)
    dw = np.nan_to_num(fronts)
    amp = np.where(alive, table.amplitude_at(dw), 0.0)
    sigma = table.width_at(dw) * FWHM_TO_SIGMA
    z = (dr - dw[..., None]) / sigma[..., None]  # [..., m, R]
    pulse = amp[..., None] * np.exp(-0.5 * z * z)
    return np.max(pulse, axis=-2)


def nearest_front(table: MotilityTable, t):
    """Distance [m] of the live wavefront nearest to the pylorus at times t [s] (inf without one)."""
    fronts = wave_fronts(table, t)
    return np.min(np.where(np.isnan(fronts), np.inf, fronts), axis=-1)


def sphincter_diameter(table: MotilityTable, t):
    """Open diameter of the pyloric sphincter [m] at times t [s] (paper §2.2.3, Fig. 1E)."""
    dn = nearest_front(table, t)
    a, b = table.sphincter_closing_start, table.sphincter_closed
    c, e = table.sphincter_opening_start, table.sphincter_open
    closing = _smoothstep((dn - b) / (a - b))  # 1 beyond closing_start, 0 at closed
    opening = _smoothstep((c - dn) / (c - e))  # 0 at opening_start, 1 at open
    f = np.where(dn > b, closing, opening)
    lo, hi = table.sphincter_closed_diameter, table.sphincter_open_diameter
    return lo + (hi - lo) * f


# ------------------------------------------------------------------------------------------------------------
# the motility of a rigged geometry


def check_min_gap(min_gap, name: str = "min_gap") -> float:
    """min_gap [m] as a float; InputError (naming it as name) unless it is a finite diameter >= 0."""
    if not (math.isfinite(float(min_gap)) and float(min_gap) >= 0.0):
        raise InputError(f"{name} must be a finite diameter >= 0 [m], got {min_gap!r}")
    return float(min_gap)


class AntralMotility:
    """A MotilityTable applied to the rings and rigged nodes of an AntrumGeometry (paper §2.2.2-2.2.3).

    geometry: warpgut.stomach.AntrumGeometry; table: MotilityTable (default pattern if None); rig: the rigged
    wall points to move (default: the mesh vertices; use geometry.rig(points) for sampled wall particles).
    min_gap: the narrowest a ring closes [m], as a diameter (0: as the table says, down to the centreline). A
    particle model resolves no passage narrower than its spacing: a meal run uses meal.MIN_GAP (1.5 spacings) from
    t = 0 (build_meal, meal.open_to_min_gap), so that the closed sphincter (and a table's TAC that closes as far)
    leaves a neck a particle passes with room instead of squeezing the liquid in it between the walls (docs/model.md, "The
    start"; docs/stomach.md §3).
    neck_gap: the same for every ring but the sphincter's [m] (None: min_gap), so that the TAC's neck can stay
    wide enough to pass the liquid it squeezes back (at dx 1.5 mm a neck one or two spacings wide shut the liquid
    between it and the closed sphincter in, which the TAC then compressed by 28 %; docs/results.md, 2026-12-15,
    commit decf0f2) while the closed sphincter keeps min_gap.
    """

    def __init__(self, geometry, table: MotilityTable | None = None, *, rig=None, min_gap: float = 0.0,
                 neck_gap: float | None = None):
        self.min_gap = check_min_gap(min_gap)
        self.neck_gap = self.min_gap if neck_gap is None else check_min_gap(neck_gap, "neck_gap")
        self.geometry = geometry
        self.table = table if table is not None else MotilityTable()
        if not isinstance(self.table, MotilityTable):
            raise InputError(f"motility table must be a MotilityTable, got {type(self.table).__name__}")
        self.rig = rig if rig is not None else geometry.vertex_rig
        self.ring_distance = geometry.ring_distance
        self.ring_rest_radius = geometry.ring_rest_radius
        self.sphincter_ring = geometry.sphincter_ring
        gap = np.full(len(self.ring_rest_radius), self.neck_gap)
        gap[self.sphincter_ring] = self.min_gap
        self.max_contraction = np.clip(1.0 - 0.5 * gap / self.ring_rest_radius, 0.0, 1.0)
        if self.table.birth_distance < float(np.max(self.ring_distance)) - 1e-9:
            raise InputError(
                f"motility table {self.table.name!r} starts waves at {self.table.birth_distance:.4g} m from the "
                f"pylorus, short of the proximal ring at {float(np.max(self.ring_distance)):.4g} m"
            )

    # per ring ------------------------------------------------------------------------------------------------
    def sphincter_diameter(self, t):
        """Open diameter of the sphincter [m] at times t [s]."""
        return sphincter_diameter(self.table, t)

    def wave_fronts(self, t):
        """Distances to the pylorus [m] of the live wavefronts at t [s], shape [..., m], NaN for empty slots."""
        return wave_fronts(self.table, t)

    def ring_contraction(self, t):
        """Radial contraction fraction [-] of each ring at times t [s], shape [..., R]: the ACWs, and at the
        sphincter ring the larger of the ACW and the sphincter's closure 1 - D / (2 r_rest); no ring narrower than
        neck_gap, the sphincter's no narrower than min_gap."""
        c = acw_contraction(self.table, self.ring_distance, t)
        r0 = self.ring_rest_radius[self.sphincter_ring]
        cs = np.clip(1.0 - self.sphincter_diameter(t) / (2.0 * r0), 0.0, 1.0)
        c[..., self.sphincter_ring] = np.maximum(c[..., self.sphincter_ring], cs)
        return np.minimum(c, self.max_contraction)

    def with_min_gap(self, min_gap: float, neck_gap: float | None = None):
        """The same motility (geometry, table, rig) with another min_gap and neck_gap [m] (None: min_gap)."""
        return type(self)(self.geometry, self.table, rig=self.rig, min_gap=min_gap, neck_gap=neck_gap)

    def ring_radii(self, t):
        """Radius of each ring [m] at times t [s], shape [..., R]."""
        return self.ring_rest_radius * (1.0 - self.ring_contraction(t))

    def extended_contraction(self, t):
        """Ring contractions with the fixed virtual rings at both ends, shape [..., R + 2] (NodeRig numbering)."""
        c = self.ring_contraction(t)
        pad = [(0, 0)] * (c.ndim - 1) + [(1, 1)]
        return np.pad(c, pad)

    # per node ------------------------------------------------------------------------------------------------
    def node_contraction(self, t, rig=None):
        """Contraction fraction [-] of each rigged point at time t [s] (scalar), shape [n]."""
        rig = rig if rig is not None else self.rig
        ce = self.extended_contraction(float(t))
        return (1.0 - rig.weight) * ce[rig.lower] + rig.weight * ce[rig.lower + 1]

    def node_displacement(self, t, rig=None):
        """Displacement [m] of each rigged point from its rest position at time t [s], shape [n, 3]: radially
        towards the centreline by its Gaussian-weighted ring contraction (paper §2.2.2)."""
        rig = rig if rig is not None else self.rig
        return -self.node_contraction(t, rig)[:, None] * rig.radial

    def node_positions(self, t, rig=None):
        """Positions [m] of the rigged points at time t [s], shape [n, 3]."""
        rig = rig if rig is not None else self.rig
        return rig.rest + self.node_displacement(t, rig)

    def node_velocities(self, t, rig=None, *, dt: float = 1.0e-3):
        """Velocities [m/s] of the rigged points at time t [s] by a central difference over +-dt [s]."""
        rig = rig if rig is not None else self.rig
        rate = (self.node_contraction(t + dt, rig) - self.node_contraction(t - dt, rig)) / (2.0 * dt)
        return -rate[:, None] * rig.radial

    # bounds (the WallMotion interface) ---------------------------------------------------------------------
    def max_displacement(self, end_time: float = math.inf) -> float:
        """Upper bound of any rigged point's displacement [m]."""
        return float(np.max(np.linalg.norm(self.rig.radial, axis=1))) if len(self.rig) else 0.0

    def max_speed(self, *, dt: float = 0.01) -> float:
        """Largest wall speed [m/s] over one birth period, sampled every dt [s] (ring contraction rate times the
        largest radial offset of the points it moves)."""
        t = np.arange(0.0, float(self.table.birth_period), dt)
        c = self.extended_contraction(np.concatenate([t - 1e-3, t + 1e-3]))
        rate = np.abs(c[len(t):] - c[: len(t)]) / 2e-3  # [T, R + 2]
        rmax = np.zeros(c.shape[-1])
        rad = np.linalg.norm(self.rig.radial, axis=1)
        np.maximum.at(rmax, self.rig.lower, rad)
        np.maximum.at(rmax, self.rig.lower + 1, rad)
        return float(np.max(rate * rmax[None, :]))


# ------------------------------------------------------------------------------------------------------------
# measured timings (for tests, the plot tool and docs)


def _first(t, mask, after=-math.inf):
    idx = np.flatnonzero(mask & (t > after))
    return float(t[idx[0]]) if len(idx) else math.nan


def timing_summary(motility: AntralMotility, *, t_end: float = 60.0, dt: float = 0.005,
                   terminal_length: float = 0.030, tac_threshold: float = 0.60,
                   relaxed_threshold: float = 0.05, bead_diameter: float = 0.0127) -> dict:
    """The REFERENCE §3 timing facts as measured from the model over [0, t_end] s, sampled every dt [s].

    TAC measures (design): the terminal antrum is the rings with 0 < d <= terminal_length (the sphincter ring
    excluded); the TAC begins when its deepest ring contraction first exceeds tac_threshold (deeper than the
    0.58 occlusion of an ordinary ACW, Kwiatek 2006), peaks at the largest terminal occlusion (the fraction
    of the terminal lumen volume squeezed out, 1 - sum r^2 (1 - c)^2 / sum r^2), and has relaxed when the
    deepest terminal contraction falls below relaxed_threshold.
    """
    table = motility.table
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    D = motility.sphincter_diameter(t)
    dmax = table.sphincter_open_diameter
    tol = 1e-9
    births = [float(table.birth_phase + k * table.birth_period)
              for k in range(math.floor((0.0 - table.birth_phase) / table.birth_period),
                             math.ceil((t_end - table.birth_phase) / table.birth_period) + 1)]
    births = [b for b in births if 0.0 <= b < t_end]
    life = table.lifetime
    out = {
        "birth_times_s": births,
        "birth_period_s": float(table.birth_period),
        "travel_mm": 1e3 * table.birth_distance,
        "travel_time_s": life,
        "front_at_40s_mm": 1e3 * float(front_distance(table, 40.0)),
        "age_at_30mm_s": float(front_age(table, 0.030)),
    }
    # sphincter: first cycle
    t_open0 = _first(t, D > tol)
    t_open1 = _first(t, D >= dmax - tol, t_open0)
    t_close0 = _first(t, D < dmax - tol, t_open1)
    t_close1 = _first(t, D <= tol, t_close0)
    out["sphincter"] = {
        "diameter_at_0s_mm": 1e3 * float(D[0]),
        "opening_start_s": t_open0,
        "fully_open_s": t_open1,
        "diameter_at_4s_mm": 1e3 * float(motility.sphincter_diameter(4.0)),
        "bead_jams_at_4s": bool(motility.sphincter_diameter(4.0) >= 0.9 * dmax and bead_diameter > dmax),
        "closing_start_s": t_close0,
        "closed_s": t_close1,
        "open_diameter_mm": 1e3 * dmax,
        "opening_starts_s": [float(x) for x in t[1:][(D[1:] > tol) & (D[:-1] <= tol)]],
    }
    # TAC
    c = motility.ring_contraction(t)
    dr = motility.ring_distance
    term = (dr > 1e-9) & (dr <= terminal_length + 1e-9)
    r2 = motility.ring_rest_radius[term] ** 2
    occl = 1.0 - np.sum(r2 * (1.0 - c[:, term]) ** 2, axis=1) / np.sum(r2)
    cmax = np.max(c[:, term], axis=1)
    tacs = []
    after = -math.inf
    while True:
        on = _first(t, cmax > tac_threshold, after)
        if math.isnan(on):
            break
        off = _first(t, cmax < relaxed_threshold, on)
        end = off if not math.isnan(off) else t[-1]
        win = (t >= on) & (t <= end)
        i = int(np.argmax(np.where(win, occl, -1.0)))
        tacs.append({"onset_s": on, "peak_s": float(t[i]), "relaxed_s": off,
                     "peak_occlusion": float(occl[i]), "peak_contraction": float(np.max(cmax[win]))})
        after = end
    out["tac"] = tacs
    out["terminal_rings"] = int(np.count_nonzero(term))
    if len(tacs) > 1:
        out["tac_period_s"] = float(np.mean(np.diff([x["peak_s"] for x in tacs])))
    return out


REFERENCE_FACTS = {
    "birth_period_s": 20.0,
    "travel_mm": 142.0,
    "travel_time_s": 54.0,
    "front_at_40s_mm": 30.0,
    "sphincter_closed_at_s": 0.0,
    "sphincter_opening_start_s": 2.0,
    "sphincter_open_enough_by_s": 4.0,
    "sphincter_closing_start_s": 5.0,
    "sphincter_closed_s": 9.0,
    "tac_onset_s": 9.5,
    "tac_peak_s": 11.0,
    "tac_relaxed_by_s": 12.0,
    "tac_times_s": [10.0, 30.0, 50.0],
    "period_s": 20.0,
}
"""REFERENCE §3 (paper §2.2.2 and results) timing facts that the default motility honours."""
