"""Prescribed (kinematic) wall motion evaluated on the device (paper §2.1.6, §2.2.2).

Each wall particle belongs to a wall group; a group has a motion kind and a row of parameters.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

MOTION_STATIC = wp.constant(0)
MOTION_LINEAR = wp.constant(1)
MOTION_OSCILLATE = wp.constant(2)
MOTION_RING = wp.constant(3)
"""Ring-rigged group (warpgut.walls.RingMotion): prescribed_wall_motion leaves it at rest, and
ring_rigged_wall_motion then moves it."""


@wp.kernel
def prescribed_wall_motion(
    rest_x: wp.array(dtype=wp.vec3),
    group: wp.array(dtype=wp.int32),
    group_kind: wp.array(dtype=wp.int32),
    group_params: wp.array2d(dtype=float),
    t: float,
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
):
    """Wall particle positions [m] and velocities [m/s] at time t [s] from their rest positions.

    linear:    params (vx, vy, vz, t_start, t_stop): moves at v while t_start <= t < t_stop.
    oscillate: params (ax, ay, az, omega, phase): x = x0 + a (sin(omega t + phase) - sin(phase)).
    """
    i = wp.tid()
    g = group[i]
    kind = group_kind[g]
    x0 = rest_x[i]
    x = x0
    vel = wp.vec3(0.0)
    if kind == MOTION_LINEAR:
        u = wp.vec3(group_params[g, 0], group_params[g, 1], group_params[g, 2])
        t0 = group_params[g, 3]
        t1 = group_params[g, 4]
        tc = wp.clamp(t, t0, t1)
        x = x0 + (tc - t0) * u
        if t >= t0 and t < t1:
            vel = u
    elif kind == MOTION_OSCILLATE:
        a = wp.vec3(group_params[g, 0], group_params[g, 1], group_params[g, 2])
        omega = group_params[g, 3]
        phase = group_params[g, 4]
        x = x0 + (wp.sin(omega * t + phase) - wp.sin(phase)) * a
        vel = (omega * wp.cos(omega * t + phase)) * a
    x_out[i] = x
    v_out[i] = vel


@wp.kernel
def ring_rigged_wall_motion(
    rest_x: wp.array(dtype=wp.vec3),
    rig_lower: wp.array(dtype=wp.int32),
    rig_weight: wp.array(dtype=float),
    rig_radial: wp.array(dtype=wp.vec3),
    rig_dweight: wp.array(dtype=float),
    rig_tangent: wp.array(dtype=wp.vec3),
    rest_n: wp.array(dtype=wp.vec3),
    ring_c: wp.array(dtype=float),
    ring_c_rate: wp.array(dtype=float),
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    n_out: wp.array(dtype=wp.vec3),
):
    """Wall particles rigged to the antral rings (paper §2.2.2; warpgut.stomach.NodeRig), one thread per rigged
    particle (pass the rigged group's range of the wall arrays, e.g. views wall_x[start:start + count]).

    rest_x: rest positions [m] of the rigged particles; rig_lower: lower of the two nearest rings in the extended
    numbering (0 and R + 1 are fixed virtual rings); rig_weight: weight w of ring lower + 1 [-]; rig_radial: offset
    of the (surface) point from the centreline, perpendicular to it [m]; ring_c: extended ring contraction
    fractions [-], shape [R + 2]; ring_c_rate: their time derivatives [1/s].
    x = rest - c radial [m] and v = -dc/dt radial [m/s], with c = (1 - w) ring_c[lower] + w ring_c[lower + 1].
    The normal [-] turns with the deformation: n = F^-T n_rest / |F^-T n_rest|, F = dx/dX = I - c (I - t t) -
    dc/ds radial t (rig_dweight: dw/ds [1/m]; rig_tangent: the centreline tangent t; centreline curvature
    neglected), so that a wall flank steepened by a contraction pushes the fluid along its true normal.
    """
    i = wp.tid()
    k = rig_lower[i]
    w = rig_weight[i]
    c = (1.0 - w) * ring_c[k] + w * ring_c[k + 1]
    rate = (1.0 - w) * ring_c_rate[k] + w * ring_c_rate[k + 1]
    r = rig_radial[i]
    x_out[i] = rest_x[i] - c * r
    v_out[i] = -rate * r
    t = rig_tangent[i]
    c_s = (ring_c[k + 1] - ring_c[k]) * rig_dweight[i]
    tt = wp.outer(t, t)
    F = wp.identity(n=3, dtype=float) - c * (wp.identity(n=3, dtype=float) - tt) - c_s * wp.outer(r, t)
    n = wp.transpose(wp.inverse(F)) * rest_n[i]
    n_out[i] = wp.normalize(n)
