"""Particle orderings: neighbours in space near in memory, so that a kernel's gathers over its neighbours share
cache lines (the cell sorting of DualSPHysics, Dominguez et al. 2011, done once when the model is built)."""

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
    span = float(np.max(p.max(axis=0) - lo))
    side = max(float(cell), span / float(2**MORTON_BITS - 1), np.finfo(float).tiny)
    q = np.minimum(((p - lo) / side).astype(np.int64), 2**MORTON_BITS - 1)
    key = _spread_bits(q[:, 0]) | (_spread_bits(q[:, 1]) << 1) | (_spread_bits(q[:, 2]) << 2)
    return np.argsort(key, kind="stable")
