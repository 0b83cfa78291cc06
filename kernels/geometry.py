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
