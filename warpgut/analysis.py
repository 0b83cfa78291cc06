"""Bead breakdown measures: fragments, surface area, elongation, damage and plastic strain.

These are the quantities of Ghosh, Harrison & Cleary (SPH breakdown of soft food beads in the stomach)
computed from particles.  Every function takes plain numpy arrays (positions in metres, shape ``[n, 3]``,
and per-particle arrays of length ``n``), so it works on a live :class:`~warpgut.State` copied to the host
as well as on arrays read back from an output file.

The module imports only numpy at import time.  ``scipy`` (fragments), ``warp`` (the surface's kernel sum and
marching cubes) and ``trimesh`` (mesh area and volume) are imported inside the functions that need them.

Definitions (see ``docs/analysis.md``):

* **Fragment**: a connected component of one body's particles, where two particles of the *same* body
  are bonded when they are at most ``bond_distance * dx`` apart.  A particle whose damage is at least
  ``damage_threshold`` bonds to nothing and belongs to no fragment (label ``-1``): it is *debris*.
* **Surface**: the ``level`` iso-surface (default 0.5, half the bulk value 1) of a smoothed particle
  indicator field built from the cubic-spline kernel, with a curvature correction (see
  :func:`indicator_field`) that puts the surface on the particle volume boundary, i.e. half a particle
  spacing outside the outermost particle centres of a flat face, and keeps the enclosed volume equal to
  the particle volume for curved bodies too.
* **Elongation**: extent of the particle centres along the principal axis (eigenvector of the largest
  eigenvalue of the position covariance), plus one ``dx`` when ``dx`` is given, divided by the initial
  diameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CUBIC_SPLINE_PLANAR_MOMENT",
    "Fragment",
    "Fragments",
    "average_damage",
    "bead_metrics",
    "centroid",
    "cubic_spline_kernel",
    "elongation",
    "equivalent_sphere_area",
    "fragment_count",
    "fragments",
    "indicator_field",
    "peak_plastic_strain",
    "principal_extent",
    "surface_area",
    "surface_mesh",
]

#: Planar second moment of the cubic-spline kernel over its planar integral, in units of h^2:
#: ``int_plane W x^2 dA / int_plane W dA = 31/98``.  It is the inward shift (times the mean curvature) of
#: the 0.5 level of a smoothed indicator, and the coefficient of the Laplacian correction that removes it.
CUBIC_SPLINE_PLANAR_MOMENT = 31.0 / 98.0

_DEFAULT_H_FACTOR = 1.2  # h = 1.2 dx
_DEFAULT_GRID_FACTOR = 0.5  # grid spacing = dx / 2
_MAX_GRID_NODES = 64_000_000


# --------------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------------


def _positions(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions must have shape [n, 3], got {x.shape}")
    return x


def _per_particle(a, n: int, name: str, dtype=np.float64) -> np.ndarray:
    a = np.asarray(a, dtype=dtype).reshape(-1)
    if a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} entries, expected {n} (one per particle)")
    return a


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a positive finite number, got {value}")
    return value


def _per_body_reduce(values: np.ndarray, body, reduce) -> float | dict[int, float]:
    if body is None:
        return float(reduce(values)) if values.size else float("nan")
    body = _per_particle(body, values.shape[0], "body", dtype=np.int64)
    return {int(b): float(reduce(values[body == b])) for b in np.unique(body)}


def equivalent_sphere_area(volume: float) -> float:
    """Surface area [m^2] of the sphere of the given volume [m^3]: ``pi^(1/3) (6 V)^(2/3)``."""
    return float(math.pi ** (1.0 / 3.0) * (6.0 * max(float(volume), 0.0)) ** (2.0 / 3.0))


# --------------------------------------------------------------------------------------------------
# centroid, damage, plastic strain, elongation
# --------------------------------------------------------------------------------------------------


def centroid(x, mass=None) -> np.ndarray:
    """Centre of the particles [m], shape ``(3,)``.

    Args:
        x: positions [m], shape ``[n, 3]``.
        mass: optional per-particle mass [kg] (or any positive weight, e.g. volume [m^3]); the plain
            mean of the positions when omitted.
    """
    x = _positions(x)
    if x.shape[0] == 0:
        raise ValueError("centroid of no particles")
    if mass is None:
        return x.mean(axis=0)
    m = _per_particle(mass, x.shape[0], "mass")
    total = m.sum()
    if not total > 0.0:
        raise ValueError("total mass must be positive")
    return (m[:, None] * x).sum(axis=0) / total


def average_damage(damage, body=None) -> float | dict[int, float]:
    """Mean damage (dimensionless, 0 intact .. 1 fully broken) of the particles.

    Returns a float when ``body`` is None, else ``{body_id: mean damage of that body's particles}``.
    """
    damage = np.asarray(damage, dtype=np.float64).reshape(-1)
    return _per_body_reduce(damage, body, np.mean)


def peak_plastic_strain(eps_p, body=None) -> float | dict[int, float]:
    """Largest accumulated (equivalent) plastic strain (dimensionless) of the particles.

    Returns a float when ``body`` is None, else ``{body_id: peak plastic strain of that body}``.
    """
    eps_p = np.asarray(eps_p, dtype=np.float64).reshape(-1)
    return _per_body_reduce(eps_p, body, np.max)


def principal_extent(x, dx: float | None = None) -> tuple[float, np.ndarray]:
    """Extent [m] of the particles along their principal axis, and that axis (unit vector).

    The principal axis is the eigenvector of the largest eigenvalue of the covariance of the positions;
    the extent is ``max - min`` of the centres projected on it, plus ``dx`` when ``dx`` is given (each
    particle then stands for a cell of width ``dx``, so a lattice rod of ``m`` particles has extent
    ``m dx``).
    """
    x = _positions(x)
    if x.shape[0] == 0:
        raise ValueError("extent of no particles")
    pad = 0.0 if dx is None else _positive(dx, "dx")
    if x.shape[0] == 1:
        return pad, np.array([1.0, 0.0, 0.0])
    c = x - x.mean(axis=0)
    cov = c.T @ c / x.shape[0]
    _, vecs = np.linalg.eigh(cov)
    axis = vecs[:, -1]
    p = c @ axis
    return float(p.max() - p.min()) + pad, axis


def elongation(x, initial_diameter: float, *, dx: float | None = None, reference=None) -> float:
    """Elongation (dimensionless): principal extent of the particles over the initial bead diameter.

    ``elongation = principal_extent(x, dx) / initial_diameter``; 1 for an undeformed spherical bead
    when ``dx`` is given, the aspect ratio ``a / b`` for an ellipsoid of semi-axes ``a >= b = b`` whose
    initial diameter is ``2 b``.

    With ``reference`` (the same particles' positions before the deformation), the initial diameter is
    measured on the particles themselves: the extent along the principal axis ``e`` over the reference
    extent along ``F^T e`` normalised (the reference direction whose projection the deformation carries onto
    ``e``), F the least-squares (affine) deformation gradient from ``reference`` to ``x``. A lattice ball's
    extent depends on the direction by several per cent (its faceting; 0.955-1.106 of the diameter at 8
    particles across), and a round bead's principal axis may point anywhere; measured against the same
    particles in the matching direction, a rigidly moved bead reads 1 exactly, and an affinely deformed one
    ``|F^T e|`` (its stretch when ``e`` is a principal direction of the stretch). Falls back to
    ``initial_diameter`` when the reference spans no volume (fewer than 4 particles, or all in a plane).

    Args:
        x: positions [m], shape ``[n, 3]``.
        initial_diameter: diameter of the bead before deformation [m].
        dx: particle spacing [m]; when given, one ``dx`` is added to the extent of the centres.
        reference: optional positions [m] of the same particles before deformation, shape ``[n, 3]``.
    """
    d0 = _positive(initial_diameter, "initial_diameter")
    extent, axis = principal_extent(x, dx)
    if reference is None:
        return extent / d0
    x, X = _positions(x), _positions(reference)
    if X.shape != x.shape:
        raise ValueError(f"reference has shape {X.shape}, the positions {x.shape}")
    if X.shape[0] < 4:
        return extent / d0
    A, B = X - X.mean(axis=0), x - x.mean(axis=0)
    Ft, _, rank, _ = np.linalg.lstsq(A, B, rcond=1e-9)  # B ~ A F^T
    if rank < 3:  # a planar (or linear) reference spans no volume
        return extent / d0
    e0 = Ft @ axis  # F^T e: (F X) . e = X . F^T e
    e0 /= np.linalg.norm(e0)
    p = A @ e0
    return extent / (float(p.max() - p.min()) + (0.0 if dx is None else dx))


# --------------------------------------------------------------------------------------------------
# fragments
# --------------------------------------------------------------------------------------------------


@dataclass
class Fragment:
    """One fragment of a body.

    Attributes:
        body: body id.
        label: index of the fragment within its body (0 is the largest).
        count: number of particles.
        volume: volume [m^3] (``count dx^3``, or the sum of the given per-particle volumes).
        centroid: centre [m], shape ``(3,)`` (volume-weighted when per-particle volumes are given).
        indices: indices of its particles in the input arrays.
    """

    body: int
    label: int
    count: int
    volume: float
    centroid: np.ndarray
    indices: np.ndarray = field(repr=False)

    def to_dict(self) -> dict:
        """JSON-serialisable summary (without the particle indices)."""
        return {
            "body": int(self.body),
            "label": int(self.label),
            "count": int(self.count),
            "volume": float(self.volume),
            "centroid": [float(v) for v in self.centroid],
        }


@dataclass
class Fragments:
    """Result of :func:`fragments`.

    Attributes:
        labels: per-particle fragment label within the particle's body (0 = largest fragment of that body),
            ``-1`` for particles in no counted fragment: debris (damage >= threshold), fragments smaller than
            ``min_particles``, and bodies not analysed.
        bodies: the body ids analysed, ascending.
        fragments: all fragments, by body then by size (largest first).
        debris: ``{body: number of fully damaged particles}``.
        small: ``{body: number of particles in fragments smaller than min_particles}``.
    """

    labels: np.ndarray
    bodies: list[int]
    fragments: list[Fragment]
    debris: dict[int, int]
    small: dict[int, int]

    def of_body(self, body: int) -> list[Fragment]:
        """The fragments of one body, largest first."""
        return [f for f in self.fragments if f.body == int(body)]

    def count(self, body: int | None = None) -> int | dict[int, int]:
        """Number of fragments of ``body``, or ``{body: count}`` for all analysed bodies."""
        if body is not None:
            return len(self.of_body(body))
        return {b: len(self.of_body(b)) for b in self.bodies}

    def volumes(self, body: int) -> list[float]:
        """Fragment volumes [m^3] of one body, largest first."""
        return [f.volume for f in self.of_body(body)]

    def to_dict(self) -> dict:
        """JSON-serialisable summary: per body, the fragment count, debris and fragments."""
        return {
            int(b): {
                "fragment_count": len(self.of_body(b)),
                "debris_particles": int(self.debris[b]),
                "small_fragment_particles": int(self.small[b]),
                "fragments": [f.to_dict() for f in self.of_body(b)],
            }
            for b in self.bodies
        }


def _bonded_components(x: np.ndarray, radius: float) -> list[np.ndarray]:
    """Connected components of particles bonded when at most ``radius`` [m] apart.

    Args:
        x: positions [m], shape ``[k, 3]`` (k >= 1), of the particles that may bond (one body's intact ones).
        radius: bond length [m].

    Returns:
        One index array (into ``x``, ascending) per component, largest component first, components of the same
        size ordered by their first particle, so the order is deterministic.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    k = x.shape[0]
    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(pairs.shape[0], dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(k, k))
    ncomp, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp, minlength=ncomp)
    first = np.full(ncomp, k, dtype=np.int64)
    np.minimum.at(first, comp, np.arange(k))
    order = np.lexsort((first, -sizes))  # largest first, ties by first particle: deterministic
    members = np.argsort(comp, kind="stable")
    starts = np.concatenate(([0], np.cumsum(sizes)))
    return [members[starts[c] : starts[c + 1]] for c in order]


def _body_fragments(
    x: np.ndarray, idx: np.ndarray, b: int, radius: float, dx: float, vol, min_particles: int, labels: np.ndarray
) -> tuple[list[Fragment], int]:
    """The fragments of one body: the components (:func:`_bonded_components`) of its intact particles.

    Args:
        x: positions [m] of all particles, shape ``[n, 3]``.
        idx: indices (into ``x``) of the body's intact particles, non-empty.
        b: body id.
        radius: bond length [m].
        dx: particle spacing [m]; a fragment's volume is ``count dx^3`` when ``vol`` is None.
        vol: optional per-particle volume [m^3], length ``n``.
        min_particles: smallest fragment counted.
        labels: per-particle labels, length ``n``; each counted fragment's particles are set to its label
            (0 the largest), the others are left untouched.

    Returns:
        ``(fragments, small)``: the counted fragments, largest first, and the number of particles in fragments
        smaller than ``min_particles``.
    """
    out: list[Fragment] = []
    small = 0
    label = 0
    for members in _bonded_components(x[idx], radius):
        part = idx[members]
        if part.size < min_particles:
            small += int(part.size)
            continue
        labels[part] = label
        if vol is None:
            fvol = part.size * dx**3
            cen = x[part].mean(axis=0)
        else:
            fvol = float(vol[part].sum())
            cen = centroid(x[part], vol[part])
        out.append(Fragment(b, label, int(part.size), float(fvol), cen, part))
        label += 1
    return out, small


def fragments(
    x,
    body,
    dx: float,
    *,
    bond_distance: float = 1.5,
    damage=None,
    damage_threshold: float = 1.0,
    volume=None,
    min_particles: int = 1,
    bodies=None,
) -> Fragments:
    """Split each body into fragments: connected components of bonded particles.

    Two particles are bonded when they belong to the same body, are at most ``bond_distance * dx`` apart
    and neither is fully damaged.  Particles with ``damage >= damage_threshold`` are debris: they belong to
    no fragment (label ``-1``) and are counted in ``Fragments.debris``.  Particles of different bodies
    never bond, so touching bodies are split correctly.

    Args:
        x: positions [m], shape ``[n, 3]``.
        body: per-particle integer body id, length ``n``.
        dx: initial particle spacing [m].
        bond_distance: bond length in units of ``dx`` (default 1.5: face and edge neighbours of a cubic
            lattice, and room for moderate stretching).
        damage: optional per-particle damage (dimensionless, 0..1).
        damage_threshold: damage at or above which a particle is debris.
        volume: optional per-particle volume [m^3]; fragment volume is then their sum, else ``count dx^3``.
        min_particles: fragments with fewer particles are not counted (their particles get label ``-1``
            and are counted in ``Fragments.small``); the default 1 counts every fragment.
        bodies: body ids to analyse (default: every id present in ``body``).

    Returns:
        :class:`Fragments`.
    """
    x = _positions(x)
    n = x.shape[0]
    dx = _positive(dx, "dx")
    radius = _positive(bond_distance, "bond_distance") * dx
    body = _per_particle(body, n, "body", dtype=np.int64)
    if min_particles < 1:
        raise ValueError(f"min_particles must be at least 1, got {min_particles}")
    broken = np.zeros(n, dtype=bool)
    if damage is not None:
        broken = _per_particle(damage, n, "damage") >= float(damage_threshold)
    vol = None if volume is None else _per_particle(volume, n, "volume")
    ids = np.unique(body) if bodies is None else np.unique(np.asarray(bodies, dtype=np.int64))

    labels = np.full(n, -1, dtype=np.int64)
    out: list[Fragment] = []
    debris: dict[int, int] = {}
    small: dict[int, int] = {}
    for b in ids:
        b = int(b)
        in_body = body == b
        debris[b] = int(np.count_nonzero(in_body & broken))
        small[b] = 0
        idx = np.flatnonzero(in_body & ~broken)
        if idx.size:
            body_fragments, small[b] = _body_fragments(x, idx, b, radius, dx, vol, min_particles, labels)
            out.extend(body_fragments)
    return Fragments(labels, [int(b) for b in ids], out, debris, small)


def fragment_count(x, body, dx: float, **kwargs) -> dict[int, int]:
    """Number of fragments of each body: ``{body_id: count}``.  Keyword arguments as :func:`fragments`."""
    return fragments(x, body, dx, **kwargs).count()


# --------------------------------------------------------------------------------------------------
# surface
# --------------------------------------------------------------------------------------------------


def cubic_spline_kernel(r, h: float) -> np.ndarray:
    """Cubic-spline (M4) SPH kernel W(r, h) [1/m^3], support 2h, 3D normalisation ``1 / (pi h^3)``.

    ``W = (1 - 1.5 q^2 + 0.75 q^3) / (pi h^3)`` for ``q = r/h < 1``, ``0.25 (2 - q)^3 / (pi h^3)`` for
    ``1 <= q < 2``, 0 beyond.
    """
    q = np.asarray(r, dtype=np.float64) / h
    w = np.where(q < 1.0, 1.0 - 1.5 * q * q + 0.75 * q**3, np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0))
    return w / (math.pi * h**3)


def _neighbour_sum(f: np.ndarray, ax: int) -> np.ndarray:
    """f[i - 1] + f[i + 1] along axis ax, 0 beyond the ends: np.roll's sum where the grid's faces hold 0, as the
    indicator grid's margin leaves them, without rolling copies of the field."""
    t = np.zeros_like(f)
    hi = tuple(slice(1, None) if k == ax else slice(None) for k in range(f.ndim))
    lo = tuple(slice(None, -1) if k == ax else slice(None) for k in range(f.ndim))
    t[hi] = f[lo]
    t[lo] += f[hi]
    return t


def _binomial_smooth(f: np.ndarray, passes: int) -> np.ndarray:
    for _ in range(passes):
        for ax in range(3):
            f = 0.5 * f + 0.25 * _neighbour_sum(f, ax)
    return f


def _laplacian(f: np.ndarray, spacing: float) -> np.ndarray:
    lap = -6.0 * f
    for ax in range(3):
        lap += _neighbour_sum(f, ax)
    return lap / (spacing * spacing)


def _indicator_grid(x: np.ndarray, margin: float, gs: float) -> tuple[np.ndarray, np.ndarray]:
    """The regular grid of :func:`indicator_field`: the particles' bounding box grown by ``margin`` on every side.

    Args:
        x: positions [m], shape ``[n, 3]`` (n >= 1).
        margin: room [m] left around the particle centres.
        gs: grid spacing [m].

    Returns:
        ``(lower, shape)``: the position [m] of node ``(0, 0, 0)``, shape ``(3,)``, and the number of nodes
        along each axis (int64, shape ``(3,)``).  Raises ``ValueError`` past ``_MAX_GRID_NODES`` nodes.
    """
    lower = x.min(axis=0) - margin
    shape = np.ceil((x.max(axis=0) + margin - lower) / gs).astype(np.int64) + 1
    nodes = int(np.prod(shape))
    if nodes > _MAX_GRID_NODES:
        raise ValueError(
            f"surface grid of {shape.tolist()} nodes is too large; compute the surface per fragment "
            "(bead_metrics does) or pass a coarser resolution"
        )
    return lower, shape


def _kernel_sum(
    x: np.ndarray, weights: np.ndarray, h: float, lower: np.ndarray, shape: np.ndarray, gs: float, device="cpu"
) -> np.ndarray:
    """Step 1 of :func:`indicator_field`: ``c(g) = sum_j V_j W(|g - x_j|, h)`` on the grid nodes ``g``.

    Each node gathers the particles within the support ``2 h`` of it through a ``wp.HashGrid``
    (``warpgut.kernels.geometry.indicator_kernel_sum``, float32, on ``device``).

    Args:
        x: positions [m], shape ``[n, 3]`` (n >= 1), inside the grid with at least ``2 h`` to spare.
        weights: per-particle volume ``V_j`` [m^3], length ``n``.
        h: smoothing length [m] of the cubic-spline kernel (:func:`cubic_spline_kernel`).
        lower: position [m] of node ``(0, 0, 0)``, shape ``(3,)``.
        shape: number of nodes along each axis, shape ``(3,)``.
        gs: grid spacing [m].
        device: the Warp device of the sum.

    Returns:
        ``c``, float64 array of the grid's ``shape`` (dimensionless, 1 inside the body).
    """
    import warp as wp

    from warpgut.kernels import geometry as gk

    support = 2.0 * h
    rel = np.ascontiguousarray(x - lower, dtype=np.float32)  # positions from node (0, 0, 0): float32 keeps dx / 1e4
    extent = (np.asarray(shape) - 1) * gs
    dims = [int(min(128, max(1, math.ceil(e / support)))) for e in extent]
    with wp.ScopedDevice(device):
        xw = wp.array(rel, dtype=wp.vec3)
        vw = wp.array(np.asarray(weights, dtype=np.float32), dtype=float)
        grid = wp.HashGrid(*dims)
        grid.build(xw, support)
        c = wp.empty(int(np.prod(shape)), dtype=float)
        wp.launch(gk.indicator_kernel_sum, dim=len(c), inputs=[grid.id, xw, vw, float(h), float(gs), int(shape[1]),
                                                              int(shape[2])], outputs=[c])
        return c.numpy().astype(np.float64).reshape(tuple(int(v) for v in shape))


def indicator_field(
    x,
    dx: float,
    *,
    h: float | None = None,
    resolution: float | None = None,
    volume=None,
    smoothing: float = 0.5,
    device="cpu",
) -> tuple[np.ndarray, np.ndarray, float]:
    """Curvature-corrected smoothed indicator of the particles on a regular grid.

    1. ``c(g) = sum_j V_j W(|g - x_j|, h)`` with the cubic-spline kernel (:func:`cubic_spline_kernel`),
       ``V_j = dx^3`` (or ``volume``) and ``h = 1.2 dx`` by default: 1 inside the body, 0 outside.
    2. ``s = B^k c``: ``k`` passes of the separable binomial filter (1/4, 1/2, 1/4), with
       ``k = round(2 smoothing dx^2 / resolution^2)`` (each pass adds a variance of ``resolution^2 / 2``
       per axis, so the filter adds ``smoothing * dx^2``; the default 0.5 is 4 passes at ``dx/2``).  This
       damps the bumps of the particle lattice on the surface.
    3. ``f = s - beta * Laplacian(s)`` with ``beta = (31/98) h^2 + k resolution^2 / 2`` (the planar second
       moment of the combined kernel).  The 0.5 level of a smoothed indicator lies ``beta * H`` inside the
       true boundary (``H`` the mean curvature); this correction removes that shift (exactly for a
       sphere with the continuous cubic-spline field), so the 0.5 level of ``f`` lies on the particle
       volume boundary: half a spacing outside the outer particle centres of a flat face, and enclosing
       the particle volume of a curved body.

    Args:
        x: positions [m], shape ``[n, 3]`` (n >= 1).
        dx: particle spacing [m].
        h: smoothing length [m] (default ``1.2 dx``).
        resolution: grid spacing [m] (default ``dx / 2``).
        volume: optional per-particle volume [m^3] (default ``dx^3``).
        smoothing: extra smoothing variance in units of ``dx^2`` (0 disables the binomial passes).
        device: the Warp device of step 1 (default ``"cpu"``).

    Returns:
        ``(f, lower, spacing)``: the field (float64 array ``[nx, ny, nz]``, bulk value 1), the position
        [m] of node ``(0, 0, 0)`` and the grid spacing [m].
    """
    x = _positions(x)
    if x.shape[0] == 0:
        raise ValueError("indicator field of no particles")
    dx = _positive(dx, "dx")
    h = _DEFAULT_H_FACTOR * dx if h is None else _positive(h, "h")
    gs = _DEFAULT_GRID_FACTOR * dx if resolution is None else _positive(resolution, "resolution")
    if smoothing < 0.0:
        raise ValueError(f"smoothing must be >= 0, got {smoothing}")
    passes = int(round(2.0 * smoothing * dx * dx / (gs * gs)))
    if volume is None:
        weights = np.full(x.shape[0], dx**3)
    else:
        weights = _per_particle(volume, x.shape[0], "volume")

    support = 2.0 * h
    # margin: kernel support, the binomial passes (one node each) and the Laplacian stencil, plus two nodes
    # so the boundary nodes are empty and the surface closes
    margin = support + (passes + 3) * gs
    lower, shape = _indicator_grid(x, margin, gs)
    c = _kernel_sum(x, weights, h, lower, shape, gs, device)

    s_field = _binomial_smooth(c, passes)
    beta = CUBIC_SPLINE_PLANAR_MOMENT * h * h + passes * gs * gs / 2.0
    return s_field - beta * _laplacian(s_field, gs), lower, gs


def _extract(f: np.ndarray, lower: np.ndarray, spacing: float, level: float, device) -> tuple[np.ndarray, np.ndarray]:
    import warp as wp
    import warp.geometry

    upper = lower + (np.array(f.shape) - 1) * spacing
    field_wp = wp.array(np.ascontiguousarray(f, dtype=np.float32), dtype=wp.float32, device=device)
    verts, indices = warp.geometry.IsoSurfaceMarchingCubes.extract(
        field_wp, float(level), lower=tuple(float(v) for v in lower), upper=tuple(float(v) for v in upper)
    )
    v = verts.numpy().astype(np.float64).reshape(-1, 3)
    t = indices.numpy().astype(np.int64).reshape(-1, 3)
    return v, t


def surface_mesh(
    x,
    dx: float,
    *,
    h: float | None = None,
    level: float = 0.5,
    resolution: float | None = None,
    volume=None,
    smoothing: float = 0.5,
    device="cpu",
):
    """Triangle mesh (``trimesh.Trimesh``, metres) of the particles' surface.

    The ``level`` iso-surface of :func:`indicator_field` (its kernel sum on ``device``) extracted with Warp's
    marching cubes (``warp.geometry.IsoSurfaceMarchingCubes``) on ``device`` (default ``"cpu"``).  ``level`` is a
    fraction of the bulk field value 1; the default 0.5 puts the surface on the particle volume boundary.
    Arguments as :func:`indicator_field`.  The triangles are wound with outward normals.  No particles (or
    too few to reach the level, e.g. a single particle) give an empty mesh.
    """
    import trimesh

    x = _positions(x)
    if x.shape[0] == 0:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), process=False)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    f, lower, gs = indicator_field(x, dx, h=h, resolution=resolution, volume=volume, smoothing=smoothing,
                                   device=device)
    verts, faces = _extract(f, lower, gs, level, device)
    mesh = trimesh.Trimesh(verts, faces, process=True)
    if len(mesh.faces) and mesh.volume < 0.0:
        mesh.invert()  # outward normals
    return mesh


def surface_area(
    x,
    dx: float,
    *,
    h: float | None = None,
    level: float = 0.5,
    resolution: float | None = None,
    volume=None,
    smoothing: float = 0.5,
    device="cpu",
) -> tuple[float, float]:
    """Area [m^2] and enclosed volume [m^3] of the particles' surface (see :func:`surface_mesh`).

    Accuracy (``docs/analysis.md``): a sphere of diameter 12.7 mm sampled on a cubic lattice of spacing
    0.6 mm gives the area within about 1 % of ``pi d^2`` and the volume within 0.1 % of the particle
    volume; edges and corners are rounded with a radius of about ``h``.  Bodies only a few particles
    across are poorly resolved (a single particle gives an empty surface).
    """
    mesh = surface_mesh(
        x, dx, h=h, level=level, resolution=resolution, volume=volume, smoothing=smoothing, device=device
    )
    if len(mesh.faces) == 0:
        return 0.0, 0.0
    return float(mesh.area), float(abs(mesh.volume))


def _detached(sel: np.ndarray, fl: list, dmg, damage_threshold: float, vol, dx: float, area) -> dict:
    """The paper's counts of one body (docs/analysis.md, "The paper's counts"): the pieces separated from its
    largest fragment, each fully damaged particle one of them; their share of the body's volume; the surface area
    with each such particle's sphere added (None without the surface)."""
    broken = sel[np.asarray(dmg)[sel] >= float(damage_threshold)] if dmg is not None else sel[:0]
    pv = (lambda i: np.asarray(vol)[i]) if vol is not None else (lambda i: np.full(len(i), dx**3))
    body_volume = float(pv(sel).sum())
    detached_volume = float(sum(f.volume for f in fl[1:]) + pv(broken).sum())
    out = {"detached_fragments": max(len(fl) - 1, 0) + int(broken.size),
           "detached_volume_fraction": detached_volume / body_volume if body_volume > 0 else None}
    if area is not None:
        out["surface_area_with_debris"] = float(area + sum(equivalent_sphere_area(v) for v in pv(broken)))
    return out


def _merged_mesh(parts: list) -> tuple[np.ndarray, np.ndarray]:
    """One (vertices [V, 3] float32, triangles [F, 3] int32) of several trimesh meshes."""
    verts, tris, base = [], [], 0
    for m in parts:
        verts.append(np.asarray(m.vertices, np.float32))
        tris.append(np.asarray(m.faces, np.int64) + base)
        base += len(m.vertices)
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    return np.concatenate(verts), np.concatenate(tris).astype(np.int32)


# --------------------------------------------------------------------------------------------------
# everything per body
# --------------------------------------------------------------------------------------------------


def _bead_inputs(x, body, damage, plastic_strain, volume, mass, reference) -> tuple:
    """The arrays of :func:`bead_metrics`, checked: ``(x, body, damage, plastic_strain, volume, mass, reference)``.

    ``x`` [m] as float64 ``[n, 3]``, ``body`` as int64 length ``n``, the optional per-particle arrays (damage,
    plastic strain, volume [m^3], mass [kg]) as float64 length ``n`` or None, and the optional ``reference``
    positions [m] as float64 of the shape of ``x`` or None; raises ``ValueError`` on a wrong shape.
    """
    x = _positions(x)
    n = x.shape[0]
    body = _per_particle(body, n, "body", dtype=np.int64)
    dmg = None if damage is None else _per_particle(damage, n, "damage")
    eps = None if plastic_strain is None else _per_particle(plastic_strain, n, "plastic_strain")
    vol = None if volume is None else _per_particle(volume, n, "volume")
    mas = None if mass is None else _per_particle(mass, n, "mass")
    ref = None if reference is None else _positions(reference)
    if ref is not None and ref.shape != x.shape:
        raise ValueError(f"reference has shape {ref.shape}, the positions {x.shape}")
    return x, body, dmg, eps, vol, mas, ref


def _body_entry(frags: Fragments, b: int, sel: np.ndarray, fl: list[Fragment], dmg, eps) -> dict:
    """The entry of one body in :func:`bead_metrics`, with every key in its order: the particle and fragment
    counts, the fragment volumes [m^3], the average damage and peak plastic strain of the body's particles
    ``sel`` (None without ``dmg`` / ``eps`` or particles), and None for the measures filled in afterwards
    (:func:`_shape_measures`, :func:`_fragment_surfaces`, :func:`_detached`)."""
    return {
        "particles": int(sel.size),
        "debris_particles": int(frags.debris[b]),
        "small_fragment_particles": int(frags.small[b]),
        "fragment_count": len(fl),
        "fragment_volumes": [float(f.volume) for f in fl],
        "volume": float(sum(f.volume for f in fl)),
        "fragment_areas": None,
        "fragment_surface_volumes": None,
        "surface_area": None,
        "surface_volume": None,
        "sphere_fallback_fragments": None,
        "surface_mesh": None,
        "detached_fragments": None,
        "detached_volume_fraction": None,
        "surface_area_with_debris": None,
        "elongation": None,
        "largest_fragment_elongation": None,
        "centroid": None,
        "average_damage": None if dmg is None or sel.size == 0 else float(dmg[sel].mean()),
        "peak_plastic_strain": None if eps is None or sel.size == 0 else float(eps[sel].max()),
        "plastic_strain_p95": None if eps is None or sel.size == 0 else float(np.percentile(eps[sel], 95.0)),
    }


def _shape_measures(x: np.ndarray, sel: np.ndarray, fl: list[Fragment], d0, dx: float, mas, ref) -> dict:
    """The centroid [m] (weighted by the per-particle mass ``mas`` [kg] if given) of one body's particles ``sel``
    (non-empty), and with an initial diameter ``d0`` [m] their :func:`elongation` (with ``dx``, against the
    reference positions ``ref`` [m] if given) and that of the largest fragment (``fl[0]``, if any); returns the
    ``centroid`` (a list of 3 floats), ``elongation`` and ``largest_fragment_elongation`` keys it computed."""
    out: dict = {"centroid": [float(v) for v in centroid(x[sel], None if mas is None else mas[sel])]}
    if d0 is not None:
        out["elongation"] = float(elongation(x[sel], d0, dx=dx, reference=None if ref is None else ref[sel]))
        if fl:
            idx = fl[0].indices
            out["largest_fragment_elongation"] = float(
                elongation(x[idx], d0, dx=dx, reference=None if ref is None else ref[idx]))
    return out


def _fragment_surfaces(x: np.ndarray, fl: list[Fragment], dx: float, vol, min_surface_fraction: float,
                       meshes: bool, options: dict) -> dict:
    """The surface measures of one body in :func:`bead_metrics`, each fragment of ``fl`` on its own.

    Each fragment's :func:`surface_mesh` (with ``options``: h, level, resolution, smoothing, device; its
    particles' volumes from ``vol`` [m^3] if given) gives its area [m^2] and enclosed volume [m^3]; a fragment
    whose surface encloses less than ``min_surface_fraction`` of its particle volume is given the sphere of that
    volume instead (:func:`equivalent_sphere_area`).  Returns ``fragment_areas``, ``fragment_surface_volumes``,
    their sums ``surface_area`` and ``surface_volume``, the count ``sphere_fallback_fragments`` and, with
    ``meshes``, ``surface_mesh``: the other fragments' meshes as one (:func:`_merged_mesh`).
    """
    out: dict = {}
    areas, svols, fallback, parts = [], [], 0, []
    for f in fl:
        mesh = surface_mesh(x[f.indices], dx, volume=None if vol is None else vol[f.indices], **options)
        a, v = (float(mesh.area), float(abs(mesh.volume))) if len(mesh.faces) else (0.0, 0.0)
        if v < min_surface_fraction * f.volume:
            a, v = equivalent_sphere_area(f.volume), f.volume
            fallback += 1
        elif meshes:
            parts.append(mesh)
        areas.append(float(a))
        svols.append(float(v))
    if meshes:
        out["surface_mesh"] = _merged_mesh(parts)
    out["fragment_areas"] = areas
    out["fragment_surface_volumes"] = svols
    out["surface_area"] = float(sum(areas))
    out["surface_volume"] = float(sum(svols))
    out["sphere_fallback_fragments"] = fallback
    return out


def bead_metrics(x, body, dx: float, *, damage=None, plastic_strain=None, initial_diameter=None, volume=None,
                 mass=None, reference=None, bond_distance: float = 1.5, damage_threshold: float = 1.0,
                 min_particles: int = 1, bodies=None, surface: bool = True, h: float | None = None, level: float = 0.5,
                 resolution: float | None = None, smoothing: float = 0.5, min_surface_fraction: float = 0.5,
                 device="cpu", precomputed_fragments=None, meshes: bool = False) -> dict[int, dict]:
    """All bead measures, per body, as a dict ``{body_id: {...}}`` (JSON-serialisable but for ``surface_mesh``).

    Per body:

    * ``particles``: number of particles; ``debris_particles``: fully damaged ones (in no fragment);
      ``small_fragment_particles``: those in fragments below ``min_particles``.
    * ``fragment_count``; ``fragment_volumes`` [m^3] (largest first, from particle volumes);
      ``volume`` [m^3]: their sum.
    * ``fragment_areas`` [m^2], ``fragment_surface_volumes`` [m^3]: surface of each fragment computed on
      its own (:func:`surface_area`); ``surface_area``, ``surface_volume``: their sums.  A fragment whose
      surface encloses less than ``min_surface_fraction`` of its particle volume (a fragment one or two
      particles across, which the smoothed field cannot resolve) is given the area and volume of the
      sphere of its particle volume instead, and counted in ``sphere_fallback_fragments``.
    * ``elongation``: :func:`elongation` of all the body's particles (with ``dx``) over its
      ``initial_diameter``, or against their ``reference`` positions when given;
      ``largest_fragment_elongation``: the same for its largest fragment.
    * ``centroid`` [m] of all the body's particles (weighted by ``mass`` if given).
    * ``average_damage``, ``peak_plastic_strain``: over all the body's particles; ``plastic_strain_p95``: the 95th
      percentile of their plastic strains (the peak is one particle's, which grows as the particles get smaller
      where the strain concentrates; a twentieth of the bead's particles lie above the percentile).

    Values that cannot be computed (no damage array, no initial diameter, no fragment) are ``None``.

    Args:
        x, body, dx, damage, damage_threshold, bond_distance, volume, min_particles, bodies: as
            :func:`fragments`.
        plastic_strain: optional per-particle accumulated plastic strain.
        initial_diameter: initial bead diameter [m]: one float for all bodies or ``{body_id: diameter}``.
        mass: optional per-particle mass [kg] for the centroids.
        reference: optional per-particle positions [m] before deformation (e.g. the model's initial
            positions) for the elongation (see :func:`elongation`).
        surface: compute the surfaces (False skips the marching cubes, leaving the surface fields None).
        h, level, resolution, smoothing, device: as :func:`surface_area`.
        min_surface_fraction: see ``fragment_areas`` above.
        precomputed_fragments: the :func:`fragments` result of the same particles and options, if the caller
            has it (it is not computed again).
        (the paper's counts, docs/analysis.md) ``detached_fragments``: the pieces separated from the body's largest
            fragment, each fully damaged particle one of them; ``detached_volume_fraction``: their share of the
            body's volume; ``surface_area_with_debris`` [m^2]: ``surface_area`` plus the sphere area of each fully
            damaged particle's volume (None without ``surface``).
        meshes: with surface, also ``surface_mesh``: the surfaces of the body's fragments as one triangle mesh,
            (vertices [V, 3] float32 [m], triangles [F, 3] int32), outward normals, fragments drawn as spheres in the
            area (``sphere_fallback_fragments``) left out.
    """
    x, body, dmg, eps, vol, mas, ref = _bead_inputs(x, body, damage, plastic_strain, volume, mass, reference)
    frags = precomputed_fragments if precomputed_fragments is not None else fragments(
        x, body, dx, bond_distance=bond_distance, damage=dmg, damage_threshold=damage_threshold, volume=vol,
        min_particles=min_particles, bodies=bodies)
    surface_options = {"h": h, "level": level, "resolution": resolution, "smoothing": smoothing, "device": device}

    result: dict[int, dict] = {}
    for b in frags.bodies:
        sel, fl = np.flatnonzero(body == b), frags.of_body(b)
        d0 = initial_diameter.get(b) if isinstance(initial_diameter, dict) else initial_diameter
        entry = _body_entry(frags, b, sel, fl, dmg, eps)
        if sel.size:
            entry.update(_shape_measures(x, sel, fl, d0, dx, mas, ref))
        if surface:
            entry.update(_fragment_surfaces(x, fl, dx, vol, min_surface_fraction, meshes, surface_options))
        if sel.size:
            entry.update(_detached(sel, fl, dmg, damage_threshold, vol, dx, entry["surface_area"]))
        result[int(b)] = entry
    return result
