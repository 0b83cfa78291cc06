"""The particle order on the device: the liquid sorted along a Morton curve of cells at neighbour-list rebuilds
(the key of warpgut.ordering.morton_keys; the cell sorting of DualSPHysics, Dominguez et al. 2011), and the gathers
that permute its arrays with it."""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})

MORTON_MASK = wp.constant(1023)
"""The largest cell coordinate of a Morton key on an axis (warpgut.ordering.MORTON_BITS = 10)."""


@wp.func
def spread_bits(v: int) -> int:
    """The 10 low bits of v spread to every third bit (warpgut.ordering._spread_bits)."""
    v = v & 0x3FF
    v = (v | (v << 16)) & 0x030000FF
    v = (v | (v << 8)) & 0x0300F00F
    v = (v | (v << 4)) & 0x030C30C3
    v = (v | (v << 2)) & 0x09249249
    return v


@wp.kernel
def morton_cell_keys(
    x: wp.array(dtype=wp.vec3),
    lo: wp.vec3,
    inv_side: float,
    # outputs
    keys: wp.array(dtype=wp.int32),
    values: wp.array(dtype=wp.int32),
):
    """keys[i]: the Morton key of the cell of side 1 / inv_side [m] from the corner lo [m] that holds x[i] [m], each
    axis's cell clamped to [0, 1023] (warpgut.ordering.morton_keys); values[i] = i, for a radix sort of the pairs."""
    i = wp.tid()
    p = (x[i] - lo) * inv_side
    qx = wp.clamp(int(wp.floor(p[0])), 0, MORTON_MASK)
    qy = wp.clamp(int(wp.floor(p[1])), 0, MORTON_MASK)
    qz = wp.clamp(int(wp.floor(p[2])), 0, MORTON_MASK)
    keys[i] = spread_bits(qx) | (spread_bits(qy) << 1) | (spread_bits(qz) << 2)
    values[i] = i


@wp.kernel
def gather(
    src: wp.array(dtype=Any),
    index: wp.array(dtype=wp.int32),
    # outputs
    dst: wp.array(dtype=Any),
):
    """dst[i] = src[index[i]] (a permutation's gather; any element type)."""
    i = wp.tid()
    dst[i] = src[index[i]]
