"""Uniaxial compression of an elastic-plastic bar (von Mises radial return, paper eq 12-16; REFERENCE §5).

Setup: a square bar of nx x nx x (nz + 2 ng) particles on a cubic lattice of spacing dx, one body, no gravity and
no fluid; the ng end layers at each end are the grips, the nz layers between them the gauge. The bar is loaded in
axial true strain eps(t) (a smooth (1 - cos) start of the rate over ``ramp_time``, then ``strain_rate``): the
driven particles follow the homogeneous axial stretch about the bar's centre zc,

    z(t) = zc + lambda(t) (z0 - zc),   v_z = dlambda/dt (z0 - zc),   lambda(t) = exp(-eps(t)),

while their lateral (x, y) motion is left to the solver, so that the lateral faces are free and the bar is in
uniaxial stress (frictionless ends). Driven are either every particle (``--drive axial``, default: the gauge's
axial strain is exactly homogeneous, the lateral response and the constitutive update are what is tested) or
the grips only (``--drive grips``: the gauge's axial motion comes from the momentum equation too). There is no
API for prescribed solid particles, so the case imposes the motion itself: after every solver step it writes
z and v_z of the driven particles, and inside every rate evaluation it replaces their axial acceleration by the
prescribed one (a wrapper of the solver's rate function), so that the motion also holds at the predictor's half
step. In grips mode the grips are an elastic material of the same E and nu (per-particle material set after
finalize), so that they neither yield nor break.

Measured over the gauge's middle half, without the outer lateral layer of particles (its truncated kernel
support under-reads the strain rate; the section mean with it is reported as well):
  * axial stress sigma_zz = -P + S_zz (sigma = -P I + S, eq 8), P = K (rho / rho0 - 1) (eq 6-7);
  * axial true strain ln(dz / dz0), a least-squares fit of the current z against the initial z0.
Reference (von Mises, linear hardening H on sigma_vm vs eps_p): slope E below yield, E H / (E + H) after it;
no plastic strain anywhere while the gauge stress is below the yield stress.
"""

from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

from warpgut.validate.base import Param, device_of, register, sim_options, step_params

wp.set_module_options({"enable_backward": False})


# ------------------------------------------------------------------------------------------------------------
# shared helpers (also used by brittle_bar)
# ------------------------------------------------------------------------------------------------------------


@wp.kernel
def drive_axial(
    idx: wp.array(dtype=wp.int32),
    z_rel: wp.array(dtype=float),
    zc: float,
    lam: float,
    lam_dot: float,
    # in and out
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
):
    """Prescribed axial motion of the driven particles idx: z = zc + lam z_rel, v_z = lam_dot z_rel; x, y and
    their velocities are left as the solver computed them."""
    t = wp.tid()
    i = idx[t]
    zr = z_rel[t]
    xi = x[i]
    vi = v[i]
    x[i] = wp.vec3(xi[0], xi[1], zc + lam * zr)
    v[i] = wp.vec3(vi[0], vi[1], lam_dot * zr)


@wp.kernel
def constrain_axial_acceleration(
    idx: wp.array(dtype=wp.int32),
    z_rel: wp.array(dtype=float),
    lam_ddot: float,
    # in and out
    acc: wp.array(dtype=wp.vec3),
):
    """The axial acceleration of the driven particles idx is the prescribed one, lam_ddot z_rel [m/s^2]."""
    t = wp.tid()
    i = idx[t]
    a = acc[i]
    acc[i] = wp.vec3(a[0], a[1], lam_ddot * z_rel[t])


def moduli(E: float, nu: float) -> dict:
    """Bulk, shear and P-wave moduli from Young's modulus and Poisson's ratio [Pa]."""
    K = E / (3.0 * (1.0 - 2.0 * nu))
    G = E / (2.0 * (1.0 + nu))
    return {"K": K, "G": G, "M": K + 4.0 * G / 3.0}


def ramped_strain(t: float, rate: float, ramp: float) -> tuple[float, float, float]:
    """Axial strain eps(t), its rate and its second derivative for a (1 - cos) ramp of the rate over ``ramp``
    [s], then a constant rate."""
    if ramp <= 0.0 or t >= ramp:
        eps0 = 0.5 * rate * ramp if ramp > 0.0 else 0.0
        return eps0 + rate * (t - ramp if ramp > 0.0 else t), rate, 0.0
    s = math.pi * t / ramp
    return (0.5 * rate * (t - ramp / math.pi * math.sin(s)), 0.5 * rate * (1.0 - math.cos(s)),
            0.5 * rate * math.pi / ramp * math.sin(s))


def time_for_strain(eps: float, rate: float, ramp: float) -> float:
    """Time at which ramped_strain reaches eps [s]."""
    e_ramp = 0.5 * rate * ramp
    if eps >= e_ramp:
        return ramp + (eps - e_ramp) / rate
    lo, hi = 0.0, ramp
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ramped_strain(mid, rate, ramp)[0] < eps else (lo, mid)
    return hi


def _bar_model(wg, p: dict, material, grip_material, keep, zones):
    """The model of the bar of :class:`AxialBar`: the cubic lattice of ``width_cells`` x ``width_cells`` x
    (``length_cells`` + 2 ``grip_layers``) points of spacing ``dx`` [m] at (i + 1/2) dx (filtered by ``keep``),
    one body of the specimen ``material``, with the grip and zone materials added for per-particle assignment;
    no gravity, no fluid. Raises InputError for a zone material of another density. Returns (model, grip
    material index, zone material indices)."""
    dx = p["dx"]
    nx, nz, ng = int(p["width_cells"]), int(p["length_cells"]), int(p["grip_layers"])
    ntot = nz + 2 * ng
    ax = (np.arange(nx) + 0.5) * dx
    az = (np.arange(ntot) + 0.5) * dx
    pts = np.stack(np.meshgrid(ax, ax, az, indexing="ij"), -1).reshape(-1, 3)
    if keep is not None:
        pts = pts[keep(pts)]
    b = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], gravity=(0.0, 0.0, 0.0))
    m_spec = b.add_solid_material(material)
    m_grip = b.add_solid_material(grip_material)
    m_zones = [b.add_solid_material(zm) for zm, _ in zones]
    for zm, _ in zones:
        if zm.density != material.density:
            raise wg.InputError("a zone material must have the specimen's density (particle masses are set by it)")
    # one body: pairs of different bodies act only through contact. The contact stiffness is irrelevant
    # for one body; it is set low so that its time step (0.2 sqrt(m / k)) does not limit dt.
    b.add_solid_particles(pts, m_spec)
    b.set_contact(wg.ContactParams(stiffness=1.0e-6))
    model = b.finalize(device_of(p))
    assert model.fluid_count == 0  # particle index = solid index in AxialBar
    return model, m_grip, m_zones


class AxialBar:
    """A square bar along z with driven end grips (see the module docstring) and its measurements.

    Args:
        wg: the warpgut package.
        p: the case parameters (dx, smoothing_ratio, cfl, device, width_cells, length_cells, grip_layers).
        material: SolidMaterial of the specimen; grip_material: the (elastic) one of the grips.
        keep: optional function of the lattice points [n, 3] returning a boolean mask (False removes a point).
        sign: +1 pulls (tension), -1 pushes (compression).
        drive: "grips" (only the end slabs driven) or "axial" (every particle's axial motion driven).
        zones: (SolidMaterial, function of the initial positions returning a mask) pairs: specimen particles
            given another material (same density), e.g. a weak cross-section.
    """

    def __init__(self, wg, p: dict, material, grip_material, *, sign: float, keep=None, drive: str = "grips",
                 zones=()):
        dx = p["dx"]
        nx, nz, ng = int(p["width_cells"]), int(p["length_cells"]), int(p["grip_layers"])
        if nx < 3 or nz < 4 or ng < 1:
            raise wg.InputError("the bar needs width_cells >= 3, length_cells >= 4 and grip_layers >= 1")
        ntot = nz + 2 * ng
        model, m_grip, m_zones = _bar_model(wg, p, material, grip_material, keep, zones)
        x0 = model.particle_q0
        ijk = np.round(x0 / dx - 0.5).astype(np.int64)  # lattice indices of the initial positions
        z0 = x0[:, 2]
        self.model, self.dx, self.sign, self.x0 = model, dx, float(sign), x0
        self.zc = 0.5 * ntot * dx
        self.length0, self.width = nz * dx, nx * dx
        self.grip = (ijk[:, 2] < ng) | (ijk[:, 2] >= ng + nz)
        self.spec = ~self.grip
        if drive not in ("grips", "axial"):
            raise wg.InputError(f"drive must be 'grips' or 'axial', got {drive!r}")
        # per-particle materials (one body can only be built with one): the zones, then the grips
        mats = model.particle_material.numpy()
        for mid_, (_, mask) in zip(m_zones, zones):
            mats[np.asarray(mask(x0), bool) & ~self.grip] = mid_
        if drive == "grips":
            mats[self.grip] = m_grip
        model.particle_material.assign(mats)
        self.material_ids = mats
        self.drive_mode = drive
        # measured region: the middle half of the gauge length, without the outer lateral layer (whose
        # truncated kernel support under-reads the strain rate, see docs/validation.md, yield)
        self.middle = np.abs(z0 - self.zc) <= 0.25 * nz * dx + 1e-9 * dx
        lateral = ijk[:, :2]
        self.core = np.all((lateral >= 1) & (lateral <= nx - 2), axis=1)
        self.gauge = self.middle & self.core
        self.sim = wg.Simulation(model, **sim_options(p))
        idx = np.flatnonzero(self.grip if drive == "grips" else np.ones(len(x0), bool)).astype(np.int32)
        self._idx = wp.array(idx, dtype=wp.int32, device=model.device)
        self._zrel = wp.array(z0[idx] - self.zc, dtype=float, device=model.device)
        self.rho0 = material.density
        self.K = material.bulk_modulus
        self.volume = dx**3
        # The driven particles' axial acceleration is replaced by the prescribed one inside every rate evaluation
        # (after_rates, a SolverWCSPH rate hook), so that the prescribed motion also holds at the predictor's
        # half step: overwriting x and v only after each step leaves v(t + dt/2) = v + dt/2 a with the stress
        # divergence a, which let the driven ends relax (docs/validation.md, yield).
        self._lam_ddot = 0.0
        self.sim.solver.rate_hooks.append(self)

    def after_rates(self, solver, x, v, acc, drho) -> None:
        """SolverWCSPH rate hook: the driven particles' axial acceleration set to the prescribed one."""
        wp.launch(constrain_axial_acceleration, dim=len(self._idx), inputs=[self._idx, self._zrel, self._lam_ddot],
                  outputs=[acc], device=self.model.device)

    def drive(self, eps: float, eps_dot: float) -> None:
        """Impose the grip motion for axial true strain sign * eps (tension positive) and its rate."""
        lam = math.exp(self.sign * eps)
        wp.launch(drive_axial, dim=len(self._idx),
                  inputs=[self._idx, self._zrel, self.zc, lam, self.sign * eps_dot * lam],
                  outputs=[self.sim.state.particle_x, self.sim.state.particle_v], device=self.model.device)

    def step(self, rate: float, ramp: float) -> None:
        """One solver step under the prescribed axial strain history, then the exact z and v_z of the driven
        particles (removing the round-off drift of the integrator)."""
        eps, eps_dot, eps_ddot = ramped_strain(self.sim.time, rate, ramp)
        self._lam_ddot = self.sign * (eps_ddot + self.sign * eps_dot**2) * math.exp(self.sign * eps)
        self.sim.step()
        eps, eps_dot, _ = ramped_strain(self.sim.time, rate, ramp)
        self.drive(eps, eps_dot)

    def hold(self, eps: float) -> None:
        """One solver step with the driven particles held at the strain eps."""
        self._lam_ddot = 0.0
        self.sim.step()
        self.drive(eps, 0.0)

    def sample(self) -> dict:
        """Axial stress and true strain of the gauge (middle half of the length, without the outer lateral
        layer), the section-mean axial stress there (all particles: force / area), and the kinetic energy of
        the specimen about the driven axial field [J]."""
        st = self.sim.state
        x = st.particle_x.numpy()
        v = st.particle_v.numpy()
        rho = st.particle_rho.numpy()
        S = st.solid_stress.numpy()
        P = self.K * (rho / self.rho0 - 1.0)
        g = self.gauge
        szz = -P + S[:, 2, 2]
        slope = np.polyfit(self.x0[g, 2] - self.zc, x[g, 2] - self.zc, 1)[0]
        gr = self.grip
        rate = (v[gr, 2] @ (x[gr, 2] - self.zc)) / max(float(np.sum((x[gr, 2] - self.zc) ** 2)), 1e-300)
        dv = v.copy()
        dv[:, 2] -= rate * (x[:, 2] - self.zc)
        ke = 0.5 * self.rho0 * self.volume * float(np.sum(dv[self.spec] ** 2))
        return {
            "t": self.sim.time,
            "strain": float(math.log(slope)),
            "stress": float(np.mean(szz[g])),
            "stress_std": float(np.std(szz[g])),
            "section_stress": float(np.mean(szz[self.middle])),
            "lateral_stress": float(np.mean(-P[g] + 0.5 * (S[g, 0, 0] + S[g, 1, 1]))),
            "kinetic_energy": ke,
            "szz": szz,
            "S": S,
            "P": P,
        }


def linear_fit(x, y):
    """Slope, intercept and rms residual of a least-squares line."""
    x, y = np.asarray(x), np.asarray(y)
    if len(x) < 3:
        return float("nan"), float("nan"), float("nan")
    a, b = np.polyfit(x, y, 1)
    return float(a), float(b), float(np.sqrt(np.mean((y - (a * x + b)) ** 2)))


def common_bar_params(dx: float, width: int, length: int) -> list[Param]:
    return [
        Param("dx", dx, "initial particle spacing", "m"),
        Param("width_cells", width, "particles across the square section"),
        Param("length_cells", length, "particles along the gauge between the grips"),
        Param("grip_layers", 4, "grip (end slab) layers at each end"),
        Param("smoothing_ratio", 1.3, "h / dx"),
        Param("cfl", 1.0, "factor on the eq-4 time step"),
        *step_params(),
        Param("sample_every", 4, "steps between measurements"),
        Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
    ]


# ------------------------------------------------------------------------------------------------------------
# the case
# ------------------------------------------------------------------------------------------------------------

PARAMS = [
    Param("youngs_modulus", 5.0e4, "Young's modulus E (K = E / (3 (1 - 2 nu)))", "Pa"),
    Param("poisson_ratio", 0.3, "Poisson's ratio nu"),
    Param("density", 1000.0, "density rho0", "kg/m^3"),
    Param("yield_stress", 250.0, "initial von Mises yield stress sigma_y", "Pa"),
    Param("hardening", 1.25e4, "linear hardening modulus H (d sigma_y / d eps_p)", "Pa"),
    Param("strain_rate", 0.1, "axial compressive true strain rate after the ramp", "1/s"),
    Param("ramp_time", 0.02, "duration of the smooth (1 - cos) start of the loading rate", "s"),
    Param("max_strain", 0.02, "axial compressive true strain at the end of the run"),
    Param("tensile_correction", 0.3, "Gray et al. artificial-stress coefficient (0 = off)", positive=False),
    Param("av_alpha", 1.0, "linear artificial-viscosity coefficient", positive=False),
    Param("av_beta", 1.0, "quadratic artificial-viscosity coefficient", positive=False),
    *common_bar_params(1.0e-3, 8, 18),
    Param("drive", "axial", "axial: every particle's axial motion is the homogeneous compression, lateral motion "
          "free; grips: only the end slabs are driven", choices=("axial", "grips")),
    Param("post_yield_start", 0.3, "post-yield fit starts this fraction of the way from yield to the peak stress"),
    Param("below_yield_fraction", 0.98, "plastic strain must be exactly 0 while the gauge stress is below this "
          "fraction of the yield stress (loading branch)"),
]


def _compress(bar: AxialBar, p: dict, t_end: float):
    """Compress the bar to ``t_end`` [s] (``strain_rate`` after the smooth start over ``ramp_time``), sampling
    every ``sample_every`` steps.

    Returns (rows, first_yield, max_ep_below): per sample (t [s], gauge strain, gauge stress [Pa] (compression
    positive), its spread [Pa], the lateral stress [Pa], the kinetic energy [J], the largest plastic strain,
    the gauge's mean plastic strain, the section-mean stress [Pa]); the first sample with plastic strain (stress
    over the yield stress, strain, time [s], particles yielded; None if none); the largest plastic strain while
    the gauge stress is below ``below_yield_fraction`` of the yield stress on the loading branch."""
    sy, rate, ramp = p["yield_stress"], p["strain_rate"], p["ramp_time"]
    below = p["below_yield_fraction"] * sy
    rows = []
    first_yield = None
    max_ep_below = 0.0
    loading_below = True  # on the loading branch, before the gauge stress first reaches `below`
    while bar.sim.time < t_end - 1e-12:
        for _ in range(int(p["sample_every"])):
            bar.step(rate, ramp)
        s = bar.sample()
        ep = bar.sim.state.solid_plastic_strain.numpy()
        s_abs = -s["stress"]
        ep_max = float(np.max(ep))  # every particle, grips and end layers included
        loading_below = loading_below and s_abs < below
        if loading_below:
            max_ep_below = max(max_ep_below, ep_max)
        if first_yield is None and ep_max > 0.0:
            first_yield = {"stress_ratio": s_abs / sy, "strain": -s["strain"], "time": s["t"],
                           "particles_yielded": int(np.count_nonzero(ep > 0.0))}
        rows.append((s["t"], -s["strain"], s_abs, s["stress_std"], s["lateral_stress"], s["kinetic_energy"], ep_max,
                     float(np.mean(ep[bar.gauge])), -s["section_stress"]))
    return rows, first_yield, max_ep_below


def _slope_fits(p: dict, a: np.ndarray) -> dict:
    """The stress-strain slopes [Pa] of the samples ``a`` [n, 9] (the rows of :func:`_compress`) on the loading
    branch (up to the largest gauge strain): before yield (after the ramp, 0.2 to 0.8 of the yield stress) and,
    when ``max_strain`` goes well past the yield strain (``reached``), after it (from ``post_yield_start`` of the
    way from yield to the peak stress, with plastic strain in the gauge; NaN otherwise), of the gauge stress
    (with the rms residuals [Pa]) and of the section-mean stress; the sample masks and the peak's index."""
    t, eps, sig, _, _, _, _, epmid, sec = a.T
    E, sy = p["youngs_modulus"], p["yield_stress"]
    # the loading branch: up to the largest gauge strain (the gauge would unload if the strain localised elsewhere)
    peak = int(np.argmax(eps))
    load = np.arange(len(t)) <= peak
    after_ramp = t >= p["ramp_time"]
    pre = load & after_ramp & (sig >= 0.2 * sy) & (sig <= 0.8 * sy)
    E_meas, _, res_pre = linear_fit(eps[pre], sig[pre])
    E_sec = linear_fit(eps[pre], sec[pre])[0]
    s_peak = float(sig[peak])
    # the post-yield slope is checked when the run goes well past the yield strain
    reached = p["max_strain"] > 1.5 * sy / E
    Et_meas = res_post = Et_sec = math.nan
    post = np.zeros(len(t), bool)
    if reached:
        s_lo = sy + p["post_yield_start"] * (s_peak - sy)
        post = load & (sig >= s_lo) & (epmid > 0.0)
        Et_meas, _, res_post = linear_fit(eps[post], sig[post])
        Et_sec = linear_fit(eps[post], sec[post])[0]
    return {"peak": peak, "after_ramp": after_ramp, "pre": pre, "post": post, "reached": reached, "E": E_meas,
            "res_pre": res_pre, "E_sec": E_sec, "Et": Et_meas, "res_post": res_post, "Et_sec": Et_sec}


def _measured(a: np.ndarray, fit: dict, first_yield: dict | None, max_ep_below: float, ke_ratio: float) -> dict:
    """The case's measurements from the samples ``a`` [n, 9] (the rows of :func:`_compress`), the slopes ``fit``
    of :func:`_slope_fits`, the first yield, the largest plastic strain below yield and the largest kinetic to
    strain energy ratio ``ke_ratio``: slopes [Pa], peak and end values, fit residuals and a 40-point curve."""
    t, eps, sig, sig_std, lat, _, epmax, epmid, _ = a.T
    peak = fit["peak"]
    curve_idx = np.linspace(0, len(t) - 1, min(len(t), 40)).astype(int)
    return {
        "pre_yield_slope_Pa": fit["E"],
        "post_yield_slope_Pa": fit["Et"],
        "max_plastic_strain_below_yield": max_ep_below,
        "first_yield": first_yield,
        "peak_strain": float(eps[peak]),
        "peak_stress_Pa": float(sig[peak]),
        "end_strain": float(eps[-1]),
        "end_stress_Pa": float(sig[-1]),
        "end_mean_plastic_strain": float(epmid[-1]),
        "end_max_plastic_strain": float(epmax[-1]),
        "end_lateral_stress_Pa": float(lat[-1]),
        "max_stress_spread_std_Pa": float(np.max(sig_std)),
        "section_slopes_Pa": {"pre_yield": fit["E_sec"], "post_yield": fit["Et_sec"]},
        "fit_residual_rms_Pa": {"pre_yield": fit["res_pre"], "post_yield": fit["res_post"]},
        "max_kinetic_to_strain_energy": ke_ratio,
        "fit_points": {"pre_yield": int(np.count_nonzero(fit["pre"])),
                       "post_yield": int(np.count_nonzero(fit["post"]))},
        "curve": {"strain": eps[curve_idx].tolist(), "stress_Pa": sig[curve_idx].tolist()},
    }


@register("yield", "uniaxial compression of an elastic-plastic bar: post-yield slope E H / (E + H), no plastic "
          "strain below yield", PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg

    E, nu, rho0, sy, H = p["youngs_modulus"], p["poisson_ratio"], p["density"], p["yield_stress"], p["hardening"]
    if not nu < 0.5:
        raise wg.InputError(f"yield: --poisson-ratio must be below 0.5, got {nu}")
    mod = moduli(E, nu)
    common = dict(density=rho0, bulk_modulus=mod["K"], poisson_ratio=nu, tensile_correction=p["tensile_correction"],
                  av_alpha=p["av_alpha"], av_beta=p["av_beta"])
    mat = wg.SolidMaterial(kind="plastic", yield_stress=sy, hardening=H, name="specimen", **common)
    grip = wg.SolidMaterial(kind="elastic", name="grip", **common)
    t0 = time.perf_counter()
    bar = AxialBar(wg, p, mat, grip, sign=-1.0, drive=p["drive"])
    t_end = time_for_strain(p["max_strain"], p["strain_rate"], p["ramp_time"])
    rows, first_yield, max_ep_below = _compress(bar, p, t_end)
    run_seconds = time.perf_counter() - t0
    a = np.array(rows)
    fit = _slope_fits(p, a)
    eps, sig = a[:, 1], a[:, 2]
    Et_ref = E * H / (E + H)
    tol = 0.05
    E_meas = fit["E"]
    err_pre = abs(E_meas - E) / E if math.isfinite(E_meas) else math.inf
    error = {"pre_yield_slope": err_pre, "max_plastic_strain_below_yield": max_ep_below}
    tolerance = {"pre_yield_slope": tol, "max_plastic_strain_below_yield": 0.0}
    if fit["reached"]:
        Et_meas = fit["Et"]
        error["post_yield_slope"] = abs(Et_meas - Et_ref) / Et_ref if math.isfinite(Et_meas) else math.inf
        tolerance["post_yield_slope"] = tol
    # quasi-static check: kinetic energy (about the driven axial field) over the strain energy sigma^2 / (2E) V
    after_ramp, ke = fit["after_ramp"], a[:, 5]
    w = sig**2 / (2.0 * E) * int(np.count_nonzero(bar.spec)) * bar.volume
    ke_ratio = float(np.max(ke[after_ramp] / np.maximum(w[after_ramp], 1e-300))) if np.any(after_ramp) else math.nan
    passed = bool(all(error[k] <= tolerance[k] for k in error))
    eps_peak = float(eps[fit["peak"]])
    return {
        "measured": _measured(a, fit, first_yield, max_ep_below, ke_ratio),
        "reference": {"pre_yield_slope_Pa": E, "post_yield_slope_Pa": Et_ref, "yield_stress_Pa": sy,
                      "yield_strain": sy / E, "max_plastic_strain_below_yield": 0.0,
                      "peak_stress_Pa": sy + Et_ref * (eps_peak - sy / E) if eps_peak > sy / E else E * eps_peak},
        "error": error,
        "tolerance": tolerance,
        "passed": passed,
        "steps": bar.sim.steps,
        "dt": bar.sim.dt,
        "particles": bar.model.particle_count,
        "run_seconds": run_seconds,
    }
