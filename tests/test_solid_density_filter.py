"""The solids' density re-initialisation (solid.colagrossi2003_shepard_density, Simulation(solid_density_filter=N)):
the Shepard-normalised sum over the particle's own body, against the formula evaluated here with the cubic spline."""

import math

import numpy as np
import pytest

import warpgut as wg

DX = 1.5e-3
RHO = 1005.0


def _block(device, n=6):
    b = wg.ModelBuilder(DX, smoothing_ratio=1.3, gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=RHO, bulk_modulus=2.1e4, poisson_ratio=0.45))
    b.add_solid_box((0.0, 0.0, 0.0), (n * DX, n * DX, n * DX), mat)
    return b.finalize(device)


def _cubic_w(r, h):
    q = np.asarray(r) / h
    w = np.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0))
    return w / (math.pi * h**3)


def test_a_uniform_body_keeps_its_density_and_one_squeezed_particle_comes_back(device):
    model = _block(device)
    sim = wg.Simulation(model, check_interval=0)
    sim.solver.update_neighbors(sim.state, force=True)
    rho = sim.state.particle_rho.numpy()
    assert np.allclose(rho, RHO, rtol=1e-6)
    sim.solver.reinitialise_solid_density(sim.state)
    np.testing.assert_allclose(sim.state.particle_rho.numpy(), RHO, rtol=2e-6)  # surface particles too (normalised)

    # one particle in the middle left at 1.3 rho0: back to within 5 % of rho0 in one pass (its own weight W(0) is the
    # largest in the sum), as the formula has it
    x = sim.state.particle_x.numpy()
    i = int(np.argmin(np.linalg.norm(x - x.mean(0), axis=1)))
    rho = np.full(len(x), RHO, dtype=np.float32)
    rho[i] = 1.3 * RHO
    sim.state.particle_rho.assign(rho)
    sim.solver.reinitialise_solid_density(sim.state)
    got = sim.state.particle_rho.numpy()
    h = model.h
    w = _cubic_w(np.linalg.norm(x - x[i], axis=1), h)  # w[i] = W(0)
    m = model.particle_mass.numpy().astype(np.float64)
    expect = np.sum(m * w) / np.sum(m / rho * w)
    assert got[i] == pytest.approx(expect, rel=1e-5)
    assert 1.0 < got[i] / RHO < 1.05
    # its neighbours see it: the nearest ones rise a little, as the formula has it for them
    j = int(np.argsort(np.linalg.norm(x - x[i], axis=1))[1])
    wj = _cubic_w(np.linalg.norm(x - x[j], axis=1), h)
    assert got[j] == pytest.approx(np.sum(m * wj) / np.sum(m / rho * wj), rel=1e-5)
    assert RHO < got[j] < got[i]


def test_the_simulation_filters_every_n_steps_and_refuses_a_negative_interval(device):
    model = _block(device, n=4)
    with pytest.raises(wg.InputError, match="solid_density_filter"):
        wg.Simulation(model, solid_density_filter=-1)
    sim = wg.Simulation(model, check_interval=0, solid_density_filter=3)
    rho = sim.state.particle_rho.numpy()
    rho[5] = 1.2 * RHO
    sim.state.particle_rho.assign(rho)
    sim.run(steps=2)
    assert sim.state.particle_rho.numpy()[5] > 1.15 * RHO  # two steps: not yet filtered
    sim.run(steps=1)
    assert sim.state.particle_rho.numpy()[5] < 1.05 * RHO  # the third: re-initialised from its neighbours'
