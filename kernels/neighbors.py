"""Verlet neighbour lists built from Warp's HashGrid, reused over the steps while no two points can have come
within the support from beyond the search radius, and the displacement check that decides when to rebuild."""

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
    max_count_out[0] (zeroed before the launch) receives the largest count found where some count exceeds the
    capacity, so that the caller can grow it, and stays 0 where all fit (no thread then makes an atomic).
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
    if c > capacity:
        wp.atomic_max(max_count_out, 0, c)


@wp.kernel
def max_displacement(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    x_ref: wp.array(dtype=wp.vec3),
    wall_x: wp.array(dtype=wp.vec3),
    wall_v: wp.array(dtype=wp.vec3),
    wall_x_ref: wp.array(dtype=wp.vec3),
    period: wp.vec3,
    clock: wp.array(dtype=wp.float64),
    lead_steps: float,
    # outputs
    partial_out: wp.array(dtype=float),
):
    """partial_out[t] = max (|x_i - x_ref_i| + lead_steps dt |v_i|) [m] over points i = t, t + T, ... of the particles
    and of the wall (T = partial_out.shape[0] threads, reduce.partial_threads; either set may be empty): each point's
    displacement since the last build and the way it goes on in lead_steps steps of dt = clock[1] [s] at its
    velocity [m/s]; reduce.max_reduce then takes the maximum of the T."""
    t = wp.tid()
    stride = partial_out.shape[0]
    ahead = lead_steps * float(clock[1])
    m = float(0.0)
    i = t
    while i < x.shape[0]:
        m = wp.max(m, wp.length(min_image(x[i] - x_ref[i], period)) + ahead * wp.length(v[i]))
        i += stride
    i = t
    while i < wall_x.shape[0]:
        m = wp.max(m, wp.length(min_image(wall_x[i] - wall_x_ref[i], period)) + ahead * wp.length(wall_v[i]))
        i += stride
    partial_out[t] = m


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
    start: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    # outputs
    owner_out: wp.array(dtype=wp.int32),
    entry_out: wp.array(dtype=wp.int32),
):
    """The compact (CSR) numbering of a padded neighbour list's real pairs: pair p = start[i] + k (k < count[i], start
    the exclusive scan of the list's counts) belongs to query point i, owner_out[p] = i, and holds its neighbour,
    entry_out[p] = nbr[k, i], so that a launch over the pairs reads its neighbours contiguously. One thread a pair,
    launched with dim = pair_total's count: i is the last point whose start is at most p (a binary search of start),
    so that the writes are contiguous and a point with many pairs holds up no warp."""
    p = wp.tid()
    lo = int(0)
    hi = start.shape[0] - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if start[mid] <= p:
            lo = mid
        else:
            hi = mid - 1
    owner_out[p] = lo
    entry_out[p] = nbr[p - start[lo], lo]
