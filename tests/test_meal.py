"""Meal scenes end to end on the CPU device (issue 4): the USD scene round trip, bad scenes refused before any
compute, and a tiny run whose USD and HDF5 outputs open with pxr and h5py, with time samples at the output
interval, and whose resumed continuation repeats the uninterrupted run."""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_RUN

import warpgut as wg
from warpgut.stomach.author import PAPER_SCENES, author_scene
from warpgut.stomach.scene import BeadSpec, check_scene, read_scene, with_overrides, write_scene

DX = 3.0e-3  # coarse: the beads are 4 particles across; enough for the pipeline, not for the physics
# the fixtures eb_scene (the EB baseline at DX) and tiny_runs are in conftest.py (tests/test_run_safety.py
# uses them too)


def test_paper_scenes_round_trip_through_usd(tmp_path, eb_scene):
    from pxr import Usd, UsdPhysics

    path = write_scene(eb_scene, tmp_path / "eb.usda")
    back = read_scene(path)
    assert back.procedural == eb_scene.procedural and back.fill_level == eb_scene.fill_level
    assert [b.name for b in back.beads] == [f"bead{k}" for k in range(1, 7)]
    for a, b in zip(eb_scene.beads, back.beads):
        assert np.allclose(a.center, b.center, atol=1e-9) and math.isclose(a.diameter, b.diameter, rel_tol=1e-6)
    assert back.materials["eb_ts0025"] == eb_scene.materials["eb_ts0025"]
    assert back.motility == eb_scene.motility_table().to_dict()
    assert (back.friction, back.restitution, back.gravity) == (0.25, 0.6, pytest.approx((0.0, 0.0, -9.81)))
    stage = Usd.Stage.Open(str(path))
    mat = stage.GetPrimAtPath("/World/Materials/eb_ts0025")
    assert mat.HasAPI(UsdPhysics.MaterialAPI) and mat.GetAttribute("warpgut:thresholdStrain").Get() == 0.025
    # the geometry rebuilt from the scene is the procedural one: same volume to rounding
    assert back.geometry().antral_volume == pytest.approx(eb_scene.geometry().antral_volume, rel=1e-12)
    # the looks: each bead's colour and the stomach's opacity come back (the writer's palette where unset)
    assert back.beads[0].color == pytest.approx((0.5, 0.2, 0.7)) and back.wall_opacity == pytest.approx(0.3)
    looks = with_overrides(back, wall_opacity=0.6)
    looks.beads = [BeadSpec(b.name, b.center, b.diameter, b.material, (1.0, 0.0, 0.25)) for b in back.beads]
    again = read_scene(write_scene(looks, tmp_path / "looks.usda"))
    assert again.wall_opacity == pytest.approx(0.6) and again.beads[3].color == pytest.approx((1.0, 0.0, 0.25))
    assert set(PAPER_SCENES) == {"liquid_only", "ep_ys100", "ep_ys250", "ep_ys500", "eb_ts0025", "eb_ts001", "eb_ts005"}


@pytest.mark.parametrize("change, words", [
    (lambda s: s.beads.__setitem__(0, BeadSpec("bead1", (0.0, 0.2, -0.05), 0.0127, s.beads[0].material)),
     "outside the stomach wall"),
    (lambda s: setattr(s, "fill_level", -0.06), "above the fill level"),
    (lambda s: s.beads.__setitem__(1, BeadSpec("bead2", tuple(np.add(s.beads[0].center, (0.005, 0, 0))), 0.0127,
                                               s.beads[1].material)), "overlap"),
    (lambda s: s.beads.__setitem__(0, BeadSpec("bead1", s.beads[0].center, 0.0127, "jelly")), "not defined"),
    (lambda s: setattr(s, "wall_opacity", 1.5), "opacity must lie in"),
])
def test_bad_scene_is_refused_before_compute(eb_scene, change, words):
    scene = with_overrides(eb_scene)
    scene.beads = list(eb_scene.beads)
    change(scene)
    with pytest.raises(wg.InputError, match=words):
        check_scene(scene)


def test_bad_scene_files_are_refused(tmp_path, eb_scene):
    with pytest.raises(wg.InputError, match="not found"):
        read_scene(tmp_path / "missing.usda")
    path = str(write_scene(eb_scene, tmp_path / "eb.usda"))
    with open(path) as f:
        text = f.read()
    bad = tmp_path / "typo.usda"
    bad.write_text(text.replace("double warpgut:thresholdStrain", "double warpgut:thresholdStrian"))
    with pytest.raises(wg.InputError, match="unknown attribute 'warpgut:thresholdStrian'"):
        read_scene(bad)
    shared = write_scene(eb_scene, tmp_path / "shared" / "eb.usda", stomach_file=tmp_path / "shared" / "antrum.usda")
    assert read_scene(shared).beads == eb_scene.beads
    (tmp_path / "shared" / "antrum.usda").unlink()
    with pytest.raises(wg.InputError, match="missing file './antrum.usda'"):
        read_scene(shared)
    neg = tmp_path / "neg.usda"
    neg.write_text(text.replace("double warpgut:bulkModulus = 21000", "double warpgut:bulkModulus = -21000"))
    with pytest.raises(wg.InputError, match="bulk_modulus"):
        read_scene(neg)
    # a user mesh with a hole: the procedural marker removed and one triangle dropped
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(path)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Stomach"))
    idx = list(mesh.GetFaceVertexIndicesAttr().Get())
    mesh.GetFaceVertexIndicesAttr().Set(idx[3:])
    mesh.GetFaceVertexCountsAttr().Set([3] * (len(idx) // 3 - 1))
    stage.GetPrimAtPath("/World/Stomach").RemoveProperty("warpgut:procedural")
    stage.Export(str(tmp_path / "open.usda"))
    with pytest.raises(wg.InputError, match="watertight|open"):
        read_scene(tmp_path / "open.usda").geometry()


def test_author_places_random_beads_without_overlap(tmp_path):
    scene = author_scene("rand", beads=4, diameter=0.01, material={"kind": "elastic"}, placement="random", seed=3,
                         fluid_volume=120e-6, dx=DX)
    c = np.array([b.center for b in scene.beads])
    gaps = np.linalg.norm(c[:, None] - c[None], axis=-1)[np.triu_indices(4, 1)] - 0.01
    assert len(scene.beads) == 4 and gaps.min() >= DX
    assert scene.fill_level < 0.0 and np.all(c[:, 2] + 0.005 <= scene.fill_level)
    back = read_scene(write_scene(scene, tmp_path / "rand.usd"))
    assert np.allclose([b.center for b in back.beads], c)


def test_author_of_a_paper_scene_keeps_the_motility_given(tmp_path):
    """`warpgut author --paper NAME --motility FILE` writes the paper's meal with that table (it was dropped once)."""
    from warpgut.cli import main
    from warpgut.stomach.motility import MotilityTable

    table = Path(__file__).resolve().parents[1] / "scenes" / "motility_near_occlusion.json"
    out = tmp_path / "liq.usda"
    assert main(["author", "--paper", "liquid_only", "--motility", str(table), str(out)]) == 0
    back = read_scene(out).motility_table()
    assert back == MotilityTable.from_dict(json.loads(table.read_text())) and back != MotilityTable()


@pytest.mark.parametrize("tol", [0.0, 1.0, -0.1])
@pytest.mark.parametrize("phase", ["density_tolerance", "solid_density_tolerance"])
def test_run_refuses_a_density_tolerance_outside_0_1_before_building(tmp_path, eb_scene, tol, phase):
    from warpgut.stomach.run import run_meal

    with pytest.raises(wg.InputError, match=f"^{phase} must lie in"):
        run_meal(eb_scene, out=str(tmp_path), device="cpu", progress=False, **{phase: tol})
    assert not list(tmp_path.iterdir())  # refused before any output or build


def test_a_meal_run_stopped_by_the_liquids_bound_says_how_to_go_on(tmp_path, eb_scene):
    # stopped at its first output, it has no checkpoint to resume from (test_run_safety: one that has)
    from warpgut.stomach.run import run_meal

    with pytest.raises(wg.InstabilityError, match="start again with --overwrite --density-tolerance") as e:
        run_meal(eb_scene, out=str(tmp_path), device="cpu", end_time=0.002, output_interval=0.002, settle=False,
                 progress=False, log=lambda *a: None, density_tolerance=1e-9)
    assert e.value.report["fluid_density_error"] > 1e-9 and "in the liquid" in str(e.value)


def test_a_meal_run_stopped_by_the_beads_bound_says_how_to_go_on(tmp_path, eb_scene):
    from warpgut.stomach.run import run_meal

    with pytest.raises(wg.InstabilityError, match="start again with --overwrite --solid-density-tolerance") as e:
        run_meal(eb_scene, out=str(tmp_path), device="cpu", end_time=0.002, output_interval=0.002, settle=False,
                 progress=False, log=lambda *a: None, solid_density_tolerance=1e-9)
    rep = e.value.report
    assert rep["solid_density_error"] > 1e-9 and rep["fluid_density_error"] <= 0.1 and "in a solid" in str(e.value)
    assert (tmp_path / "eb_ts0025.h5").exists()  # the outputs so far are kept


def test_a_run_without_the_bar_logs_a_line_an_output(tiny_runs):
    full, _ = tiny_runs
    rows = [ln for ln in full["log"] if ln.startswith("warpgut: t = ")]
    assert len(rows) == 3  # the outputs after t = 0
    steps = [int(ln.split("step ")[1].split(",")[0]) for ln in rows]
    assert steps == sorted(steps) and steps[-1] == full["steps"]
    assert float(rows[-1].split("t = ")[1].split(" s")[0]) == pytest.approx(full["end_time"], abs=5e-5)


def test_run_outputs_open_with_time_samples_at_the_output_interval(tiny_runs, eb_scene):
    import h5py
    from pxr import Usd, UsdGeom

    full, _ = tiny_runs
    stage = Usd.Stage.Open(full["outputs"]["usd"])
    tps = stage.GetTimeCodesPerSecond()
    assert tps == pytest.approx(500.0)
    wall = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach")).GetPointsAttr().GetTimeSamples()
    bead = UsdGeom.Points(stage.GetPrimAtPath("/Run/Beads/bead1")).GetPointsAttr().GetTimeSamples()
    with h5py.File(full["outputs"]["hdf5"], "r") as f:
        t = f["metrics/time"][()]
        assert len(t) == 4 and np.allclose(np.diff(t), 0.002, atol=3e-4)  # outputs at the first step past each
        # the frames on the output times' codes (integers), the state's time beside them
        assert wall == bead == [0.0, 1.0, 2.0, 3.0]
        clock = stage.GetPrimAtPath("/Run").GetAttribute("warpgut:time")
        assert np.allclose([clock.Get(c) for c in wall], t, rtol=1e-12)
        # the bead's surface, the area measure's, at every frame (a closed mesh: area within 1e-4 of the metric's);
        # its points coloured by damage (a brittle bead)
        surf = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/BeadSurfaces/bead1"))
        assert surf.GetPointsAttr().GetTimeSamples() == wall
        import trimesh

        last = trimesh.Trimesh(np.array(surf.GetPointsAttr().Get(3.0)),
                               np.array(surf.GetFaceVertexIndicesAttr().Get(3.0)).reshape(-1, 3), process=False)
        assert last.is_watertight
        assert last.area == pytest.approx(f["metrics/beads/bead1/surface_area"][3], rel=1e-4)
        points = stage.GetPrimAtPath("/Run/Beads/bead1")
        assert points.GetAttribute("warpgut:colourField").Get() == "damage"
        assert f["metrics/beads/bead1/fragments"][()].tolist() == [1.0] * 4
        # one fragment and no debris: the largest fragment's elongation is the whole bead's
        b1 = f["metrics/beads/bead1"]
        whole = b1["debris_particles"][()] == 0
        assert whole[0] and np.allclose(b1["largest_fragment_elongation"][whole], b1["elongation"][whole], rtol=1e-12)
        assert np.all(np.isfinite(b1["largest_fragment_elongation"][()]))
        # the paper's counts: the pieces off the bead, each fully damaged particle one of them
        assert np.array_equal(b1["detached_fragments"][()], b1["fragments"][()] - 1 + b1["debris_particles"][()])
        assert b1["detached_fragments"].attrs["unit"] == "count" and b1["surface_area_with_debris"].attrs["unit"] == "m^2"
        assert np.all(b1["surface_area_with_debris"][()] >= b1["surface_area"][()])
        assert np.all(f["metrics/flow/leaked_particles"][()] == 0)
        # how near the health check's density bounds the run came: the largest rho / rho0 of the liquid and of each
        # bead at each output, those of the snapshot's particles
        last, nf = f["snapshots/000003"], full["fluid"]
        rho, body = last["rho"][()], last["body"][()]
        assert f["metrics/flow/peak_density_ratio"][3] == pytest.approx(rho[:nf].max() / eb_scene.fluid.density)
        for k, bead in enumerate(eb_scene.beads):
            ref = eb_scene.materials[bead.material].density
            got = f[f"metrics/beads/{bead.name}/peak_density_ratio"][3]
            assert got == pytest.approx(rho[nf:][body == k].max() / ref) and 0.9 < got < 1.1
        assert np.all(np.isfinite(f["metrics/beads/bead3/surface_area"][()]))
        snap = f["snapshots/000003"]
        assert snap["x"].shape == (full["particles"], 3) and snap["damage"].shape == (full["solid"],)
        assert json.loads(f.attrs["scene"])["beads"][0]["name"] == "bead1"


def test_resumed_run_repeats_the_uninterrupted_one(tiny_runs):
    import h5py

    full, resumed = tiny_runs
    with h5py.File(full["outputs"]["hdf5"], "r") as a, h5py.File(resumed["outputs"]["hdf5"], "r") as b:
        assert a["checkpoint"].attrs["step"] == b["checkpoint"].attrs["step"]
        for k in ("particle_x", "particle_v", "particle_rho", "solid_stress", "solid_damage", "contact_xi"):
            assert np.array_equal(a["checkpoint"][k][()], b["checkpoint"][k][()]), k
        assert np.array_equal(a["metrics/time"][()], b["metrics/time"][()])
        assert np.array_equal(a["metrics/beads/bead1/centroid"][()], b["metrics/beads/bead1/centroid"][()])
        assert len(a["snapshots"]) == len(b["snapshots"]) == 4


def test_a_resumed_runs_wall_time_is_the_sum_of_its_calls(tiny_runs):
    """run_wall_s: an uninterrupted run's is its call's wall time; a resumed run's is its call's plus the wall time
    its checkpoint recorded, which the first call wrote at its last output, before its summary."""
    import json

    import h5py

    full, resumed = tiny_runs
    first = resumed["first_call"]
    assert full["run_wall_s"] == full["wall_s"] > 0 and first["run_wall_s"] == first["wall_s"] > 0
    before = resumed["run_wall_s"] - resumed["wall_s"]  # what the resume read from the first call's checkpoint
    assert 0 < before <= first["wall_s"]
    assert before > 0.2 * first["wall_s"]  # the first call's stepping and outputs, not only its start
    with h5py.File(resumed["outputs"]["hdf5"], "r") as f:  # the final checkpoint's sum: all but the summary's end
        ckpt = json.loads(f["checkpoint"].attrs["extra"])["wall_s"]
    assert before + 0.2 * resumed["wall_s"] < ckpt <= resumed["run_wall_s"]


def test_the_run_keeps_its_min_gap_kernel_and_interval_and_resume_refuses_others(tiny_runs, eb_scene):
    import os

    import h5py

    from warpgut.errors import InputError
    from warpgut.stomach.meal import KERNEL, MIN_GAP
    from warpgut.stomach.run import run_meal

    full, _ = tiny_runs
    with h5py.File(full["outputs"]["hdf5"], "r") as f:
        assert f.attrs["min_gap"] == pytest.approx(MIN_GAP * DX, rel=1e-12)
        assert f.attrs["kernel"] == KERNEL == "cubic_tc"
        assert bool(f.attrs["wall_crowding"])  # the penalty's crowding divisor (kernels/fluid.py), on for meals
        # the sphincter, closed by the table over the run's first 6 ms, is reported as the wall holds it: min_gap open
        np.testing.assert_allclose(f["metrics/flow/sphincter_diameter"][:], MIN_GAP * DX, rtol=1e-6)
    for other in ({"min_gap": 0.0}, {"kernel": "cubic"}, {"integrator": "pec"}):
        with pytest.raises(InputError, match="min_gap, kernel, integrator, wall sampling and particle order"):
            run_meal(eb_scene, out=os.path.dirname(full["outputs"]["hdf5"]), end_time=0.008, resume=True,
                     device="cpu", settle=False, progress=False, log=lambda *a: None, **other)
    # its outputs go on every 2 ms, at the frames it numbered: another interval is refused before the build
    with pytest.raises(InputError, match="every 0.002 s; resume it with that interval"):
        run_meal(eb_scene, out=os.path.dirname(full["outputs"]["hdf5"]), end_time=0.008, resume=True,
                 device="cpu", settle=False, progress=False, log=lambda *a: None, output_interval=0.001)


def test_a_resume_may_widen_the_neck_only_where_the_wall_does_not_move(tiny_runs, eb_scene, tmp_path):
    import shutil

    import h5py

    from warpgut.errors import InputError
    from warpgut.stomach.meal import MIN_GAP
    from warpgut.stomach.run import run_meal

    full, _ = tiny_runs
    src = Path(full["outputs"]["hdf5"]).parent
    kw = {"device": "cpu", "settle": False, "progress": False, "log": lambda *a: None, "resume": True,
          "density_tolerance": TINY_RUN["density_tolerance"]}  # the unsettled tiny run's bound, as it was run
    with h5py.File(full["outputs"]["hdf5"], "r") as f:
        t0 = float(f["checkpoint"].attrs["time"])
        assert f.attrs["neck_gap"] == f.attrs["min_gap"] == pytest.approx(MIN_GAP * DX, rel=1e-12)
    mot = eb_scene.wall_driver()
    antral = np.delete(2.0 * mot.ring_radii(t0), mot.sphincter_ring)
    squeezed = np.delete(mot.ring_contraction(t0), mot.sphincter_ring)
    assert squeezed.max() > 0.3  # an ACW under way at the checkpoint
    # wider than the most contracted ring at the checkpoint: the wall would jump there, refused before any step
    shutil.copytree(src, tmp_path / "wide")
    with pytest.raises(InputError, match="would move the wall at the resume"):
        run_meal(eb_scene, out=str(tmp_path / "wide"), end_time=0.008, neck_gap=1.01 * antral[squeezed.argmax()],
                 **kw)
    # narrower than every antral ring then: the run goes on with it, and the file says from when
    shutil.copytree(src, tmp_path / "ok")
    neck = 0.5 * (MIN_GAP * DX + antral.min())
    assert neck > MIN_GAP * DX
    res = run_meal(eb_scene, out=str(tmp_path / "ok"), end_time=0.008, neck_gap=neck, **kw)
    with h5py.File(res["outputs"]["hdf5"], "r") as f:
        assert f.attrs["neck_gap"] == pytest.approx(neck, rel=1e-12)
        assert json.loads(f.attrs["neck_gap_from"]) == [[0.0, pytest.approx(MIN_GAP * DX)], [t0, pytest.approx(neck)]]
        assert f["metrics/time"][-1] >= 0.008 - 1e-4 and json.loads(f["checkpoint"].attrs["extra"])["neck_gap"] == neck


def test_a_resume_without_its_usd_writes_a_new_one_from_the_checkpoint(tiny_runs, eb_scene, tmp_path):
    import shutil

    import h5py
    from pxr import Usd, UsdGeom

    from warpgut.stomach.run import run_meal

    full, _ = tiny_runs
    shutil.copytree(Path(full["outputs"]["hdf5"]).parent, tmp_path / "h5only")
    (tmp_path / "h5only" / "eb_ts0025.usd").unlink()
    lines = []
    res = run_meal(eb_scene, out=str(tmp_path / "h5only"), end_time=0.010, resume=True, device="cpu", settle=False,
                   progress=False, log=lines.append, density_tolerance=0.2)  # as conftest.TINY_RUN
    assert any("a new one from t = " in ln for ln in lines)
    with h5py.File(res["outputs"]["hdf5"], "r") as f:
        t = f["metrics/time"][()]
        t0 = t[3]  # the checkpoint of the 6 ms run, its fourth output
        assert len(t) == 6 and t[-1] >= 0.010 - 1e-4
    stage = Usd.Stage.Open(res["outputs"]["usd"])
    tps = stage.GetTimeCodesPerSecond()
    codes = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach")).GetPointsAttr().GetTimeSamples()
    assert codes == [4.0, 5.0] and tps == pytest.approx(500.0)  # the frames after the checkpoint, at 8 and 10 ms
    clock = stage.GetPrimAtPath("/Run").GetAttribute("warpgut:time")
    np.testing.assert_allclose([clock.Get(c) for c in codes], t[4:], rtol=1e-12)
    assert clock.Get(codes[0]) > t0


def test_a_run_carried_as_its_resume_only_file_goes_on_as_the_whole_one(tiny_runs, eb_scene, tmp_path):
    # tools/compact_run.py --resume-only: no snapshots, no USD, a checkpoint without the wall's arrays; resumed, it
    # repeats the resume of the whole file bit for bit (the wall put where its motion has it at that time)
    import shutil

    import h5py
    from _tools import load_tool

    from warpgut.stomach.run import run_meal

    full, _ = tiny_runs
    src = Path(full["outputs"]["hdf5"])
    shutil.copytree(src.parent, tmp_path / "whole")
    load_tool("compact_run").main([str(src), str(tmp_path / "slim" / src.name), "--resume-only"])
    with h5py.File(tmp_path / "slim" / src.name, "r") as f:
        assert len(f["snapshots"]) == 0 and not any(k.startswith("wall_") for k in f["checkpoint"])
        assert "particle_x" in f["checkpoint"] and len(f["metrics/time"]) == 4
    kw = {"end_time": 0.008, "resume": True, "device": "cpu", "settle": False, "progress": False,
          "log": lambda *a: None, "density_tolerance": TINY_RUN["density_tolerance"]}
    a = run_meal(eb_scene, out=str(tmp_path / "whole"), **kw)
    b = run_meal(eb_scene, out=str(tmp_path / "slim"), **kw)
    with h5py.File(a["outputs"]["hdf5"], "r") as fa, h5py.File(b["outputs"]["hdf5"], "r") as fb:
        assert fa["checkpoint"].attrs["step"] == fb["checkpoint"].attrs["step"] > full["steps"]
        for k in fa["checkpoint"]:
            assert np.array_equal(fa["checkpoint"][k][()], fb["checkpoint"][k][()]), k
        assert np.array_equal(fa["metrics/time"][()], fb["metrics/time"][()])


def test_time_sampled_stomach_points_drive_the_wall(tmp_path, eb_scene):
    """A scene whose stomach mesh carries time-sampled points (here the motility's own vertex positions every
    2 ms) is driven by them: it round-trips through USD, and its wall particles at a sample time lie where the
    ring-rigged wall puts them: 99 % within 5 % of dx, all within 25 % (near the closed sphincter, where the
    coarse triangles' linear interpolation departs most from the rig's per-particle blend). With either wall the
    liquid starts out of every wall node's penalty reach (ModelBuilder.in_penalty_reach on the host's frame of the
    wall at t = 0, which is the device's), so at least 0.9 dx from every wall particle, and the duodenum is full: its
    particles' volume within 6 % of its lumen beyond the pylorus section (a lattice kept dx/2 inside the wall held
    26 % less at this dx; the closed sphincter's reach keeps 4 of the 657 points that the old 0.9 dx rule let in)."""
    from scipy.spatial import cKDTree

    from warpgut.stomach.meal import build_meal, duodenal_lumen

    liquid = with_overrides(eb_scene)
    liquid.beads, liquid.materials = [], {}
    times = np.array([0.0, 0.002, 0.004, 0.006])
    mot = liquid.wall_driver()
    samples = np.array([mot.node_positions(t) for t in times])
    sampled = with_overrides(liquid, wall_samples=(times, samples))
    back = read_scene(write_scene(sampled, tmp_path / "sampled.usda"))
    assert np.allclose(back.wall_samples[0], times) and np.abs(back.wall_samples[1] - samples).max() < 1e-7
    walls = []
    for scene in (liquid, back):
        model, info = build_meal(scene, device="cpu")
        solver = wg.SolverWCSPH(model)
        st = model.state()
        solver.update_walls(0.0, *solver.wall_arrays(st))
        x_fluid = st.particle_x.numpy()[:model.fluid_count].astype(np.float64)
        gap, _ = cKDTree(st.wall_x.numpy()).query(x_fluid, distance_upper_bound=2.0 * DX)  # bounded: fast
        assert gap.min() >= 0.9 * DX * (1.0 - 1e-5)
        p, n = info.pylorus_point, info.pylorus_tangent
        lumen = duodenal_lumen(mot.node_positions(0.0), info.geometry.mesh.faces, p, n)
        duodenal = np.count_nonzero((x_fluid - p) @ n > 0.0) * DX**3
        assert duodenal == pytest.approx(lumen, rel=0.06)
        solver.update_walls(0.004, *solver.wall_arrays(st))
        walls.append((st.wall_x.numpy(), st.wall_normal.numpy()))
    assert (model.wall_sampled_motion is not None) and walls[0][0].shape == walls[1][0].shape
    err = np.linalg.norm(walls[0][0] - walls[1][0], axis=1)
    assert np.percentile(err, 99) < 0.05 * DX and err.max() < 0.25 * DX
    cos = np.sum(walls[0][1] * walls[1][1], axis=1)
    assert np.percentile(cos, 1) > 0.99


def test_default_run_on_the_cpu_preset_settles_and_runs(tmp_path):
    """`warpgut run` with no scene (the EP baseline on the CPU preset, dx 2.5 mm, to 0.05 s): the settle and the run
    stay healthy (a closed-sphincter blow-up in the settle once escaped the tiny scenes), no liquid goes through the
    wall and the liquid's mass is the same in every metrics row."""
    import h5py

    from warpgut.stomach.run import run_meal

    res = run_meal(None, out=str(tmp_path), device="cpu", progress=False, log=lambda *a: None)
    assert res["steps"] > 100 and res["last"]["flow/leaked_particles"] == 0
    with h5py.File(res["outputs"]["hdf5"], "r") as f:
        mass = f["metrics/flow/fluid_mass"][:]
    assert len(mass) >= 2 and np.all(mass == mass[0]) and mass[0] > 0.0


def test_sphincter_flux_of_a_uniform_stream_is_its_speed_times_the_section():
    """The throat metrics of a plug flow u along the pylorus axis through a lumen of radius R (a lattice at dx,
    tilted): mean and peak axial speed u, volume rate u dx^2 times the particles in one section (and u pi R^2 within
    the 4 % by which a lattice disc 8 dx in radius misses the disc's area)."""
    from types import SimpleNamespace

    from warpgut.stomach.probes import flow_metrics

    dx, R, u = 5.0e-4, 4.0e-3, 0.015
    tangent = np.array([0.6, 0.0, -0.8])
    g = np.arange(-12, 13) * dx
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    p = p[np.hypot(p[:, 0], p[:, 1]) < R]  # a cylinder along z, turned onto the tangent
    e1 = np.cross(tangent, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(tangent, e1)
    origin = np.array([0.09, 0.0, -0.065])
    x = origin + p[:, :1] * e1 + p[:, 1:2] * e2 + p[:, 2:] * tangent
    v = np.tile(u * tangent, (len(x), 1))
    info = SimpleNamespace(pylorus_point=origin, pylorus_tangent=tangent, motility=None,
                           geometry=SimpleNamespace(rings=[SimpleNamespace(rest_radius=2.0 * R)]))
    m = flow_metrics(SimpleNamespace(fluid_count=len(x)), info, x, v, dx, {"t": 0.0, "t_prev": 0.0, "duo": 0.0})
    assert m["flow/sphincter_speed"] == pytest.approx(u, rel=1e-6)
    assert m["flow/sphincter_peak_speed"] == pytest.approx(u, rel=1e-6)
    disc = np.count_nonzero(p[:, 2] == 0.0)  # the lattice's particles in one section
    assert m["flow/sphincter_flux"] == pytest.approx(u * disc * dx**2, rel=1e-6)
    assert m["flow/sphincter_flux"] == pytest.approx(u * math.pi * R**2, rel=0.05)


def test_the_terminal_jets_are_reported_as_distributions():
    """In the terminal 30 mm before the pylorus, liquid moving back at speeds 1, 2, ..., 100 mm/s and forward at
    10 mm/s: the retrograde median 50.5 mm/s, 95th percentile 95.05 mm/s (numpy's linear interpolation), fastest 100
    mm/s; the forward all 10 mm/s; liquid outside the region counts in none."""
    from types import SimpleNamespace

    from warpgut.stomach.probes import flow_metrics

    tangent = np.array([1.0, 0.0, 0.0])
    origin = np.zeros(3)
    back = np.linspace(1e-3, 0.1, 100)
    x = np.concatenate([np.tile([-0.01, 0.0, 0.0], (110, 1)), [[-0.05, 0.0, 0.0]]])  # the last beyond 30 mm
    vt = np.concatenate([-back, np.full(10, 0.01), [-5.0]])
    v = vt[:, None] * tangent
    info = SimpleNamespace(pylorus_point=origin, pylorus_tangent=tangent, motility=None,
                           geometry=SimpleNamespace(rings=[SimpleNamespace(rest_radius=0.005)]))
    m = flow_metrics(SimpleNamespace(fluid_count=len(x)), info, x, v, 1e-3, {"t": 0.0, "t_prev": 0.0, "duo": 0.0})
    assert m["flow/peak_retrograde_speed"] == pytest.approx(0.1)
    assert m["flow/retrograde_speed_median"] == pytest.approx(0.0505)
    assert m["flow/retrograde_speed_p95"] == pytest.approx(0.09505)
    assert m["flow/forward_speed_median"] == pytest.approx(0.01) and m["flow/forward_speed_p95"] == pytest.approx(0.01)


def test_equalize_duodenum_gives_the_closed_part_the_antrums_hydrostatic_pressure():
    """equalize_duodenum on a still block split by a 'pylorus' plane x = 0: the particles beyond it take the Tait
    density of rho0 g depth below the other part's free surface (its top particle + dx/2), their masses scale so
    that m / rho stays, and the other part is left as it was."""
    from types import SimpleNamespace

    from warpgut.stomach.meal import equalize_duodenum

    dx, g = 2.0e-3, 9.81
    b = wg.ModelBuilder(dx, gravity=(0.0, 0.0, -g), reference_speed=1.0)
    fluid = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.01))
    b.add_fluid_block((-0.02, -0.01, -0.03), (0.02, 0.01, 0.0), fluid)
    b.set_bounds((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
    model = b.finalize("cpu")
    sim = wg.Simulation(model)
    x = sim.state.particle_x.numpy().astype(np.float64)
    rho_before, m_before = sim.state.particle_rho.numpy().copy(), model.particle_mass.numpy().copy()
    info = SimpleNamespace(pylorus_point=np.zeros(3), pylorus_tangent=np.array([1.0, 0.0, 0.0]))
    change = equalize_duodenum(sim, info, dx, (0.0, 0.0, -g))
    rho, m = sim.state.particle_rho.numpy(), model.particle_mass.numpy()
    duo = x[:, 0] > 0.0
    level = x[~duo, 2].max() + 0.5 * dx
    c = float(model.material_c.numpy()[0])
    p = 1000.0 * g * (level - x[duo, 2])
    assert np.allclose(rho[duo], 1000.0 * (1.0 + 7.0 * p / (1000.0 * c * c)) ** (1.0 / 7.0), rtol=1e-6)
    assert np.allclose(m[duo] / rho[duo], m_before[duo] / rho_before[duo], rtol=1e-6)
    assert np.array_equal(rho[~duo], rho_before[~duo]) and np.array_equal(m[~duo], m_before[~duo])
    assert change == pytest.approx(np.max(np.abs(rho[duo] / rho_before[duo] - 1.0)), rel=1e-4)


def test_duodenal_lumen_is_the_volume_beyond_the_cut():
    """duodenal_lumen of a 2 x 2 x 2 cube (volume 8) cut by the plane x = 0.5 is 0.5 x 4 = 2 [m^3], and by the
    tilted plane through its centre, half of it."""
    import trimesh

    from warpgut.stomach.meal import duodenal_lumen

    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    assert duodenal_lumen(box.vertices, box.faces, (0.5, 0.0, 0.0), (1.0, 0.0, 0.0)) == pytest.approx(2.0, rel=1e-12)
    tilted = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    assert duodenal_lumen(box.vertices, box.faces, (0.0, 0.0, 0.0), tilted) == pytest.approx(4.0, rel=1e-12)


def test_build_reports_its_stages_and_the_settle_shows_a_bar(eb_scene, capsys):
    """build_meal names each of BUILD_STAGES once, in order, as it begins (the run's build bar), and
    Simulation.settle(progress=True) draws a bar over the settling time on stderr."""
    from warpgut.stomach.meal import BUILD_STAGES, build_meal

    seen = []
    model, _ = build_meal(eb_scene, dx=4.0e-3, device="cpu", stage=seen.append)
    assert seen == list(BUILD_STAGES) and model.solid_count > 0
    b = wg.ModelBuilder(1.0e-3, gravity=(0.0, 0.0, -9.81), reference_speed=1.0)
    b.add_fluid_block((0, 0, 0), (3e-3, 3e-3, 3e-3), b.add_fluid_material(wg.FluidMaterial(1000.0, 1e-3)))
    sim = wg.Simulation(b.finalize("cpu"))
    sim.settle(2.0e-3, progress=True)
    err = capsys.readouterr().err
    assert "settle" in err and "s before t = 0" in err and sim.time == 0.0


def test_frames_per_layer_keeps_a_run_in_one_file_until_it_would_pass_the_layer_size():
    from warpgut.stomach.recorder import LAYER_BYTES, frames_per_layer

    assert frames_per_layer(1000, 1000, layer_bytes=10**6) is None  # exactly full: one file
    assert frames_per_layer(1000, 1001, layer_bytes=10**6) == 1000
    assert frames_per_layer(3 * 10**6, 10, layer_bytes=10**6) == 1  # a frame over the size: one a layer
    # the paper's dx 0.6 mm: ~30 000 bead particles and a 2 000-vertex wall at 48 and 12 bytes, 1 201 frames
    per = frames_per_layer(48 * 30_000 + 12 * 2_000, 1201)
    assert per is not None and per * (48 * 30_000 + 12 * 2_000) <= LAYER_BYTES < (per + 1) * (48 * 30_000 + 12 * 2_000)


def test_a_run_in_value_clips_resumes_to_the_frames_of_the_unbroken_one(tiny_runs, eb_scene, tmp_path, monkeypatch):
    """With two frames a layer (frames_per_layer forced), a run stopped at 4 ms and resumed to 6 ms has its frames in
    clip layers of two, two frames, and its composed stage the same samples as the unbroken one-file run's."""
    from pxr import Usd

    from warpgut.stomach import recorder
    from warpgut.stomach.run import run_meal

    full, _ = tiny_runs
    monkeypatch.setattr(recorder, "frames_per_layer", lambda frame_bytes, frames, layer_bytes: 2)
    kw = {**TINY_RUN, "log": lambda *a: None}
    run_meal(eb_scene, out=str(tmp_path / "clips"), end_time=0.004, **kw)
    out = run_meal(eb_scene, out=str(tmp_path / "clips"), end_time=0.006, resume=True, **kw)
    usd = out["outputs"]["usd"]
    folder = os.path.splitext(usd)[0] + ".clips"
    assert sorted(os.listdir(folder)) == ["00000.usdc", "00001.usdc"]
    a, b = Usd.Stage.Open(full["outputs"]["usd"]), Usd.Stage.Open(usd)
    n = 0
    for prim in a.Traverse():
        for attr in prim.GetAttributes():
            codes = attr.GetTimeSamples()
            other = b.GetPrimAtPath(prim.GetPath()).GetAttribute(attr.GetName())
            assert other.GetTimeSamples() == codes, (prim.GetPath(), attr.GetName())
            for c in codes:
                assert np.array_equal(np.array(attr.Get(c)), np.array(other.Get(c))), (prim.GetPath(), attr.GetName(), c)
                n += 1
    assert n > 40 and len(a.GetPrimAtPath("/Run/Stomach").GetAttribute("points").GetTimeSamples()) == 4


def test_a_resume_refuses_a_scene_whose_motility_table_is_not_the_runs(tmp_path):
    """The default table's TAC changed (2026-12-25): a run resumed with a scene of another table would move its wall
    otherwise from the checkpoint on, so the resume is refused before any compute; with the run's table it goes on."""
    import dataclasses
    import json
    import pathlib

    from conftest import TINY_DX

    from warpgut.errors import InputError
    from warpgut.stomach.author import paper_scene
    from warpgut.stomach.run import run_meal

    near = json.loads((pathlib.Path(__file__).resolve().parents[1] / "scenes" / "motility_near_occlusion.json")
                      .read_text())
    scene = paper_scene("liquid_only", dx=TINY_DX)
    former = dataclasses.replace(scene, motility=near)
    kw = {"device": "cpu", "output_interval": 0.002, "settle": False, "progress": False, "density_tolerance": 0.2,
          "log": lambda *a: None, "out": str(tmp_path)}
    run_meal(former, end_time=0.002, **kw)
    with pytest.raises(InputError, match="another motility table than the scene's"):
        run_meal(scene, end_time=0.004, resume=True, **kw)
    assert run_meal(former, end_time=0.004, resume=True, **kw)["end_time"] >= 0.004 - 1e-9
