"""Prescribed (kinematic) wall motion evaluated on the device (paper §2.1.6, §2.2.2).

Each wall particle belongs to a wall group; a group has a motion kind and a row of parameters.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

MOTION_STATIC = wp.constant(0)
MOTION_LINEAR = wp.constant(1)
MOTION_OSCILLATE = wp.constant(2)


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
