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
    extrema_out: wp.array(dtype=float),
):
    """counts_out: [non-finite particles, particles outside [lo, hi]];
    extrema_out: [max |rho / rho0 - 1| of the fluid [-], max speed [m/s], max |rho / rho0 - 1| of the solids [-]]
    (atomic maxima; zero them before launch).

    A fully damaged solid particle (damage[i - n_fluid] >= 1) carries no tension (Benz & Asphaug 1995), so
    nothing holds its density up as it comes loose: only its compression (rho > rho0) counts."""
    i = wp.tid()
    p = x[i]
    u = v[i]
    r = rho[i]
    if not (wp.isfinite(p) and wp.isfinite(u) and wp.isfinite(r)):
        wp.atomic_add(counts_out, 0, 1)
        return
    if p[0] < lo[0] or p[1] < lo[1] or p[2] < lo[2] or p[0] > hi[0] or p[1] > hi[1] or p[2] > hi[2]:
        wp.atomic_add(counts_out, 1, 1)
    off = r / mat_rho0[material[i]] - 1.0
    if i >= n_fluid:
        if off < 0.0 and damage[i - n_fluid] >= 1.0:
            off = 0.0
        wp.atomic_max(extrema_out, 2, wp.abs(off))
    else:
        wp.atomic_max(extrema_out, 0, wp.abs(off))
    wp.atomic_max(extrema_out, 1, wp.length(u))
