"""Contact validation (REFERENCE §5, linear spring-dashpot): a sphere dropped on a plane rebounds with the set
restitution e; a block sliding at v0 on a plane stops after v0^2 / (2 mu g); a block on a slope sticks below the
friction angle (the tangential spring holds it) and slides above it with g (sin theta - mu cos theta)."""

from __future__ import annotations

import math

import numpy as np

from warpgut.validate.base import Param, device_of, register, sim_options, step_params


def _solid_params(stiffness: float):
    return [
        Param("density", 1005.0, "solid density rho0", "kg/m^3"),
        Param("bulk_modulus", 1.0e6, "bulk modulus K (stiff, so that the body moves nearly rigidly)", "Pa"),
        Param("poisson_ratio", 0.3, "Poisson's ratio nu"),
        Param("stiffness", stiffness, "contact normal stiffness k_n per particle pair", "N/m"),
        Param("dx", 1.0e-3, "initial particle spacing", "m"),
        Param("smoothing_ratio", 1.3, "h / dx"),
        Param("cfl", 1.0, "factor on the time step"),
        *step_params(),
        Param("device", "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
    ]


def _com(sim, mass):
    x = sim.state.particle_x.numpy()
    v = sim.state.particle_v.numpy()
    w = mass / mass.sum()
    return (x * w[:, None]).sum(0), (v * w[:, None]).sum(0)


BOUNCE = [
    Param("restitution", 0.6, "coefficient of restitution e (paper: 0.6)"),
    Param("diameter", 12.7e-3, "sphere diameter (the paper's bead)", "m"),
    Param("speed", 0.1, "impact speed", "m/s"),
    *_solid_params(5.0),
]


@register("bounce", "a sphere hitting a plane rebounds with the set restitution", BOUNCE)
def run_bounce(p: dict) -> dict:
    import warpgut as wg

    dx, d, v0, e = p["dx"], p["diameter"], p["speed"], p["restitution"]
    if not 0.0 < e <= 1.0:
        raise wg.InputError(f"bounce: --restitution must lie in (0, 1], got {e}")
    b = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=p["density"], bulk_modulus=p["bulk_modulus"],
                                                poisson_ratio=p["poisson_ratio"], name="sphere"))
    b.add_solid_sphere((0.0, 0.0, 0.5 * d + 0.6 * dx), d, mat, velocity=(0.0, 0.0, -v0))
    n = int(math.ceil(d / dx)) + 8
    b.add_wall(wg.sample_plane((-0.5 * n * dx, -0.5 * n * dx, 0.0), (1, 0, 0), (0, 1, 0), n, n, dx, (0, 0, 1)))
    b.set_contact(wg.ContactParams(stiffness=p["stiffness"], restitution=e, friction=0.0))
    model = b.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))
    mass = model.particle_mass.numpy()
    touched, released, t_contact = False, False, 0.0
    max_contacts = 0.0
    while not released:
        sim.run(steps=10)
        _, v = _com(sim, mass)
        contacts = float(sim.solver.body_contacts[0])
        max_contacts = max(max_contacts, contacts)
        if contacts > 0 and not touched:
            touched, t_contact = True, sim.time
        if touched and contacts == 0 and v[2] > 0:
            released = True
        if sim.time > 1.0:
            raise wg.InstabilityError("bounce: the sphere did not leave the plane within 1 s")
    sim.run(steps=50)  # let the contact's last transients pass
    _, v = _com(sim, mass)
    e_meas = float(v[2] / v0)
    err = abs(e_meas - e) / e
    return {
        "measured": {"restitution": e_meas, "contact_duration_s": sim.time - t_contact,
                     "max_contact_particles": max_contacts},
        "reference": {"restitution": e},
        "error": {"restitution": err},
        "tolerance": {"restitution": 0.05},
        "passed": bool(err <= 0.05),
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }


SLIDE = [
    Param("friction", 0.25, "Coulomb friction coefficient mu (paper: 0.25)"),
    Param("speed", 0.05, "initial sliding speed v0", "m/s"),
    Param("gravity", 9.81, "gravitational acceleration g", "m/s^2"),
    Param("size", 6.0e-3, "edge of the cubic block", "m"),
    Param("restitution", 0.6, "coefficient of restitution e"),
    *_solid_params(5.0),
]


@register("slide", "a block sliding on a plane stops after v0^2 / (2 mu g)", SLIDE)
def run_slide(p: dict) -> dict:
    import warpgut as wg

    dx, a, v0, mu, g = p["dx"], p["size"], p["speed"], p["friction"], p["gravity"]
    if mu <= 0.0:
        raise wg.InputError(f"slide: --friction must be positive for the block to stop, got {mu}")
    b = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"], gravity=(0.0, 0.0, -g))
    mat = b.add_solid_material(wg.SolidMaterial(density=p["density"], bulk_modulus=p["bulk_modulus"],
                                                poisson_ratio=p["poisson_ratio"], name="block"))
    k_tot_guess = p["stiffness"] * (a / dx) ** 2
    sag = p["density"] * a**3 * g / k_tot_guess  # static overlap under the block's weight
    z0 = 0.5 * dx + sag
    b.add_solid_box((0.0, 0.0, z0 - 0.5 * dx), (a, a, z0 - 0.5 * dx + a), mat)
    stop = v0 * v0 / (2.0 * mu * g)
    nx = int(math.ceil((a + stop) / dx)) + 10
    ny = int(math.ceil(a / dx)) + 8
    b.add_wall(wg.sample_plane((-4 * dx, -4 * dx, 0.0), (1, 0, 0), (0, 1, 0), nx, ny, dx, (0, 0, 1)))
    b.set_contact(wg.ContactParams(stiffness=p["stiffness"], restitution=p["restitution"], friction=mu))
    model = b.finalize(device_of(p))
    sim = wg.Simulation(model, **sim_options(p))
    mass = model.particle_mass.numpy()
    # settle on the plane at rest, then launch
    sim.settle(0.05, relaxation_time=0.01)
    x_start, _ = _com(sim, mass)
    v = sim.state.particle_v.numpy()
    v[:, 0] += v0
    sim.state.particle_v.assign(v)
    t0 = sim.time
    t_stop = 4.0 * v0 / (mu * g)
    while True:
        sim.run(steps=20)
        x, vc = _com(sim, mass)
        if vc[0] <= 1.0e-3 * v0 or sim.time - t0 > t_stop:
            break
    dist = float(x[0] - x_start[0])
    err = abs(dist - stop) / stop
    return {
        "measured": {"stopping_distance_m": dist, "stopping_time_s": sim.time - t0},
        "reference": {"stopping_distance_m": stop, "stopping_time_s": v0 / (mu * g)},
        "error": {"stopping_distance": err},
        "tolerance": {"stopping_distance": 0.05},
        "passed": bool(err <= 0.05),
        "steps": sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }


INCLINE = [
    Param("friction", 0.25, "Coulomb friction coefficient mu (paper: 0.25)"),
    Param("stick_angle", 10.0, "slope of the sticking run, below the friction angle atan(mu)", "deg"),
    Param("slide_angle", 20.0, "slope of the sliding run, above the friction angle atan(mu)", "deg"),
    Param("gravity", 9.81, "gravitational acceleration g", "m/s^2"),
    Param("size", 6.0e-3, "edge of the cubic block", "m"),
    Param("restitution", 0.6, "coefficient of restitution e"),
    Param("settle_time", 0.05, "damped settling of the sticking block on the slope before the hold", "s"),
    Param("hold_duration", 0.1, "undamped hold over which the sticking block's creep is measured", "s"),
    Param("slide_duration", 0.1, "duration of the sliding run", "s"),
    Param("fit_start", 0.02, "start of the fit of the sliding speed (after the start transient)", "s"),
    Param("hold_time", 60.0, "time a resting body must hold without creeping one spacing dx (the paper's "
          "60 s run): the creep tolerance is dx / hold_time", "s"),
    *_solid_params(5.0),
]


def _incline_model(p: dict, angle_deg: float, travel: float):
    """A cubic block on a horizontal plane under gravity tilted by angle_deg about y: the block's frame on a
    slope of that angle (downhill = +x). The plane reaches ``travel`` [m] downhill of the block."""
    import warpgut as wg

    dx, a, g = p["dx"], p["size"], p["gravity"]
    th = math.radians(angle_deg)
    b = wg.ModelBuilder(dx, smoothing_ratio=p["smoothing_ratio"],
                        gravity=(g * math.sin(th), 0.0, -g * math.cos(th)))
    mat = b.add_solid_material(wg.SolidMaterial(density=p["density"], bulk_modulus=p["bulk_modulus"],
                                                poisson_ratio=p["poisson_ratio"], name="block"))
    sag = p["density"] * a**3 * g * math.cos(th) / (p["stiffness"] * (a / dx) ** 2)  # static normal overlap
    z0 = 0.5 * dx + sag
    b.add_solid_box((0.0, 0.0, z0 - 0.5 * dx), (a, a, z0 - 0.5 * dx + a), mat)
    nx = int(math.ceil((a + travel) / dx)) + 10
    ny = int(math.ceil(a / dx)) + 8
    b.add_wall(wg.sample_plane((-4 * dx, -4 * dx, 0.0), (1, 0, 0), (0, 1, 0), nx, ny, dx, (0, 0, 1)))
    b.set_contact(wg.ContactParams(stiffness=p["stiffness"], restitution=p["restitution"], friction=p["friction"]))
    return b.finalize(device_of(p))


def _incline_stick(p: dict) -> dict:
    """The sticking run of the incline case (slope ``stick_angle``, below the friction angle): the block settles
    (damped for ``settle_time``), then is held undamped to ``hold_duration`` [s], its downhill centre of mass
    sampled every 10 steps.

    Returns a dict: the creep speed [m/s] (a line fitted over the hold) and its tolerance dx / ``hold_time``, the
    mean tangential spring displacement of the wall contacts [m] against M g sin theta / (k_t N) and its relative
    error, the contact count N, the creep of the regularised Coulomb dashpot [m/s], the contact-history
    overflow, the steps run and the particle masses [kg] (``mass``)."""
    import warpgut as wg

    g, dx = p["gravity"], p["dx"]
    th_s = math.radians(p["stick_angle"])
    model = _incline_model(p, p["stick_angle"], 4.0 * dx)
    sim = wg.Simulation(model, **sim_options(p))
    mass = model.particle_mass.numpy()
    sim.settle(p["settle_time"], relaxation_time=0.2 * p["settle_time"])
    ts, xs = [], []
    while sim.time < p["hold_duration"]:
        x, _ = _com(sim, mass)
        ts.append(sim.time)
        xs.append(x[0])
        sim.run(steps=10)
    creep = abs(float(np.polyfit(np.array(ts), np.array(xs), 1)[0]))
    creep_allowed = dx / p["hold_time"]
    partner = sim.state.contact_partner.numpy()[0]
    xi_wall = sim.state.contact_xi.numpy()[0][partner == -2]
    k_t = model.contact.effective_tangential_stiffness
    n_contacts = float(sim.solver.body_contacts[0])
    m_body = float(mass.sum())
    xi_ref = m_body * g * math.sin(th_s) / (k_t * n_contacts)
    xi_meas = float(xi_wall[:, 0].mean()) if len(xi_wall) else 0.0
    xi_err = abs(xi_meas - xi_ref) / xi_ref
    creep_regularised = m_body * g * math.sin(th_s) / (n_contacts * 0.5 * float(mass.min()) / sim.dt)
    return {"creep": creep, "creep_allowed": creep_allowed, "xi_meas": xi_meas, "xi_ref": xi_ref, "xi_err": xi_err,
            "n_contacts": n_contacts, "creep_regularised": creep_regularised,
            "overflow": sim.solver.contact_history_overflow, "steps": sim.steps, "mass": mass}


def _incline_slide(p: dict, mass: np.ndarray):
    """The sliding run of the incline case (slope ``slide_angle``, above the friction angle): the block starts at
    rest and slides for ``slide_duration`` [s], its downhill centre-of-mass speed (with the particle masses
    ``mass`` [kg]) sampled every 10 steps. Returns (the acceleration [m/s^2] fitted from ``fit_start``, the
    reference g (sin theta - mu cos theta) [m/s^2], the simulation, the model)."""
    import warpgut as wg

    mu, g, dx = p["friction"], p["gravity"], p["dx"]
    th_d = math.radians(p["slide_angle"])
    a_ref = g * (math.sin(th_d) - mu * math.cos(th_d))
    travel = 0.5 * a_ref * p["slide_duration"] ** 2
    model = _incline_model(p, p["slide_angle"], travel + 4.0 * dx)
    sim = wg.Simulation(model, **sim_options(p))
    ts, vs = [], []
    while sim.time < p["slide_duration"]:
        sim.run(steps=10)
        _, v = _com(sim, mass)
        ts.append(sim.time)
        vs.append(v[0])
    ts, vs = np.array(ts), np.array(vs)
    sel = ts >= p["fit_start"]
    acc = float(np.polyfit(ts[sel], vs[sel], 1)[0])
    return acc, a_ref, sim, model


@register("incline", "a block on a slope sticks below the friction angle (tangential spring) and slides above it "
          "with g (sin theta - mu cos theta)", INCLINE)
def run_incline(p: dict) -> dict:
    """Two runs of the Cundall-Strack tangential spring (kernels/contact.py).

    Stick (tan theta < mu): the block settles on the slope (damped for settle_time), then is held undamped for
    hold_duration. Measured: the creep speed (slope of a line fitted to the downhill centre of mass over the
    hold) and the mean tangential spring displacement of the wall contacts. References: the creep tolerance is
    dx / hold_time (a body may creep less than one spacing over the paper's 60 s); in static equilibrium the
    springs carry the downhill weight, sum_s W_s k_t xi_s = M g sin theta, so the mean displacement is
    M g sin theta / (k_t N) with N = sum_s W_s the body's contact count (exact for a rigid block, whose wall
    contacts all displace alike). For comparison, the regularised Coulomb of before (a tangential dashpot
    c_t = 0.5 m / dt, no spring) creeps at M g sin theta / (N c_t).

    Slide (tan theta > mu): the block starts at rest on the slope. Measured: the downhill acceleration, the
    slope of a line fitted to the centre-of-mass speed from fit_start to slide_duration. Reference
    g (sin theta - mu cos theta).
    """
    import warpgut as wg

    mu = p["friction"]
    th_s, th_d = math.radians(p["stick_angle"]), math.radians(p["slide_angle"])
    if not math.tan(th_s) < mu:
        raise wg.InputError(f"incline: --stick-angle must lie below the friction angle atan(mu) = "
                            f"{math.degrees(math.atan(mu)):.4g} deg, got {p['stick_angle']}")
    if not (mu < math.tan(th_d) and p["slide_angle"] < 90.0):
        raise wg.InputError(f"incline: --slide-angle must lie between the friction angle "
                            f"{math.degrees(math.atan(mu)):.4g} deg and 90 deg, got {p['slide_angle']}")
    if not p["fit_start"] < p["slide_duration"]:
        raise wg.InputError("incline: --fit-start must be shorter than --slide-duration")

    stick = _incline_stick(p)
    creep, creep_allowed, xi_meas = stick["creep"], stick["creep_allowed"], stick["xi_meas"]
    acc, a_ref, sim, model = _incline_slide(p, stick["mass"])  # the stick model's masses (the same block)
    acc_err = abs(acc - a_ref) / a_ref
    overflow = stick["overflow"] + sim.solver.contact_history_overflow

    errors = {"creep_speed": creep / creep_allowed, "spring_displacement": stick["xi_err"], "acceleration": acc_err}
    tol = {"creep_speed": 1.0, "spring_displacement": 0.05, "acceleration": 0.05}
    return {
        "measured": {"creep_speed_m_s": creep, "spring_displacement_m": xi_meas, "wall_contacts": stick["n_contacts"],
                     "acceleration_m_s2": acc, "history_overflow": overflow},
        "reference": {"creep_speed_max_m_s": creep_allowed, "spring_displacement_m": stick["xi_ref"],
                      "acceleration_m_s2": a_ref, "regularised_coulomb_creep_m_s": stick["creep_regularised"]},
        "error": errors,
        "tolerance": tol,
        "passed": bool(all(errors[k] <= tol[k] for k in tol) and overflow == 0),
        "steps": stick["steps"] + sim.steps,
        "dt": sim.dt,
        "particles": model.particle_count,
    }
