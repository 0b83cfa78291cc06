"""Reductions to one value without a queue of atomics on one address: a kernel of up to PARTIAL_THREADS threads
writes each thread's partial maximum or minimum over a stride of the points into its own slot, then max_reduce or
min_reduce folds the slots with REDUCE_THREADS atomics. One atomic a point took ~0.4 ms for the 660 000 particles
of dx 0.6 mm on an H100 (cleary_time_step), one a thread of 16 384 ~0.03 ms (max_displacement)."""

import warp as wp

wp.set_module_options({"enable_backward": False})

PARTIAL_THREADS = 65536
"""Threads (at most) of a kernel that writes partial extrema: thread t takes points t, t + T, ... (T its thread
count, the partial array's length)."""

REDUCE_THREADS = 256
"""Threads of max_reduce and min_reduce: each takes every 256th partial and makes one atomic."""


def partial_threads(n: int) -> int:
    """The length of the partial array (and thread count) for n points: min(n, PARTIAL_THREADS), at least 1."""
    return max(1, min(int(n), PARTIAL_THREADS))


@wp.kernel
def max_reduce(
    values: wp.array(dtype=float),
    stride: int,
    # outputs
    out: wp.array(dtype=float),
):
    """out[0] = max(out[0], max_i values_i) (atomic maximum; set out before launch), launched with stride threads
    (min(len(values), REDUCE_THREADS)), thread t taking values t, t + stride, ..."""
    t = wp.tid()
    m = values[t]
    i = t + stride
    while i < values.shape[0]:
        m = wp.max(m, values[i])
        i += stride
    wp.atomic_max(out, 0, m)


@wp.kernel
def min_reduce(
    values: wp.array(dtype=float),
    stride: int,
    # outputs
    out: wp.array(dtype=float),
):
    """out[0] = min(out[0], min_i values_i) (atomic minimum; set out before launch), launched as max_reduce."""
    t = wp.tid()
    m = values[t]
    i = t + stride
    while i < values.shape[0]:
        m = wp.min(m, values[i])
        i += stride
    wp.atomic_min(out, 0, m)
