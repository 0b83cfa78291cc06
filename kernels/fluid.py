"""Weakly compressible SPH fluid of Ghosh, Harrison & Cleary (paper §2.1.1, eq 1-4) with the
Lennard-Jones-style wall penalty and no-slip viscous wall term of §2.1.6.

Arrays are flat struct-of-arrays in SI units, inputs first, outputs last.
"""

import warp as wp

from warpgut.kernels.smoothing import cubic_spline_w2d, min_image, sph_dwdr, sph_grad, sph_w

wp.set_module_options({"enable_backward": False})


@wp.struct
class SPHParams:
    """Scalar parameters shared by the SPH interaction kernels."""

    h: float
    """Smoothing length [m]."""
    radius: float
    """Neighbour search radius [m]: kernel support 2h plus the skin that covers motion within a step."""
    xi: float
    """Normalisation constant of Cleary's viscous term (eq 2, 4) [-]."""
    grad_norm: float
    """1 / kappa: makes the kernel gradient exact for a linear field on the initial lattice [-]."""
    eta2: float
    """Regulariser eta^2 of the viscous term's denominator [m^2]."""
    gravity: wp.vec3
    """Body acceleration [m/s^2]."""
    period: wp.vec3
    """Period length per axis [m]; 0 on axes that are not periodic."""
    period_lo: wp.vec3
    """Lower corner of the periodic box [m] (used where period > 0)."""
    wall_strength: float
    """Lennard-Jones-style penalty strength D [m^2/s^2]."""
    wall_r0: float
    """Penalty cut-off distance r0 [m]: the force acts for normal distances below r0."""
    wall_p1: float
    """Repulsive exponent of the penalty [-]."""
    wall_p2: float
    """Attractive exponent of the penalty [-] (p2 < p1; the force stays repulsive for d < r0)."""
    wall_adami: int
    """1: wall pairs also carry the pressure and continuity terms with the wall pressure of Adami et al. (2012)."""
    beta_floor: float
    """Smallest fluid-to-surface distance in the Morris no-slip factor beta = 1 + d_w / max(d_a, beta_floor) [m]."""
    n_fluid: int
    """Number of fluid particles: particles i >= n_fluid are solid (kernels/solid.py)."""
    spacing: float
    """Initial particle spacing dx [m]."""
    delta: float
    """Coefficient of the density diffusion term (Molteni & Colagrossi 2009, Fourtakas et al. 2019) [-]; 0 = off."""
    kernel: int
    """Smoothing kernel: smoothing.KERNEL_CUBIC (0), KERNEL_WENDLAND_C2 (1) or KERNEL_CUBIC_TC (2)."""
    wall_crowding: int
    """1: each wall node's penalty is divided by the surface weight of the nodes with like normals where that
    exceeds one (like_normal_surface_weight), so a wall counts once however its nodes crowd; 0: the plain sum."""
    wall_damping: float
    """Dashpot rate gamma [1/s] of the wall penalty: a particle within a node's reach also takes
    -A_w W2D gamma ((v_a - v_w) . n) n (wall_pair_terms); 0: the penalty alone."""
    wall_fill: float
    """Largest share of a fluid particle's kernel support that the fluid and the wall particles fill together
    (wall_fill_factor) [-]; 0: no limit."""


@wp.func
def tait_pressure(rho: float, rho0: float, c: float) -> float:
    """Tait equation of state (eq 3), gamma = 7: P = c^2 rho0 / 7 ((rho / rho0)^7 - 1) [Pa]."""
    s = rho / rho0
    s2 = s * s
    s7 = s2 * s2 * s2 * s
    return c * c * rho0 / 7.0 * (s7 - 1.0)


@wp.func
def isotropic_pressure_over_rho2(sigma_rho2: wp.mat33) -> float:
    """P / rho^2 = -tr(sigma / rho^2) / 3 [m^5/(kg s^2)] of a solid particle from its sigma / rho^2: the isotropic
    part of its stress, which meets a fluid particle's P / rho^2 (and a wet wall node's) in the pressure sums."""
    return -(sigma_rho2[0, 0] + sigma_rho2[1, 1] + sigma_rho2[2, 2]) / 3.0


@wp.kernel
def tait_eos(
    rho: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_rho0: wp.array(dtype=float),
    mat_c: wp.array(dtype=float),
    # outputs
    pressure_out: wp.array(dtype=float),
    p_over_rho2_out: wp.array(dtype=float),
):
    """Pressure [Pa] and P / rho^2 [m^5/(kg s^2)] of every fluid particle from its density (eq 3)."""
    i = wp.tid()
    m = material[i]
    r = rho[i]
    p = tait_pressure(r, mat_rho0[m], mat_c[m])
    pressure_out[i] = p
    p_over_rho2_out[i] = p / (r * r)


@wp.kernel
def pack_neighbor_state(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p_over_rho2: wp.array(dtype=float),
    mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_mu: wp.array(dtype=float),
    # outputs
    xm_out: wp.array(dtype=wp.vec4),
    vrho_out: wp.array(dtype=wp.vec4),
    pmu_out: wp.array(dtype=wp.vec2),
):
    """What wcsph_rates reads of each neighbour, packed so that a gather touches three records instead of seven
    arrays: xm_out = (x [m], mass [kg]), vrho_out = (v [m/s], rho [kg/m^3]), pmu_out = (P / rho^2
    [m^5/(kg s^2)], the material's viscosity mu [Pa s]); one thread per particle, the values copied unchanged."""
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    xm_out[i] = wp.vec4(xi[0], xi[1], xi[2], mass[i])
    vrho_out[i] = wp.vec4(vi[0], vi[1], vi[2], rho[i])
    pmu_out[i] = wp.vec2(p_over_rho2[i], mat_mu[material[i]])


@wp.func
def cleary_viscous_coefficient(xi: float, mu_a: float, mu_b: float, rho_a: float, rho_b: float) -> float:
    """xi / (rho_a rho_b) * 4 mu_a mu_b / (mu_a + mu_b) of Cleary's viscous term (eq 2) [m^6/(kg s)]."""
    if mu_a + mu_b <= 0.0:
        return 0.0
    return xi / (rho_a * rho_b) * 4.0 * mu_a * mu_b / (mu_a + mu_b)


@wp.kernel
def adami2012_wall_pressure(
    wf_count: wp.array(dtype=wp.int32),
    wf_nbr: wp.array2d(dtype=wp.int32),
    wall_x: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    pressure: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_rho0: wp.array(dtype=float),
    mat_c: wp.array(dtype=float),
    params: SPHParams,
    # outputs
    wall_p_out: wp.array(dtype=float),
    wall_rho_out: wp.array(dtype=float),
):
    """Wall pressure [Pa] and density [kg/m^3] of each wall particle (Adami, Hu & Adams 2012, eq 27).

    P_w = (sum_f P_f W_wf + g . sum_f rho_f (x_w - x_f) W_wf) / sum_f W_wf over the fluid particles f
    near the wall particle, clamped at zero so that a wall never pulls on the fluid; the density follows
    from the Tait EOS (eq 3) of the nearest fluid particle's material. Wall acceleration is not included.
    A dry node (no fluid particle within 2h) gets density 0: it mirrors no fluid, and solids meet it through
    the contact only (kernels/solid.py solid_rates).
    """
    w = wp.tid()
    xw = wall_x[w]
    h = params.h
    support = 2.0 * h
    sw = float(0.0)
    sp = float(0.0)
    near = int(-1)
    rmin = float(1.0e30)
    for k in range(wf_count[w]):
        f = wf_nbr[k, w]
        r_wf = min_image(xw - x[f], params.period)
        r = wp.length(r_wf)
        if r < support and f < params.n_fluid:
            wgt = sph_w(r, h, params.kernel)
            sw += wgt
            sp += wgt * (pressure[f] + rho[f] * wp.dot(params.gravity, r_wf))
            if r < rmin:
                rmin = r
                near = f
    if near < 0:
        wall_p_out[w] = 0.0
        wall_rho_out[w] = 0.0
        return
    m = material[near]
    p = float(0.0)
    if sw > 0.0:
        p = wp.max(sp / sw, 0.0)
    rho0 = mat_rho0[m]
    c = mat_c[m]
    wall_p_out[w] = p
    wall_rho_out[w] = rho0 * wp.pow(1.0 + 7.0 * p / (c * c * rho0), 1.0 / 7.0)


@wp.func
def adami2012_wall_pair(v_aw: wp.vec3, grad: wp.vec3, p_over_rho2_a: float, wall_p: float, wall_rho: float,
                        volume: float, grad_norm: float):
    """Continuity rate [kg/(m^3 s)] and acceleration [m/s^2] that a wall node gives particle a as a particle of
    mass rho_w V_w and pressure P_w (Adami et al. 2012; adami2012_wall_pressure): v_aw = v_a - v_w [m/s],
    grad = grad W_aw [1/m^4], p_over_rho2_a = P_a / rho_a^2 [m^5/(kg s^2)], wall_rho > 0 (a wet node)."""
    mw = wall_rho * volume
    return (grad_norm * mw * wp.dot(v_aw, grad),
            -(grad_norm * mw * (p_over_rho2_a + wall_p / (wall_rho * wall_rho))) * grad)


@wp.func
def wall_fill_factor(fluid_fill: float, wall_fill: float, params: SPHParams) -> float:
    """Factor [-] on the wall particles' volumes in a fluid particle's sums (the viscous and Adami terms): 1 unless
    the wall's Shepard sum wall_fill = S_w = sum_w V_w W_aw exceeds what the fluid's, fluid_fill = S_f = sum_b
    (m_b / rho_b) W_ab (a itself included), leaves of params.wall_fill, then (params.wall_fill - S_f)_+ / S_w. The
    wall particles complete a kernel support that the fluid leaves empty (S_f + S_w ~ 1 beside a wall); where the
    nodes crowd on their rest volumes (the closed sphincter's ring on the centreline) or a neck is narrower than the
    support, they fill it several times over (S_w 2.6 beside S_f 0.35 at the closed sphincter, dx 0.75 mm), and the
    wall's pressure term threw the particle at 3e4 m/s^2 (docs/model.md, "The wall's fill"). *Design*; the penalty
    stays the guard."""
    if params.wall_fill <= 0.0 or wall_fill <= 0.0:
        return 1.0
    room = params.wall_fill - fluid_fill
    if wall_fill <= room:
        return 1.0
    return wp.max(room, 0.0) / wall_fill


LIKE_NORMAL_COS = wp.constant(0.5)
"""Wall nodes whose normals lie within 60 degrees count as one wall in the crowding sum of the penalty."""


@wp.func
def wall_patch_distance(d: float, s: float, spacing: float) -> float:
    """Distance [m] from a fluid particle to a wall node's patch, a disc of radius dx/2 in the node's tangent plane,
    from the particle's normal distance d [m] and tangential distance s [m] to the node."""
    sl = wp.max(s - 0.5 * spacing, 0.0)
    return wp.sqrt(d * d + sl * sl)


@wp.func
def wall_penalty_weight(r_aw: wp.vec3, n: wp.vec3, area: float, params: SPHParams) -> float:
    """Surface weight A_w W2D(s) [-] of a wall node in the penalty of a fluid particle at r_aw [m] from it (paper
    §2.1.6), zero outside the penalty's reach: the normal distance d within r0 and the distance to the node's patch
    (wall_patch_distance) below r0, so a curved wall's distant nodes, whose tangent planes pass near the particle,
    do not count as near."""
    if area <= 0.0:
        return 0.0
    r0 = params.wall_r0
    d = wp.dot(r_aw, n)
    if d >= r0 or d <= -r0:
        return 0.0
    s = wp.length(r_aw - d * n)
    dd = wall_patch_distance(d, s, params.spacing)
    if s < 2.0 * params.h and dd < r0 and (d > 0.0 or s < 0.5 * params.spacing):
        return area * cubic_spline_w2d(s, params.h)
    return 0.0


@wp.func
def wall_contact_overlap(r_aw: wp.vec3, n: wp.vec3, depth: float, area: float, dc: float, h: float) -> wp.vec2:
    """(overlap delta [m], surface weight A_w W2D(s) [-]) of a solid particle with a wall node: the particle (a
    sphere of diameter dc [m]) overlaps the wall surface, which lies ``depth`` [m] in front of the node along its
    normal n, by delta = dc/2 - (r_aw . n - depth); the weight spreads the contact over the nodes within reach.
    Both are 0 unless the node carries surface (area > 0) and delta > 0."""
    out = wp.vec2(0.0, 0.0)
    if area > 0.0:
        dn = wp.dot(r_aw, n)
        delta = 0.5 * dc - (dn - depth)
        if delta > 0.0:
            out = wp.vec2(delta, area * cubic_spline_w2d(wp.length(r_aw - dn * n), h))
    return out


@wp.func
def lennard_jones_wall(dd: float, params: SPHParams) -> float:
    """Lennard-Jones-style penalty D ((r0/dd)^p1 - (r0/dd)^p2) / dd [m/s^2 per unit weight] (paper §2.1.6) at the
    distance dd [m] to a wall node's patch (wall_patch_distance), floored at r0 / 20."""
    r0 = params.wall_r0
    dd_ = wp.max(dd, 0.05 * r0)
    q = r0 / dd_
    return params.wall_strength * (wp.pow(q, params.wall_p1) - wp.pow(q, params.wall_p2)) / dd_


@wp.kernel
def pack_wall_state(
    wall_x: wp.array(dtype=wp.vec3),
    wall_v: wp.array(dtype=wp.vec3),
    wall_n: wp.array(dtype=wp.vec3),
    wall_area: wp.array(dtype=float),
    wall_volume: wp.array(dtype=float),
    wall_depth: wp.array(dtype=float),
    wall_p: wp.array(dtype=float),
    wall_rho: wp.array(dtype=float),
    # outputs
    xa_out: wp.array(dtype=wp.vec4),
    nv_out: wp.array(dtype=wp.vec4),
    vd_out: wp.array(dtype=wp.vec4),
    pr_out: wp.array(dtype=wp.vec2),
):
    """What the wall pair kernels read of each wall particle, packed so that a pair's gather touches four records
    instead of eight arrays: xa_out = (x [m], area [m^2]), nv_out = (normal [-], volume [m^3]), vd_out = (v [m/s],
    depth [m]), pr_out = (the Adami pressure [Pa], density [kg/m^3]); one thread per wall particle, the values
    copied unchanged."""
    w = wp.tid()
    x = wall_x[w]
    n = wall_n[w]
    v = wall_v[w]
    xa_out[w] = wp.vec4(x[0], x[1], x[2], wall_area[w])
    nv_out[w] = wp.vec4(n[0], n[1], n[2], wall_volume[w])
    vd_out[w] = wp.vec4(v[0], v[1], v[2], wall_depth[w])
    pr_out[w] = wp.vec2(wall_p[w], wall_rho[w])


@wp.kernel
def wall_pair_surface_terms(
    pair_owner: wp.array(dtype=wp.int32),
    pair_node: wp.array(dtype=wp.int32),
    pair_total: wp.array(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    wall_xa: wp.array(dtype=wp.vec4),
    wall_nv: wp.array(dtype=wp.vec4),
    params: SPHParams,
    # outputs
    surface_out: wp.array(dtype=wp.vec4),
):
    """Each real wall pair's share of like_normal_surface_weight, one thread a pair of the wall list's compact
    numbering (neighbors.pair_owners; pairs p >= pair_total[0] do nothing): surface_out[p] = (n_w, A_w W2D(s_w)),
    the node's normal [-] and its surface weight [-] seen from the pair's particle (s_w [m] the tangential distance
    to the node), the weight 0 where the node carries no surface or lies 2h or more from the particle along n_w;
    wall_xa, wall_nv as pack_wall_state packs them."""
    p = wp.tid()
    if p >= pair_total[0]:
        return
    w = pair_node[p]
    xa = wall_xa[w]
    nv = wall_nv[w]
    n = wp.vec3(nv[0], nv[1], nv[2])
    area = xa[3]
    weight = float(0.0)
    if area > 0.0:
        support = 2.0 * params.h
        r_aw = min_image(x[pair_owner[p]] - wp.vec3(xa[0], xa[1], xa[2]), params.period)
        d = wp.dot(r_aw, n)
        if d < support and d > -support:
            weight = area * cubic_spline_w2d(wp.length(r_aw - d * n), params.h)
    surface_out[p] = wp.vec4(n[0], n[1], n[2], weight)


@wp.func
def like_normal_surface_weight(s0: int, count: int, n: wp.vec3, pair_surface: wp.array(dtype=wp.vec4)) -> float:
    """max(1, sum_w A_w W2D(s_w)) [-] over a particle's wall pairs s0 .. s0 + count - 1 of the compact numbering
    whose nodes' normals lie within 60 degrees of n, from their (n_w, A_w W2D(s_w)) of wall_pair_surface_terms:
    the surface weight of one wall, about 1 where its nodes keep their rest spacing (the 2D kernel integrates to
    one), more where a contraction bunches nodes that carry their rest areas. Dividing a node's penalty by it
    counts the wall once (SPHParams.wall_crowding)."""
    like = float(0.0)
    for q in range(s0, s0 + count):
        t = pair_surface[q]
        if wp.dot(wp.vec3(t[0], t[1], t[2]), n) > LIKE_NORMAL_COS:
            like += t[3]
    return wp.max(like, 1.0)


WALL_PAIR_LAUNCH_BOUNDS = (256, 4)
"""CUDA launch bounds of wall_pair_terms (at most 64 registers a thread, as RATES_LAUNCH_BOUNDS): on an H100 at dx 0.6
mm the kernel fell from 0.561 to 0.531 ms a step with them (docs/performance.md)."""


@wp.kernel(launch_bounds=WALL_PAIR_LAUNCH_BOUNDS)
def wall_pair_terms(
    wall_nbr_count: wp.array(dtype=wp.int32),
    wall_start: wp.array(dtype=wp.int32),
    pair_owner: wp.array(dtype=wp.int32),
    pair_node: wp.array(dtype=wp.int32),
    pair_total: wp.array(dtype=wp.int32),
    pair_surface: wp.array(dtype=wp.vec4),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p_over_rho2: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_mu: wp.array(dtype=float),
    wall_xa: wp.array(dtype=wp.vec4),
    wall_nv: wp.array(dtype=wp.vec4),
    wall_vd: wp.array(dtype=wp.vec4),
    wall_pr: wp.array(dtype=wp.vec2),
    contact_spacing: float,
    params: SPHParams,
    # outputs
    like_out: wp.array(dtype=float),
    volume_acc_out: wp.array(dtype=wp.vec3),
    volume_drho_out: wp.array(dtype=float),
    fill_out: wp.array(dtype=float),
    penalty_out: wp.array(dtype=wp.vec3),
):
    """What each real wall pair (particle a, its wall neighbour k, node w) gives a (paper §2.1.6), one thread a pair
    over the pairs' compact numbering (neighbors.pair_owners: pair p = wall_start[a] + k belongs to a =
    pair_owner[p], its node is pair_node[p]; pairs p >= pair_total[0] do nothing, so that the launch may cover the
    arrays' capacity), so that a particle beside a crowded wall costs its warp no more than one beside a plain one
    (wcsph_rates then sums the pair's entries in order); the wall particles' state as pack_wall_state packs it
    (wall_xa, wall_nv, wall_vd, wall_pr), each pair's like-normal inputs from wall_pair_surface_terms
    (pair_surface):

    - like_out [-]: like_normal_surface_weight where the node is within reach of the particle (a fluid particle's
      penalty, wall_penalty_weight; a solid particle's contact of diameter contact_spacing [m],
      wall_contact_overlap), 1 elsewhere (with params.wall_crowding each node's penalty or contact weight is divided
      by it);
    - fluid particles only (a solid particle's entries are left as they are: only wcsph_rates, over the liquid,
      reads them): volume_acc_out [m/s^2] and volume_drho_out [kg/(m^3 s)], the terms that scale
      with the node's volume V_w: Cleary's viscous term against the wall velocity (no slip, the Morris et al. 1997
      extrapolation; the node carries the particle's density and viscosity) and, with params.wall_adami, the
      pressure and continuity terms of Adami et al. 2012 (adami2012_wall_pair); fill_out [-], V_w W_aw, the node's
      share of the wall's Shepard sum (wall_fill_factor); penalty_out [m/s^2], the Lennard-Jones-style penalty
      with its dashpot, A_w W2D / like (LJ(d) - gamma (v_a - v_w) . n) n.
    """
    p = wp.tid()
    if p >= pair_total[0]:
        return
    i = pair_owner[p]
    w = pair_node[p]
    s0 = wall_start[i]
    m = wall_nbr_count[i]
    xi_ = x[i]
    xa = wall_xa[w]
    nv = wall_nv[w]
    vd = wall_vd[w]
    n = wp.vec3(nv[0], nv[1], nv[2])
    area = xa[3]
    depth = vd[3]
    r_aw = min_image(xi_ - wp.vec3(xa[0], xa[1], xa[2]), params.period)
    if i >= params.n_fluid:
        like = float(1.0)
        if wall_contact_overlap(r_aw, n, depth, area, contact_spacing, params.h)[1] > 0.0:
            like = like_normal_surface_weight(s0, m, n, pair_surface)
        like_out[p] = like
        return
    h = params.h
    vi = v[i]
    rhoi = rho[i]
    r = wp.length(r_aw)
    d = wp.dot(r_aw, n)
    acc = wp.vec3(0.0)
    drho = float(0.0)
    sw = float(0.0)
    v_w = wp.vec3(vd[0], vd[1], vd[2])
    if r < 2.0 * h:
        vol = nv[3]
        sw = vol * sph_w(r, h, params.kernel)
        if r > 1.0e-12:
            grad = sph_grad(r_aw, r, h, params.kernel)
            # Morris et al. (1997): extrapolate the velocity difference across the wall surface for no slip
            beta = 1.0 + depth / wp.max(d - depth, params.beta_floor)
            v_aw = beta * (vi - v_w)
            visc = params.xi / rhoi * 2.0 * mat_mu[material[i]] * wp.dot(v_aw, r_aw) / (r * r + params.eta2)
            acc = vol * visc * grad
            pr = wall_pr[w]
            if params.wall_adami != 0 and pr[1] > 0.0:
                drho_w, acc_w = adami2012_wall_pair(vi - v_w, grad, p_over_rho2[i], pr[0], pr[1], vol,
                                                    params.grad_norm)
                drho = drho_w
                acc += acc_w
    like = float(1.0)
    pen = wp.vec3(0.0)
    a_w = wall_penalty_weight(r_aw, n, area, params)
    if a_w > 0.0:
        if params.wall_crowding != 0:
            # the surface weight of the nodes that face the same way: more than one where the nodes crowd
            # (a contracted ring keeps its rest areas on a shorter circumference)
            like = like_normal_surface_weight(s0, m, n, pair_surface)
            a_w = a_w / like
        dd = wall_patch_distance(d, wp.length(r_aw - d * n), params.spacing)
        pen = (a_w * (lennard_jones_wall(dd, params) - params.wall_damping * wp.dot(vi - v_w, n))) * n
    like_out[p] = like
    volume_acc_out[p] = acc
    volume_drho_out[p] = drho
    fill_out[p] = sw
    penalty_out[p] = pen


RATES_LAUNCH_BOUNDS = (256, 4)
"""CUDA launch bounds of wcsph_rates: 256 threads a block, at least 4 blocks an SM, which caps its registers at 64 a
thread (80 unbounded, which held it to 37.5 % occupancy). On an H100 at dx 0.6 mm the kernel fell from 1.29 to 1.16
ms a step and on the 1M tank from 1.47 to 1.26; 5 blocks (51 registers) gained less (docs/performance.md)."""


@wp.kernel(launch_bounds=RATES_LAUNCH_BOUNDS)
def wcsph_rates(
    nbr_count: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    xm: wp.array(dtype=wp.vec4),
    vrho: wp.array(dtype=wp.vec4),
    pmu: wp.array(dtype=wp.vec2),
    material: wp.array(dtype=wp.int32),
    mat_rho0: wp.array(dtype=float),
    mat_c: wp.array(dtype=float),
    wall_nbr_count: wp.array(dtype=wp.int32),
    wall_start: wp.array(dtype=wp.int32),
    pair_volume_acc: wp.array(dtype=wp.vec3),
    pair_volume_drho: wp.array(dtype=float),
    pair_fill: wp.array(dtype=float),
    pair_penalty: wp.array(dtype=wp.vec3),
    sigma_rho2: wp.array(dtype=wp.mat33),
    art_stress: wp.array(dtype=wp.mat33),
    params: SPHParams,
    # outputs
    drho_out: wp.array(dtype=float),
    acc_out: wp.array(dtype=wp.vec3),
):
    """Continuity density rate (eq 1) [kg/(m^3 s)] and acceleration (eq 2) [m/s^2] of each fluid particle, from
    the particles' positions, masses, velocities, densities, P / rho^2 and viscosities as pack_neighbor_state
    packs them (xm, vrho, pmu).

    Fluid-fluid pairs: pressure and Cleary's viscous term. Fluid-solid pairs: the solid's pressure
    -tr(sigma_b) / 3 against the fluid's, Gray's artificial stress of the solid, and Cleary's term with the
    fluid's viscosity (no density diffusion). Fluid-wall pairs (§2.1.6), computed pair by pair in
    wall_pair_terms (pair_* arrays in the compact numbering, wall_start the exclusive scan of wall_nbr_count) and
    summed here in order: a Lennard-Jones-style penalty along the wall node's normal, weighted over the wall
    surface by a 2D kernel times the node's area (with params.wall_crowding divided by the weight of the nodes
    with like normals where that exceeds one), and the viscous term against the wall velocity (no slip), the wall
    node taking the fluid particle's density and viscosity. With params.wall_adami = 1 the wall particles also
    enter the continuity and pressure sums as particles of volume V_w, pressure P_w and density rho_w from
    adami2012_wall_pressure, which completes the kernel support next to a wall; with 0 (the paper) the
    wall acts through the penalty and the viscous term only. The terms that scale with V_w are scaled by
    wall_fill_factor where the wall overfills the kernel.

    With params.delta > 0 the continuity rate gains the density diffusion term of Molteni & Colagrossi
    (2009) in the hydrostatic-corrected form of Fourtakas et al. (2019), which damps the pressure
    modes that the symmetric pressure gradient cannot see, without disturbing a hydrostatic column.
    """
    i = wp.tid()
    xmi = xm[i]
    vrhoi = vrho[i]
    xi_ = wp.vec3(xmi[0], xmi[1], xmi[2])
    vi = wp.vec3(vrhoi[0], vrhoi[1], vrhoi[2])
    rhoi = vrhoi[3]
    pmui = pmu[i]
    pi = pmui[0]
    mat_i = material[i]
    mui = pmui[1]
    ci = mat_c[mat_i]
    rho0i = mat_rho0[mat_i]
    ddt = params.delta * params.h * ci
    g_c2 = params.gravity * (rho0i / (ci * ci))
    h = params.h
    support = 2.0 * h
    support2 = support * support
    gn = params.grad_norm
    eta2 = params.eta2
    w_dx = sph_w(params.spacing, h, params.kernel)
    drho = float(0.0)
    acc = params.gravity

    # the fluid's Shepard sum S_f for wall_fill_factor, a itself included, where a has wall neighbours (elsewhere the
    # wall adds nothing)
    n_wall = wall_nbr_count[i]
    need_fill = n_wall > 0 and params.wall_fill > 0.0
    fluid_fill = xmi[3] / rhoi * sph_w(0.0, h, params.kernel)

    for k in range(nbr_count[i]):
        j = nbr[k, i]
        xmj = xm[j]
        r_ab = min_image(xi_ - wp.vec3(xmj[0], xmj[1], xmj[2]), params.period)
        r2 = wp.dot(r_ab, r_ab)
        if r2 < support2:
            r = wp.sqrt(r2)
            mj = xmj[3]
            vrhoj = vrho[j]
            rhoj = vrhoj[3]
            if need_fill and r < support:
                fluid_fill += mj / rhoj * sph_w(r, h, params.kernel)
            if r2 <= 1.0e-24:
                continue
            f = sph_dwdr(r, h, params.kernel) / r  # grad W = f r_ab
            v_ab = vi - wp.vec3(vrhoj[0], vrhoj[1], vrhoj[2])
            vr = wp.dot(v_ab, r_ab)
            inv_r2 = 1.0 / (r2 + eta2)
            drho += gn * mj * f * vr
            if j >= params.n_fluid:
                # a solid neighbour: its pressure -tr(sigma)/3 against this fluid's, the fluid's viscosity (no slip)
                grad = f * r_ab
                sj = j - params.n_fluid
                acc -= (gn * mj * (pi + isotropic_pressure_over_rho2(sigma_rho2[sj]))) * grad
                fw = sph_w(r, h, params.kernel) / w_dx
                fw2 = fw * fw
                acc += (mj * fw2 * fw2) * (art_stress[sj] * grad)
                acc += (mj * params.xi / (rhoi * rhoj) * 2.0 * mui * vr * inv_r2) * grad
                continue
            if ddt > 0.0:
                # Fourtakas et al. (2019): diffuse the departure from the hydrostatic density difference
                rho_ba = rhoj - rhoi + wp.dot(g_c2, r_ab)
                drho -= ddt * (mj / rhoj) * 2.0 * rho_ba * f * r2 * inv_r2
            pmuj = pmu[j]
            visc = cleary_viscous_coefficient(params.xi, mui, pmuj[1], rhoi, rhoj) * vr * inv_r2
            acc -= (mj * (gn * (pi + pmuj[0]) - visc) * f) * r_ab

    # the wall pairs' terms (wall_pair_terms), in the pairs' order; those that scale with the nodes' volumes once
    # more scaled where the wall overfills the kernel (wall_fill_factor)
    if n_wall > 0:
        s0 = wall_start[i]
        wall_acc = wp.vec3(0.0)
        wall_drho = float(0.0)
        wall_fill = float(0.0)
        penalty = wp.vec3(0.0)
        for q in range(s0, s0 + n_wall):
            wall_acc += pair_volume_acc[q]
            wall_drho += pair_volume_drho[q]
            wall_fill += pair_fill[q]
            penalty += pair_penalty[q]
        fill = wall_fill_factor(fluid_fill, wall_fill, params)
        acc += fill * wall_acc + penalty
        drho += fill * wall_drho

    drho_out[i] = drho
    acc_out[i] = acc


@wp.kernel
def cleary_time_step(
    rho: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_c: wp.array(dtype=float),
    mat_mu: wp.array(dtype=float),
    h: float,
    xi: float,
    # outputs
    partial_out: wp.array(dtype=float),
):
    """Courant step with the viscous modification (eq 4), 0.5 h / (c + 2 xi mu_a / (h rho_a)) [s], its minimum over
    particles a = t, t + T, ... into partial_out[t] (T = partial_out.shape[0] threads, reduce.partial_threads; 1e30
    where a thread has none); reduce.min_reduce then takes the minimum of the T."""
    t = wp.tid()
    stride = partial_out.shape[0]
    dt = float(1.0e30)
    i = t
    while i < rho.shape[0]:
        m = material[i]
        dt = wp.min(dt, 0.5 * h / (mat_c[m] + 2.0 * xi * mat_mu[m] / (h * rho[i])))
        i += stride
    partial_out[t] = dt

