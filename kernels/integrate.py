"""Second-order predictor-corrector (midpoint) integration of Monaghan (1989), as in the paper §2.1.1."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def wrap_periodic(x: wp.vec3, lo: wp.vec3, period: wp.vec3) -> wp.vec3:
    """Position [m] wrapped into [lo, lo + period) along the periodic axes (period > 0)."""
    out = x
    for k in range(3):
        if period[k] > 0.0:
            out[k] = lo[k] + wp.mod(wp.mod(x[k] - lo[k], period[k]) + period[k], period[k])
    return out


@wp.kernel
def midpoint_predict(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    acc: wp.array(dtype=wp.vec3),
    drho: wp.array(dtype=float),
    half_dt: float,
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    rho_out: wp.array(dtype=float),
):
    """Predictor: the state at t + dt/2 from the rates at t (positions unwrapped within the step)."""
    i = wp.tid()
    x_out[i] = x[i] + half_dt * v[i]
    v_out[i] = v[i] + half_dt * acc[i]
    rho_out[i] = rho[i] + half_dt * drho[i]


@wp.kernel
def midpoint_correct(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    acc_half: wp.array(dtype=wp.vec3),
    drho_half: wp.array(dtype=float),
    dt: float,
    period_lo: wp.vec3,
    period: wp.vec3,
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    rho_out: wp.array(dtype=float),
):
    """Corrector: v(t+dt) = v + dt a(t+dt/2), x(t+dt) = x + dt (v + dt/2 a(t+dt/2)), rho likewise."""
    i = wp.tid()
    a = acc_half[i]
    v_mid = v[i] + 0.5 * dt * a
    x_out[i] = wrap_periodic(x[i] + dt * v_mid, period_lo, period)
    v_out[i] = v[i] + dt * a
    rho_out[i] = rho[i] + dt * drho_half[i]


@wp.kernel
def damp_velocity(factor: float, v: wp.array(dtype=wp.vec3)):
    """v <- factor v: the velocity damping of a settling phase (not part of the physical model)."""
    i = wp.tid()
    v[i] = factor * v[i]
