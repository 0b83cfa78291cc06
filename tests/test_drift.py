"""The validation case "drift" (Haberman & Sayre 1958; REFERENCE §5, the paper's appendix validation) on the CPU device:
a free, neutrally buoyant elastic bead on the axis of Poiseuille flow in a periodic tube, its steady speed U over the
centreline speed V0 against U / V0 = (1 - 2/3 l^2 - 0.20217 l^5) / (1 - 0.75857 l^5), l = r / R."""

import math

import numpy as np
import pytest

import warpgut as wg
from warpgut.cli import main
from warpgut.validate import CASES, drift, run_case


def test_haberman_sayre_against_hand_values():
    hs = drift.haberman_sayre
    assert hs(0.0) == 1.0  # a vanishing sphere moves with the centreline
    # by hand: l = 0.5: (1 - 0.25 * 2/3 - 0.20217 / 32) / (1 - 0.75857 / 32) = 0.8270155 / 0.9762947
    assert hs(0.5) == pytest.approx(0.8270155 / 0.9762947, rel=1e-6)
    assert hs(0.5) == pytest.approx(0.847096, abs=1e-6)
    # l = 0.1: (1 - 0.01 * 2/3 - 0.20217e-5) / (1 - 0.75857e-5)
    assert hs(0.1) == pytest.approx(0.99333131 / 0.99999241, rel=1e-7)
    # small spheres: 1 - 2/3 l^2 (Faxen: the mean of the undisturbed flow over the sphere's surface)
    for lam in (1e-3, 1e-2):
        assert hs(lam) == pytest.approx(1.0 - 2.0 / 3.0 * lam * lam, abs=1e-9)
    lam = np.linspace(0.0, 0.9, 91)
    values = np.array([hs(x) for x in lam])
    assert np.all(np.diff(values) < 0.0)  # a bigger bead lags the centreline more
    assert 0.0 < values[-1] < 1.0


def test_lattice_tube_wall_fills_the_lattice_beyond_the_liquid():
    R, dx = 5e-3, 1e-3
    w = drift.lattice_tube_wall(R, 6e-3, dx, 3)
    r = np.hypot(w.points[:, 1], w.points[:, 2])
    assert r.min() > R - 0.5 * dx and r.max() <= R + 3 * dx
    np.testing.assert_allclose(w.depths, r - R)
    np.testing.assert_allclose(np.einsum("ij,ij->i", w.normals, w.points) / r, -np.ones(len(r)), atol=1e-12)
    assert np.all(w.normals[:, 0] == 0.0)
    surface = w.areas > 0
    assert np.all((w.depths[surface] >= 0.5 * dx) & (w.depths[surface] < 1.5 * dx))
    np.testing.assert_allclose(w.volumes, dx**3)


@pytest.mark.parametrize("ratio", [0.0, -0.2, 1.0, 1.5, float("nan")])
def test_bad_ratio_is_refused_before_anything_is_built(monkeypatch, ratio):
    def no_build(*args, **kwargs):
        raise AssertionError("a model was built for a bad --ratio")

    monkeypatch.setattr(wg, "ModelBuilder", no_build)
    with pytest.raises(wg.InputError, match=r"--ratio r / R must lie in \(0, 1\)"):
        run_case("drift", {"ratio": ratio, "device": "cpu"})


def test_bad_geometry_and_cli_exit_code(monkeypatch, capsys):
    def no_build(*args, **kwargs):
        raise AssertionError("a model was built for bad input")

    monkeypatch.setattr(wg, "ModelBuilder", no_build)
    with pytest.raises(wg.InputError, match="gap between bead and wall"):
        run_case("drift", {"ratio": 0.95, "dx": 1e-3, "device": "cpu"})
    with pytest.raises(wg.InputError, match="fewer than 3 particles across"):
        run_case("drift", {"ratio": 0.1, "dx": 1e-3, "device": "cpu"})
    with pytest.raises(wg.InputError, match="far slab"):
        run_case("drift", {"length": 0.01, "device": "cpu"})
    assert main(["validate", "drift", "--ratio", "1.2", "--device", "cpu"]) == 2
    assert "--ratio r / R must lie in (0, 1)" in capsys.readouterr().err


def test_every_physical_parameter_is_a_flag():
    names = {p.name for p in CASES["drift"].params}
    assert {"ratio", "radius", "length", "viscosity", "density", "centreline_speed", "force", "bulk_modulus",
            "poisson_ratio", "dx", "smoothing_ratio", "cfl", "device", "viscous_times", "tolerance"} <= names


def test_coarse_bead_speed_near_haberman_sayre(device):
    """r / R = 0.5, R / dx = 8 (the bead 8 particles across, 268 of them; 5,504 particles and 6,784 wall particles),
    0.4 R^2 / nu (602 steps), Re = 0.25: measured U / V0 = 0.8631 against 0.8471, +1.9 % (CPU, ~20 s); bound 4 %.
    The bead stays on the axis (it is symmetric about it, so only round-off can move it)."""
    res = run_case("drift", {"ratio": 0.5, "dx": 0.625e-3, "tolerance": 0.04, "device": str(device)})
    m, ref = res["measured"], res["reference"]
    assert res["setup"]["bead_particles_across"] == pytest.approx(8.0)
    assert ref["u_over_v0"] == pytest.approx(drift.haberman_sayre(0.5))
    assert res["passed"], (res["error"], res["checks"])
    assert 0.0 < res["error"]["u_over_v0_signed"] < 0.04, res["error"]
    assert m["radial_drift_max_m"] < 1e-3 * res["params"]["dx"]
    assert ref["reynolds"] < 1.0
    # the far flow is Poiseuille's: no slip at R, centreline speed within 3 % of F R^2 / (4 nu)
    assert m["effective_wall_radius_m"] == pytest.approx(res["params"]["radius"], rel=0.01)
    assert m["v0_far_over_analytic"] == pytest.approx(1.0, abs=0.03)
    # steady: the two halves of the averaging window agree within 1 %
    u1, u2 = m["bead_speed_halves_m_s"]
    assert abs(u1 / u2 - 1.0) < 0.01
    assert math.isclose(m["bead_mean_velocity_m_s"], m["bead_speed_m_s"], rel_tol=0.01)
    assert m["density_error_end"] < 0.01
