"""Geometric queries on triangle meshes through wp.Mesh (scene building: fill lattices inside the wall)."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def mesh_signed_distance(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    max_dist: float,
    # outputs
    dist_out: wp.array(dtype=float),
):
    """Signed distance [m] of each point to a closed mesh: negative inside, positive outside (winding-number
    sign of wp.mesh_query_point_sign_normal); +max_dist where no face lies within max_dist [m]."""
    i = wp.tid()
    p = points[i]
    q = wp.mesh_query_point_sign_normal(mesh, p, max_dist)
    d = max_dist
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        d = q.sign * wp.length(p - c)
    dist_out[i] = d
