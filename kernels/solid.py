"""SPH solids of Ghosh, Harrison & Cleary (paper §2.1.2-2.1.5): elastic stress (eq 5-11) with Gray et al.'s
tensile-instability correction, von Mises radial return (eq 12-16) and Benz-Asphaug damage (eq 17-19); the
contact between bodies is in :mod:`warpgut.kernels.contact`.

Solid particles follow the fluid particles in the particle arrays: particle i is solid when
i >= n_fluid, and its solid data (deviatoric stress, plastic strain, damage, yield stress) sit at
s = i - n_fluid of the solid arrays. Arrays are flat struct-of-arrays in SI units, inputs first, outputs last.
"""

import warp as wp

from warpgut.kernels.fluid import SPHParams, adami2012_wall_pair, isotropic_pressure_over_rho2
from warpgut.kernels.smoothing import min_image, sph_grad, sph_w

wp.set_module_options({"enable_backward": False})

KIND_FLUID = wp.constant(0)
KIND_ELASTIC = wp.constant(1)
KIND_PLASTIC = wp.constant(2)
KIND_BRITTLE = wp.constant(3)


@wp.struct
class SolidParams:
    """Scalar parameters of the solid kernels."""

    n_fluid: int
    """Number of fluid particles; solid particle i has solid index i - n_fluid."""
    spacing: float
    """Initial particle spacing dx [m] (Gray's f = W(r) / W(dx); contact diameter)."""
    contact_stiffness: float
    """Normal stiffness k_n of the spring-dashpot per particle pair [N/m]."""
    contact_zeta: float
    """Damping ratio zeta = -ln e / sqrt(pi^2 + ln^2 e) from the restitution e [-]."""
    friction: float
    """Coulomb friction coefficient mu [-]."""


@wp.func
def solid_pressure(rho: float, rho0: float, c: float) -> float:
    """Linear solid EOS (eq 6): P = c^2 (rho - rho0) [Pa], c = sqrt(K / rho0) (eq 7)."""
    return c * c * (rho - rho0)


@wp.func
def gray2001_stress_rate(L: wp.mat33, S: wp.mat33, G: float) -> wp.mat33:
    """Jaumann rate of the deviatoric stress (eq 9): dS/dt = 2G (eps_dot - tr(eps_dot)/3 I) + S Omega^T + Omega S
    [Pa/s], with eps_dot = (L + L^T)/2 and Omega = (L - L^T)/2 from the velocity gradient L [1/s] (eq 10-11)."""
    eps = 0.5 * (L + wp.transpose(L))
    omega = 0.5 * (L - wp.transpose(L))
    tr = (eps[0, 0] + eps[1, 1] + eps[2, 2]) / 3.0
    dev = eps - wp.diag(wp.vec3(tr, tr, tr))
    return 2.0 * G * dev + S * wp.transpose(omega) + omega * S


@wp.func
def von_mises(S: wp.mat33) -> float:
    """Von Mises stress sqrt(3/2 S:S) of a deviatoric stress [Pa]."""
    s2 = float(0.0)
    for a in range(3):
        for b in range(3):
            s2 += S[a, b] * S[a, b]
    return wp.sqrt(1.5 * s2)


@wp.kernel
def solid_stress(
    rho: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_rho0: wp.array(dtype=float),
    mat_c: wp.array(dtype=float),
    mat_tensile: wp.array(dtype=float),
    S: wp.array(dtype=wp.mat33),
    damage: wp.array(dtype=float),
    n_fluid: int,
    # outputs
    pressure_out: wp.array(dtype=float),
    sigma_rho2_out: wp.array(dtype=wp.mat33),
    art_stress_out: wp.array(dtype=wp.mat33),
):
    """Per solid particle: pressure (eq 6) [Pa], sigma / rho^2 (eq 8, with damage) [m^5/(kg s^2)] and Gray et al.
    (2001) artificial stress R [m^5/(kg s^2)].

    Damage D (Benz & Asphaug 1995) removes tension: sigma = -P_d I + (1 - D) S, P_d = P when P >= 0 and
    (1 - D) P otherwise. R is -eps sigma_k / rho^2 along each principal direction with tensile sigma_k > 0,
    0 otherwise (eps = the material's tensile-correction coefficient, 0.3 in the paper; 0 = off).
    """
    s = wp.tid()
    i = n_fluid + s
    m = material[i]
    r = rho[i]
    p = solid_pressure(r, mat_rho0[m], mat_c[m])
    d = damage[s]
    pd = p
    if p < 0.0:
        pd = (1.0 - d) * p
    sigma = (1.0 - d) * S[s] - wp.diag(wp.vec3(pd, pd, pd))
    inv_r2 = 1.0 / (r * r)
    pressure_out[i] = p
    sigma_rho2_out[s] = sigma * inv_r2
    eps = mat_tensile[m]
    R = wp.mat33(0.0)
    if eps > 0.0:
        Q = wp.mat33()
        ev = wp.vec3()
        wp.eig3(sigma, Q, ev)
        rd = wp.vec3(0.0)
        for k in range(3):
            if ev[k] > 0.0:
                rd[k] = -eps * ev[k] * inv_r2
        R = Q * wp.diag(rd) * wp.transpose(Q)
    art_stress_out[s] = R


@wp.kernel
def bonet_lok1999_correction(
    nbr_count: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    body: wp.array(dtype=wp.int32),
    mat_correction: wp.array(dtype=wp.int32),
    params: SPHParams,
    sp: SolidParams,
    # outputs
    corr_out: wp.array(dtype=wp.mat33),
):
    """Kernel-gradient correction C_a [-] of each solid particle (Bonet & Lok 1999): the corrected gradient is
    C_a grad W_ab with C_a = M_a^-T, M_a = sum_b V_b (x_b - x_a) (x) grad W_ab over the particle's own body
    (V_b = m_b / rho_b), so that sum_b V_b (f_b - f_a) C_a grad W_ab is the exact gradient of a linear f.

    Materials without the correction, and particles whose M_a is near singular (debris, a sliver: det M_a < 0.01
    or an entry of C_a beyond 8; a cube's corner has 0.021 and 3.9), get C_a = grad_norm I, the plain sums.
    """
    s = wp.tid()
    i = sp.n_fluid + s
    gn = params.grad_norm
    plain = wp.diag(wp.vec3(gn, gn, gn))
    if mat_correction[material[i]] == 0:
        corr_out[s] = plain
        return
    xi_ = x[i]
    bi = body[i]
    h = params.h
    support2 = 4.0 * h * h
    M = wp.mat33(0.0)
    for k in range(nbr_count[i]):
        j = nbr[k, i]
        if j >= sp.n_fluid and body[j] == bi:
            r_ab = min_image(xi_ - x[j], params.period)
            r2 = wp.dot(r_ab, r_ab)
            if r2 < support2 and r2 > 1.0e-24:
                r = wp.sqrt(r2)
                grad = sph_grad(r_ab, r, h, params.kernel)
                M -= (mass[j] / rho[j]) * wp.outer(r_ab, grad)
    C = plain
    if wp.determinant(M) > 0.01:
        Ci = wp.transpose(wp.inverse(M))
        big = float(0.0)
        for a in range(3):
            for b in range(3):
                big = wp.max(big, wp.abs(Ci[a, b]))
        if big < 8.0:
            C = Ci
    corr_out[s] = C


@wp.func
def brackbill1992_colour_gradient_pair(m_b: float, rho_b: float, grad: wp.vec3) -> wp.vec3:
    """-V_b grad W_ab [1/m], V_b = m_b / rho_b: particle b's share of the outward colour gradient of its body at a
    (Brackbill, Kothe & Zemach 1992), for a pair within one body."""
    return -(m_b / rho_b) * grad


SOLID_PAIR_LANES = 8
"""Threads a solid particle of solid_pair_terms: lane l sums the particle's neighbours l, l + 8, l + 16, ... of its
list, so that a bead particle's listed pairs run as 8 serial loops in parallel and each lane's 16 sums, not each
pair's terms (one row a slot of the list's capacity), go through memory (4 and 16 lanes measured no better,
docs/performance.md)."""


SOLID_PAIR_LAUNCH_BOUNDS = (256, 4)
"""CUDA launch bounds of solid_pair_terms (at most 64 registers a thread): on an H200 at dx 0.6 mm the kernel took
0.27 ms a step with them against 0.33 without (docs/performance.md)."""


@wp.kernel(launch_bounds=SOLID_PAIR_LAUNCH_BOUNDS)
def solid_pair_terms(
    nbr_count: wp.array(dtype=wp.int32),
    nbr: wp.array2d(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p_over_rho2: wp.array(dtype=float),
    mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    body: wp.array(dtype=wp.int32),
    mat_c: wp.array(dtype=float),
    mat_mu: wp.array(dtype=float),
    mat_av_alpha: wp.array(dtype=float),
    mat_av_beta: wp.array(dtype=float),
    sigma_rho2: wp.array(dtype=wp.mat33),
    art_stress: wp.array(dtype=wp.mat33),
    corr: wp.array(dtype=wp.mat33),
    params: SPHParams,
    sp: SolidParams,
    # outputs
    lane_drho_out: wp.array2d(dtype=float),
    lane_acc_out: wp.array2d(dtype=wp.vec3),
    lane_L_out: wp.array2d(dtype=wp.mat33),
    lane_colour_out: wp.array2d(dtype=wp.vec3),
):
    """What the neighbours k = l, l + lanes, l + 2 lanes, ... (lanes = the outputs' first dimension,
    SOLID_PAIR_LANES) of solid particle s = nf + s' give it, summed in that order into [l, s'] of the outputs
    (solid_rates adds the lanes in order; its docstring states the terms): the density rate [kg/(m^3 s)], the
    acceleration [m/s^2] and the velocity gradient [1/s] of those pairs, and their share -sum V_b grad W_ab [1/m] of
    the body's colour gradient (brackbill1992_colour_gradient_pair); pairs beyond the support or with another body
    give nothing. One thread a (l, s') lane, launched with dim = (lanes, solid count)."""
    l, s = wp.tid()
    lanes = lane_drho_out.shape[0]
    i = sp.n_fluid + s
    xi_ = x[i]
    vi = v[i]
    rhoi = rho[i]
    mat_i = material[i]
    bi = body[i]
    sig_i = sigma_rho2[s]
    R_i = art_stress[s]
    C_i = corr[s]
    ps_i = isotropic_pressure_over_rho2(sig_i)
    h = params.h
    gn = params.grad_norm
    w_dx = sph_w(sp.spacing, h, params.kernel)
    drho = float(0.0)
    acc = wp.vec3(0.0)
    L = wp.mat33(0.0)
    colour = wp.vec3(0.0)
    for k in range(l, nbr_count[i], lanes):
        j = nbr[k, i]
        r_ab = min_image(xi_ - x[j], params.period)
        r2 = wp.dot(r_ab, r_ab)
        if r2 < 4.0 * h * h and r2 > 1.0e-24:
            r = wp.sqrt(r2)
            grad = sph_grad(r_ab, r, h, params.kernel)
            v_ab = vi - v[j]
            mj = mass[j]
            if j < sp.n_fluid:
                # fluid neighbour: its pressure against this solid's isotropic stress, and the fluid's viscosity
                drho += gn * mj * wp.dot(v_ab, grad)
                a = -(gn * mj * (ps_i + p_over_rho2[j])) * grad
                fwf = sph_w(r, h, params.kernel) / w_dx
                fwf2 = fwf * fwf
                a += (mj * fwf2 * fwf2) * (R_i * grad)
                visc = params.xi / (rhoi * rho[j]) * 2.0 * mat_mu[material[j]] * wp.dot(v_ab, r_ab) / (r2 + params.eta2)
                acc += a + mj * visc * grad
            elif body[j] == bi:
                sj = j - sp.n_fluid
                rhoj = rho[j]
                colour += brackbill1992_colour_gradient_pair(mj, rhoj, grad)
                g_i = C_i * grad
                drho += mj * wp.dot(v_ab, g_i)
                L += -(mj / rhoj) * wp.outer(v_ab, g_i)
                a = mj * (sig_i * g_i + sigma_rho2[sj] * (corr[sj] * grad))
                vr = wp.dot(v_ab, r_ab)
                if vr < 0.0:
                    mu_ab = h * vr / (r2 + params.eta2)
                    c_ab = 0.5 * (mat_c[mat_i] + mat_c[material[j]])
                    rho_ab = 0.5 * (rhoi + rhoj)
                    pi_ab = (-mat_av_alpha[mat_i] * c_ab * mu_ab + mat_av_beta[mat_i] * mu_ab * mu_ab) / rho_ab
                    a -= mj * pi_ab * grad
                fw = sph_w(r, h, params.kernel) / w_dx
                fw2 = fw * fw
                acc += a + (mj * fw2 * fw2) * ((R_i + art_stress[sj]) * grad)
    lane_drho_out[l, s] = drho
    lane_acc_out[l, s] = acc
    lane_L_out[l, s] = L
    lane_colour_out[l, s] = colour


@wp.kernel
def solid_rates(
    lane_drho: wp.array2d(dtype=float),
    lane_acc: wp.array2d(dtype=wp.vec3),
    lane_L: wp.array2d(dtype=wp.mat33),
    lane_colour: wp.array2d(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    material: wp.array(dtype=wp.int32),
    mat_G: wp.array(dtype=float),
    S: wp.array(dtype=wp.mat33),
    sigma_rho2: wp.array(dtype=wp.mat33),
    wall_nbr_count: wp.array(dtype=wp.int32),
    wall_nbr: wp.array2d(dtype=wp.int32),
    wall_x: wp.array(dtype=wp.vec3),
    wall_v: wp.array(dtype=wp.vec3),
    wall_volume: wp.array(dtype=float),
    wall_p: wp.array(dtype=float),
    wall_rho: wp.array(dtype=float),
    params: SPHParams,
    sp: SolidParams,
    # outputs
    drho_out: wp.array(dtype=float),
    acc_out: wp.array(dtype=wp.vec3),
    dS_out: wp.array(dtype=wp.mat33),
    colour_grad_out: wp.array(dtype=wp.vec3),
):
    """Density rate (eq 1) [kg/(m^3 s)], acceleration (eq 5) [m/s^2] and Jaumann stress rate (eq 9) [Pa/s] of
    each solid particle.

    Pairs within the same body: continuity, stress (sigma_a / rho_a^2 C_a + sigma_b / rho_b^2 C_b) grad W, Monaghan's
    artificial viscosity Pi_ab (alpha, beta of the material), Gray et al.'s artificial stress
    (R_a + R_b) (W / W(dx))^4, and the velocity gradient L = -sum V_b v_ab (x) C_a grad W (eq 10-11), with the
    gradient correction C of bonet_lok1999_correction (grad_norm I for the paper's plain sums). The pair's
    stress forces are equal and opposite, and the work of the force is the rate of the strain energy (the
    velocity gradient uses the same C_a), as in Bonet & Lok (1999).
    Pairs with a fluid particle: the isotropic part of the solid's stress against the fluid's pressure,
    -(P_a / rho_a^2 + P_b / rho_b^2) grad W with P_a = -tr(sigma_a) / 3 (the deviatoric stress stays in the
    body, whose velocity gradient alone drives it, so its work is the body's elastic energy), Cleary's viscous
    term with the fluid's viscosity (no slip on the bead), and continuity (so that the pair's pressure work enters
    both internal energies); fluid particles do not enter the velocity gradient. Pairs with other bodies act
    through contact only (linear_spring_dashpot_contact).
    Wet wall nodes (params.wall_adami = 1 and a density from adami2012_wall_pressure, i.e. liquid within 2h of
    the node) enter the isotropic pressure sum as the fluid's wall pairs do, with the pressure and density the
    node mirrors from the liquid: a bead particle near a wetted wall then has the whole kernel support the liquid
    beside it has (without it, its own pressure pushed it towards the wall). They do not enter its continuity:
    where wet and dry nodes mix, a bead sliding along the wall gained density from them at a steady distance
    (the EB baseline's bead 1 in the TAC, to 1.51 rho0; docs/results.md, 2026-12-16, commit 5f09473). And they
    push only: a particle in tension (P_a < 0) would be drawn into the wall by the pair's
    (P_a / rho_a^2 + P_w / rho_w^2), with no continuity term to raise its pressure as it closed in (the EP baseline's
    bead 1 in the TAC, a surface particle pulled 1.4 -> 0.14 dx to the wall in 5 ms while its density fell 0.92 -> 0.43
    rho0; 2026-12-16, commit afaba2e). Dry nodes act through the contact only. The particle pairs' terms come from
    solid_pair_terms (lane_* [l, s], each lane's sum), added here in lane order; the wall pairs are evaluated here.
    colour_grad_out: the outward colour gradient g_a = -sum_b V_b grad W_ab [1/m] over the particle's own body
    (Brackbill, Kothe & Zemach 1992), which the contact between bodies takes its direction from
    (contact.linear_spring_dashpot_contact): up to |g| ~ 0.7 / h along the outward normal on a body's surface,
    near zero inside it and for a lone particle.
    """
    s = wp.tid()
    i = sp.n_fluid + s
    h = params.h
    drho = float(0.0)
    acc = params.gravity
    L = wp.mat33(0.0)
    g = wp.vec3(0.0)
    for l in range(lane_drho.shape[0]):
        drho += lane_drho[l, s]
        acc += lane_acc[l, s]
        L += lane_L[l, s]
        g += lane_colour[l, s]

    if params.wall_adami != 0:
        xi_ = x[i]
        vi = v[i]
        ps_i = isotropic_pressure_over_rho2(sigma_rho2[s])  # met by the fluid
        for k in range(wall_nbr_count[i]):
            w = wall_nbr[k, i]
            if wall_rho[w] > 0.0:
                r_aw = min_image(xi_ - wall_x[w], params.period)
                r = wp.length(r_aw)
                if r < 2.0 * h and r > 1.0e-12:
                    # the pressure only, and a push only (see above)
                    drho_w, acc_w = adami2012_wall_pair(vi - wall_v[w], sph_grad(r_aw, r, h, params.kernel), ps_i,
                                                        wall_p[w], wall_rho[w], wall_volume[w], params.grad_norm)
                    if wp.dot(acc_w, r_aw) > 0.0:
                        acc += acc_w

    drho_out[i] = drho
    acc_out[i] = acc
    dS_out[s] = gray2001_stress_rate(L, S[s], mat_G[material[i]])
    colour_grad_out[s] = g


@wp.kernel
def radial_return(
    material: wp.array(dtype=wp.int32),
    mat_kind: wp.array(dtype=wp.int32),
    mat_G: wp.array(dtype=float),
    mat_hardening: wp.array(dtype=float),
    n_fluid: int,
    # in and out
    S: wp.array(dtype=wp.mat33),
    yield_stress: wp.array(dtype=float),
    plastic_strain: wp.array(dtype=float),
):
    """Von Mises radial return with linear hardening (eq 12-16) on elastic-plastic particles, in place:
    d eps_p = (sigma_vm - sigma_y) / (3G + H), sigma_y += H d eps_p, S <- (sigma_y / sigma_vm) S."""
    s = wp.tid()
    m = material[n_fluid + s]
    if mat_kind[m] != KIND_PLASTIC:
        return
    Str = S[s]
    svm = von_mises(Str)
    sy = yield_stress[s]
    if svm > sy:
        H = mat_hardening[m]
        deps = (svm - sy) / (3.0 * mat_G[m] + H)
        sy_new = sy + H * deps
        S[s] = (sy_new / svm) * Str
        yield_stress[s] = sy_new
        plastic_strain[s] = plastic_strain[s] + deps


@wp.kernel
def benz_asphaug_damage(
    rho: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    mat_kind: wp.array(dtype=wp.int32),
    mat_rho0: wp.array(dtype=float),
    mat_c: wp.array(dtype=float),
    mat_modulus: wp.array(dtype=float),
    mat_threshold: wp.array(dtype=float),
    mat_weibull: wp.array(dtype=float),
    mat_alpha13: wp.array(dtype=float),
    S: wp.array(dtype=wp.mat33),
    n_fluid: int,
    clock: wp.array(dtype=wp.float64),
    # in and out
    damage: wp.array(dtype=float),
):
    """Damage growth (eq 17-19) on elastic-brittle particles over the step dt of clock (t [s], dt [s];
    integrate.step_clock), in place [-].

    eps = sigma_max / (K + 4G/3) from the largest principal stress of the undamaged stress (eq 19); while
    eps > TS, dD^(1/3)/dt = (m + 3)/3 alpha^(1/3) eps^(m/3) (Benz & Asphaug 1995; the paper's eq 17 as
    REFERENCE §1 reads it), alpha = 8 pi C_g^3 k / ((m+1)(m+2)(m+3)) (eq 18, precomputed as alpha^(1/3)).
    """
    s = wp.tid()
    i = n_fluid + s
    m = material[i]
    if mat_kind[m] != KIND_BRITTLE:
        return
    d = damage[s]
    if d >= 1.0:
        return
    p = solid_pressure(rho[i], mat_rho0[m], mat_c[m])
    sigma = S[s] - wp.diag(wp.vec3(p, p, p))
    Q = wp.mat33()
    ev = wp.vec3()
    wp.eig3(sigma, Q, ev)
    smax = wp.max(ev[0], wp.max(ev[1], ev[2]))
    eps = smax / mat_modulus[m]
    if eps > mat_threshold[m]:
        wm = mat_weibull[m]
        rate = (wm + 3.0) / 3.0 * mat_alpha13[m] * wp.pow(eps, wm / 3.0)
        d13 = wp.pow(d, 1.0 / 3.0) + float(clock[1]) * rate
        damage[s] = wp.min(1.0, d13 * d13 * d13)


@wp.kernel
def stress_advance(S: wp.array(dtype=wp.mat33), dS: wp.array(dtype=wp.mat33), clock: wp.array(dtype=wp.float64),
                   fraction: float,
                   # outputs
                   S_out: wp.array(dtype=wp.mat33)):
    """Deviatoric stress advanced by fraction dt [s] with the rate dS [Pa/s] (predictor: fraction 1/2, corrector: 1)
    [Pa]; clock: the step's (t [s], dt [s]) (integrate.step_clock)."""
    s = wp.tid()
    step = fraction * float(clock[1])
    S_out[s] = S[s] + step * dS[s]
