"""Kernel constants, neighbour lists against brute force, and the solver's failure reporting."""

import math

import numpy as np
import pytest
import warp as wp

import warpgut as wg
from warpgut.builder import _lattice, gradient_normalisation
from warpgut.kernels import fluid, neighbors, reduce, smoothing


def test_cubic_spline_lattice_sum_is_normalised():
    # sum_b V W_ab on the unit lattice approximates the integral of W = 1
    for ratio in (1.2, 1.5, 2.0):
        p, r, _ = _lattice(ratio)
        q = r / ratio
        w = np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2 - q) ** 3) / (math.pi * ratio**3)
        w0 = 1.0 / (math.pi * ratio**3)
        assert abs(w.sum() + w0 - 1.0) < 3e-3


@wp.kernel
def _eval_kernel(r: wp.array(dtype=float), h: float, kernel: int, w: wp.array(dtype=float),
                 dwdr: wp.array(dtype=float)):
    i = wp.tid()
    w[i] = smoothing.sph_w(r[i], h, kernel)
    dwdr[i] = smoothing.sph_dwdr(r[i], h, kernel)


@pytest.mark.parametrize("kernel", wg.KERNELS)
def test_each_kernel_integrates_to_one_and_its_derivative_is_its_slope(device, kernel):
    # the device's W(r) integrates to 1 over its support 2h, vanishes beyond it, and dW/dr is the slope of W;
    # the builder's lattice dW/dr (which sets xi and grad_norm) is the device's
    h = 1.3e-3
    r = np.linspace(0.0, 2.2 * h, 22001)
    w, dwdr = (wp.zeros(len(r), dtype=float, device=device) for _ in range(2))
    wp.launch(_eval_kernel, dim=len(r), inputs=[wp.array(r, dtype=float, device=device), h,
                                                wg.KERNELS.index(kernel)], outputs=[w, dwdr], device=device)
    w, dwdr = w.numpy().astype(np.float64), dwdr.numpy().astype(np.float64)
    f = 4.0 * np.pi * r**2 * w
    assert abs(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(r)) - 1.0) < 1e-4
    assert np.all(w[r >= 2.0 * h * (1 + 1e-6)] == 0.0)
    slope = np.gradient(w[::20], r[::20])  # coarse enough that float32 W's rounding stays below the check
    exact = r[::20] >= (2.0 / 3.0 + 1e-3) * h if kernel == "cubic_tc" else np.ones(len(slope), bool)
    assert np.abs(slope - dwdr[::20])[exact][1:-1].max() < 2e-3 * np.abs(dwdr).max()
    if kernel == "cubic_tc":  # Thomas & Couchman (1992): inside 2h/3 the gradient stays at the spline's extreme
        np.testing.assert_allclose(dwdr[r < 2.0 / 3.0 * h], -1.0 / (np.pi * h**4), rtol=1e-5)
    _, rl, dl = _lattice(1.3, kernel)
    np.testing.assert_allclose(np.interp(rl * 1e-3, r, dwdr) * 1e-12, dl, rtol=2e-3, atol=1e-4 * abs(dl).max())
    with pytest.raises(wg.InputError, match="kernel"):
        wg.ModelBuilder(1e-3, kernel="gaussian")


def _jittered_column_pairs(device, kernel: str) -> int:
    """Pairs closer than dx/2 in a 4 cm water column whose lattice was jittered by 0.15 dx, after 0.1 s of damped
    settling and 0.2 s of free motion under gravity (dx 2 mm, 1 620 particles, laterally periodic)."""
    dx, depth, n = 2.0e-3, 0.04, 9
    nz = round(depth / dx)
    b = wg.ModelBuilder(dx, kernel=kernel, reference_speed=math.sqrt(9.81 * depth))
    mat = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.2, name="water"))
    b.add_fluid_block((0, 0, 0.5 * dx), (n * dx, n * dx, 0.5 * dx + nz * dx), mat, hydrostatic=True)
    b.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), n, n, dx, (0, 0, 1), layers=3, depth0=0.5 * dx))
    b.set_periodic((0, 0, 0), (n * dx, n * dx, 0), axes=(0, 1))
    m = b.finalize(device)
    sim = wg.Simulation(m)
    x = sim.state.particle_x.numpy().copy()
    x[: m.fluid_count] += np.random.default_rng(0).normal(0.0, 0.15 * dx, (m.fluid_count, 3))
    sim.state.particle_x.assign(x)
    sim.solver.update_neighbors(sim.state, force=True)
    sim.settle(0.1, relaxation_time=4.0 * depth / m.sound_speed)
    sim.run(end_time=0.2)
    x = sim.state.particle_x.numpy()[: m.fluid_count].copy()
    d = x[:, None, :] - x[None, :, :]
    d[..., :2] -= n * dx * np.round(d[..., :2] / (n * dx))
    r = np.linalg.norm(d, axis=-1)
    return int(np.count_nonzero(r[np.triu_indices(len(x), 1)] < 0.5 * dx))


def test_thomas_couchman_gradient_keeps_a_disordered_liquid_from_pairing(device):
    # the plain cubic spline's gradient vanishes at r = 0: a disordered liquid under pressure pairs up (tens of
    # pairs within dx/2 here, 58 % of the stomach's liquid at dx 3 mm); held at its extreme inside 2h/3 it does not
    cubic, tc = (_jittered_column_pairs(device, k) for k in ("cubic", "cubic_tc"))
    assert tc <= 2
    assert cubic >= 10


def test_cleary_xi_tends_to_the_continuum_value():
    # the lattice-calibrated xi tends to d + 2 = 5 as the kernel spans more particles
    assert abs(wg.cleary_xi(1.2) - 5.85) < 0.01
    assert abs(wg.cleary_xi(2.0) - 5.0) < 0.1 < abs(wg.cleary_xi(1.2) - 5.0)
    assert abs(1.0 / gradient_normalisation(2.0) - 1.0) < 1e-3


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (-3.7, -11.2, -0.4), (40.0, -25.0, 90.0)])
def test_neighbor_list_matches_brute_force_anywhere(device, offset):
    # HashGrid cells wrap, so points far outside dims x cell or at negative coordinates must still be found
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.0, 0.05, size=(600, 3)) + np.asarray(offset)
    pts[:100] += 1.3  # a far-away cluster that aliases onto the same hash cells
    radius = 0.006
    grid = wp.HashGrid(8, 8, 8, device=device)
    x = wp.array(pts, dtype=wp.vec3, device=device)
    grid.build(x, radius)
    cap = 128
    count = wp.zeros(len(pts), dtype=wp.int32, device=device)
    lst = wp.zeros((cap, len(pts)), dtype=wp.int32, device=device)
    mx = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(neighbors.build_neighbor_list, dim=len(pts),
              inputs=[grid.id, x, x, radius, wp.vec3(0.0), 1], outputs=[count, lst, mx], device=device)
    c, l = count.numpy().copy(), lst.numpy()  # a copy: on the CPU numpy() is a view, and count is reused below
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    for i in range(len(pts)):
        expect = set(np.flatnonzero((d[i] < radius) & (np.arange(len(pts)) != i)))
        assert set(l[: c[i], i]) == expect
    assert mx.numpy()[0] == 0  # every count fit the capacity: no largest count reported
    small = wp.zeros((3, len(pts)), dtype=wp.int32, device=device)
    wp.launch(neighbors.build_neighbor_list, dim=len(pts),
              inputs=[grid.id, x, x, radius, wp.vec3(0.0), 1], outputs=[count, small, mx], device=device)
    assert mx.numpy()[0] == c.max() > 3 and count.numpy().max() == 3  # too small: the largest count, to grow to


def test_pair_owners_number_the_real_pairs_compactly(device):
    # points with no pairs first, between and last: each pair's owner and neighbour, in the list's order
    counts = np.array([0, 0, 3, 0, 1, 5, 0, 2, 0, 0], np.int32)
    cap = 6
    nbr = np.arange(cap * len(counts), dtype=np.int32).reshape(cap, len(counts)) + 100
    start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
    total = int(counts.sum())
    owner = wp.zeros(total, dtype=wp.int32, device=device)
    entry = wp.zeros(total, dtype=wp.int32, device=device)
    wp.launch(neighbors.pair_owners, dim=total, inputs=[wp.array(start, dtype=wp.int32, device=device),
                                                         wp.array(nbr, dtype=wp.int32, device=device)],
              outputs=[owner, entry], device=device)
    want_owner = np.repeat(np.arange(len(counts)), counts)
    want_entry = [nbr[k, i] for i in range(len(counts)) for k in range(counts[i])]
    assert owner.numpy().tolist() == want_owner.tolist() and entry.numpy().tolist() == want_entry


@pytest.mark.parametrize("n, nw, in_wall", [(5, 0, False), (5, 3, True), (reduce.PARTIAL_THREADS + 7, 11, False),
                                            (3 * reduce.PARTIAL_THREADS + 1, reduce.PARTIAL_THREADS - 2, True)])
def test_max_displacement_matches_numpy(device, n, nw, in_wall):
    # fewer points than threads, and more (each thread striding over several), the largest anywhere in either set:
    # each point's displacement since the reference plus lead_steps steps of dt (the clock's) at its velocity
    rng = np.random.default_rng(n + nw)
    ref = rng.uniform(-0.1, 0.1, size=(n + nw, 3))
    moved = ref + rng.normal(0.0, 1e-4, size=(n + nw, 3))
    moved[n + nw // 2 if in_wall else n // 2] += 3e-3
    vel = rng.normal(0.0, 0.05, size=(n + nw, 3))
    vel[n + nw - 1 if in_wall else n - 1] = (0.0, 0.0, 12.0)  # the fastest, not the farthest moved
    dt, lead = 2.5e-4, 2.0
    arrays = [wp.array(a, dtype=wp.vec3, device=device)
              for a in (moved[:n], vel[:n], ref[:n], moved[n:], vel[n:], ref[n:])]
    clock = wp.array([0.0, dt], dtype=wp.float64, device=device)
    threads = reduce.partial_threads(n + nw)
    partial = wp.zeros(threads, dtype=float, device=device)
    wp.launch(neighbors.max_displacement, dim=threads, inputs=[*arrays, wp.vec3(0.0), clock, lead],
              outputs=[partial], device=device)
    out = wp.zeros(1, dtype=float, device=device)
    reduce.launch_max(partial, out, device)
    x, v, r = (np.concatenate([arrays[k].numpy(), arrays[k + 3].numpy()]).astype(np.float64) for k in range(3))
    bound = np.linalg.norm(x - r, axis=1) + lead * dt * np.linalg.norm(v, axis=1)
    expect = np.max(bound)
    assert expect > 2e-3 and np.argmax(bound) != np.argmax(np.linalg.norm(x - r, axis=1))
    assert out.numpy()[0] == pytest.approx(expect, rel=1e-5)


def test_neighbor_list_periodic_minimum_image(device):
    # along a periodic axis whose length is dims x cell, neighbours across the boundary are found
    length, cells = 0.03, 5
    cell = length / cells
    rng = np.random.default_rng(5)
    pts = rng.uniform(0.0, length, size=(400, 3))
    grid = wp.HashGrid(cells, cells, cells, device=device)
    x = wp.array(pts, dtype=wp.vec3, device=device)
    grid.build(x, cell)
    count = wp.zeros(len(pts), dtype=wp.int32, device=device)
    lst = wp.zeros((128, len(pts)), dtype=wp.int32, device=device)
    mx = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(neighbors.build_neighbor_list, dim=len(pts),
              inputs=[grid.id, x, x, cell, wp.vec3(length, length, length), 1], outputs=[count, lst, mx],
              device=device)
    r = pts[:, None] - pts[None]
    r -= length * np.round(r / length)
    d = np.linalg.norm(r, axis=2)
    c, l = count.numpy(), lst.numpy()
    for i in range(len(pts)):
        assert set(l[: c[i], i]) == set(np.flatnonzero((d[i] < cell) & (np.arange(len(pts)) != i)))


def _still_box(device, cfl=1.0, **kw):
    dx = 1.0e-3
    b = wg.ModelBuilder(dx, gravity=(0, 0, -9.81), reference_speed=0.5, **kw)
    m = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.2))
    b.add_fluid_block((0, 0, 0.5 * dx), (9 * dx, 9 * dx, 6.5 * dx), m, hydrostatic=True)
    b.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), 9, 9, dx, (0, 0, 1), layers=3, depth0=0.5 * dx))
    b.set_periodic((0, 0, 0), (9 * dx, 9 * dx, 0), axes=(0, 1))
    return wg.Simulation(b.finalize(device), cfl=cfl)


def test_time_step_follows_eq4(device):
    sim = _still_box(device)
    m = sim.model
    mu, rho = 0.2, sim.state.particle_rho.numpy()
    expect = np.min(0.5 * m.h / (m.sound_speed + 2 * m.xi * mu / (m.h * rho)))
    assert sim.dt == pytest.approx(expect, rel=1e-5)


def test_neighbor_reuse_matches_rebuilding_every_step(device):
    a, b = _still_box(device), _still_box(device)
    b.solver.neighbor_reuse = False
    a.run(steps=60)
    b.run(steps=60)
    np.testing.assert_allclose(a.state.particle_x.numpy(), b.state.particle_x.numpy(), atol=1e-9)
    assert b.solver.rebuilds >= 60 > a.solver.rebuilds


def test_reused_lists_hold_every_pair_within_the_support_and_outlast_the_displacement_rule(device, monkeypatch):
    """A sheared liquid (v_x = U sin(2 pi y / L), U = 0.2 m/s, mu = 1e-3 Pa s, periodic in x and y) over 150 steps:
    after every step each pair of its midpoint positions within the support 2h is in the neighbour list the step
    used (the rebuild rule's bound, SolverWCSPH.REBUILD_FRACTION and LEAD_STEPS), where lists never rebuilt miss
    pairs; and the lists are built fewer times than under the rule before it (a displacement of 0.4 x half the
    skin, no velocity)."""
    dx = 1.0e-3

    def sheared():
        b = wg.ModelBuilder(dx, gravity=(0, 0, -9.81), reference_speed=1.0)
        mat = b.add_fluid_material(wg.FluidMaterial(1000.0, 1.0e-3))
        b.add_fluid_block((0, 0, 0.5 * dx), (9 * dx, 9 * dx, 6.5 * dx), mat, hydrostatic=True)
        b.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), 9, 9, dx, (0, 0, 1), layers=3, depth0=0.5 * dx))
        b.set_periodic((0, 0, 0), (9 * dx, 9 * dx, 0), axes=(0, 1))
        sim = wg.Simulation(b.finalize(device))
        x = sim.state.particle_x.numpy()
        v = np.zeros_like(x)
        v[:, 0] = 0.2 * np.sin(2.0 * np.pi * x[:, 1] / (9 * dx))
        sim.state.particle_v.assign(v)
        return sim

    def missing(sim, steps):
        """Pairs of each step's midpoint positions within 2h that its list lacks, summed over the steps."""
        m, solver = sim.model, sim.solver
        n, period, out = m.fluid_count, np.asarray(m.period), 0
        for _ in range(steps):
            sim.step()
            x = solver._x_half.numpy()[:n]
            d = x[:, None] - x[None]
            for k in (0, 1):
                d[..., k] -= period[k] * np.round(d[..., k] / period[k])
            near = (np.linalg.norm(d, axis=2) < 2.0 * m.h) & ~np.eye(n, dtype=bool)
            count, lst = solver._nbr_count.numpy(), solver._nbr.numpy()
            out += sum(len(set(np.flatnonzero(near[i])) - set(lst[: count[i], i])) for i in range(n))
        return out

    sim = sheared()
    assert missing(sim, 150) == 0
    builds = sim.solver.rebuilds
    old = sheared()
    monkeypatch.setattr(type(sim.solver), "REBUILD_FRACTION", 0.4)
    monkeypatch.setattr(type(sim.solver), "LEAD_STEPS", 0.0)
    old.run(steps=150)
    assert 1 < builds < 0.75 * old.solver.rebuilds, (builds, old.solver.rebuilds)
    monkeypatch.setattr(type(sim.solver), "REBUILD_FRACTION", 1.0e3)  # the first build only: pairs go missing
    assert missing(sheared(), 150) > 1000


def test_walls_at_rest_step_by_copies_bit_for_bit(device):
    """A model whose walls are all at rest (Model.walls_static) copies them from step to step instead of launching
    their motion (SolverWCSPH.static_walls): 60 steps of the still box, with either integrator, end in the same bits
    as the same steps with the motion launched; a moving wall is not static."""
    for integrator in ("epec", "pec"):
        a, b = _still_box(device), _still_box(device)
        for sim in (a, b):
            sim.solver.integrator = integrator
        assert a.model.walls_static and a.solver.static_walls
        b.solver.static_walls = False
        a.run(steps=60)
        b.run(steps=60)
        for name in ("particle_x", "particle_v", "particle_rho", "wall_x", "wall_v", "wall_normal", "wall_area"):
            assert np.array_equal(getattr(a.state, name).numpy(), getattr(b.state, name).numpy()), (integrator, name)
    moving = wg.ModelBuilder(1.0e-3, gravity=(0, 0, 0), reference_speed=0.5)
    liquid = moving.add_fluid_material(wg.FluidMaterial(1000.0, 0.2))
    moving.add_fluid_block((0, 0, 0.5e-3), (4e-3, 4e-3, 3.5e-3), liquid)
    moving.add_wall(wg.sample_plane((0, 0, 0), (1, 0, 0), (0, 1, 0), 4, 4, 1.0e-3, (0, 0, 1), layers=3),
                    wg.LinearMotion((0.0, 0.0, 0.01)))
    assert not moving.finalize(device).walls_static


def test_too_large_a_time_step_stops_with_a_clear_error(device):
    sim = _still_box(device, cfl=6.0)
    with pytest.raises(wg.InstabilityError, match="unstable"):
        sim.run(steps=400)


def test_density_sum_is_compensated_over_many_steps(device):
    """The corrector adds each step's density change with Kahan's compensated sum (kernels/integrate.py): from
    rho = 1000 kg/m^3, 4000 steps of increments between 0.3 and 2.7 float32 units of rho (ulp 6.1e-5 kg/m^3,
    the solid plate's range) end within one unit of the float64 sum, where plain float32 sums lose or gain up to
    0.5 unit a step (asserted too: hundreds of units off)."""
    from warpgut.kernels import integrate

    n, steps, dt = 5, 4000, 1.0e-5
    ulp = float(np.spacing(np.float32(1000.0)))
    drho = np.array([0.3, 0.7, 1.2, 1.5, 2.7]) * ulp / dt  # [kg/(m^3 s)]
    zeros3 = wp.zeros(n, dtype=wp.vec3, device=device)
    rho = [wp.full(n, 1000.0, dtype=float, device=device), wp.zeros(n, dtype=float, device=device)]
    res = [wp.zeros(n, dtype=float, device=device), wp.zeros(n, dtype=float, device=device)]
    x_out, v_out = wp.zeros(n, dtype=wp.vec3, device=device), wp.zeros(n, dtype=wp.vec3, device=device)
    rate = wp.array(drho, dtype=float, device=device)
    clock = wp.array([0.0, dt], dtype=wp.float64, device=device)
    for k in range(steps):
        a, b = k % 2, (k + 1) % 2
        wp.launch(integrate.midpoint_correct, dim=n,
                  inputs=[zeros3, zeros3, rho[a], zeros3, rate, res[a], clock, wp.vec3(0.0), wp.vec3(0.0)],
                  outputs=[x_out, v_out, rho[b], res[b]], device=device)
    exact = 1000.0 + steps * (np.float32(dt) * drho.astype(np.float32)).astype(np.float64)
    got = rho[steps % 2].numpy().astype(np.float64)
    assert np.max(np.abs(got - exact)) <= ulp
    plain = np.full(n, 1000.0, np.float32)
    for _ in range(steps):
        plain = plain + np.float32(dt) * drho.astype(np.float32)
    assert np.min(np.abs(plain.astype(np.float64) - exact)) > 100 * ulp


def test_time_step_limits_name_each_limit_and_combine_to_the_step(device):
    # a liquid block beside a solid block: each limit of eq 4 on its own, the combination equal to time_step's
    b = wg.ModelBuilder(1.0e-3, gravity=(0.0, 0.0, 0.0), reference_speed=1.0)
    fluid = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.2))
    b.add_fluid_block((0, 0, 0), (4e-3, 4e-3, 4e-3), fluid)
    solid = b.add_solid_material(wg.SolidMaterial(density=1005.0, bulk_modulus=1e6, poisson_ratio=0.3))
    b.add_solid_box((6e-3, 0, 0), (8e-3, 2e-3, 2e-3), solid)
    sim = wg.Simulation(b.finalize(device), cfl=0.8)
    m, lim = sim.model, sim.solver.time_step_limits(sim.state)
    assert set(lim) == {"fluid_sound", "fluid_viscous", "fluid", "solid_sound", "contact", "step"}
    rho = sim.state.particle_rho.numpy()[: m.fluid_count]
    c = m.material_wave_speed.numpy()
    assert lim["fluid_sound"] == pytest.approx(0.8 * 0.5 * m.h / c[fluid], rel=1e-6)
    assert lim["solid_sound"] == pytest.approx(0.8 * 0.5 * m.h / c[solid], rel=1e-6)
    assert lim["fluid_viscous"] == pytest.approx(0.8 * m.h**2 * rho.min() / (4 * m.xi * 0.2), rel=1e-6)
    assert lim["fluid"] >= 1.0 / (1.0 / lim["fluid_sound"] + 1.0 / lim["fluid_viscous"]) * (1 - 1e-6)
    assert lim["contact"] == pytest.approx(0.8 * m.contact_time_step, rel=1e-12)
    assert lim["step"] == pytest.approx(sim.solver.time_step(sim.state), rel=1e-5)



def test_time_step_is_the_eq4_minimum_over_every_particle(device):
    # fluid.cleary_time_step's partial minima and reduce.min_reduce: the smallest 0.5 h / (c + 2 xi mu / (h rho)),
    # here the densest particle's, wherever it lies among more particles than the kernel has threads
    n = reduce.PARTIAL_THREADS * 2 + 5
    rng = np.random.default_rng(5)
    rho = rng.uniform(990.0, 1010.0, n).astype(np.float32)
    rho[n - 3] = 0.5  # a particle this light has the viscous limit far below the others
    h, xi, c, mu = 1.3e-3, 4.96, 10.0, 0.2
    partial = wp.zeros(reduce.partial_threads(n), dtype=float, device=device)
    wp.launch(fluid.cleary_time_step, dim=len(partial),
              inputs=[wp.array(rho, device=device), wp.zeros(n, dtype=wp.int32, device=device),
                      wp.array([c], dtype=float, device=device), wp.array([mu], dtype=float, device=device), h, xi],
              outputs=[partial], device=device)
    out = wp.array([1.0e30], dtype=float, device=device)
    reduce.launch_min(partial, out, device)
    expect = np.min(0.5 * h / (c + 2.0 * xi * mu / (h * rho.astype(np.float64))))
    assert out.numpy()[0] == pytest.approx(expect, rel=1e-5)
    assert expect < 0.1 * 0.5 * h / c
