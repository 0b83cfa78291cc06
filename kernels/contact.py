"""Contact between solid bodies and with walls (paper §2.1.5): a linear spring-dashpot per particle pair, normal
and tangential, the tangential spring capped by Coulomb friction (Cundall & Strack 1979).

Solid particle i (i >= n_fluid) has solid index s = i - n_fluid. Arrays are flat struct-of-arrays in SI units,
inputs first, outputs last.

Contact history: the tangential spring of each contact stretches by the tangential relative displacement
xi [m] accumulated since the contact began, so xi must survive across steps. Each solid particle s keeps
``slots`` history slots, arrays ``partner[slots, n_solid]`` (int32) and ``xi[slots, n_solid]`` (vec3) held in
the State: row 0 is the particle's wall slot (partner CONTACT_WALL while it touches a wall, the wall contact
being one weighted sum over wall nodes), rows 1.. hold its contacts with particles of other bodies (partner =
the other particle's index, CONTACT_FREE for an empty slot), packed from row 1 in neighbour-list order. A pair
(a, b) has a slot at a (partner b) and one at b (partner a); the two evolve as exact opposites. Slots are
looked up by partner index, never by position in the neighbour list, so a neighbour-list rebuild leaves the
history intact.
"""

import warp as wp

from warpgut.kernels.fluid import SPHParams, wall_contact_overlap
from warpgut.kernels.smoothing import min_image
from warpgut.kernels.solid import SolidParams

wp.set_module_options({"enable_backward": False})

CONTACT_FREE = wp.constant(-1)
"""Partner code of an empty history slot."""
CONTACT_WALL = wp.constant(-2)
"""Partner code of the wall slot (row 0) while the particle touches a wall."""


@wp.kernel
def other_body_neighbours(
    nbr_count: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    body: wp.array(dtype=wp.int32),
    n_fluid: int,
    # outputs
    near_out: wp.array(dtype=wp.int32),
):
    """near_out[s] = 1 where solid particle n_fluid + s lists a particle of another body among its neighbours, else
    0; at each list build, whose skin holds every contact until the next (a contact needs r < dx, the list 2.3 h),
    so that count_contacts and linear_spring_dashpot_contact skip the neighbour loop of a particle with none (most
    of a bead's particles), which adds nothing there."""
    s = wp.tid()
    i = n_fluid + s
    bi = body[i]
    near = int(0)
    for k in range(nbr_count[i]):
        j = nbr[k, i]
        if j >= n_fluid:
            if body[j] != bi:
                near = 1
                break
    near_out[s] = near


@wp.struct
class ContactWalls:
    """The wall as the contact kernels read it at one stage: each particle's wall list (count [particle_count],
    nbr [capacity, particle_count]: node indices), its pairs' compact numbering (start [particle_count]) and their
    like-normal surface weights (like [pairs], fluid.wall_pair_terms); the wall particles' positions x [m],
    velocities v [m/s], normals into the fluid n [-], areas [m^2] and depths behind the wall surface [m]."""

    count: wp.array(dtype=wp.int32)
    nbr: wp.array2d(dtype=wp.int32)
    start: wp.array(dtype=wp.int32)
    like: wp.array(dtype=float)
    x: wp.array(dtype=wp.vec3)
    v: wp.array(dtype=wp.vec3)
    n: wp.array(dtype=wp.vec3)
    area: wp.array(dtype=float)
    depth: wp.array(dtype=float)


@wp.kernel
def count_contacts(
    nbr_count: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    near_other: wp.array(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    body: wp.array(dtype=wp.int32),
    walls: ContactWalls,
    params: SPHParams,
    sp: SolidParams,
    # outputs
    body_contacts_out: wp.array(dtype=float),
):
    """Number of particle contacts of each body with other bodies and walls (zero it before launch) [-].

    A contact with another body's particle counts 1; a wall contact counts its surface weight
    sum_w A_w W2D(s) (about 1 for a particle touching a flat wall; with params.wall_crowding each node's weight
    divided by its like-normal surface weight walls.like, from fluid.wall_pair_terms)."""
    s = wp.tid()
    i = sp.n_fluid + s
    bi = body[i]
    xi_ = x[i]
    dc = sp.spacing
    cnt = float(0.0)
    pairs = int(0)
    if near_other[s] != 0:  # other_body_neighbours
        pairs = nbr_count[i]
    for k in range(pairs):
        j = nbr[k, i]
        if j >= sp.n_fluid:
            if body[j] != bi:
                r_ab = min_image(xi_ - x[j], params.period)
                if wp.dot(r_ab, r_ab) < dc * dc:
                    cnt += 1.0
    for k in range(walls.count[i]):
        w = walls.nbr[k, i]
        r_aw = min_image(xi_ - walls.x[w], params.period)
        wgt = wall_contact_overlap(r_aw, walls.n[w], walls.depth[w], walls.area[w], dc, params.h)[1]
        if wgt > 0.0 and params.wall_crowding != 0:
            wgt = wgt / walls.like[walls.start[i] + k]
        cnt += wgt
    if cnt > 0.0:
        wp.atomic_add(body_contacts_out, bi, cnt)


@wp.func
def contact_normal(r_ab: wp.vec3, r: float, g_a: wp.vec3, g_b: wp.vec3, h: float) -> wp.vec3:
    """Unit normal of the contact of particle a with particle b of another body, along which b pushes a: the
    difference of the two bodies' outward colour gradients g_b - g_a (solid.solid_rates sums them from
    solid.brackbill1992_colour_gradient_pair), blended with the pair direction r_ab / r at weight 0.1 / h, which
    alone decides between two particles with no surface about them. Along the pair direction alone, a particle
    that met the other body between its particles had its pushes cancel and could pass into it; along the
    surfaces' normal every overlapping pair pushes it out."""
    n = (g_b - g_a) + (0.1 / h) * (r_ab / r)
    nl = wp.length(n)
    if nl > 0.0:
        return n / nl
    return r_ab / r


@wp.func
def rotate_to_tangent_plane(xi: wp.vec3, n: wp.vec3) -> wp.vec3:
    """The spring displacement xi [m] turned into the plane normal to the current contact normal n: its
    projection on the plane, rescaled to keep |xi| (the pair's frame turns, the spring does not shrink)."""
    l = wp.length(xi)
    p = xi - wp.dot(xi, n) * n
    lp = wp.length(p)
    if lp > 1.0e-6 * l and lp > 0.0:
        return p * (l / lp)
    return wp.vec3(0.0)


@wp.func
def cundall_strack1979_tangential(
    xi: wp.vec3, n: wp.vec3, vt: wp.vec3, tau: float, k_t: float, c_t: float, f_max: float
):
    """Tangential spring-dashpot capped by Coulomb friction (Cundall & Strack 1979).

    xi [m] is the spring displacement at the start of the step (zero for a new contact), n the contact
    normal, vt [m/s] the tangential relative velocity, tau [s] the time over which this evaluation advances
    the spring (dt/2 in the predictor, dt in the corrector), k_t [N/m] and c_t [N s/m] the spring and
    dashpot, f_max = mu max(F_n, 0) [N] the Coulomb limit. Returns (force [N], new xi [m]):
    xi' = rot(xi) + vt tau, F = -k_t xi' - c_t vt; if |F| > f_max the contact slips: xi' is scaled to
    k_t |xi'| = f_max and F = -k_t xi' (Coulomb, along -xi')."""
    xt = rotate_to_tangent_plane(xi, n) + tau * vt
    f = -k_t * xt - c_t * vt
    fl = wp.length(f)
    if fl > f_max:
        xl = wp.length(xt)
        if xl * k_t > 1.0e-12 * f_max and xl > 0.0:
            xt = xt * (f_max / (k_t * xl))
            f = -k_t * xt
        else:
            # no spring displacement to scale (a new contact whose dashpot alone exceeds the limit)
            f = f * (f_max / fl)
            xt = -f / k_t
    return f, xt


@wp.kernel
def linear_spring_dashpot_contact(
    nbr_count: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    near_other: wp.array(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    mass: wp.array(dtype=float),
    body: wp.array(dtype=wp.int32),
    body_mass: wp.array(dtype=float),
    body_contacts: wp.array(dtype=float),
    walls: ContactWalls,
    colour_grad: wp.array(dtype=wp.vec3),
    partner_in: wp.array2d(dtype=wp.int32),
    xi_in: wp.array2d(dtype=wp.vec3),
    params: SPHParams,
    sp: SolidParams,
    tangential_stiffness: float,
    tangential_zeta: float,
    clock: wp.array(dtype=wp.float64),
    fraction: float,
    # outputs
    acc_out: wp.array(dtype=wp.vec3),
    partner_out: wp.array2d(dtype=wp.int32),
    xi_out: wp.array2d(dtype=wp.vec3),
    overflow_out: wp.array(dtype=wp.int32),
):
    """Contact acceleration [m/s^2] of each solid particle (paper §2.1.5), added to acc_out, and its contact
    history advanced by tau = fraction dt [s] from (partner_in, xi_in) into (partner_out, xi_out) (see the module
    notes; the in and out arrays must be distinct); clock: the step's (t [s], dt [s]) (integrate.step_clock).

    Particles of different bodies touch when closer than dx (particles as spheres of diameter dx), with the
    overlap dx - r along the normal of the two bodies' surfaces (contact_normal, from colour_grad); a particle
    touches a wall when its distance to the wall surface is below dx/2, weighted over the surface by
    A_w W2D(s) like the fluid penalty (with params.wall_crowding each node's weight divided by its like-normal
    surface weight walls.like, so crowded nodes of one wall count once). Normal: F_n = k_n delta - c_n v_n.
    Tangential: the spring k_t with dashpot c_t, capped at mu max(F_n, 0) (cundall_strack1979_tangential). The dashpots
    are c = 2 zeta sqrt(k m*) with the body masses shared over their contacts, m_a* = M_a / N_a, m* = m_a* m_b* / (m_a*
    + m_b*) (m* = m_a* for a wall), so that a body touching with N particles rebounds with the set restitution and its
    stick oscillation has the set tangential damping ratio; c / m is capped at 0.5 / dt with the lighter particle's mass
    m (explicit stability: one dashpot does not reverse a velocity within a step; the pair's two forces stay equal and
    opposite). The wall contact of a particle is one contact: its normal force is the weighted sum over wall nodes as
    before, its tangential spring has stiffness W k_t and dashpot W c_t with W = sum A_w W2D, the weight-averaged normal
    and wall velocity, and the Coulomb limit mu max(sum_w A_w W2D F_n,w, 0). A particle with more particle contacts than
    slots counts each unstored contact in overflow_out[0] (its force is applied, its history lost).
    """
    s = wp.tid()
    i = sp.n_fluid + s
    tau = fraction * float(clock[1])
    max_damping_rate = float(wp.float64(0.5) / clock[1])
    bi = body[i]
    xi_ = x[i]
    vi = v[i]
    mi = mass[i]
    dc = sp.spacing
    k_n = sp.contact_stiffness
    k_t = tangential_stiffness
    mu = sp.friction
    slots = partner_in.shape[0]
    ma = body_mass[bi] / wp.max(body_contacts[bi], 1.0)
    f = wp.vec3(0.0)
    nslot = int(1)
    pairs = int(0)
    if near_other[s] != 0:  # other_body_neighbours
        pairs = nbr_count[i]
    for k in range(pairs):
        j = nbr[k, i]
        if j >= sp.n_fluid:
            bj = body[j]
            if bj != bi:
                r_ab = min_image(xi_ - x[j], params.period)
                r2 = wp.dot(r_ab, r_ab)
                if r2 < dc * dc and r2 > 1.0e-24:
                    r = wp.sqrt(r2)
                    n = contact_normal(r_ab, r, colour_grad[s], colour_grad[j - sp.n_fluid], params.h)
                    mb = body_mass[bj] / wp.max(body_contacts[bj], 1.0)
                    m_eff = ma * mb / (ma + mb)
                    c_cap = max_damping_rate * wp.min(mi, mass[j])
                    c_n = wp.min(2.0 * sp.contact_zeta * wp.sqrt(k_n * m_eff), c_cap)
                    c_t = wp.min(2.0 * tangential_zeta * wp.sqrt(k_t * m_eff), c_cap)
                    v_rel = vi - v[j]
                    vn = wp.dot(v_rel, n)
                    fn = k_n * (dc - r) - c_n * vn
                    hist = wp.vec3(0.0)
                    for q in range(1, slots):
                        p = partner_in[q, s]
                        if p == j:
                            hist = xi_in[q, s]
                            break
                        if p == CONTACT_FREE:
                            break
                    ft, hist = cundall_strack1979_tangential(hist, n, v_rel - vn * n, tau, k_t, c_t,
                                                             mu * wp.max(fn, 0.0))
                    f += fn * n + ft
                    if nslot < slots:
                        partner_out[nslot, s] = j
                        xi_out[nslot, s] = hist
                        nslot += 1
                    else:
                        wp.atomic_add(overflow_out, 0, 1)
    for q in range(nslot, slots):
        partner_out[q, s] = CONTACT_FREE
        xi_out[q, s] = wp.vec3(0.0)

    # the wall: one contact, weighted over the wall nodes within reach
    c_cap_w = max_damping_rate * mi
    c_w = wp.min(2.0 * sp.contact_zeta * wp.sqrt(k_n * ma), c_cap_w)
    c_tw = wp.min(2.0 * tangential_zeta * wp.sqrt(k_t * ma), c_cap_w)
    wsum = float(0.0)
    fn_sum = float(0.0)
    n_sum = wp.vec3(0.0)
    vw_sum = wp.vec3(0.0)
    f_wall = wp.vec3(0.0)
    for k in range(walls.count[i]):
        w = walls.nbr[k, i]
        n = walls.n[w]
        ov = wall_contact_overlap(min_image(xi_ - walls.x[w], params.period), n, walls.depth[w], walls.area[w], dc,
                                  params.h)
        wgt = ov[1]
        if wgt > 0.0:
            if params.wall_crowding != 0:
                wgt = wgt / walls.like[walls.start[i] + k]
            fn_w = k_n * ov[0] - c_w * wp.dot(vi - walls.v[w], n)
            f_wall += (wgt * fn_w) * n
            fn_sum += wgt * fn_w
            wsum += wgt
            n_sum += wgt * n
            vw_sum += wgt * walls.v[w]
    nl = wp.length(n_sum)
    if wsum > 0.0 and nl > 0.0:
        n = n_sum / nl
        v_rel = vi - vw_sum / wsum
        hist = wp.vec3(0.0)
        if partner_in[0, s] == CONTACT_WALL:
            hist = xi_in[0, s]
        ft, hist = cundall_strack1979_tangential(hist, n, v_rel - wp.dot(v_rel, n) * n, tau, wsum * k_t,
                                                 wsum * c_tw, mu * wp.max(fn_sum, 0.0))
        f += f_wall + ft
        partner_out[0, s] = CONTACT_WALL
        xi_out[0, s] = hist
    else:
        partner_out[0, s] = CONTACT_FREE
        xi_out[0, s] = wp.vec3(0.0)
    acc_out[i] = acc_out[i] + f / mi
