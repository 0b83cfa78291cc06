"""Verlet neighbour lists built from Warp's HashGrid, reused over the steps while particles move less
than half the skin, and the displacement check that decides when to rebuild."""

import warp as wp

from warpgut.kernels.smoothing import min_image

wp.set_module_options({"enable_backward": False})


@wp.kernel
def build_neighbor_list(
    grid: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    query: wp.array(dtype=wp.vec3),
    radius: float,
    period: wp.vec3,
    exclude_self: int,
    # outputs
    count_out: wp.array(dtype=wp.int32),
    list_out: wp.array2d(dtype=wp.int32),
    max_count_out: wp.array(dtype=wp.int32),
):
    """For each query point i: the points j of ``grid`` within ``radius`` [m] (minimum image on periodic axes).

    list_out has shape [capacity, n] (column k of every particle contiguous, for coalesced reads);
    max_count_out[0] receives the largest count found, so that the caller can grow the capacity.
    """
    i = wp.tid()
    xi = query[i]
    capacity = list_out.shape[0]
    r2max = radius * radius
    c = int(0)
    for j in wp.hash_grid_query(grid, xi, radius):
        if exclude_self == 0 or j != i:
            r = min_image(xi - points[j], period)
            if wp.dot(r, r) < r2max:
                if c < capacity:
                    list_out[c, i] = j
                c += 1
    count_out[i] = wp.min(c, capacity)
    wp.atomic_max(max_count_out, 0, c)


DISPLACEMENT_THREADS = 16384
"""Threads of a max_displacement launch (at most): each takes every DISPLACEMENT_THREADS-th point and makes one
atomic, so that a million points do not queue a million atomics on one address."""


@wp.kernel
def max_displacement(
    x: wp.array(dtype=wp.vec3),
    x_ref: wp.array(dtype=wp.vec3),
    period: wp.vec3,
    stride: int,
    # outputs
    out: wp.array(dtype=float),
):
    """out[0] = max_i |x_i - x_ref_i| [m] (atomic maximum; zero it before launch). Launched with ``stride``
    threads (min(n, DISPLACEMENT_THREADS)), thread t taking points t, t + stride, ..."""
    t = wp.tid()
    n = x.shape[0]
    m = float(0.0)
    i = t
    while i < n:
        m = wp.max(m, wp.length(min_image(x[i] - x_ref[i], period)))
        i += stride
    wp.atomic_max(out, 0, m)


SCAN_BLOCK = wp.constant(256)
"""Entries a thread takes in the blocked scan (block_sums, block_offsets, block_scan)."""


@wp.kernel
def block_sums(
    count: wp.array(dtype=wp.int32),
    # outputs
    sums_out: wp.array(dtype=wp.int32),
):
    """sums_out[b] = the sum of count over block b (entries b SCAN_BLOCK to (b + 1) SCAN_BLOCK - 1). One thread a
    block. With block_offsets and block_scan: an exclusive scan that allocates nothing, so that a captured rebuild
    can run it inside a conditional graph node (wp.utils.array_scan takes CUB's scratch from the allocator)."""
    b = wp.tid()
    n = count.shape[0]
    s = int(0)
    for i in range(b * SCAN_BLOCK, wp.min((b + 1) * SCAN_BLOCK, n)):
        s += count[i]
    sums_out[b] = s


@wp.kernel
def block_offsets(
    sums: wp.array(dtype=wp.int32),
    # outputs
    offsets_out: wp.array(dtype=wp.int32),
):
    """The exclusive scan of the block sums (block_sums). One thread."""
    s = int(0)
    for b in range(sums.shape[0]):
        offsets_out[b] = s
        s += sums[b]


@wp.kernel
def block_scan(
    count: wp.array(dtype=wp.int32),
    offsets: wp.array(dtype=wp.int32),
    # outputs
    start_out: wp.array(dtype=wp.int32),
):
    """start_out = the exclusive scan of count, block b from its offset (block_offsets). One thread a block."""
    b = wp.tid()
    n = count.shape[0]
    s = offsets[b]
    for i in range(b * SCAN_BLOCK, wp.min((b + 1) * SCAN_BLOCK, n)):
        start_out[i] = s
        s += count[i]


@wp.kernel
def pair_total(
    count: wp.array(dtype=wp.int32),
    start: wp.array(dtype=wp.int32),
    # outputs
    total_out: wp.array(dtype=wp.int32),
):
    """total_out[0] = the number of real pairs of a padded neighbour list, start[n - 1] + count[n - 1] (start the
    exclusive scan of count); one thread."""
    n = count.shape[0]
    total_out[0] = start[n - 1] + count[n - 1]


@wp.kernel
def pair_owners(
    count: wp.array(dtype=wp.int32),
    start: wp.array(dtype=wp.int32),
    # outputs
    owner_out: wp.array(dtype=wp.int32),
):
    """The compact (CSR) numbering of a padded neighbour list's real pairs: pair start[i] + k (k < count[i], start
    the exclusive scan of count) belongs to query point i, owner_out[start[i] + k] = i. One thread per query point;
    pairs past owner_out's length are left out (a captured rebuild that outgrew it: clamp_pairs)."""
    i = wp.tid()
    s = start[i]
    for k in range(wp.min(count[i], owner_out.shape[0] - s)):
        owner_out[s + k] = i


@wp.kernel
def clamp_pairs(
    start: wp.array(dtype=wp.int32),
    capacity: int,
    # in and out
    count: wp.array(dtype=wp.int32),
):
    """A padded list's counts cut so that no pair start[i] + k lies at or past capacity (the per-pair arrays'
    length): after a captured rebuild that found more pairs than they hold, nothing reads or writes past them (the
    run then takes the steps since its last check again, SolverWCSPH.lists_overflowed). One thread per query
    point."""
    i = wp.tid()
    count[i] = wp.max(0, wp.min(count[i], capacity - start[i]))


@wp.kernel
def keep_peak(
    value: wp.array(dtype=wp.int32),
    # in and out
    peak: wp.array(dtype=wp.int32),
):
    """peak[0] = max(peak[0], value[0]). One thread."""
    peak[0] = wp.max(peak[0], value[0])


@wp.kernel
def rebuild_due(
    moved: wp.array(dtype=float),
    limit: wp.float64,
    # outputs
    due_out: wp.array(dtype=wp.int32),
):
    """due_out[0] = 1 where 2 moved[0] > limit [m] (the largest displacement since the last build against the
    skin's fraction, in float64 as the host decides it; SolverWCSPH.update_neighbors), else 0. One thread."""
    due_out[0] = wp.where(wp.float64(2.0) * wp.float64(moved[0]) > limit, 1, 0)


@wp.kernel
def count_build(builds: wp.array(dtype=wp.int32)):
    """builds[0] += 1: a rebuild inside a captured step, counted on the device. One thread."""
    builds[0] = builds[0] + 1
