"""Particle orderings: neighbours in space near in memory, so that a kernel's gathers over its neighbours share
cache lines (the cell sorting of DualSPHysics, Dominguez et al. 2011), done when the model is built and, with
SolverWCSPH.sort_liquid, for the liquid again at every neighbour-list rebuild (kernels/ordering.py)."""

from __future__ import annotations

import numpy as np

MORTON_BITS = 10
"""Bits of each axis in a Morton key: 1024 cells an axis."""


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """The 10 low bits of each v [int64] spread to every third bit (the interleave of a 3D Morton key)."""
    v = v & 0x3FF
    v = (v | (v << 16)) & 0x030000FF
    v = (v | (v << 8)) & 0x0300F00F
    v = (v | (v << 4)) & 0x030C30C3
    v = (v | (v << 2)) & 0x09249249
    return v


def morton_order(points, cell: float) -> np.ndarray:
    """The stable permutation [n] that orders points [m] (shape [n, 3]) along a Morton (Z-order) curve over cubic
    cells of side cell [m], coarsened where the points span more than 2^MORTON_BITS cells an axis. Points in one
    cell keep their order. ``points[morton_order(points, cell)]`` is the sorted set."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    lo = p.min(axis=0)
    side = morton_cell_side(cell, float(np.max(p.max(axis=0) - lo)))
    return np.argsort(morton_keys(p, lo, side), kind="stable")


def morton_cell_side(cell: float, span: float) -> float:
    """The side [m] of a Morton key's cells: ``cell`` [m], coarsened where ``span`` [m] (the largest extent of the
    points) covers more than 2^MORTON_BITS - 1 of them (never zero)."""
    return max(float(cell), float(span) / float(2**MORTON_BITS - 1), np.finfo(float).tiny)


def morton_keys(points, lo, side: float) -> np.ndarray:
    """The Morton key [int64] of each point's cubic cell of side ``side`` [m] counted from the corner ``lo`` [m]
    (shape [3]), each axis's cell clamped to [0, 2^MORTON_BITS - 1]: the key kernels/ordering.py morton_cell_keys
    computes on the device (there in float32)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = np.clip(np.floor((p - np.asarray(lo, dtype=np.float64)) / float(side)), 0, 2**MORTON_BITS - 1).astype(np.int64)
    return _spread_bits(q[:, 0]) | (_spread_bits(q[:, 1]) << 1) | (_spread_bits(q[:, 2]) << 2)


def by_id(values, ids) -> np.ndarray:
    """The rows of ``values`` (shape [n, ...], in memory order) in particle-id order: row k of the result is the
    row of the particle whose id is k (State.particle_id, a permutation of 0..n-1, shape [n]); ``values`` itself
    where the ids are in order."""
    values, ids = np.asarray(values), np.asarray(ids)
    if len(ids) == 0 or np.array_equal(ids, np.arange(len(ids))):
        return values
    out = np.empty_like(values)
    out[ids] = values
    return out
