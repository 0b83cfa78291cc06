"""Geometric queries on triangle meshes through wp.Mesh (scene building: fill lattices inside the wall), and the
particles' kernel sum on a regular grid (warpgut.analysis.indicator_field, the beads' surfaces)."""

import warp as wp
from warpgut.kernels.smoothing import cubic_spline_w

wp.set_module_options({"enable_backward": False})


@wp.kernel
def mesh_signed_distance(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    max_dist: float,
    # outputs
    dist_out: wp.array(dtype=float),
):
    """Signed distance [m] of each point to a closed mesh: negative inside, positive outside (the sign from the
    generalised winding number, wp.mesh_query_point_sign_winding_number: robust where the nearest feature is an
    edge or a vertex, which fools the nearest face's normal); +max_dist where no face lies within max_dist [m]."""
    i = wp.tid()
    p = points[i]
    q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
    d = max_dist
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        d = q.sign * wp.length(p - c)
    dist_out[i] = d


@wp.kernel
def mesh_closest_point(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    max_dist: float,
    # outputs
    face_out: wp.array(dtype=wp.int32),
    bary_out: wp.array(dtype=wp.vec3),
):
    """The mesh triangle nearest each point and the barycentric coordinates [-] of the closest point on it, in the
    order of the triangle's vertices (wp.mesh_query_point_no_sign; face -1 where none lies within max_dist [m])."""
    i = wp.tid()
    q = wp.mesh_query_point_no_sign(mesh, points[i], max_dist)
    face_out[i] = -1
    if q.result:
        face_out[i] = q.face
        bary_out[i] = wp.vec3(q.u, q.v, 1.0 - q.u - q.v)


@wp.kernel
def indicator_kernel_sum(
    grid: wp.uint64,
    x: wp.array(dtype=wp.vec3),
    volume: wp.array(dtype=float),
    h: float,
    spacing: float,
    ny: int,
    nz: int,
    # outputs
    c_out: wp.array(dtype=float),
):
    """c(g) = sum_j V_j W(|g - x_j|, h) [-] (warpgut.analysis.indicator_field step 1; W the 3D cubic spline,
    smoothing.cubic_spline_w) at grid node g = spacing (i, j, k) [m], one thread a node, c_out's flat index
    (i ny + j) nz + k; x: positions [m] relative to node (0, 0, 0), in ``grid`` (a wp.HashGrid of cell size at
    least 2h); volume: V_j [m^3]. Each node sums its particles in the grid's order, so the field does not depend on
    the threads' schedule."""
    tid = wp.tid()
    i = tid // (ny * nz)
    j = (tid // nz) % ny
    k = tid % nz
    g = wp.vec3(float(i), float(j), float(k)) * spacing
    s = float(0.0)
    query = wp.hash_grid_query(grid, g, 2.0 * h)
    p = int(0)
    while wp.hash_grid_query_next(query, p):
        s += volume[p] * cubic_spline_w(wp.length(g - x[p]), h)
    c_out[tid] = s
