"""Oscillating cantilever plate (Gray, Monaghan & Swift 2001; REFERENCE §5): period of the first mode.

A plate of length L and thickness H, clamped at its root, starts from rest in its undeformed shape with the
transverse velocity of the first cantilever mode, v_y(x) = V0 f(x) / f(L), where (Gray et al. 2001)

    f(x) = (cos kx - cosh kx) - (cos kL + cosh kL) / (sin kL + sinh kL) (sin kx - sinh kx),  kL = 1.875104,

and oscillates with the thin-plate (plane strain) period T = 2 pi / omega,

    omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)).

Plane strain: the third axis (z) is periodic with a short period (9 dx, the least that holds three hash cells
of 2.3 h at h = 1.3 dx), so the plate is infinitely wide; that is why (1 - nu^2) appears. The particles fill
the plate on a cubic lattice, H / dx layers through the thickness (centres dx/2 inside the faces), so the SPH
plate has the mass of the plate of thickness H.

Small amplitude. The default tip speed V0 = 0.05 m/s gives a tip amplitude V0 / omega = 2 mm = 0.1 H (0.01 L):
the linear check. Gray's artificial stress is off by default (tensile_correction 0): its force is
proportional to the tensile principal stresses at every resolution (f = W(r) / W(dx) does not shrink with dx),
so it softens the tension side of the plate by a fixed fraction and lengthens the period by a few per cent
that no refinement removes; a small-amplitude plate has no tensile instability to suppress in a few periods.
The artificial viscosity (alpha = beta = 1) acts only on approaching pairs and costs < 0.1 % of the period.

Clamp. The API has no fixed solid particles, walls touch solids only through the repulsive spring-dashpot
contact (no clamp), and a second body would meet the plate through contact only. The clamp is therefore a
block of ``clamp_layers`` particle layers of the plate's own body (x in [-clamp_layers dx, 0]) that never
move: this module adds a rate hook to the Simulation's solver (Clamp, SolverWCSPH.rate_hooks) that zeroes their
acceleration after each rate evaluation, so they stay at x0 (to float32 rounding, ~1e-8 m) with v = 0 at
the midpoint too. What their neighbours see of them depends on ``clamp``:

- "held" (default): the block particles show v = 0 (the fixed particles of Gray et al.); their density and
  stress evolve from their SPH sums. Their velocity gradient, and so their stress, comes from the plate
  side alone, about half the root's, so the root passes on too little bending moment: a partial hinge, the
  period 5 % longer than with "mirror" at H / dx = 4 and L / H = 10 (11 % at L / H = 5), 1.3 % at H / dx = 16.
  The linearised equations with this clamp are symmetric (the SPH forces derive from the strain energy of
  all particles, block included): real frequencies, no growing mode.
- "mirror": in each rate evaluation the block particles carry, for the SPH sums only, the velocity mirrored
  from the plate particle at (-x, y, z), v_ghost = -v(-x, y, z) (an image of the root, as ghost particles
  make a no-slip wall), zero again after. The axial velocity of bending then continues smoothly into the
  block, which carries the root's bending stress: the root is stiffer (the 5 % above goes). But the images
  enter the sums without reaction, the linearised equations are not symmetric and have growing modes
  (~50 /s at ~2000-2600 rad/s, damped by the artificial viscosity only): at a tip speed of 0.25 m/s the root
  goes unstable within one period, with or without the tensile correction. Diagnostic only.

Measurement. The tip displacement y(t) (mean y displacement of the outermost particle column) is sampled
every ``sample_every`` steps over ``periods`` theoretical periods (default 1.5, over one period of the SPH
plate even where it is 30 % slow) and fitted by least squares with y = c + a sin(w t) + b cos(w t) over the
whole record (the frequency by a scan and a bounded refinement): T = 2 pi / w. The crossings of y - c are
reported too, with the period from consecutive crossings (T = 2 x their mean spacing) as a check.

Accuracy of the SPH plate (why the default fails). ``linearised_sph_period`` gives the small-amplitude
period of the discretisation itself: the eigenfrequency of the linearised SPH equations of kernels/solid.py
on the initial lattice, same clamp. The simulations reproduce it within 0.5 % with the held clamp (H / dx =
4, 6, 8; L / H = 10, and 3 and 5 below), so what remains is spatial discretisation error, of two kinds:

- Free surfaces (all layer counts): the sums of Gray et al.'s equations lose the neighbours beyond the faces,
  within 2h of them, and under-count the velocity gradient and the stress divergence where the outer fibres
  carry most of the bending stiffness: the plate bends like one ~0.9 dx thinner, too soft at first order in
  dx / H. With H / dx even, at L / H = 10, h = 1.3 dx, held clamp, T / T_ref = 1.31, 1.24, 1.18, 1.15, 1.13,
  1.10, 1.065, 1.050, 1.041 at H / dx = 4, 6, 8, 10, 12, 16, 24, 32, 40 (mirror: 1.25, 1.20, 1.15, 1.13,
  1.11, 1.08, 1.056, 1.043 to 32), tending to the Timoshenko value (~1.005): 5 % needs H / dx >= 33 (held),
  hours of CPU. A kernel-gradient correction (Randles-Libersky / Bonet-Lok) of both the velocity gradient and
  the force would cut the error at H / dx = 8 from 15 % to 6 % (mirror clamp), not at 4.
- Odd layer counts (a layer on the mid-plane): the discrete bending mode carries a shear strain that
  alternates in sign from layer to layer (42 % of its strain energy at H / dx = 5, 2 % at 4 or 6), a
  spurious stiffness that grows with the slenderness, like shear locking (seen in a periodic plate too).
  T / T_ref at H / dx = 3: 1.27, 0.80, 0.58 for L / H = 5, 10, 15 (simulated at L / H = 10: 0.797); at
  H / dx = 5: 1.28, 1.0075, 0.82 (simulated at L / H = 10: 1.0076). H / dx = 5 at L / H = 10 lands within 1 %
  by this cancellation alone, 18 % fast at L / H = 15: the default keeps H / dx even.
Gray et al.'s and PySPH's plates put particles on the faces, H / dx + 1 layers (10 % too much mass at
H / dx = 10), whose extra thickness cancels most of the surface error (0.98 at H / dx = 8, 1.00 at 10, held).
The time step is the solver's (eq 4, 0.5 h / c_p with the P-wave speed c_p = sqrt((K + 4G/3) / rho)).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from warpgut.validate.base import Param, device_of, kernel_param, register, sim_options, step_params

KL = 1.875104069
"""First root of cos(kL) cosh(kL) = -1 (REFERENCE §5 rounds it to 1.875)."""

CLAMPS = ("held", "mirror")

PARAMS = [
    Param("length", 0.2, "free length L of the plate beyond the clamp", "m"),
    Param("thickness", 0.02, "plate thickness H", "m"),
    Param("density", 1000.0, "density rho", "kg/m^3"),
    Param("youngs_modulus", 2.0e6, "Young's modulus E (bulk modulus K = E / (3 (1 - 2 nu)))", "Pa"),
    Param("poisson_ratio", 0.3975, "Poisson's ratio nu"),
    Param("tip_speed", 0.05, "initial transverse speed V0 of the tip (amplitude V0 / omega; default 0.1 H)", "m/s"),
    Param("tensile_correction", 0.0, "Gray's artificial-stress coefficient (default 0 = off; 0.3 lengthens the "
                                     "small-amplitude period by ~3 %)", positive=False),
    Param("gradient_correction", 1, "Bonet & Lok (1999) kernel-gradient correction in the plate (1 = on, 0 = the "
                                     "paper's plain sums)", choices=(0, 1)),
    Param("av_alpha", 1.0, "linear artificial-viscosity coefficient", positive=False),
    Param("av_beta", 1.0, "quadratic artificial-viscosity coefficient", positive=False),
    Param("periods", 1.5, "simulated time in theoretical periods (>= 1.05; the fit needs one SPH period)"),
    Param("clamp", "held", "clamp block: held (v = 0) or mirror (image velocities of the root in the SPH sums; "
                           "stiffer root, but growing modes: diagnostic only)", choices=CLAMPS),
    Param("clamp_layers", 4, "particle layers of the clamp block (>= 2h / dx = 2.6)"),
    Param("dx", 0.005, "initial particle spacing (H / dx particles through the thickness)", "m"),
    Param("smoothing_ratio", 1.3, "h / dx"),
    kernel_param(),
    Param("cfl", 1.0, "factor on the eq-4 time step"),
    *step_params(),
    Param("sample_every", 5, "steps between samples of the tip displacement"),
    Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
]


@wp.kernel
def zero_acceleration(idx: wp.array(dtype=wp.int32),
                      # in and out
                      acc: wp.array(dtype=wp.vec3)):
    """Zero the acceleration of the listed particles [m/s^2] (the clamp: they start at rest and stay)."""
    acc[idx[wp.tid()]] = wp.vec3(0.0)


@wp.kernel
def zero_rate(idx: wp.array(dtype=wp.int32),
              # in and out
              drho: wp.array(dtype=float)):
    """drho[idx] = 0 [kg/(m^3 s)]: the clamp particles out of the plate's reach keep rho0."""
    drho[idx[wp.tid()]] = 0.0


@wp.kernel
def mirror_velocity(idx: wp.array(dtype=wp.int32), partner: wp.array(dtype=wp.int32),
                    # in and out
                    v: wp.array(dtype=wp.vec3)):
    """v[idx] = -v[partner] [m/s]: the image of the root in the clamp block (for one rate evaluation)."""
    t = wp.tid()
    v[idx[t]] = -v[partner[t]]


@wp.kernel
def zero_velocity(idx: wp.array(dtype=wp.int32),
                  # in and out
                  v: wp.array(dtype=wp.vec3)):
    """v[idx] = 0 [m/s] (the clamp block after a rate evaluation)."""
    v[idx[wp.tid()]] = wp.vec3(0.0)


def mirror_partners(x0: np.ndarray, held: np.ndarray, dx: float) -> np.ndarray:
    """Index of the particle at (-x, y, z) for each held particle at (x, y, z) on the initial lattice."""
    key = {tuple(k): i for i, k in enumerate(np.rint(2.0 * x0 / dx).astype(np.int64).tolist())}
    img = np.rint(2.0 * x0[held] / dx).astype(np.int64)
    img[:, 0] = -img[:, 0]
    try:
        return np.array([key[tuple(k)] for k in img.tolist()], dtype=np.int32)
    except KeyError as e:  # pragma: no cover (the plate is longer than the block)
        raise ValueError("plate: a clamp particle has no mirror image in the plate") from e


class Clamp:
    """The clamp block as a SolverWCSPH rate hook (SolverWCSPH.rate_hooks): its particles ``held`` (indices) never
    move.

    Their accelerations are zeroed after each rate evaluation (both the predictor's and the corrector's), so
    they keep x0 and v = 0 through the midpoint too, while their density and stress evolve. With ``partner``
    (the mirror clamp), each rate evaluation first gives them the velocity -v[partner] and sets it back to
    zero after, so that only the SPH sums see the image velocities. The particles ``idle`` (held ones
    beyond 2h of every plate particle, whose density and stress act on no moving particle) keep rho0: with
    the mirror, the one-sided continuity sum at the block's back face reads the image of the root's rotation
    as compression, a density harmless to the plate that would trip the health check (10 %).
    Resetting positions and velocities after each step instead is not enough: the predictor would give them
    v(t + dt/2) = dt/2 a, and dt/2 a ~ sigma / (rho c) is of the order of the plate's own strain-rate
    velocities, an O(1) error that softens the root into a hinge.
    """

    def __init__(self, model, held: np.ndarray, partner: np.ndarray | None = None, idle: np.ndarray | None = None):
        dev = model.device
        self.device = dev
        self.held = wp.array(np.asarray(held, np.int32), dtype=wp.int32, device=dev)
        self.partner = None if partner is None else wp.array(np.asarray(partner, np.int32), dtype=wp.int32,
                                                             device=dev)
        self.idle = wp.array(np.asarray([] if idle is None else idle, np.int32), dtype=wp.int32, device=dev)

    def before_rates(self, solver, x, v) -> None:
        if len(self.held) and self.partner is not None:
            wp.launch(mirror_velocity, dim=len(self.held), inputs=[self.held, self.partner], outputs=[v],
                      device=self.device)

    def after_rates(self, solver, x, v, acc, drho) -> None:
        n = len(self.held)
        if n:
            if self.partner is not None:
                wp.launch(zero_velocity, dim=n, inputs=[self.held], outputs=[v], device=self.device)
            wp.launch(zero_acceleration, dim=n, inputs=[self.held], outputs=[acc], device=self.device)
        if len(self.idle):
            wp.launch(zero_rate, dim=len(self.idle), inputs=[self.idle], outputs=[drho], device=self.device)


def mode_shape(x, length: float) -> np.ndarray:
    """First cantilever mode f(x) of Gray et al. (2001), x [m] from the clamp, not normalised [-]."""
    k = KL / length
    kx = k * np.asarray(x, dtype=np.float64)
    a = (math.cos(KL) + math.cosh(KL)) / (math.sin(KL) + math.sinh(KL))
    return (np.cos(kx) - np.cosh(kx)) - a * (np.sin(kx) - np.sinh(kx))


def thin_plate_period(length: float, thickness: float, density: float, youngs: float, nu: float) -> float:
    """T = 2 pi / omega, omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)), k = 1.875104 / L [s]."""
    k = KL / length
    omega2 = youngs * thickness**2 * k**4 / (12.0 * density * (1.0 - nu * nu))
    return 2.0 * math.pi / math.sqrt(omega2)


def zero_crossings(t, y) -> np.ndarray:
    """Times [s] where y changes sign, linearly interpolated (samples exactly 0 at the start are skipped)."""
    t, y = np.asarray(t), np.asarray(y)
    out = []
    for a in range(len(y) - 1):
        if y[a] == 0.0:
            continue
        if y[a] * y[a + 1] < 0.0 or y[a + 1] == 0.0:
            out.append(t[a] - y[a] * (t[a + 1] - t[a]) / (y[a + 1] - y[a]))
    return np.array(out)


def fit_sinusoid(t, y, omega_guess: float) -> dict:
    """Least-squares fit y = c + a sin(w t) + b cos(w t) over the whole record: w by a scan over
    [0.4, 1.6] omega_guess and a bounded refinement [rad/s]; returns omega, period, amplitude, offset and the
    rms residual relative to the amplitude."""
    from scipy.optimize import minimize_scalar

    t, y = np.asarray(t, np.float64), np.asarray(y, np.float64)

    def solve(w):
        M = np.stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)], 1)
        coef = np.linalg.lstsq(M, y, rcond=None)[0]
        return float(np.sum((M @ coef - y) ** 2)), coef

    grid = np.linspace(0.4, 1.6, 241) * omega_guess
    res = [solve(w)[0] for w in grid]
    k = int(np.argmin(res))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    w = float(minimize_scalar(lambda w: solve(w)[0], bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-7 * omega_guess}).x)
    r, (c, a, b) = solve(w)
    amp = math.hypot(a, b)
    return {"omega": w, "period": 2.0 * math.pi / w, "amplitude": amp, "offset": float(c),
            "rms_residual": math.sqrt(r / len(t)) / amp if amp > 0 else float("inf")}


def _kernel_dwdr(r, h):
    q = r / h
    s = 1.0 / (math.pi * h**4)
    return np.where(q < 1.0, s * (-3.0 * q + 2.25 * q * q), np.where(q < 2.0, -s * 0.75 * (2.0 - q) ** 2, 0.0))


def _support_gradients(ratio: float, dx: float, h: float) -> dict:
    """Kernel gradients grad_a W [1/m^4] (x_a - x_b = -o dx) of the lattice offsets o inside the support 2h
    (smoothing length ``h`` = ``ratio`` dx [m]), summed over the z offsets: {(di, dj): [2] in-plane gradient}."""
    R = math.ceil(2.0 * ratio)
    d = np.arange(-R, R + 1)
    o = np.stack(np.meshgrid(d, d, d, indexing="ij"), -1).reshape(-1, 3).astype(np.float64)
    r = np.linalg.norm(o, axis=1) * dx
    keep = (r > 0.0) & (r < 2.0 * h)
    o, r = o[keep], r[keep]
    g = (-o * dx) * (_kernel_dwdr(r, h) / r)[:, None]  # grad_a W for x_a - x_b = -o dx
    offs = {}
    for (di, dj, _), gv in zip(o.astype(int).tolist(), g):
        offs[(di, dj)] = offs.get((di, dj), 0.0) + gv[:2]
    return offs


def _neighbour_pairs(offs: dict, ii: np.ndarray, jj: np.ndarray, nx: int, ny: int, nc: int, dx: float, V: float):
    """The neighbour pairs of the particles (``ii``, ``jj``) [n] of one z layer (i in [-nc, nx), j in [0, ny))
    per offset of ``offs`` (:func:`_support_gradients`), and the in-plane correction M_a = sum_b V (x_b - x_a)
    (x) grad W_ab (``V`` the particle volume [m^3]). Returns (pairs: a list of (a, b, grad W), M [n, 2, 2])."""
    n = len(ii)
    pairs = []
    M = np.zeros((n, 2, 2))
    for (di, dj), gv in offs.items():
        ib, jb = ii + di, jj + dj
        ok = (ib >= -nc) & (ib < nx) & (jb >= 0) & (jb < ny)
        a = np.flatnonzero(ok)
        pairs.append((a, (ib[ok] + nc) * ny + jb[ok], gv))
        M[a] += V * np.outer(np.array([di, dj], np.float64) * dx, gv)
    return pairs, M


def _clamp_map(ii: np.ndarray, jj: np.ndarray, ny: int, nc: int, clamp: str):
    """The displacement of every particle (2 per particle) from the free dofs (2 per plate particle, i >= 0):
    the clamp particles (i < 0) held (u = 0) or, with ``clamp`` "mirror", the image of the plate (u = -u(-x)).
    Returns (Q [2 n, 2 n_free] sparse, the plate particles' mask [n])."""
    import scipy.sparse as sp

    n = len(ii)
    free = ii >= 0
    fidx = -np.ones(n, np.int64)
    fidx[free] = np.arange(int(free.sum()))
    rows, cols, vals = [], [], []
    for comp in (0, 1):
        a = np.flatnonzero(free)
        rows.append(2 * a + comp); cols.append(2 * fidx[a] + comp); vals.append(np.ones(len(a)))
        if clamp == "mirror":
            a = np.flatnonzero(~free)
            b = (-ii[a] - 1 + nc) * ny + jj[a]
            rows.append(2 * a + comp); cols.append(2 * fidx[b] + comp); vals.append(-np.ones(len(a)))
    nfree = 2 * int(free.sum())
    Q = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * n, nfree))
    return Q, free


def _strain_and_force(pairs: list, CT: np.ndarray, free: np.ndarray, V: float, rho: float):
    """The linearised strain and force operators of the n particles: B [3 n, 2 n] maps all displacements to the
    strains (xx, yy, xy), eps_a = sym(-V sum_b (u_a - u_b) (x) C_a grad W_ab); F [2 n, 3 n] maps the stresses
    to the accelerations of the plate particles (``free``), V / rho sum_b (sigma_a C_a + sigma_b C_b) grad W_ab,
    with the neighbour ``pairs`` of :func:`_neighbour_pairs`, the corrections C_a^T ``CT`` [n, 2, 2], the
    particle volume ``V`` [m^3] and density ``rho`` [kg/m^3]. Returns (B, F) sparse."""
    import scipy.sparse as sp

    n = len(free)
    br, bc, bv, fr, fc, fv = [], [], [], [], [], []
    for a, b, gv in pairs:
        ga = V * (CT[a] @ gv)  # V C_a grad W_ab, per pair
        gx, gy = ga[:, 0], ga[:, 1]
        for s, q in ((-1.0, a), (1.0, b)):  # -V (u_a - u_b) (x) C_a g
            br += [3 * a, 3 * a + 2, 3 * a + 1, 3 * a + 2]
            bc += [2 * q, 2 * q, 2 * q + 1, 2 * q + 1]
            bv += [s * gx, 0.5 * s * gy, s * gy, 0.5 * s * gx]
        a_f, b_f = a[free[a]], b[free[a]]
        for q in (a_f, b_f):  # V / rho (sigma_a C_a + sigma_b C_b) . g on plate particles
            gq = (V / rho) * (CT[q] @ gv)
            fr += [2 * a_f, 2 * a_f, 2 * a_f + 1, 2 * a_f + 1]
            fc += [3 * q, 3 * q + 2, 3 * q + 2, 3 * q + 1]
            fv += [gq[:, 0], gq[:, 1], gq[:, 0], gq[:, 1]]
    B = sp.csr_matrix((np.concatenate(bv), (np.concatenate(br), np.concatenate(bc))), shape=(3 * n, 2 * n))
    F = sp.csr_matrix((np.concatenate(fv), (np.concatenate(fr), np.concatenate(fc))), shape=(2 * n, 3 * n))
    return B, F


def _bending_frequency(A, w_ref: float) -> float:
    """The lowest angular frequency [rad/s] among the three eigenmodes of the stiffness operator ``A`` (u'' = -A u,
    dofs (x, y) per plate particle) nearest (0.8 ``w_ref``)^2 that are transverse (bending: more y than x motion).
    Raises RuntimeError when none is."""
    import scipy.sparse.linalg as spl

    ev, vec = spl.eigs(A.tocsc(), k=3, sigma=(0.8 * w_ref) ** 2)
    best = None
    for lam_k, v in zip(ev, vec.T):
        u = np.abs(v.real).reshape(-1, 2)
        if u[:, 1].sum() > u[:, 0].sum() and lam_k.real > 0.0:  # transverse (bending) mode
            w = math.sqrt(lam_k.real)
            best = w if best is None else min(best, w)
    if best is None:
        raise RuntimeError("plate: no bending mode near the thin-plate frequency")
    return best


def linearised_sph_period(p: dict) -> float:
    """Small-amplitude period [s] of the first mode of the SPH discretisation itself: the eigenvalue of the
    linearised equations of kernels/solid.py (continuity and Jaumann stress rate integrated to a strain,
    eps_a = sym(-V sum_b (u_a - u_b) (x) C_a grad W_ab), sigma = K tr(eps) I + 2G dev(eps), acceleration
    V / rho sum_b (sigma_a C_a + sigma_b C_b) grad W_ab) on the initial lattice, plane strain (z-uniform, u_z = 0),
    with the clamp of p (held: u = 0; mirror: u = -u(-x)). C_a is the Bonet-Lok correction M_a^-T of
    bonet_lok1999_correction with p["gradient_correction"] = 1, grad_norm I without. No artificial viscosity
    or stress. This is what the simulation converges to at small amplitude and small dt; its distance from
    thin_plate_period is the spatial discretisation error."""
    import scipy.sparse as sp

    from warpgut.builder import gradient_normalisation

    L, H, rho, E, nu, dx = p["length"], p["thickness"], p["density"], p["youngs_modulus"], p["poisson_ratio"], p["dx"]
    ratio = p["smoothing_ratio"]
    ny, nx, nc = round(H / dx), round(L / dx), int(p["clamp_layers"])
    h, gn, V = ratio * dx, gradient_normalisation(ratio), dx**3
    K, G = E / (3.0 * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))
    lam = K - 2.0 * G / 3.0
    # particles (i, j) of one z layer; clamp i < 0
    ii, jj = np.meshgrid(np.arange(-nc, nx), np.arange(ny), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    n = len(ii)
    # z-summed gradients of the 2D offsets inside the support
    offs = _support_gradients(ratio, dx, h)
    # neighbour pairs (a, b) per offset, and the in-plane correction M_a = sum_b V (x_b - x_a) (x) grad W_ab
    pairs, M = _neighbour_pairs(offs, ii, jj, nx, ny, nc, dx, V)
    if int(p.get("gradient_correction", 0)):
        CT = np.transpose(np.linalg.inv(M), (0, 2, 1))
    else:
        CT = np.broadcast_to(gn * np.eye(2), (n, 2, 2))
    # displacement of every particle from the free dofs (2 per plate particle): Q
    Q, free = _clamp_map(ii, jj, ny, nc, p["clamp"])
    # strain (xx, yy, xy) of every particle from all displacements: B; forces on plate particles: F
    B, F = _strain_and_force(pairs, CT, free, V, rho)
    D = sp.kron(sp.identity(n), sp.csr_matrix(np.array([[lam + 2 * G, lam, 0.0], [lam, lam + 2 * G, 0.0],
                                                        [0.0, 0.0, 2 * G]])))
    rows_free = np.flatnonzero(np.repeat(free, 2))
    A = -(F[rows_free] @ D @ B @ Q)
    w_ref = 2.0 * math.pi / thin_plate_period(L, H, rho, E, nu)
    return 2.0 * math.pi / _bending_frequency(A, w_ref)


def build(p: dict):
    """The plate's Model and Simulation (with the clamped solver) for resolved parameters p; returns
    (model, sim, info), info with the held (clamp) particle indices, the tip mask, the theoretical period and
    amplitude."""
    import warpgut as wg

    L, H, rho, E, nu, dx = p["length"], p["thickness"], p["density"], p["youngs_modulus"], p["poisson_ratio"], p["dx"]
    if not -1.0 < nu < 0.5:
        raise wg.InputError(f"plate: --poisson-ratio must lie in (-1, 0.5), got {nu}")
    ny, nx = int(round(H / dx)), int(round(L / dx))
    if abs(ny * dx - H) > 1e-6 * H or abs(nx * dx - L) > 1e-6 * L:
        raise wg.InputError(f"plate: --length {L} and --thickness {H} must be whole multiples of --dx {dx}")
    if ny < 3 or nx < 4 * ny:
        raise wg.InputError(f"plate: H / dx = {ny} and L / dx = {nx}; need >= 3 particles through the thickness "
                            f"and L >= 4 H (thin plate)")
    nc = int(p["clamp_layers"])
    if nc < 3:
        raise wg.InputError(f"plate: --clamp-layers must be >= 3 (the kernel support 2h), got {nc}")
    if nc > nx:
        raise wg.InputError(f"plate: --clamp-layers {nc} must not exceed L / dx = {nx} (the mirror images)")
    K = E / (3.0 * (1.0 - 2.0 * nu))
    T_ref = thin_plate_period(L, H, rho, E, nu)
    V0 = p["tip_speed"]
    amplitude = V0 * T_ref / (2.0 * math.pi)

    W = 9 * dx  # periodic width: 3 hash cells of 2.3 h at h = 1.3 dx
    builder = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], kernel=p["kernel"], gravity=(0.0, 0.0, 0.0))
    mat = builder.add_solid_material(wg.SolidMaterial(
        density=rho, bulk_modulus=K, poisson_ratio=nu, kind="elastic", tensile_correction=p["tensile_correction"],
        gradient_correction=bool(p["gradient_correction"]), av_alpha=p["av_alpha"], av_beta=p["av_beta"], name="plate"))
    axes = [(np.arange(n) + 0.5) * dx for n in (nc + nx, ny, 9)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    pts[:, 0] -= nc * dx  # clamp block in x < 0, free plate in 0 < x < L
    pts[:, 1] -= 0.5 * H  # mid-plane at y = 0
    f = mode_shape(np.clip(pts[:, 0], 0.0, None), L)
    vel = np.zeros_like(pts)
    vel[:, 1] = np.where(pts[:, 0] > 0.0, V0 * f / mode_shape(L, L), 0.0)
    builder.add_solid_particles(pts, mat, velocity=vel)
    builder.set_periodic((0, 0, 0), (0, 0, W), axes=(2,))
    reach = 3.0 * amplitude + 4.0 * dx
    builder.set_bounds((-(nc + 4) * dx, -0.5 * H - reach, -W), (L + 4 * dx + reach, 0.5 * H + reach, 2 * W))
    dev = device_of(p)
    model = builder.finalize(dev)
    sim = wg.Simulation(model, **sim_options(p))

    x0 = model.particle_q0
    held = np.flatnonzero(x0[:, 0] < 0.0).astype(np.int32)
    partner = mirror_partners(x0, held, dx) if p["clamp"] == "mirror" else None
    idle = np.flatnonzero(x0[:, 0] < 0.5 * dx - 2.0 * model.h).astype(np.int32)
    sim.solver.rate_hooks.append(Clamp(model, held, partner, idle))

    info = {"held": held, "tip": x0[:, 0] > L - dx, "T_ref": T_ref, "amplitude": amplitude,
            "material": model.materials[mat], "particles_through_thickness": ny}
    return model, sim, info


@register("plate", "oscillating cantilever plate (plane strain): first-mode period vs thin-plate theory", PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg

    if p["periods"] < 1.05:
        raise wg.InputError(f"plate: --periods must be >= 1.05 to see the crossing at T, got {p['periods']}")
    model, sim, info = build(p)
    x0, tip, T_ref = model.particle_q0, info["tip"], info["T_ref"]
    held = info["held"]
    every = max(1, int(p["sample_every"]))
    t_end = p["periods"] * T_ref
    ts, ys = [0.0], [0.0]
    while sim.time < t_end:
        sim.step()
        if sim.steps % every == 0:
            x = sim.state.particle_x.numpy()
            ts.append(sim.time)
            ys.append(float(np.mean(x[tip, 1] - x0[tip, 1])))
    health = sim.check()
    x_end = sim.state.particle_x.numpy()
    ts, ys = np.array(ts), np.array(ys)
    fit = fit_sinusoid(ts, ys, 2.0 * math.pi / T_ref)
    T = fit["period"]
    crossings = zero_crossings(ts, ys - fit["offset"])
    crossings = crossings[crossings > 0.05 * T]
    T_cross = 2.0 * float(np.mean(np.diff(crossings))) if len(crossings) >= 2 else float("nan")
    err = abs(T - T_ref) / T_ref if math.isfinite(T) else float("inf")
    T_lin = linearised_sph_period(p)
    tol = 0.05
    stride = max(1, len(ts) // 60)
    return {
        "measured": {"period_s": T, "period_from_crossings_s": T_cross, "zero_crossings_s": crossings.tolist(),
                     "tip_amplitude_m": fit["amplitude"], "tip_offset_m": fit["offset"],
                     "fit_rms_residual": fit["rms_residual"], "periods_fitted": float(ts[-1] / T),
                     "tip_history": {"t_s": ts[::stride].tolist(), "y_m": ys[::stride].tolist()},
                     "tip_x_displacement_m": float(np.mean(x_end[tip, 0] - x0[tip, 0])),
                     "clamp_max_displacement_m": float(np.max(np.abs(x_end[held] - x0[held]))) if len(held) else 0.0,
                     "density_error_end": health["density_error"]},
        "reference": {"period_s": T_ref, "tip_amplitude_m": info["amplitude"], "kL": KL,
                      "omega_rad_s": 2.0 * math.pi / T_ref, "linearised_sph_period_s": T_lin},
        "error": {"period": err, "period_signed": (T - T_ref) / T_ref},
        "tolerance": {"period": tol},
        "passed": bool(err <= tol),
        "particles_through_thickness": info["particles_through_thickness"],
        "held_particles": int(len(held)),
        "p_wave_speed_m_s": info["material"].p_wave_speed,
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }
