"""Simulation.settle keeps solids elastic: its damped start-up is numerical, not a load that may break or yield a
bead (the stomach's lattice-filled liquid reaches ~1 m/s in its first steps at dx 3 mm). On the CPU device."""

import numpy as np
import pytest

import warpgut as wg


def stretched_block(device, kind: str):
    """A 6 x 4 x 4 block of Table 1's bead material (threshold strain 0.0025), stretched along x by an initial
    velocity v_x = 100 (x - x_c) / s (0.3 m/s at its ends: a strain of order v / c ~ 6 %), no gravity, nothing
    around it."""
    dx = 1.0e-3
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, 0.0))
    mat = b.add_solid_material(wg.SolidMaterial(density=1005.0, bulk_modulus=21000.0, poisson_ratio=0.45, kind=kind,
                                                yield_stress=100.0, threshold_strain=0.0025))
    axes = [(np.arange(n) + 0.5) * dx for n in (6, 4, 4)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    vel = np.zeros_like(pts)
    vel[:, 0] = 100.0 * (pts[:, 0] - pts[:, 0].mean())
    b.add_solid_particles(pts, mat, velocity=vel)
    return wg.Simulation(b.finalize(device))


@pytest.mark.parametrize("kind, field", [("brittle", "solid_damage"), ("plastic", "solid_plastic_strain")])
def test_settle_holds_damage_and_plastic_flow(device, kind, field):
    plain = stretched_block(device, kind)
    plain.run(end_time=0.001)
    assert getattr(plain.state, field).numpy().max() > 0.0  # the stretch breaks or yields it within 0.001 s

    settled = stretched_block(device, kind)
    settled.settle(0.01)
    assert getattr(settled.state, field).numpy().max() == 0.0
    assert settled.solver.material_failure  # on again for the run that follows
    settled.run(end_time=0.002)
    assert np.isfinite(settled.state.particle_x.numpy()).all()
