"""The validation case "peristalsis" (Shapiro, Jaffrin & Weinberg 1969; REFERENCE §5) on the CPU device at a coarse
resolution (a / dx = 4): the time-mean flow of a tube with a travelling wall wave against the long-wave,
low-Reynolds theory Q / (pi a^2 c) = 1 + phi^2 / 2 - (1 - phi^2)^2 / (1 + 3 phi^2 / 2)."""

import math

import numpy as np
import pytest

import warpgut as wg
from warpgut.validate import CASES, peristalsis, run_case


def test_shapiro_flow_limits():
    assert peristalsis.shapiro_flow(0.0) == 0.0  # no wave, no flow
    assert peristalsis.shapiro_flow(1.0) == pytest.approx(1.5)  # full occlusion: the wave carries 1 + 1/2
    phi = np.linspace(0.05, 0.95, 10)
    assert np.all(np.diff([peristalsis.shapiro_flow(p) for p in phi]) > 0)


@pytest.mark.parametrize("sampling", ["wave", "material"])
def test_peristaltic_wall_moves_with_the_wave(device, sampling):
    """Either wall sampling puts every particle at h(x, t) + depth with the wall material's velocity dh/dt e_r and
    the surface normal; the wave-frame one stays inside the period and keeps the surface evenly sampled."""
    p = CASES["peristalsis"].resolve({"device": str(device), "wall_sampling": sampling})
    model, sim = peristalsis.build(p)
    st = sim.state
    a, phi, lam, c = p["radius"], p["occlusion"], p["wavelength"], p["wave_speed"]
    t = 0.3 * lam / c
    sim.solver.update_walls(t, *sim.solver.wall_arrays(st))
    x, v, n = st.wall_x.numpy(), st.wall_v.numpy(), st.wall_normal.numpy()
    depth = model.wall_depth.numpy()
    arg = 2 * math.pi * (x[:, 0] - c * t) / lam
    h = a * (1 + phi * np.sin(arg))
    assert np.abs(np.hypot(x[:, 1], x[:, 2]) - (h + depth)).max() < 1e-7
    er = np.stack([np.zeros(len(x)), x[:, 1], x[:, 2]], 1) / np.hypot(x[:, 1], x[:, 2])[:, None]
    dh_dt = -a * phi * 2 * math.pi * c / lam * np.cos(arg)
    assert np.abs(v - dh_dt[:, None] * er).max() < 1e-8
    slope = a * phi * 2 * math.pi / lam * np.cos(arg)
    expect = np.stack([slope, np.zeros(len(x)), np.zeros(len(x))], 1) - er
    assert np.abs(n - expect / np.linalg.norm(expect, axis=1)[:, None]).max() < 1e-6
    if sampling == "wave":
        assert x[:, 0].min() >= 0.0 and x[:, 0].max() < lam
        first = depth < model.dx
        # surface particles per unit area of the surface: even along the wave (the material rings are not)
        xs, r = x[first, 0], np.hypot(x[first, 1], x[first, 2])
        bins = np.linspace(0.0, lam, 11)
        count = np.histogram(xs, bins)[0]
        area = np.histogram(xs, bins, weights=r)[0] / np.maximum(count, 1) * 2 * math.pi * np.diff(bins)
        density = count / area
        assert density.max() / density.min() < 1.1


def test_ring_fill_follows_the_tube():
    """The ring fill holds the tube's volume (particles x dx^3 against pi a^2 (1 + phi^2 / 2) lambda, within 3 %) and
    keeps every particle dx/2 (to 1e-9) inside the wall surface; the lattice fill holds ~(1 - dx / (2a))^2 of it."""
    a, phi, lam, dx = 0.005, 0.4, 0.05, 0.00125
    pts = peristalsis.ring_fill(a, phi, lam, dx)
    volume = math.pi * a * a * (1.0 + phi * phi / 2.0) * lam
    assert len(pts) * dx**3 == pytest.approx(volume, rel=0.03)
    h = a * (1.0 + phi * np.sin(2.0 * math.pi * pts[:, 0] / lam))
    assert np.max(np.hypot(pts[:, 1], pts[:, 2]) - h) <= -0.5 * dx + 1e-9


def test_time_mean_flow_near_shapiro_at_coarse_resolution(device):
    """a / dx = 3, phi = 0.4, Re = 0.5, a / lambda = 0.1, 1.2 periods, the ring fill and the evenly sampled wall:
    within issue 5's 5 % of the theory (measured +1.2 % on the CPU, 74 s; at the case's default a / dx = 4, +1.3 %
    in 224 s, the material-ring wall -0.6 %, +6.8 % with its rest areas, the cubic-lattice fill -11.4 %;
    docs/validation.md)."""
    res = run_case("peristalsis", {"device": str(device), "periods": 1.2, "tolerance": 0.05, "dx": 0.005 / 3})
    assert res["params"]["radius"] / res["params"]["dx"] == pytest.approx(3.0)
    assert res["passed"] and 0.0 < res["measured"]["theta"], res["error"]
    assert res["measured"]["density_error_end"] < 0.02
    with pytest.raises(wg.InputError, match="occlusion"):
        run_case("peristalsis", {"device": str(device), "occlusion": 1.2})


@pytest.mark.parametrize("stretch", [1, 0])
def test_material_wall_areas_follow_the_surface(device, stretch):
    """The material rings' surface areas (rest: the cylinder r = a) scale with the surface's stretch
    J = (h / a) sqrt(1 + h_x^2): they sum to the wavy tube's area int 2 pi h sqrt(1 + h_x^2) dx (within 1e-3) and
    cover it evenly (area per unit of surface within 1 % along the wave); wall_stretch = 0 keeps the rest areas."""
    p = CASES["peristalsis"].resolve({"device": str(device), "wall_sampling": "material", "wall_stretch": stretch})
    model, sim = peristalsis.build(p)
    st = sim.state
    a, phi, lam, c = p["radius"], p["occlusion"], p["wavelength"], p["wave_speed"]
    t = 0.3 * lam / c
    sim.solver.update_walls(t, *sim.solver.wall_arrays(st))
    x, area, rest = st.wall_x.numpy().astype(np.float64), st.wall_area.numpy(), model.wall_area.numpy()
    k = 2 * math.pi / lam
    s = np.linspace(0.0, lam, 20001)[:-1] + lam / 40000
    h, hx = a * (1 + phi * np.sin(k * (s - c * t))), a * phi * k * np.cos(k * (s - c * t))
    surface = float(np.sum(2 * math.pi * h * np.hypot(1.0, hx)) * lam / len(s))
    if not stretch:
        assert np.array_equal(area, rest) and np.array_equal(st.wall_volume.numpy(), model.wall_volume.numpy())
        return
    assert area.sum() == pytest.approx(surface, rel=1e-3)
    bins = np.linspace(0.0, lam, 11)
    per_bin = np.histogram(x[:, 0], bins, weights=area)[0]
    sb = np.histogram(s, bins, weights=2 * math.pi * h * np.hypot(1.0, hx) * lam / len(s))[0]
    assert np.abs(per_bin / sb - 1.0).max() < 0.01
    vol = st.wall_volume.numpy() / model.wall_volume.numpy()
    arg = k * (x[:, 0] - c * t)
    J = (1 + phi * np.sin(arg)) * np.hypot(1.0, a * phi * k * np.cos(arg))
    assert np.allclose(vol, J, rtol=1e-5)
