"""The default antral motility honours every timing fact of REFERENCE §3 (paper §2.2.2-2.2.3), one by one,
and moves the rigged mesh nodes as a Gaussian-weighted average of their two nearest rings."""

import json
import math

import numpy as np
import pytest

from warpgut.errors import InputError
from warpgut.stomach import AntralMotility, MotilityTable, front_age, front_distance, make_antrum, timing_summary
from warpgut.stomach.motility import DEFAULT_ROWS, acw_contraction, sphincter_diameter, wave_ages, wave_fronts

MM = 1e-3
BEAD = 12.7 * MM


@pytest.fixture(scope="module")
def mot():
    return AntralMotility(make_antrum(around=36))


@pytest.fixture(scope="module")
def facts(mot):
    return timing_summary(mot, dt=0.005)


@pytest.fixture(scope="module")
def table():
    return MotilityTable()


# --- the wave train ---------------------------------------------------------------------------------------------


def test_waves_are_born_every_20s_at_the_proximal_antrum(table, facts):
    assert table.birth_period == 20.0
    assert facts["birth_times_s"] == [10.0, 30.0, 50.0]
    # at a birth the newest wavefront sits at the proximal cut (142 mm); the ages of live waves differ by 20 s
    for tb in (10.0, 30.0, 50.0):
        fr = wave_fronts(table, tb)
        assert np.nanmax(fr) == pytest.approx(142.0 * MM)
        ages = wave_ages(table, tb + 3.0)
        assert np.allclose(np.diff(ages[~np.isnan(ages)]), 20.0)  # newest first


def test_a_wave_travels_142mm_in_54s(table):
    assert front_distance(table, 0.0) == pytest.approx(142.0 * MM)
    assert table.lifetime == pytest.approx(54.0, abs=0.1)
    assert front_distance(table, 53.9) < 0.5 * MM
    assert front_distance(table, 53.0) > 0.5 * MM


def test_40s_after_birth_the_front_is_30mm_from_the_sphincter(table):
    assert front_distance(table, 40.0) == pytest.approx(30.0 * MM, abs=1.0 * MM)
    assert front_age(table, 30.0 * MM) == pytest.approx(40.0, abs=0.5)


def test_amplitude_width_and_speed_rise_sharply_in_the_terminal_antrum(table):
    d = np.linspace(0.0, 0.142, 2000)
    term = d <= 30.0 * MM
    assert np.max(table.width_at(d[term])) > 1.5 * table.width_at(35.0 * MM)
    # the TAC deepens the wave by a quarter (0.58 -> 0.72: its amplitude calibrated to the paper's jets)
    assert np.max(table.amplitude_at(d[term])) > 1.2 * table.amplitude_at(35.0 * MM)
    assert np.max(table.speed_at(d[term])) > 1.3 * table.speed_at(35.0 * MM)
    # speeds of the proximal antrum 2.5-3.3 mm/s; from 28 mm a rise of ~0.2 mm/s per mm (Berry et al. 2016)
    prox = d >= 30.0 * MM
    assert np.all((table.speed_at(d[prox]) >= 2.5 * MM - 1e-12) & (table.speed_at(d[prox]) <= 3.3 * MM))
    slope = (table.speed_at(21.0 * MM) - table.speed_at(28.0 * MM)) / (7.0 * MM)
    assert slope == pytest.approx(0.2, abs=0.02)  # (mm/s) per mm
    # the occlusion of an ordinary ACW near the pylorus before the TAC (Kwiatek et al. 2006)
    assert np.max(table.amplitude_at(d[d >= 33.5 * MM])) == pytest.approx(0.58, abs=0.01)


def test_front_kinematics_integrate_the_speed_table(table):
    # RK4 on dd/dt = -v(d) against the exact piecewise solution
    dt, d, t = 4e-3, 0.142, 0.0
    checks = {}
    for step in range(int(53.0 / dt)):
        k1 = -table.speed_at(d)
        k2 = -table.speed_at(d + 0.5 * dt * k1)
        k3 = -table.speed_at(d + 0.5 * dt * k2)
        k4 = -table.speed_at(d + dt * k3)
        d += dt * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        t += dt
        if step % 1250 == 1249:
            checks[t] = d
    for t, d in checks.items():
        assert front_distance(table, t) == pytest.approx(d, abs=2e-6)
    ages = np.linspace(0.0, 53.9, 200)
    assert np.allclose(front_age(table, front_distance(table, ages)), ages, atol=1e-9)


# --- the sphincter ------------------------------------------------------------------------------------------------


def test_sphincter_closed_at_0s(mot, facts):
    assert mot.sphincter_diameter(0.0) == 0.0
    assert facts["sphincter"]["diameter_at_0s_mm"] == 0.0


def test_sphincter_opening_from_2s(mot, facts):
    t = np.arange(0.0, 1.95, 0.01)
    assert np.all(mot.sphincter_diameter(t) == 0.0)
    assert mot.sphincter_diameter(2.2) > 0.0
    assert facts["sphincter"]["opening_start_s"] == pytest.approx(2.0, abs=0.1)


def test_sphincter_open_enough_by_4s_to_take_a_bead_against_its_10mm_ring(mot, facts):
    dmax = mot.table.sphincter_open_diameter
    assert dmax == pytest.approx(10.0 * MM)
    assert mot.sphincter_diameter(4.0) >= 0.99 * dmax  # fully open: the bead is drawn in ...
    assert BEAD > dmax  # ... and jams against the ring (paper: bead 1 jams at ~4 s)
    assert facts["sphincter"]["fully_open_s"] <= 4.0
    assert facts["sphincter"]["bead_jams_at_4s"]


def test_sphincter_closing_gradually_from_5s_and_closed_at_9s(mot, facts):
    dmax = mot.table.sphincter_open_diameter
    assert np.all(mot.sphincter_diameter(np.arange(4.0, 4.9, 0.01)) == dmax)
    assert facts["sphincter"]["closing_start_s"] == pytest.approx(5.0, abs=0.2)
    assert facts["sphincter"]["closed_s"] == pytest.approx(9.0, abs=0.1)
    # gradual: monotone, through the intermediate diameters, over ~4 s
    t = np.arange(5.0, 9.0, 0.01)
    D = mot.sphincter_diameter(t)
    assert np.all(np.diff(D) <= 1e-15)
    assert mot.sphincter_diameter(7.0) == pytest.approx(0.5 * dmax, abs=0.15 * dmax)
    assert mot.sphincter_diameter(9.0) == 0.0
    # and it stays closed through the TAC
    assert np.all(mot.sphincter_diameter(np.arange(9.0, 12.5, 0.01)) == 0.0)


# --- the TAC ------------------------------------------------------------------------------------------------------


def test_tac_begins_at_9_5s_peaks_at_11s_and_relaxes_by_12_75s(facts):
    """REFERENCE §3: onset ~9.5 s, peak ~11 s, relaxed by ~12 s; the table's relaxation is calibrated to the
    paper's forward jet and ends at 12.64 s (docs/stomach.md, "The jets the TAC demands")."""
    tac = facts["tac"][0]
    assert tac["onset_s"] == pytest.approx(9.5, abs=0.25)
    assert tac["peak_s"] == pytest.approx(11.0, abs=0.25)
    assert tac["peak_s"] < tac["relaxed_s"] <= 12.75
    # the terminal antrum's peak occlusion within the literature's 0.58-0.8 (REFERENCE §3)
    assert 0.58 < tac["peak_occlusion"] <= 0.8
    assert tac["peak_contraction"] > 0.7


def test_before_the_tac_the_terminal_antrum_is_no_deeper_than_an_ordinary_acw(mot):
    term = (mot.ring_distance > 0) & (mot.ring_distance <= 30.0 * MM)
    c = mot.ring_contraction(np.arange(0.0, 9.3, 0.01))
    assert np.max(c[:, term]) < 0.6
    c = mot.ring_contraction(np.arange(12.1, 29.0, 0.01))  # relaxed until the next TAC
    assert np.max(c[:, term]) < 0.6


def test_the_cycle_repeats_every_20s_with_tacs_near_10_30_50s(mot, facts):
    t = np.linspace(0.0, 20.0, 97)
    assert np.allclose(mot.ring_contraction(t + 20.0), mot.ring_contraction(t), atol=1e-12)
    assert np.allclose(mot.sphincter_diameter(t + 40.0), mot.sphincter_diameter(t), atol=1e-15)
    peaks = [x["peak_s"] for x in facts["tac"]]
    assert len(peaks) == 3
    assert np.allclose(peaks, [10.0, 30.0, 50.0], atol=1.5)
    assert facts["tac_period_s"] == pytest.approx(20.0, abs=1e-9)
    assert np.allclose(facts["sphincter"]["opening_starts_s"], [2.0, 22.0, 42.0], atol=0.1)


# --- rings and nodes ----------------------------------------------------------------------------------------------


def test_ring_contraction_is_a_gaussian_pulse_of_the_local_width_and_amplitude(table):
    lone = MotilityTable(birth_period=200.0, birth_phase=0.0)  # one live wave at a time
    rings = np.linspace(0.142, 0.0, 55)
    for t in (5.0, 25.0, 39.8, 40.6):
        dw = float(front_distance(lone, t))
        sigma = float(lone.width_at(dw)) / (2 * math.sqrt(2 * math.log(2)))
        expect = lone.amplitude_at(dw) * np.exp(-0.5 * ((rings - dw) / sigma) ** 2)
        assert np.allclose(acw_contraction(lone, rings, t), expect, atol=1e-14)
        # half the amplitude one half-width from the front
        half = acw_contraction(lone, np.array([dw + 0.5 * lone.width_at(dw)]), t)
        assert half[0] == pytest.approx(0.5 * lone.amplitude_at(dw), rel=1e-9)


def test_ring_radii_and_the_sphincter_ring(mot):
    r0 = mot.ring_rest_radius
    for t in (0.0, 4.5, 11.0):
        r = mot.ring_radii(t)
        assert np.all(r <= r0 + 1e-15) and np.all(r >= 0.0)
    # the sphincter ring opens to the sphincter diameter, and closes completely
    assert 2 * mot.ring_radii(4.5)[-1] == pytest.approx(float(mot.sphincter_diameter(4.5)), rel=1e-9)
    assert mot.ring_radii(11.0)[-1] == 0.0


def test_nodes_on_a_ring_follow_that_ring_exactly(mot):
    rig = mot.rig
    geom = mot.geometry
    for t in (3.0, 10.4, 11.0, 26.0):
        x = mot.node_positions(t)
        c = mot.ring_contraction(t)
        for ring in geom.rings[5::7]:
            on = ring.vertices[np.abs(rig.s[ring.vertices] - ring.s) < 1e-9]
            on = on[np.linalg.norm(rig.radial[on], axis=1) > 0.5 * ring.rest_radius]  # the wall, not a cap
            # the displacement is the ring's radial contraction of each node
            disp = x[on] - rig.rest[on]
            assert np.allclose(disp, -c[ring.index] * rig.radial[on], atol=1e-15)
            rad = np.linalg.norm(x[on] - ring.centre, axis=1)
            assert np.mean(rad) == pytest.approx(mot.ring_radii(t)[ring.index], rel=1e-9)


def test_nodes_between_rings_blend_their_two_nearest_rings(mot):
    geom = mot.geometry
    k = 40
    mid = 0.5 * (geom.ring_s[k] + geom.ring_s[k + 1])
    foot, tan, _ = geom.centreline.evaluate(np.array([mid]))
    side = np.cross(tan[0], [0.0, 1.0, 0.0])
    p = foot[0] + 0.01 * side / np.linalg.norm(side)
    rig = geom.rig(p[None, :])
    c = mot.ring_contraction(10.5)
    assert rig.weight[0] == pytest.approx(0.5, abs=1e-6)
    disp = mot.node_displacement(10.5, rig)[0]
    assert np.linalg.norm(disp) == pytest.approx(0.01 * 0.5 * (c[k] + c[k + 1]), rel=1e-5)
    # far in the duodenum the wall does not move; the proximal cap follows ring 0
    s = mot.rig.s
    far = s > geom.centreline.pylorus_s + 1.01 * geom.ring_spacing
    assert np.count_nonzero(far) > 0
    assert np.all(mot.node_displacement(11.0)[far] == 0.0)
    cap = (s < 1e-12) & (np.linalg.norm(mot.rig.radial, axis=1) < 0.5 * geom.rings[0].rest_radius)
    assert np.count_nonzero(cap) > 0
    c0 = mot.ring_contraction(3.0)[0]
    assert np.allclose(mot.node_displacement(3.0)[cap], -c0 * mot.rig.radial[cap], atol=1e-15)


def test_node_velocities_and_bounds(mot):
    t = 10.8
    v = mot.node_velocities(t)
    fd = (mot.node_positions(t + 1e-4) - mot.node_positions(t - 1e-4)) / 2e-4
    assert np.allclose(v, fd, atol=1e-5)
    vmax = mot.max_speed()
    assert 0.0 < vmax < 0.1  # m/s: wall speeds of mm/s to cm/s
    assert np.max(np.linalg.norm(v, axis=1)) <= 1.05 * vmax
    assert mot.max_displacement() == pytest.approx(32.3 * MM, rel=1e-6)
    # the wall stays closed and shrinks during the TAC
    m = mot.geometry.mesh.copy()
    m.vertices = mot.node_positions(11.0)
    assert 0.0 < m.volume < mot.geometry.mesh.volume


# --- the table as scene data --------------------------------------------------------------------------------------


def test_table_round_trips_through_json(table):
    data = json.loads(json.dumps(table.to_dict()))
    back = MotilityTable.from_dict(data)
    assert back == table
    assert MotilityTable.from_dict({}) == table
    custom = MotilityTable.from_dict({"birth_period_s": 15.0, "rows": {
        "distance_m": [0.1, 0.0], "speed_m_s": [0.003, 0.003], "amplitude": [0.5, 0.5], "width_m": [0.02, 0.02]}})
    assert custom.distance == (0.0, 0.1) and custom.birth_period == 15.0
    assert custom.lifetime == pytest.approx(0.1 / 0.003)
    sphincter_diameter(custom, np.linspace(0, 30, 7))  # evaluates


@pytest.mark.parametrize("kwargs, match", [
    ({"speed": (0.0,) * len(DEFAULT_ROWS)}, "speeds must be positive"),
    ({"amplitude": (1.5,) * len(DEFAULT_ROWS)}, "amplitudes"),
    ({"width": (-1.0,) * len(DEFAULT_ROWS)}, "widths"),
    ({"distance": (0.0, 0.1), "speed": (1.0,), "amplitude": (0.1, 0.1), "width": (0.01, 0.01)}, "rows"),
    ({"distance": (0.01, 0.1), "speed": (1, 1), "amplitude": (0.1, 0.1), "width": (0.01, 0.01)}, "pylorus"),
    ({"distance": (0.0, 0.1, 0.1), "speed": (1, 1, 1), "amplitude": (0, 0, 0), "width": (1, 1, 1)}, "distinct"),
    ({"birth_period": 0.0}, "birth_period"),
    ({"sphincter_closed": 0.05}, "sphincter distances"),
    ({"sphincter_closed_diameter": 0.02}, "closed_diameter"),
])
def test_bad_tables_are_refused(kwargs, match):
    with pytest.raises(InputError, match=match):
        MotilityTable(**kwargs)


def test_from_dict_refuses_unknown_keys():
    with pytest.raises(InputError, match="unknown keys"):
        MotilityTable.from_dict({"period": 20})
    with pytest.raises(InputError, match="columns"):
        MotilityTable.from_dict({"rows": {"distance_m": [0, 1]}})


def test_a_table_shorter_than_the_antrum_is_refused(mot):
    short = MotilityTable(distance=(0.0, 0.1), speed=(0.003, 0.003), amplitude=(0.3, 0.3), width=(0.02, 0.02))
    with pytest.raises(InputError, match="short of the proximal ring"):
        AntralMotility(mot.geometry, short)


def test_wall_particle_layers_move_with_their_surface_point(mot):
    import warpgut as wg

    geom = mot.geometry
    samples = wg.sample_mesh(geom.mesh, 4e-3, fluid_side="inside", layers=2)
    rig = geom.rig_samples(samples)
    n = len(samples) // 2
    d = mot.node_displacement(11.0, rig)
    assert np.allclose(d[:n], d[n:], atol=1e-15)  # layer 2 (behind) moves exactly like layer 1
    assert np.max(np.linalg.norm(d, axis=1)) > 5e-3
    # the surface layer rigged on its own agrees with the vertex rig where the samples are mesh vertices
    solo = geom.rig(samples.points[:n])
    assert np.allclose(mot.node_displacement(11.0, solo), d[:n], atol=1e-12)


def test_min_gap_bounds_every_ring_and_leaves_wider_rings_alone(mot):
    # a min_gap of 3 mm: no ring narrower than 3 mm across (the closed sphincter), the rest unchanged
    gap = 3.0 * MM
    narrow = mot.with_min_gap(gap)
    t = np.arange(0.0, 20.0, 0.05)
    r, rn = mot.ring_radii(t), narrow.ring_radii(t)
    assert r.min() < 0.25 * gap  # the table alone closes rings below the gap (the sphincter at 0 s)
    assert rn.min() >= 0.5 * gap * (1.0 - 1e-12)
    wide = r >= 0.5 * gap
    np.testing.assert_array_equal(rn[wide], r[wide])
    np.testing.assert_allclose(rn[~wide], 0.5 * gap, rtol=1e-12)
    # the nodes blend bounded rings; min_gap 0 is the table's own motion
    assert narrow.node_contraction(11.0).max() <= narrow.max_contraction.max()
    assert narrow.with_min_gap(0.0).ring_radii(t).min() == r.min()
    with pytest.raises(InputError, match="min_gap"):
        mot.with_min_gap(-1.0e-3)


def test_neck_gap_bounds_the_antral_rings_and_min_gap_the_sphincter(mot):
    # neck_gap 10 mm, min_gap 1 mm: the TAC's neck (0.72 of ~28 mm at 27 mm before the pylorus, ~7.9 mm across
    # at 11 s) held at 10 mm, the closed sphincter at 1 mm; rings wider than their bound move as the table says
    gap, neck = 1.0 * MM, 10.0 * MM
    both = mot.with_min_gap(gap, neck)
    t = np.arange(0.0, 20.0, 0.05)
    r, rb = mot.ring_radii(t), both.ring_radii(t)
    k = mot.sphincter_ring
    antral = np.ones(r.shape[-1], dtype=bool)
    antral[k] = False
    bound = np.where(antral, 0.5 * neck, 0.5 * gap)
    assert r[:, antral].min() < 0.5 * 0.85 * neck and r[:, k].min() < 0.5 * gap  # the table closes both below
    np.testing.assert_allclose(rb.min(axis=0)[r.min(axis=0) < bound], bound[r.min(axis=0) < bound], rtol=1e-12)
    wide = r >= bound
    np.testing.assert_array_equal(rb[wide], r[wide])
    # None keeps min_gap for every ring, as before
    np.testing.assert_array_equal(mot.with_min_gap(gap).ring_radii(t), mot.with_min_gap(gap, gap).ring_radii(t))
    assert mot.with_min_gap(gap).neck_gap == gap
    with pytest.raises(InputError, match="neck_gap"):
        mot.with_min_gap(gap, -1.0e-3)
