"""An elastic-brittle bar pulled apart at a constant rate (Benz-Asphaug damage, paper eq 17-19; REFERENCE §5).

Setup: the square bar of :mod:`warpgut.validate.yield_block` (``AxialBar``), in tension, driven by its end grips
only: the grips' axial motion is prescribed (homogeneous stretch about the centre, a smooth start of the rate),
their lateral motion and the whole gauge are left to the solver, and the grips are elastic (same E and nu) so
that they cannot break. Without gravity or fluid.

Reference: in uniaxial stress sigma_zz = E eps and the effective strain of eq 19 is eps_eff = sigma_max /
(K + 4G/3) = E eps / M, so damage may start only once the axial strain exceeds eps_on = TS M / E; below it
there is no damage at all. Above it eq 17 grows D^(1/3) at (m + 3)/3 alpha^(1/3) eps^(m/3) (alpha of eq 18)
and the bar must break into two fragments (analysis.fragments with the damage: particles with D >= 1 are
debris).

Measured: the gauge strain and effective strain at the first damage (vs eps_on and TS); the damage history of
the first particle to damage against eq 17 integrated over its own effective strain history; the fragments at
the end of the pull.
"""

from __future__ import annotations

import math
import time

import numpy as np

from warpgut.validate.base import Param, register
from warpgut.validate.yield_block import AxialBar, common_bar_params, moduli, ramped_strain, time_for_strain

ONSET_TOLERANCE = 0.05
"""Largest relative difference between the gauge strain at the first damage and TS M / E (without a notch)."""

PARAMS = [
    Param("youngs_modulus", 2.0e4, "Young's modulus E (K = E / (3 (1 - 2 nu)))", "Pa"),
    Param("poisson_ratio", 0.3, "Poisson's ratio nu"),
    Param("density", 1000.0, "density rho0", "kg/m^3"),
    Param("threshold_strain", 0.005, "threshold strain TS of damage growth (eq 17-19)"),
    Param("weibull_modulus", 6.0, "Weibull modulus m"),
    Param("flaw_density", 0.0, "flaw density k (0: the material default 1 / ((0.6 mm)^3 TS^m))", "1/m^3",
          positive=False),
    Param("crack_speed", 0.0, "crack growth speed C_g (0: the material default 0.4 sqrt((K + 4G/3) / rho0))", "m/s",
          positive=False),
    Param("strain_rate", 0.1, "axial true strain rate of the pull after the ramp", "1/s"),
    Param("ramp_time", 0.02, "duration of the smooth (1 - cos) start of the pulling rate", "s"),
    Param("stretch", 1.5, "final imposed strain as a multiple of the damage-onset strain TS M / E"),
    Param("hold_time", 0.0, "time the ends are held still after the pull, before counting fragments", "s",
          positive=False),
    Param("weak_threshold_ratio", 0.85, "threshold strain of a weak cross-section at mid-length, as a fraction of TS "
          "(1: a uniform bar)"),
    Param("weak_layers", 1, "length of the weak cross-section in particle layers"),
    Param("notch_depth", 0, "depth in particle layers of a groove around the bar at mid-length (0: none)",
          positive=False),
    Param("notch_length", 1, "length of the groove in particle layers"),
    Param("tensile_correction", 0.3, "Gray et al. artificial-stress coefficient (0 = off)", positive=False),
    Param("av_alpha", 1.0, "linear artificial-viscosity coefficient", positive=False),
    Param("av_beta", 1.0, "quadratic artificial-viscosity coefficient", positive=False),
    *common_bar_params(1.0e-3, 8, 24),
    Param("density_tolerance", 0.9, "the health check's largest |rho / rho0 - 1| (debris of the crack expands)"),
    Param("bond_distance", 1.5, "fragment bond length in units of dx (analysis.fragments)"),
]


def eq17_rate(eps: np.ndarray, m: float, alpha13: float, ts: float) -> np.ndarray:
    """dD^(1/3)/dt of eq 17 [1/s]: (m + 3)/3 alpha^(1/3) eps^(m/3) where eps > TS, else 0."""
    eps = np.asarray(eps, dtype=np.float64)
    return np.where(eps > ts, (m + 3.0) / 3.0 * alpha13 * np.maximum(eps, 0.0) ** (m / 3.0), 0.0)


def eq18_alpha13(crack_speed: float, flaw_density: float, m: float) -> float:
    """alpha^(1/3) of eq 18, alpha = 8 pi C_g^3 k / ((m + 1)(m + 2)(m + 3))."""
    return (8.0 * math.pi * crack_speed**3 * flaw_density / ((m + 1.0) * (m + 2.0) * (m + 3.0))) ** (1.0 / 3.0)


def effective_strain(S: np.ndarray, P: np.ndarray, M: float) -> np.ndarray:
    """eps = sigma_max / (K + 4G/3) of eq 19 from the undamaged stress S - P I [-]."""
    sig = S - P[:, None, None] * np.eye(3)[None]
    return np.linalg.eigvalsh(0.5 * (sig + np.transpose(sig, (0, 2, 1))))[:, -1] / M


def _near_middle(pts: np.ndarray, layers: int, dx: float, n_layers: int) -> np.ndarray:
    """Mask [n] of the lattice points ``pts`` [n, 3] m in the ``layers`` particle layers nearest to mid-length of
    a bar of ``n_layers`` layers of spacing ``dx`` [m] along z (ties go to the lower layer)."""
    k = np.round(pts[:, 2] / dx - 0.5).astype(int)
    order = sorted(range(n_layers), key=lambda j: (abs(j - 0.5 * (n_layers - 1)), j))
    return np.isin(k, order[: int(layers)])


def _specimen_materials(wg, p: dict, mod: dict):
    """The specimen's brittle material, the grips' elastic one (same E and nu) and the keyword arguments of the
    brittle material (for a weak section of the same kind), from the case parameters ``p`` and the moduli
    ``mod`` of :func:`moduli`. Raises InputError for a weak-section threshold ratio above 1."""
    rho0, nu, m = p["density"], p["poisson_ratio"], p["weibull_modulus"]
    common = dict(density=rho0, bulk_modulus=mod["K"], poisson_ratio=nu, tensile_correction=p["tensile_correction"],
                  av_alpha=p["av_alpha"], av_beta=p["av_beta"])
    brittle = dict(kind="brittle", weibull_modulus=m, flaw_density=p["flaw_density"] or None,
                   crack_speed=p["crack_speed"] or None, **common)
    ratio = p["weak_threshold_ratio"]
    if ratio > 1.0:
        raise wg.InputError(f"brittle-bar: --weak-threshold-ratio must lie in (0, 1], got {ratio}")
    mat = wg.SolidMaterial(threshold_strain=p["threshold_strain"], name="specimen", **brittle)
    grip = wg.SolidMaterial(kind="elastic", name="grip", **common)
    return mat, grip, brittle


def _notch_and_weak_section(wg, p: dict, mat, brittle: dict):
    """The lattice filter of the notch and the weak-section zone of the case parameters ``p``, for
    :class:`AxialBar`, with the specimen material ``mat`` and its keyword arguments ``brittle``.

    The notch is a groove ``notch_depth`` layers deep and ``notch_length`` long around mid-length; the weak
    section, ``weak_layers`` long at mid-length, has the threshold strain ``weak_threshold_ratio`` TS. Raises
    InputError for a notch that leaves no section. Returns (keep, zones, ts_min): the filter of the lattice points
    (None without a notch), the (material, mask function) zones and the smallest threshold strain in the bar."""
    ts, ratio = p["threshold_strain"], p["weak_threshold_ratio"]
    nx, nz, ng = int(p["width_cells"]), int(p["length_cells"]), int(p["grip_layers"])
    depth, nlen = int(p["notch_depth"]), int(p["notch_length"])
    if 2 * depth > nx - 1:
        raise wg.InputError(f"brittle-bar: a notch {depth} deep leaves no section of a bar {nx} particles wide")
    dx = p["dx"]
    n_layers = nz + 2 * ng

    def keep(pts):
        ijk = np.round(pts / dx - 0.5).astype(int)
        outer = np.any((ijk[:, :2] < depth) | (ijk[:, :2] > nx - 1 - depth), axis=1)
        return ~(_near_middle(pts, nlen, dx, n_layers) & outer)

    zones = []
    ts_min = ts
    if ratio < 1.0:
        # the weak section keeps the specimen's flaw density (the default one depends on TS), so that eq 17 grows
        # damage at the same alpha there
        weak_mat = wg.SolidMaterial(threshold_strain=ratio * ts, name="weak section",
                                    **{**brittle, "flaw_density": mat.effective_flaw_density})
        zones.append((weak_mat, lambda pts: _near_middle(pts, p["weak_layers"], dx, n_layers)))
        ts_min = ratio * ts
    return (keep if depth > 0 else None), zones, ts_min


def _onset(bar: AxialBar, last: dict | None, D: np.ndarray, M: float) -> dict:
    """The first damage: time, gauge strain and effective strain (gauge stress / M, M = K + 4G/3 [Pa]) now and
    at the last sample ``last`` (now if None), the first damaged particle (largest of the damage ``D`` [n]), its
    position [m], the number of damaged particles and whether it lies in the weak section."""
    sim = bar.sim
    st = sim.state
    first = int(np.argmax(D))
    s_prev = last if last is not None else bar.sample()
    s_now = bar.sample()
    return {
        "time": sim.time,
        "gauge_strain": s_now["strain"],
        "gauge_strain_before": s_prev["strain"],
        "gauge_effective_strain": s_now["stress"] / M,
        "gauge_effective_strain_before": s_prev["stress"] / M,
        "first_particle": first,
        "first_particle_position_m": st.particle_x.numpy()[first].tolist(),
        "particles_damaged": int(np.count_nonzero(D > 0.0)),
        "in_weak_section": bool(bar.model.materials[int(bar.material_ids[first])].name == "weak section"),
    }


def _pull(bar: AxialBar, p: dict, t_pull: float, t_end: float, eps_hold: float, M: float):
    """Step the bar: pulled at ``strain_rate`` (after the smooth start over ``ramp_time``) up to ``t_pull`` [s],
    then held at the axial strain ``eps_hold`` up to ``t_end`` [s].

    Returns (onset, track, rows): the first damage (:func:`_onset`, None if none), the history of the first
    damaged particle as (dt [s], eq-19 effective strain, D) per step from the first damage until it is fully
    damaged (None if no damage), and the stress-strain samples up to the first damage, every ``sample_every``
    steps, as (t [s], gauge strain, gauge stress [Pa], largest specimen D, fully damaged specimen particles)."""
    sim, spec, rho0 = bar.sim, bar.spec, p["density"]
    rate, ramp = p["strain_rate"], p["ramp_time"]
    onset = None
    track = None  # history of the first damaged particle: (dt, eps_eff, D)
    rows = []
    last = None
    k = 0
    while sim.time < t_end - 1e-12:
        if sim.time < t_pull - 1e-12:
            bar.step(rate, ramp)
        else:  # hold: the grips stay where the pull left them
            bar.hold(eps_hold)
        k += 1
        st = sim.state
        D = st.solid_damage.numpy()
        if onset is None and float(np.max(D)) > 0.0:
            onset = _onset(bar, last, D, M)
            track = []
        if track is not None and len(track) < 100000 and (not track or track[-1][2] < 1.0):
            i = onset["first_particle"]
            S = st.solid_stress.numpy()[i : i + 1]
            P = bar.K * (st.particle_rho.numpy()[i : i + 1] / rho0 - 1.0)
            track.append((sim.dt, float(effective_strain(S, P, M)[0]), float(D[i])))
        if onset is None and k % int(p["sample_every"]) == 0:  # the stress-strain curve up to the first damage
            last = bar.sample()
            rows.append((sim.time, last["strain"], last["stress"], float(np.max(D[spec])),
                         int(np.count_nonzero(D[spec] >= 1.0))))
    return onset, track, rows


def _eq17_first_particle(bar: AxialBar, onset: dict | None, track: list | None, m: float,
                         alpha13: float) -> dict | None:
    """Eq 17 integrated along the first damaged particle's own effective strain history ``track`` (rows of
    (dt [s], eps_eff, D), see :func:`_pull`; ``onset`` names the particle) with its material's threshold strain,
    the Weibull modulus ``m`` and alpha^(1/3) ``alpha13`` [1/s], against its measured damage: the steps and time
    to full damage of both, the largest difference in D and the first 50 values of the histories. None without
    a track (no damage)."""
    if not track:
        return None
    ts_first = bar.model.materials[int(bar.material_ids[onset["first_particle"]])].threshold_strain
    tr = np.array(track)
    d13 = np.cumsum(tr[:, 0] * eq17_rate(tr[:, 1], m, alpha13, ts_first))
    d_pred = np.minimum(1.0, d13**3)
    steps_pred = int(np.argmax(d_pred >= 1.0)) + 1 if np.any(d_pred >= 1.0) else None
    steps_meas = int(np.argmax(tr[:, 2] >= 1.0)) + 1 if np.any(tr[:, 2] >= 1.0) else None
    return {
        "steps_to_full_damage": steps_meas,
        "steps_to_full_damage_eq17": steps_pred,
        "time_to_full_damage_s": float(np.sum(tr[:steps_meas, 0])) if steps_meas else None,
        "time_to_full_damage_eq17_s": float(np.sum(tr[:steps_pred, 0])) if steps_pred else None,
        "max_damage_difference": float(np.max(np.abs(d_pred - tr[:, 2]))),
        "effective_strain_history": tr[:, 1].tolist()[:50],
        "damage_history": tr[:, 2].tolist()[:50],
    }


def _errors(p: dict, n_frag: int, onset: dict | None, eps_on: float, eq17: dict | None, D: np.ndarray):
    """The case's errors and tolerances: above the onset (``stretch`` > 1) two fragments, the gauge strain at the
    first damage within ONSET_TOLERANCE of ``eps_on`` (without a notch) and the first particle's damage on eq 17;
    below it no damaged particle (damage ``D`` [n]) and one fragment. Returns (error, tolerance) dicts."""
    error, tolerance = {}, {}
    if p["stretch"] > 1.0:
        error["fragments"] = abs(n_frag - 2)
        tolerance["fragments"] = 0
        error["onset_strain"] = abs(onset["gauge_strain"] - eps_on) / eps_on if onset is not None else math.inf
        if int(p["notch_depth"]) == 0:  # a notch concentrates the stress: its onset is earlier than the reference
            tolerance["onset_strain"] = ONSET_TOLERANCE
        if eq17 is not None:
            error["eq17_damage"] = eq17["max_damage_difference"]
            tolerance["eq17_damage"] = 1e-4
    else:
        error["damaged_particles"] = int(np.count_nonzero(D > 0.0))
        tolerance["damaged_particles"] = 0
        error["fragments"] = abs(n_frag - 1)
        tolerance["fragments"] = 0
    return error, tolerance


def _measured(bar: AxialBar, fr, D: np.ndarray, rows: list, onset: dict | None, eq17: dict | None,
              ramp: float) -> dict:
    """The case's measurements at the end of the pull: the fragments ``fr`` (analysis.fragments) and the damage
    ``D`` [n] of the bar's particles, the stress-strain samples ``rows`` up to the first damage (see
    :func:`_pull`; the slope [Pa] fitted after the ramp of ``ramp_time`` ``ramp`` [s]), the first damage
    ``onset`` and the eq 17 check ``eq17`` of its particle."""
    spec = bar.spec
    a = np.array(rows) if rows else np.zeros((0, 5))
    after_ramp = a[:, 0] >= ramp
    E_meas = float(np.polyfit(a[after_ramp, 1], a[after_ramp, 2], 1)[0]) if np.count_nonzero(after_ramp) > 2 else math.nan
    return {
        "fragments": fr.count(0),
        "fragment_particles": [f.count for f in fr.of_body(0)],
        "debris_particles": int(fr.debris[0]),
        "damaged_particles": int(np.count_nonzero(D[spec] > 0.0)),
        "max_damage": float(np.max(D)),
        "max_gauge_strain_before_damage": float(np.max(a[:, 1])) if len(a) else 0.0,
        "slope_before_damage_Pa": E_meas,
        "onset": onset,
        "eq17_first_particle": eq17,
        "curve": {"strain": a[:, 1].tolist()[:: max(1, len(a) // 40)],
                  "stress_Pa": a[:, 2].tolist()[:: max(1, len(a) // 40)]},
    }


@register("brittle-bar", "an elastic-brittle bar pulled at a constant rate: no damage below the threshold strain, "
          "two fragments above it", PARAMS)
def run(p: dict) -> dict:
    import warpgut as wg
    from warpgut.analysis import fragments

    E, nu, ts, m = p["youngs_modulus"], p["poisson_ratio"], p["threshold_strain"], p["weibull_modulus"]
    if not nu < 0.5:
        raise wg.InputError(f"brittle-bar: --poisson-ratio must be below 0.5, got {nu}")
    mod = moduli(E, nu)
    mat, grip, brittle = _specimen_materials(wg, p, mod)
    keep, zones, ts_min = _notch_and_weak_section(wg, p, mat, brittle)
    t0 = time.perf_counter()
    bar = AxialBar(wg, p, mat, grip, sign=1.0, keep=keep, drive="grips", zones=zones)
    M = mod["M"]
    eps_on = ts_min * M / E  # axial strain of the damage onset in uniaxial stress
    rate, ramp = p["strain_rate"], p["ramp_time"]
    t_pull = time_for_strain(p["stretch"] * eps_on, rate, ramp)
    t_end = t_pull + p["hold_time"]
    eps_hold = ramped_strain(t_pull, rate, ramp)[0]
    alpha13 = eq18_alpha13(mat.effective_crack_speed, mat.effective_flaw_density, m)
    sim = bar.sim
    # fully damaged particles carry no tension, so the crack's debris expands freely (continuity density falls
    # as its neighbours leave): the density health check, meant for the weakly compressible fluid, is relaxed
    sim.density_tolerance = p["density_tolerance"]
    onset, track, rows = _pull(bar, p, t_pull, t_end, eps_hold, M)
    run_seconds = time.perf_counter() - t0
    st = sim.state
    D = st.solid_damage.numpy()
    x = st.particle_x.numpy()
    fr = fragments(x, bar.model.particle_body_np, p["dx"], damage=D, bond_distance=p["bond_distance"])
    n_frag = fr.count(0)
    eq17 = _eq17_first_particle(bar, onset, track, m, alpha13)
    t_fail_ts = 3.0 / ((m + 3.0) * alpha13 * ts_min ** (m / 3.0))  # eq 17 at eps = TS, from D = 0 to 1
    measured = _measured(bar, fr, D, rows, onset, eq17, ramp)
    reference = {
        "onset_axial_strain": eps_on,
        "threshold_strain": ts,
        "weakest_threshold_strain": ts_min,
        "slope_before_damage_Pa": E,
        "fragments": 2 if p["stretch"] > 1.0 else 1,
        "damaged_particles_below_threshold": 0,
        "eq17_time_to_full_damage_at_TS_s": t_fail_ts,
        "alpha_cbrt": alpha13,
    }
    error, tolerance = _errors(p, n_frag, onset, eps_on, eq17, D)
    passed = bool(all(error[key] <= tolerance[key] for key in tolerance))
    return {
        "measured": measured,
        "reference": reference,
        "error": error,
        "tolerance": tolerance,
        "passed": passed,
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": bar.model.particle_count,
        "run_seconds": run_seconds,
    }
