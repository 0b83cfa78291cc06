"""Reductions to one value without a queue of atomics on one address: a kernel of up to PARTIAL_THREADS threads
(partial_threads) writes each thread's partial maximum or minimum over a stride of the points into its own slot,
then max_reduce or min_reduce folds the slots, a block of TILE a tile reduction and one atomic. One atomic a point
took ~0.4 ms a launch for the 660 000 particles of dx 0.6 mm on an H200 (cleary_time_step), one a thread of 16 384
~0.03 ms (max_displacement), and 256 threads each folding 256 slots in turn ~0.05 ms; the tiles' fold ~0.008."""

import warp as wp

wp.set_module_options({"enable_backward": False})

TILE = 256
"""Threads of a block of max_reduce and min_reduce, and the multiple a partial array's length is rounded up to."""

PARTIAL_THREADS = 65536
"""Threads (at most) of a kernel that writes partial extrema: thread t takes points t, t + T, ... (T its thread
count, the partial array's length), and writes the reduction's identity where it has none."""


def partial_threads(n: int) -> int:
    """The length of the partial array (and thread count) for n points: min(n, PARTIAL_THREADS) rounded up to a
    multiple of TILE (at least TILE)."""
    return max(TILE, -(-min(int(n), PARTIAL_THREADS) // TILE) * TILE)


@wp.kernel
def max_reduce(
    values: wp.array(dtype=float),
    # outputs
    out: wp.array(dtype=float),
):
    """out[0] = max(out[0], max_i values_i) (atomic maximum; set out before launch): block b folds values b TILE ..
    (b + 1) TILE - 1 (launch_max)."""
    b, lane = wp.tid()
    m = wp.tile_max(wp.tile_load(values, shape=TILE, offset=b * TILE))
    if lane == 0:
        wp.atomic_max(out, 0, m[0])


@wp.kernel
def min_reduce(
    values: wp.array(dtype=float),
    # outputs
    out: wp.array(dtype=float),
):
    """out[0] = min(out[0], min_i values_i) (atomic minimum; set out before launch), as max_reduce (launch_min)."""
    b, lane = wp.tid()
    m = wp.tile_min(wp.tile_load(values, shape=TILE, offset=b * TILE))
    if lane == 0:
        wp.atomic_min(out, 0, m[0])


def launch_max(values: wp.array, out: wp.array, device) -> None:
    """max_reduce over values (length a multiple of TILE: partial_threads) into out[0]."""
    wp.launch_tiled(max_reduce, dim=[len(values) // TILE], inputs=[values], outputs=[out], block_dim=TILE,
                    device=device)


def launch_min(values: wp.array, out: wp.array, device) -> None:
    """min_reduce over values (length a multiple of TILE: partial_threads) into out[0]."""
    wp.launch_tiled(min_reduce, dim=[len(values) // TILE], inputs=[values], outputs=[out], block_dim=TILE,
                    device=device)
