"""Health checks of a running simulation: non-finite values, particles outside the domain, density error."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def particle_health(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_rho0: wp.array(dtype=float),
    damage: wp.array(dtype=float),
    n_fluid: int,
    lo: wp.vec3,
    hi: wp.vec3,
    # outputs
    counts_out: wp.array(dtype=wp.int32),
    partial_out: wp.array2d(dtype=float),
):
    """counts_out: [non-finite particles, particles outside [lo, hi]] (atomic sums, one a thread that found any;
    zero it before launch); partial_out[k, t], over particles t, t + T, ... (T = partial_out.shape[1] threads,
    reduce.partial_threads), the maxima k = 0: |rho / rho0 - 1| of the fluid [-], 1: speed [m/s], 2: |rho / rho0 - 1|
    of the solids [-] (reduce.max_reduce then takes each row's maximum).

    A fully damaged solid particle (damage[i - n_fluid] >= 1) carries no tension (Benz & Asphaug 1995), so
    nothing holds its density up as it comes loose: only its compression (rho > rho0) counts."""
    t = wp.tid()
    stride = partial_out.shape[1]
    nonfinite = int(0)
    escaped = int(0)
    e_fluid = float(0.0)
    e_speed = float(0.0)
    e_solid = float(0.0)
    i = t
    while i < x.shape[0]:
        p = x[i]
        u = v[i]
        r = rho[i]
        if not (wp.isfinite(p) and wp.isfinite(u) and wp.isfinite(r)):
            nonfinite += 1
        else:
            if p[0] < lo[0] or p[1] < lo[1] or p[2] < lo[2] or p[0] > hi[0] or p[1] > hi[1] or p[2] > hi[2]:
                escaped += 1
            off = r / mat_rho0[material[i]] - 1.0
            if i >= n_fluid:
                if off < 0.0 and damage[i - n_fluid] >= 1.0:
                    off = 0.0
                e_solid = wp.max(e_solid, wp.abs(off))
            else:
                e_fluid = wp.max(e_fluid, wp.abs(off))
            e_speed = wp.max(e_speed, wp.length(u))
        i += stride
    if nonfinite > 0:
        wp.atomic_add(counts_out, 0, nonfinite)
    if escaped > 0:
        wp.atomic_add(counts_out, 1, escaped)
    partial_out[0, t] = e_fluid
    partial_out[1, t] = e_speed
    partial_out[2, t] = e_solid
