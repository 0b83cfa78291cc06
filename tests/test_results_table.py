"""tools/results_table.py: the elongation of a bead's largest fragment from the particle snapshots, against an
affine stretch of known ratio, with a loose particle that stretches the whole body's extent."""

import json
import os

import h5py
import numpy as np
import pytest
from _tools import load_tool

DX = 2.0e-3
D = 12.7e-3


def _ball(center):
    k = int(np.ceil(0.5 * D / DX)) + 1
    g = np.arange(-k, k + 1) * DX
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return np.asarray(center) + p[np.linalg.norm(p, axis=1) < 0.5 * D]


def test_largest_fragment_elongation_reads_the_stretch_not_the_loose_particle(tmp_path):
    table = load_tool("results_table")
    c1, c2 = np.array([0.05, 0.0, -0.06]), np.array([0.0, 0.0, -0.03])
    b1, b2 = _ball(c1), _ball(c2)
    fluid = np.zeros((5, 3))
    stretch = 1.3
    F = np.diag([stretch, stretch**-0.5, stretch**-0.5])
    b1_t = c1 + (b1 - c1) @ F.T
    b1_t[0] = c1 + np.array([0.03, 0.0, 0.0])  # one particle far away: a second fragment
    frag = np.zeros(len(b1) + len(b2), dtype=np.int32)
    frag[0] = 1
    body = np.r_[np.zeros(len(b1)), np.ones(len(b2))].astype(np.int32)
    path = tmp_path / "run.h5"
    scene = {"name": "t", "beads": [{"name": "bead1", "center": c1.tolist(), "diameter": D},
                                    {"name": "bead2", "center": c2.tolist(), "diameter": D}]}
    with h5py.File(path, "w") as f:
        f.attrs["scene"] = json.dumps(scene)
        f.attrs["dx"] = DX
        for k, (t, xb) in enumerate([(0.0, b1), (1.0, b1_t)]):
            g = f.create_group(f"snapshots/{k:06d}")
            g.attrs["time"], g.attrs["n_fluid"] = t, len(fluid)
            g["x"] = np.r_[fluid, xb, b2]
            g["body"], g["fragment"] = body, (frag if k else np.zeros_like(frag))
    with h5py.File(path, "r") as f:
        got = table.largest_fragment_elongation(f)
    assert [t for t, _ in got] == [0.0, 1.0]
    assert abs(got[0][1] - 1.0) < 1e-9  # the reference itself
    # an affine stretch of the centres' extent E0 along x, plus one spacing on both (analysis.elongation with dx);
    # the ball without its loose particle is not quite isotropic, so its principal axis leans off x by a little
    e0 = np.ptp(b1[1:, 0])
    assert abs(got[1][1] / ((stretch * e0 + DX) / (e0 + DX)) - 1.0) < 1e-3, got
    whole = np.ptp(b1_t[:, 0]) + DX
    assert whole / D > stretch + 0.5  # what the loose particle does to the whole body's extent


def test_scene_files_carry_the_papers_counts_at_the_papers_times(tiny_runs, tmp_path):
    # the tiny EB run (to 6 ms): its end-of-run counts as the run's metrics have them, one JSON file a run
    table = load_tool("results_table")
    full, _ = tiny_runs
    row = table.summarize(full["outputs"]["hdf5"])
    with h5py.File(full["outputs"]["hdf5"], "r") as f:
        beads = f["metrics/beads"]
        assert row["bead1_detached_fragments_end"] == int(beads["bead1/detached_fragments"][-1])
        assert row["detached_fragments_end"] == sum(int(beads[b]["detached_fragments"][-1]) for b in beads)
        area = 1e4 * sum(float(beads[b]["surface_area_with_debris"][-1]) for b in beads)
    assert row["total_area_with_debris_cm2"][1] == area
    assert "bead1_detached_fragments_10" not in row  # the run ends long before 10 s
    (path,) = table.write_scene_files([row], str(tmp_path / "results"))
    data = json.loads(open(path).read())
    assert path.endswith("eb_ts0025.json") and data["end_time_s"] == row["t_end_s"] and data["dx_m"] == 0.003
    assert data["paper"]["fragments_bead1"] == 235 and data["measures"] == json.loads(json.dumps(row))
    # the wall time: the last checkpoint's (the final output's), which a compacted copy keeps as an attribute
    assert 0 < data["wall_s"] <= full["run_wall_s"]
    small = tmp_path / "small.h5"
    load_tool("compact_run").main([full["outputs"]["hdf5"], str(small)])
    assert table.summarize(str(small))["run_wall_s"] == data["wall_s"]
    # two runs of one scene (a study's, in their run folders): each its own file, named by its folder
    twins = [{**row, "file": str(tmp_path / d / "eb_ts0025.h5")} for d in ("eb__friction=0.2", "eb__friction=0.3")]
    paths = table.write_scene_files(twins, str(tmp_path / "study"))
    assert [os.path.basename(p) for p in paths] == ["eb__friction=0.2.json", "eb__friction=0.3.json"]
    with pytest.raises(SystemExit, match="would write one file"):
        table.write_scene_files([twins[0], twins[0]], str(tmp_path / "study"))
    # named as the paper's scenes they are, the run's own scene kept beside
    paths = table.write_scene_files(twins, str(tmp_path / "named"), ["eb_ts001", "eb_ts005"])
    assert [os.path.basename(p) for p in paths] == ["eb_ts001.json", "eb_ts005.json"]
    assert [json.loads(open(p).read())["scene"] for p in paths] == ["eb_ts001", "eb_ts005"]
    assert json.loads(open(paths[0]).read())["run_scene"] == "eb_ts0025"
    with pytest.raises(SystemExit, match="1 names for 2 files"):
        table.write_scene_files(twins, str(tmp_path / "named"), ["eb_ts001"])


def test_the_resolution_table_puts_each_dx_in_a_column_beside_the_paper(tmp_path):
    # two runs of one EP scene at two dx, their first-TAC measures written as summarize gives them: the table has a
    # column a dx from coarse to fine and the paper's figure; the figure is written
    table = load_tool("results_table")
    rows = [{"scene": "ep_ys100", "dx_mm": dx, "bead1_elongation_9.75": e, "bead1_elongation_peak": [e + 0.1, 9.7],
             "bead1_detached_fragments_10": n} for dx, e, n in ((0.6, 1.5, 12), (1.5, 1.3, 4))]
    got = table.resolution_rows(rows)["ep_ys100"]
    assert got["bead1_elongation_9.75"] == [(1.5, 1.3), (0.6, 1.5)]
    assert got["bead1_elongation_peak"] == [(1.5, 1.3 + 0.1), (0.6, 1.5 + 0.1)]  # the value of [value, time]
    md = table.resolution_table(rows).splitlines()
    assert md[2] == "| measure | dx 1.50 mm | dx 0.60 mm | paper |"
    assert "| bead 1 elongation, 9.75 s | 1.3 | 1.5 | 1.6 |" in md
    assert "| bead 1 fragments (the paper's count), 10 s | 4 | 12 | 15 |" in md
    path = tmp_path / "res.png"
    table.resolution_figure(rows, str(path))
    assert path.stat().st_size > 10_000


def test_the_issue_30_checks_read_the_result_files_and_say_met_not_met_or_no_data(tmp_path):
    """tools/results_check.py on result files written as results_table writes them: seven scenes to 60 s whose
    figures follow the paper's trends and lie within 1.5 times its figures meet every check; a trend broken, a
    figure 2 times the paper's and a run that ended at 12 s turn their checks to "not met" and "no data"."""
    check = load_tool("results_check")
    liquid = {"retrograde_speed_p95_mm_s_max_9_12s": 60.0, "forward_speed_p95_mm_s_max_9_12s": 30.0,
              "sphincter_speed_mm_s_2.5_3.5s": 12.0, "leaked_particles_max": 0, "fluid_mass_kg": [0.128, 0.128]}
    ep = {"bead1_elongation_10.0": 1.4, "bead1_detached_fragments_10": 12, "bead1_peak_plastic_strain_10": 2.5,
          "total_area_with_debris_cm2_10": 40.0, "total_area_with_debris_cm2_60": 53.0}
    eb = {"bead1_elongation_10.0": 1.2, "bead1_detached_fragments_10": 200, "bead1_average_damage_10": 0.6,
          "total_area_with_debris_cm2_60": 121.0}
    measures = {"liquid_only": liquid, "ep_ys100": ep, "eb_ts0025": eb, "ep_ys250": {}, "ep_ys500": {},
                "eb_ts001": {}, "eb_ts005": {}}
    for k, (ys, ts) in enumerate(zip(("ep_ys100", "ep_ys250", "ep_ys500"), ("eb_ts001", "eb_ts0025", "eb_ts005"))):
        measures[ys].update({"bead1_peak_plastic_strain_end": 3.0 - k, "bead1_detached_fragments_end": 20 - 5 * k})
        measures[ts].update({"bead1_average_damage_10": 0.8 - 0.2 * k, "detached_fragments_60": 3000 - 1000 * k})

    def write(folder, measures, ends=None):
        folder.mkdir()
        for scene, m in measures.items():
            end = (ends or {}).get(scene, 60.0)
            (folder / f"{scene}.json").write_text(json.dumps({"scene": scene, "end_time_s": end, "measures": m}))
        return check.checks(check.load(str(folder)))

    rows = write(tmp_path / "good", measures)
    assert len(rows) == 14 and all(r["status"] == "met" for r in rows), [r for r in rows if r["status"] != "met"]
    bad = json.loads(json.dumps(measures))
    bad["ep_ys500"]["bead1_detached_fragments_end"] = 25  # more fragments at the highest yield stress
    bad["ep_ys100"]["bead1_peak_plastic_strain_10"] = 4.2  # 2 times the paper's 2.1
    del bad["eb_ts005"]["detached_fragments_60"]  # a run that ended at 12 s
    bad.pop("liquid_only")
    rows = {r["check"]: r for r in write(tmp_path / "bad", bad, {"eb_ts005": 12.0})}
    assert rows["all seven scenes run to 60 s"]["status"] == "not met"
    assert "eb_ts005 12 s" in rows["all seven scenes run to 60 s"]["detail"]
    assert rows["the liquid's jets and transpyloric flow within 1.5 times the paper's"]["status"] == "no data"
    frag = next(r for k, r in rows.items() if k.startswith("bead 1's fragments"))
    assert frag["status"] == "not met" and "ep_ys500 25" in frag["detail"]
    assert next(r for k, r in rows.items() if k.startswith("all beads' fragments"))["status"] == "no data"
    strain = next(r for k, r in rows.items() if "peak plastic strain, 10 s" in k)
    assert strain["status"] == "not met" and "2.000 times" in strain["detail"]
    assert sum(r["status"] == "met" for r in rows.values()) == 14 - 5
    assert check.markdown(list(rows.values())).count("\n") == 15  # header, rule and 14 rows


def test_the_checks_read_the_finest_run_of_a_baseline_and_a_trend_at_the_dx_all_its_scenes_share(tmp_path):
    """A scene's runs at two resolutions (results_table --dx-in-name beside its best run's file): the baseline's
    check reads the finer run, the yield-stress trend the dx that all three scenes were run at, and each figure names
    its dx; a trend whose scenes share no dx has no data."""
    check = load_tool("results_check")
    table = load_tool("results_table")
    folder = tmp_path / "res"

    def run(scene, dx_mm, strain, fragments):
        return {"scene": scene, "dx_mm": dx_mm, "device": "cpu", "device_name": "", "t_end_s": 12.0,
                "run_wall_s": None, "file": f"{scene}.h5", "bead1_elongation_peak": [1.2, 9.7],
                "bead1_peak_plastic_strain_end": strain, "bead1_detached_fragments_end": fragments,
                "bead1_peak_plastic_strain_10": strain, "bead1_detached_fragments_10": fragments}

    coarse = [run("ep_ys100", 1.5, 4.0, 1), run("ep_ys250", 1.5, 3.0, 3), run("ep_ys500", 1.5, 1.0, 1)]
    names = [p.rsplit("/", 1)[-1] for p in table.write_scene_files(coarse, str(folder), dx_in_name=True)]
    assert names == ["ep_ys100_1.5mm.json", "ep_ys250_1.5mm.json", "ep_ys500_1.5mm.json"]
    table.write_scene_files([run("ep_ys100", 0.6, 10.0, 20)], str(folder))
    results = check.load(str(folder))
    assert [r["dx_m"] for r in results["ep_ys100"]] == [0.0006, 0.0015]
    rows = {r["check"]: r for r in check.checks(results)}
    strain = next(r for k, r in rows.items() if k.startswith("bead 1's peak plastic strain falls"))
    assert strain["status"] == "met" and strain["detail"].endswith("ep_ys500 1 (dx 1.5 mm)")
    frag = next(r for k, r in rows.items() if k.startswith("ep_ys100: bead 1 fragments"))
    assert frag["status"] == "met" and "20 (1.333 times; dx 0.6 mm)" == frag["detail"]
    assert "ep_ys100 12 s (0.6 mm)" in rows["all seven scenes run to 60 s"]["detail"]
    (folder / "ep_ys250_1.5mm.json").unlink()
    table.write_scene_files([run("ep_ys250", 1.0, 3.0, 3)], str(folder), dx_in_name=True)
    strain = next(r for r in check.checks(check.load(str(folder)))
                  if r["check"].startswith("bead 1's peak plastic strain falls"))
    assert strain["status"] == "no data" and "ep_ys250 at 1 mm" in strain["detail"]
