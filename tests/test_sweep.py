"""warpgut sweep (issue 32): a study file read and checked, its runs on a Dask LocalCluster of 2 worker processes,
one worker killed with SIGKILL mid-run, the study complete with the killed run's final state that of an
uninterrupted run (bitwise, CPU), and the study run again doing nothing."""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("distributed")

import warpgut as wg  # noqa: E402
from warpgut import sweep  # noqa: E402

SETTINGS = """[settings]
device = "cpu"
dx = 0.003
end_time = {end}
output_interval = 0.002
settle = false
density_tolerance = 0.2
surface = false
"""


def _study(tmp_path, eb_scene, end=0.012, grid='"materials.eb_ts0025.threshold_strain" = [0.01, 0.025]\n'
                                             'friction = [0.2, 0.3]\n'):
    from warpgut.stomach.scene import write_scene

    write_scene(eb_scene, tmp_path / "eb.usda")
    path = tmp_path / "study.toml"
    path.write_text('[study]\nname = "tiny"\nscenes = ["eb.usda"]\n' + SETTINGS.format(end=end) + "[grid]\n" + grid)
    return str(path)


def test_study_file_grid_names_and_edits(tmp_path, eb_scene):
    study = sweep.read_study(_study(tmp_path, eb_scene))
    assert [r.name for r in study.runs] == [f"eb__threshold_strain={t}__friction={f}"
                                            for t in ("0.01", "0.025") for f in ("0.2", "0.3")]
    scene, kw = sweep.apply_params(eb_scene, {**study.settings, **study.runs[1].params})
    assert scene.materials["eb_ts0025"].threshold_strain == 0.01 and scene.friction == 0.3
    assert eb_scene.friction == 0.25 and eb_scene.materials["eb_ts0025"].threshold_strain == 0.025  # a copy
    assert kw == {"device": "cpu", "dx": 0.003, "end_time": 0.012, "output_interval": 0.002, "settle": False,
                  "density_tolerance": 0.2, "surface": False}
    scene, _ = sweep.apply_params(eb_scene, {"motility.birth_period_s": 25.0, "motility.sphincter.open_m": 0.001,
                                             "fluid.viscosity": 0.5})
    table = scene.motility_table().to_dict()
    assert table["birth_period_s"] == 25.0 and table["sphincter"]["open_m"] == 0.001 and scene.fluid.viscosity == 0.5
    assert eb_scene.motility_table().to_dict()["birth_period_s"] != 25.0
    for bad, words in (({"motility.acw_speed": 1.0}, "no 'acw_speed'"), ({"materials.jelly.yield_stress": 1.0},
                       "no material 'jelly'"), ({"materials.eb_ts0025.yeild": 1.0}, "no field 'yeild'")):
        with pytest.raises(wg.InputError, match=words):
            sweep.apply_params(eb_scene, bad)


def test_runs_that_name_their_scene_run_it_alone(tmp_path, eb_scene):
    from warpgut.stomach.scene import write_scene

    write_scene(eb_scene, tmp_path / "eb.usda")
    write_scene(eb_scene, tmp_path / "eb2.usda")
    (tmp_path / "s.toml").write_text('[study]\nscenes = ["eb*.usda"]\n[grid]\nfriction = [0.2]\n'
                                     '[[runs]]\nscene = "eb2.usda"\ndx = 0.004\n[[runs]]\nrestitution = 0.5\n')
    study = sweep.read_study(str(tmp_path / "s.toml"))
    assert [(os.path.basename(r.scene), r.name, r.params) for r in study.runs] == [
        ("eb.usda", "eb__friction=0.2", {"friction": 0.2}), ("eb.usda", "eb__restitution=0.5", {"restitution": 0.5}),
        ("eb2.usda", "eb2__friction=0.2", {"friction": 0.2}),
        ("eb2.usda", "eb2__restitution=0.5", {"restitution": 0.5}), ("eb2.usda", "eb2__dx=0.004", {"dx": 0.004})]
    shipped = sweep.read_study(os.path.join(os.path.dirname(__file__), "..", "scenes", "study_baselines.toml"))
    assert [(os.path.basename(r.scene), r.params.get("kernel"), r.params["dx"]) for r in shipped.runs] == [
        ("liquid_only.usda", None, 0.0012), ("liquid_only.usda", "wendland_c2", 0.0012),
        ("liquid_only.usda", "cubic", 0.0012), ("ep_ys100.usda", None, 0.0015), ("eb_ts0025.usda", None, 0.0015)]


@pytest.mark.parametrize("study, field, scenes", [
    ("study_yield_stress.toml", "yield_stress", ["ep_ys100.usda", "ep_ys250.usda", "ep_ys500.usda"]),
    ("study_threshold_strain.toml", "threshold_strain", ["eb_ts001.usda", "eb_ts0025.usda", "eb_ts005.usda"]),
])
def test_the_paper_sets_vary_the_baseline_scene_as_the_papers_scenes_do(study, field, scenes):
    """Each run of the YS and TS studies (a grid of one material attribute on the baseline scene) is the paper's scene
    of that value: the same beads and materials but for the material's name, the same settings."""
    import dataclasses

    from warpgut.stomach.scene import read_scene

    here = os.path.join(os.path.dirname(__file__), "..", "scenes")
    runs = sweep.read_study(os.path.join(here, study)).runs
    assert len(runs) == len(scenes)

    def content(scene):
        (name, mat), = scene.materials.items()
        return (dataclasses.replace(mat, name=""), [dataclasses.replace(b, material="") for b in scene.beads],
                scene.fluid, scene.fill_level, scene.motility_table().to_dict())

    for run, named in zip(sorted(runs, key=lambda r: next(iter(r.params.values()))), scenes):
        edited, kw = sweep.apply_params(read_scene(run.scene), run.params)
        paper = read_scene(os.path.join(here, named))
        assert getattr(next(iter(paper.materials.values())), field) == next(iter(run.params.values()))
        assert content(edited) == content(paper)
        assert kw == {}


@pytest.mark.parametrize("body, words", [
    ('[study]\nscenes = ["eb.usda"]\n[grid]\nyield = [1, 2]\n', "unknown parameter 'yield'"),
    ('[study]\nscenes = ["nothing*.usda"]\n', "no scene file matches"),
    ('[study]\nscenes = ["eb.usda"]\n[grid]\nfriction = []\n', "non-empty list"),
    ('[study]\nscenes = ["eb.usda"]\n[grids]\n', "unknown table"),
    ('[study\n', "not a TOML file"),
    ('[[runs]]\nfriction = 0.2\n', "lists no scene file"),
    ('[[runs]]\nscene = "eb.usda"\n[[runs]]\nfriction = 0.2\n', "for the runs without a scene"),
    ('[[runs]]\nscene = "other*.usda"\n', "no scene file matches 'other"),
])
def test_bad_study_files_are_refused(tmp_path, eb_scene, body, words):
    from warpgut.stomach.scene import write_scene

    write_scene(eb_scene, tmp_path / "eb.usda")
    (tmp_path / "s.toml").write_text(body)
    with pytest.raises(wg.InputError, match=words):
        sweep.read_study(str(tmp_path / "s.toml"))


@pytest.mark.parametrize("grid, words, name", [
    ('"materials.eb_ts0025.threshold_strain" = [-0.01]\n', "threshold", "eb__threshold_strain=-0.01"),
    ('particle_order = ["morton"]\n', "particle_order must be one of", "eb__particle_order=morton"),
])
def test_a_bad_edit_is_refused_before_any_run(tmp_path, eb_scene, grid, words, name):
    path = _study(tmp_path, eb_scene, grid=grid)
    res = subprocess.run([sys.executable, "-m", "warpgut.cli", "sweep", path, "--workers", "1"], capture_output=True,
                         text=True, timeout=300, check=False)
    assert res.returncode == 2 and words in res.stderr, res.stderr
    assert not os.path.exists(tmp_path / "study_runs" / name)


def test_a_killed_worker_loses_nothing_and_a_second_sweep_does_nothing(tmp_path, eb_scene):
    from distributed import LocalCluster

    from warpgut.output import read_checkpoint

    study = sweep.read_study(_study(tmp_path, eb_scene))
    out = str(tmp_path / "runs")
    killed = {}

    def kill_one_mid_run():  # the first run with a checkpoint and no summary: its worker, SIGKILL
        deadline = time.time() + 240
        while time.time() < deadline and not killed:
            for r in study.runs:
                folder = os.path.join(out, r.name)
                h5 = os.path.join(folder, "eb.h5")
                if os.path.isfile(os.path.join(folder, sweep.SUMMARY)) or not os.path.isfile(h5):
                    continue
                try:
                    t = read_checkpoint(h5)[0]
                except Exception:  # noqa: BLE001 (being written)
                    continue
                if 0.0 < t < 0.008:
                    with open(os.path.join(folder, sweep.WORKER)) as f:
                        pid = json.load(f)["pid"]
                    os.kill(pid, signal.SIGKILL)
                    killed.update(run=r.name, pid=pid, t=t)
                    return
            time.sleep(0.05)

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        killer = threading.Thread(target=kill_one_mid_run)
        killer.start()
        summaries = sweep.run_study(study, out, scheduler=cluster.scheduler_address, log=lambda *a: None)
        killer.join()
    assert killed, "no run was caught mid-way"
    assert [s["status"] for s in summaries] == ["done"] * 4
    victim = next(s for s in summaries if s["name"] == killed["run"])
    assert victim["resumed"]  # it went on from its checkpoint on a worker, after the kill
    with open(os.path.join(out, killed["run"], sweep.WORKER)) as f:
        assert json.load(f)["pid"] != killed["pid"]
    # the killed run ends where an uninterrupted run of the same parameters ends, bit for bit
    spec = next(r for r in study.runs if r.name == killed["run"])
    ref = sweep.run_one(spec, str(tmp_path / "ref"), study.settings)
    assert ref["status"] == "done" and not ref["resumed"]
    t1, s1, a1, _, _ = read_checkpoint(os.path.join(out, spec.name, "eb.h5"))
    t2, s2, a2, _, _ = read_checkpoint(os.path.join(str(tmp_path / "ref"), spec.name, "eb.h5"))
    assert (t1, s1) == (t2, s2) and set(a1) == set(a2)
    for k in a1:
        assert np.array_equal(a1[k], a2[k]), k
    assert victim["metrics"] == ref["metrics"]
    # the table: a row a run, the parameters and the measures
    with open(os.path.join(out, "study.csv")) as f:
        rows = f.read().splitlines()
    assert len(rows) == 5 and "friction" in rows[0] and "beads/bead1/average_damage" in rows[0]
    assert all(s["device"] == "cpu" and s["particle_steps_per_s"] > 0 for s in summaries)
    assert "particle_steps_per_s" in rows[0] and "device" in rows[0]
    png = sweep.plot_study(out, "beads/bead1/average_damage")  # against the first parameter that varies
    assert png.endswith("beads_bead1_average_damage.png") and os.path.getsize(png) > 10_000
    with pytest.raises(wg.InputError, match="no measure"):
        sweep.plot_study(out, "beads/bead1/nothing")
    # a second sweep finds every run done and runs nothing: no run file changes
    stamp = {r.name: os.path.getmtime(os.path.join(out, r.name, "eb.h5")) for r in study.runs}
    again = sweep.run_study(study, out, workers=1, log=lambda *a: None)
    assert all(s.get("skipped") for s in again)
    assert stamp == {r.name: os.path.getmtime(os.path.join(out, r.name, "eb.h5")) for r in study.runs}


def test_an_unstable_run_is_reported_once_and_not_run_again(tmp_path, eb_scene):
    # the unsettled tiny start goes past the 20 % bound at 14 ms: a result of the study (exit 3, its message in the
    # run's summary), and a second sweep reports it again without running it
    path = _study(tmp_path, eb_scene, end=0.012, grid="friction = [0.25]\n")  # --set makes it 16 ms
    cmd = [sys.executable, "-m", "warpgut.cli", "sweep", path, "--workers", "1", "--json", "--set", "end_time=0.016",
           "--status-every", "0.2"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert first.returncode == 3, first.stderr
    out = json.loads(first.stdout)  # stdout the one JSON object: the workers' Warp says nothing there
    assert out["status"] == "unstable" and out["unstable"] == ["eb__friction=0.25"]
    folder = tmp_path / "study_runs" / "eb__friction=0.25"
    # the study's progress lines on stderr (not a terminal), the run's own lines and last output in its folder
    assert re.search(r"warpgut sweep: [0-9.e-]+ of 0.016 simulated s \(\d+ %\); 0 of 1 runs ended", first.stderr)
    progress = json.loads((folder / sweep.PROGRESS).read_text())
    assert progress["end_time"] == pytest.approx(0.016) and 0.0 < progress["time"] < 0.016 and progress["step"] > 0
    assert f"t = {progress['time']:.4f} s, step {progress['step']}," in (folder / sweep.RUN_LOG).read_text()
    summary = json.loads((folder / sweep.SUMMARY).read_text())
    assert summary["status"] == "unstable" and "density departs" in summary["message"]
    stamp = os.path.getmtime(folder / sweep.SUMMARY)
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert second.returncode == 3 and "1 runs, 1 already ended" in second.stderr
    assert os.path.getmtime(folder / sweep.SUMMARY) == stamp


def test_study_progress_sums_the_ended_and_running_runs(tmp_path):
    """StudyProgress from the run folders: an ended run counts its end time, a running one the time of its last
    output (capped at its end), one not started nothing."""
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / sweep.SUMMARY).write_text("{}")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / sweep.PROGRESS).write_text(json.dumps({"time": 0.5, "end_time": 2.0, "step": 7}))
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / sweep.PROGRESS).write_text(json.dumps({"time": 4.2, "end_time": 4.0, "step": 9}))
    lines = []
    p = sweep.StudyProgress(str(tmp_path), {"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0}, lines.append, tty=False)
    assert p.status() == (1.0 + 0.5 + 4.0, 10.0, 1, {"b": (0.5, 2.0), "d": (4.0, 4.0)})
    assert p.line() == ("warpgut sweep: 5.5 of 10 simulated s (55 %); 1 of 4 runs ended; under way: b t = 0.5 / 2 s, "
                        "d t = 4 / 4 s")
    p.write("x")
    assert lines == ["x"]


def test_two_studies_on_one_machine_take_different_ports_without_a_warning():
    """Two LocalClusters at once (two studies on one host): each scheduler on its own ports, no "port 8787 is already
    in use" warning (their HTTP servers on free ports)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with sweep.local_cluster(1) as a, sweep.local_cluster(1) as b:
            assert a.scheduler_address != b.scheduler_address
            ports = {c.scheduler.http_server.port for c in (a, b)}
    assert len(ports) == 2 and 8787 not in ports
    assert not [w for w in caught if "already in use" in str(w.message)]


def test_ctrl_c_stops_the_study_with_one_line_and_a_second_sweep_finishes_it(tmp_path, eb_scene):
    """SIGINT to `warpgut sweep` once one of two runs has ended: exit 130 and a last line saying how many ended and
    how to go on, no traceback; the same command again runs the other (from its checkpoint) and ends the study."""
    # the second run six times the first's length, so that the signal lands in it however loaded the machine
    path = _study(tmp_path, eb_scene, grid="end_time = [0.002, 0.012]\n")
    out = str(tmp_path / "out")
    cmd = [sys.executable, "-m", "warpgut.cli", "sweep", path, "--out", out, "--workers", "1"]
    # SIGINT at its default in the child, whatever the test process inherited or was left with (an ignored SIGINT
    # is inherited across exec, and Python then installs no KeyboardInterrupt for it)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    while not any(os.path.isfile(os.path.join(out, d, sweep.SUMMARY)) for d in
                  (os.listdir(out) if os.path.isdir(out) else [])):
        assert proc.poll() is None and time.time() - t0 < 300, "the first run did not end"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    last = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert proc.returncode == 130 and last.startswith("warpgut: interrupted: 1 of 2 runs ended"), err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    with open(os.path.join(out, "study.json")) as f:
        runs = json.load(f)["runs"]
    assert [r["status"] for r in runs] == ["done", "done"]


def test_the_sync_cancel_race_of_a_ctrl_c_is_dropped_from_tornados_log_and_nothing_else():
    """distributed's sync cancel callback can fail in the IO loop's thread on Ctrl-C (NameError, before its future
    exists): sweep._SyncCancelFilter drops that record of tornado's application logger, and only that one."""
    import io
    import logging

    sweep._drop_sync_cancel_errors()
    sweep._drop_sync_cancel_errors()  # once
    log = logging.getLogger("tornado.application")
    assert sum(isinstance(f, sweep._SyncCancelFilter) for f in log.filters) == 1
    buf = io.StringIO()
    handler = logging.StreamHandler(buf)
    log.addHandler(handler)
    try:
        log.error("Exception in callback %r", "functools.partial(<function sync.<locals>.cancel at 0x7f>)")
        log.error("Exception in callback %r", "functools.partial(<function other at 0x7f>)")
    finally:
        log.removeHandler(handler)
    assert buf.getvalue() == "Exception in callback 'functools.partial(<function other at 0x7f>)'\n"
