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


@wp.func
def kahan1965_compensated_sum(total: float, increment: float, residual: float) -> wp.vec2:
    """(total + increment, the new residual): Kahan's (1965, Comm. ACM 8(1) 40) compensated summation, which feeds
    back what the float32 sum rounded off (residual, in the units of total) so that a long run of increments far
    below total's last digit adds up as in exact arithmetic.

    Why the density needs it: a solid's density change per step is tiny next to rho itself. In the plate at
    H / dx = 16 (dt 1.25e-5 s, strain rate ~0.02 /s at the outer fibre) it is rho eps' dt ~ 2.5e-4 kg/m^3, about four
    float32 units of 1000 kg/m^3 at the peak and less than one nearer the mid-plane, and plain float32 sums round
    much of the compression away: a CPU plate at H / dx = 8 given that per-step change (a smaller tip speed) came
    out 13.7 % slower than theory instead of its linearised 9.15 % (docs/validation.md, plate)."""
    y = increment - residual
    out = total + y
    return wp.vec2(out, (out - total) - y)


@wp.kernel
def step_clock(t: wp.float64, dt: wp.float64,
               # outputs
               clock: wp.array(dtype=wp.float64)):
    """The clock of a step, (t [s], dt [s]) in float64, that the step's kernels read their step and stage times
    from (so that a captured step replays at any time and step size)."""
    clock[0] = t
    clock[1] = dt


@wp.kernel
def stage_time(clock: wp.array(dtype=wp.float64), fraction: wp.float64,
               # outputs
               t_out: wp.array(dtype=wp.float64)):
    """A stage's time t + fraction dt [s] of the step's clock (step_clock), in float64."""
    t_out[0] = clock[0] + fraction * clock[1]


@wp.kernel
def midpoint_predict(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    acc: wp.array(dtype=wp.vec3),
    drho: wp.array(dtype=float),
    clock: wp.array(dtype=wp.float64),
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    rho_out: wp.array(dtype=float),
):
    """Predictor: the state at t + dt/2 from the rates at t (positions unwrapped within the step); clock: the
    step's (t [s], dt [s]) (step_clock)."""
    i = wp.tid()
    half_dt = 0.5 * float(clock[1])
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
    rho_residual: wp.array(dtype=float),
    clock: wp.array(dtype=wp.float64),
    period_lo: wp.vec3,
    period: wp.vec3,
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    rho_out: wp.array(dtype=float),
    rho_residual_out: wp.array(dtype=float),
):
    """Corrector: v(t+dt) = v + dt a(t+dt/2), x(t+dt) = x + dt (v + dt/2 a(t+dt/2)), rho likewise, the density
    summed with kahan1965_compensated_sum (rho_residual [kg/m^3]: what float32 rounded off so far); clock: the
    step's (t [s], dt [s]) (step_clock)."""
    i = wp.tid()
    dt = float(clock[1])
    a = acc_half[i]
    v_mid = v[i] + 0.5 * dt * a
    x_out[i] = wrap_periodic(x[i] + dt * v_mid, period_lo, period)
    v_out[i] = v[i] + dt * a
    r = kahan1965_compensated_sum(rho[i], dt * drho_half[i], rho_residual[i])
    rho_out[i] = r[0]
    rho_residual_out[i] = r[1]


@wp.kernel
def damp_velocity(factor: float, v: wp.array(dtype=wp.vec3)):
    """v <- factor v: the velocity damping of a settling phase (not part of the physical model)."""
    i = wp.tid()
    v[i] = factor * v[i]
