"""The Bonet & Lok (1999) kernel-gradient correction of the solid (kernels/solid.py, bonet_lok1999_correction):
exact rates of a linear velocity field at every particle of a block, faces and corners included; equal and
opposite pair forces; and, through the linearised SPH plate, the cantilever period within 5 % of thin-plate
theory at H / dx = 16 for three geometries (the GPU runs of the simulation itself are in docs/validation.md)."""

import numpy as np
import pytest
import warp as wp

import warpgut as wg
from warpgut.validate import CASES, plate

A = np.array([[0.3, -0.2, 0.1], [0.5, -0.1, 0.25], [-0.15, 0.4, 0.2]])  # velocity gradient [1/s]


def _block_rates(device, correction: bool, velocity_of=lambda x: x @ A.T, stress=None):
    dx = 1.0e-3
    b = wg.ModelBuilder(dx, smoothing_ratio=1.3, gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=1000.0, bulk_modulus=1.0e5, poisson_ratio=0.3,
                                                tensile_correction=0.0, av_alpha=0.0, av_beta=0.0,
                                                gradient_correction=correction))
    ax = (np.arange(6) + 0.5) * dx
    x = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    b.add_solid_particles(x, mat, velocity=velocity_of(x))
    b.set_bounds((-4 * dx, -4 * dx, -4 * dx), (10 * dx, 10 * dx, 10 * dx))
    model = b.finalize(device)
    sim = wg.Simulation(model)
    st = sim.state
    if stress is not None:
        st.solid_stress.assign(stress(len(x)))
    solver = sim.solver
    solver.update_neighbors(st, force=True)
    slots = model.contact_history_slots
    ns = model.solid_count
    out = (wp.full((slots, ns), -1, dtype=wp.int32, device=device), wp.zeros((slots, ns), dtype=wp.vec3, device=device))
    solver.set_clock(0.0, sim.dt)
    solver._rates(st.particle_x, st.particle_v, st.particle_rho, st.particle_pressure, solver.wall_arrays(st),
                  st.solid_stress, st.solid_damage, contact_in=(st.contact_partner, st.contact_xi), contact_out=out,
                  fraction=0.0)
    mat0 = model.materials[mat]
    return (model.particle_q0, solver._drho.numpy(), solver._dS.numpy(), solver._acc.numpy(),
            model.particle_mass.numpy(), mat0)


def test_corrected_rates_of_a_linear_velocity_are_exact_at_every_particle(device):
    """drho = -rho tr(A) and dS = 2G dev(sym A) (S = 0) at all 216 particles of a 6^3 block, of which 152 lie
    within 2h of a face: exact to float32 rounding with the correction, off by tens of per cent at the faces
    without it."""
    eps = 0.5 * (A + A.T)
    for corr, tol in ((True, 2e-4), (False, None)):
        _, drho, dS, _, _, mat = _block_rates(device, corr)
        dev = 2.0 * mat.shear_modulus * (eps - np.trace(eps) / 3.0 * np.eye(3))
        err_rho = np.abs(drho + mat.density * np.trace(A)) / (mat.density * np.abs(np.trace(A)))
        err_S = np.abs(dS - dev).max(axis=(1, 2)) / np.abs(dev).max()
        if tol is not None:
            assert err_rho.max() < tol and err_S.max() < tol, (err_rho.max(), err_S.max())
        else:
            assert err_rho.max() > 0.2 and err_S.max() > 0.2, (err_rho.max(), err_S.max())


def test_corrected_stress_forces_conserve_momentum(device):
    """Random deviatoric stresses in a free block (no gravity, no viscosity): sum_a m_a a_a = 0 with the
    correction (equal and opposite pair forces), to float32 rounding of the largest single force."""
    rng = np.random.default_rng(3)

    def stress(n):
        S = rng.normal(0.0, 200.0, (n, 3, 3))
        S = 0.5 * (S + np.transpose(S, (0, 2, 1)))
        return (S - np.trace(S, axis1=1, axis2=2)[:, None, None] / 3.0 * np.eye(3)).astype(np.float32)

    _, _, _, acc, mass, _ = _block_rates(device, True, velocity_of=lambda x: np.zeros_like(x), stress=stress)
    force = mass[:, None] * acc
    assert np.abs(force.sum(axis=0)).max() < 1e-5 * np.abs(force).max() * len(force) ** 0.5


@pytest.mark.parametrize("geometry", [{"length": 0.2, "thickness": 0.02}, {"length": 0.3, "thickness": 0.02},
                                      {"length": 0.2, "thickness": 0.01}, {"length": 0.15, "thickness": 0.02},
                                      {"length": 0.2, "thickness": 0.025}])
def test_corrected_plate_period_within_5_percent_at_16_layers(geometry):
    """The linearised SPH plate with the correction (the equations the simulation follows: see
    test_solid_plate.py) is within 5 % of thin-plate theory at H / dx = 16 and roughly halves the plain
    sums' error there."""
    errs = {}
    for gc in (0, 1):
        p = CASES["plate"].resolve({**geometry, "dx": geometry["thickness"] / 16, "gradient_correction": gc})
        T = plate.thin_plate_period(p["length"], p["thickness"], p["density"], p["youngs_modulus"], p["poisson_ratio"])
        errs[gc] = plate.linearised_sph_period(p) / T - 1.0
    assert 0.0 < errs[1] < 0.05 and errs[1] < 0.5 * errs[0], errs
