"""No run destroys another, and a run stopped by a full disk, a failed write, Ctrl-C or kill -9 goes on with
--resume to the state an uninterrupted run reaches, bit for bit on the CPU (issue 28). The runs are the tiny EB
runs of conftest (dx 3 mm, no settle, 4 outputs 2 ms apart); through the command line the settle is skipped by
patching meal.settle_meal (the runs then start as conftest.TINY_RUN's)."""

import contextlib
import errno
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import TINY_DX, TINY_RUN

import warpgut.stomach.meal as meal
from warpgut.cli import main
from warpgut.errors import OutputError

REPO = Path(__file__).resolve().parents[1]
FLAGS = ["--device", "cpu", "--dx", str(TINY_DX), "--end-time", "0.006", "--output-interval", "0.002",
         "--density-tolerance", str(TINY_RUN["density_tolerance"])]
"""The command line of conftest.TINY_RUN to t = 6 ms."""
NO_SETTLE = "import sys\nimport warpgut.stomach.meal as m\nm.settle_meal = lambda *a, **k: 0.0\n"
"""Python that makes `warpgut run` start as run_meal(settle=False) does."""


def _hashes(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _same_final_state(a: str, b: str) -> None:
    """The two runs' HDF5 files end in the same state: every checkpoint array bit for bit, the step, the metrics'
    times and the snapshot count; and their USDs hold the same frames."""
    from pxr import Usd, UsdGeom

    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        assert fa["checkpoint"].attrs["step"] == fb["checkpoint"].attrs["step"]
        assert sorted(fa["checkpoint"]) == sorted(fb["checkpoint"])
        for k in fa["checkpoint"]:
            assert np.array_equal(fa["checkpoint"][k][()], fb["checkpoint"][k][()]), k
        assert np.array_equal(fa["metrics/time"][()], fb["metrics/time"][()])
        assert np.array_equal(fa["metrics/beads/bead1/centroid"][()], fb["metrics/beads/bead1/centroid"][()])
        assert sorted(fa["snapshots"]) == sorted(fb["snapshots"])
    frames = []
    for h5 in (a, b):
        stage = Usd.Stage.Open(h5[:-3] + ".usd")
        frames.append(UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach")).GetPointsAttr().GetTimeSamples())
    assert frames[0] == frames[1] and len(frames[0]) == 4


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory, eb_scene):
    """The tiny runs' scene as a file for the command line (its gravity is float32, so its runs are not
    tiny_runs' bit for bit: cli_reference is their reference)."""
    from warpgut.stomach.scene import write_scene

    return str(write_scene(eb_scene, tmp_path_factory.mktemp("scene") / "eb_ts0025.usda"))


@pytest.fixture(scope="module")
def cli_reference(tmp_path_factory, scene_file):
    """`warpgut run SCENE` of the tiny run to t = 6 ms, uninterrupted: its HDF5 path."""
    out = tmp_path_factory.mktemp("cli_reference")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(meal, "settle_meal", lambda *a, **k: 0.0)
        assert main(["run", scene_file, "--out", str(out), *FLAGS, "--json"]) == 0
    return str(out / "eb_ts0025.h5")


def _no_settle(monkeypatch):
    monkeypatch.setattr(meal, "settle_meal", lambda *a, **k: 0.0)


def test_a_run_into_a_folder_holding_a_run_is_refused_and_overwrite_replaces_it(tiny_runs, scene_file, tmp_path,
                                                                                 capsys, monkeypatch):
    import shutil

    full, _ = tiny_runs
    folder = tmp_path / "run"
    shutil.copytree(Path(full["outputs"]["hdf5"]).parent, folder)
    before = _hashes(folder)
    monkeypatch.setattr(meal, "build_meal", lambda *a, **k: pytest.fail("built before refusing"))
    assert main(["run", scene_file, "--out", str(folder), *FLAGS]) == 2
    err = capsys.readouterr().err
    assert "already holds a run of this scene" in err and "--resume" in err and "--overwrite" in err
    assert _hashes(folder) == before  # refused before any compute, every byte as it was
    monkeypatch.undo()
    _no_settle(monkeypatch)
    assert main(["run", scene_file, "--out", str(folder), *FLAGS, "--end-time", "0.002", "--overwrite"]) == 0
    after = _hashes(folder)
    assert set(after) == set(before) and all(after[k] != before[k] for k in before)
    with h5py.File(folder / "eb_ts0025.h5", "r") as f:
        assert len(f["metrics/time"]) == 2  # the new run's outputs at 0 and 2 ms, not the old run's 4


def test_outputs_written_while_the_run_steps_on_are_the_outputs_written_in_line(scene_file, tmp_path, monkeypatch):
    """With a checkpoint every 3 outputs the second and third outputs' files are written in the worker thread
    (Recorder.write with overlap) while the run steps to the next: every metric, every snapshot array and the end
    state are those of the same run writing in line, bit for bit."""
    _no_settle(monkeypatch)
    h5 = {}
    for flag in ("--overlap-outputs", "--no-overlap-outputs"):
        out = tmp_path / flag
        assert main(["run", scene_file, "--out", str(out), *FLAGS, "--checkpoint-every", "3", flag]) == 0
        h5[flag] = str(out / "eb_ts0025.h5")
    a, b = h5.values()
    _same_final_state(a, b)
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        series = []
        fa["metrics"].visit(lambda k: series.append(k) if isinstance(fa["metrics"][k], h5py.Dataset) else None)
        assert len(series) > 10
        for k in series:
            assert np.array_equal(fa["metrics"][k][()], fb["metrics"][k][()], equal_nan=True), k
        assert len(fa["snapshots"]) == 4
        for snap in fa["snapshots"]:
            for k in fa["snapshots"][snap]:
                assert np.array_equal(fa["snapshots"][snap][k][()], fb["snapshots"][snap][k][()]), (snap, k)


@pytest.mark.parametrize("where", ["snapshot", "checkpoint"])
def test_a_full_disk_stops_the_run_with_exit_2_and_resume_reaches_the_uninterrupted_state(
        where, scene_file, cli_reference, tmp_path, capsys, monkeypatch):
    """The third output's write fails with ENOSPC: in its snapshot (after its metrics row), or half-way through its
    checkpoint (one array written). The run stops with exit 2 and one line naming the file, the reason and
    --resume; once the disk has room, the resume ends as the uninterrupted run does."""
    from warpgut.output import RunHDF5

    _no_settle(monkeypatch)
    calls = {"n": 0}
    original = getattr(RunHDF5, f"write_{where}")

    def full_disk(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            if where == "checkpoint":  # a checkpoint begun: its group and first array are in the file
                g = self.file.require_group("checkpoint_tmp")
                g.create_dataset("particle_x", data=np.zeros(7))
                self.file.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(RunHDF5, f"write_{where}", full_disk)
    out = tmp_path / "run"
    assert main(["run", scene_file, "--out", str(out), *FLAGS, "--json"]) == 2
    stdout, err = capsys.readouterr()
    line = [ln for ln in err.splitlines() if ln.startswith("warpgut:")][-1]
    assert line.startswith("warpgut: error: ") and "Traceback" not in err
    assert "eb_ts0025.h5: writing the output failed (No space left on device)" in line
    assert "the outputs up to t = 0.0021" in line and "continue with --resume" in line
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["status"] == "write_error" and res["message"] in line and res["exit_code"] == 2
    with h5py.File(out / "eb_ts0025.h5", "r") as f:  # the last complete output's checkpoint is the one there
        assert f["checkpoint"].attrs["time"] == pytest.approx(0.0022, abs=1e-4)
    monkeypatch.setattr(RunHDF5, f"write_{where}", original)  # space is back
    assert main(["run", scene_file, "--out", str(out), *FLAGS, "--resume"]) == 0
    _same_final_state(str(out / "eb_ts0025.h5"), cli_reference)


@contextlib.contextmanager
def _tmpfs(tmp_path: Path, size: str):
    """A small real disk (a tmpfs of ``size``, e.g. "8m") mounted at tmp_path / "disk" for the block; the test is
    skipped where it cannot be mounted."""
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(disk)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here: " + r.stderr.decode().strip())
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)  # -l: even while a file there is open


def test_a_disk_filled_mid_run_stops_it_before_the_next_output_and_resume_goes_on(tiny_runs, eb_scene, tmp_path):
    """A real small disk (tmpfs; skipped where it cannot be mounted) that another program fills after the run's
    second output: the run stops before writing the third (OutputError naming the free space), and once the filler
    is gone the resume ends bit for bit as the uninterrupted run."""
    from warpgut.stomach.run import run_meal

    with _tmpfs(tmp_path, "64m") as disk:
        filler = disk / "filler"

        def log(line, *a):  # after the second output's line: the disk is filled to 200 kB
            if str(line).startswith("warpgut: t = ") and not filler.exists():
                import shutil

                with open(filler, "wb") as f:
                    f.write(b"\0" * (shutil.disk_usage(disk).free - 200_000))

        out = disk / "run"
        with pytest.raises(OutputError, match=r"has 0.\d+ MB free and the next output needs about .*the outputs up to "
                                              r"t = 0.0021\d* s are kept: free some space and continue with --resume"):
            run_meal(eb_scene, out=str(out), end_time=0.006, log=log, **TINY_RUN)
        with h5py.File(out / "eb_ts0025.h5", "r") as f:
            assert len(f["metrics/time"]) == 2 and f["checkpoint"].attrs["time"] == pytest.approx(0.0022, abs=1e-4)
        filler.unlink()
        run_meal(eb_scene, out=str(out), end_time=0.006, resume=True, log=lambda *a: None, **TINY_RUN)
        _same_final_state(str(out / "eb_ts0025.h5"), tiny_runs[0]["outputs"]["hdf5"])


def _wait_for_outputs(proc, h5: Path, outputs: int, timeout: float = 120.0) -> None:
    """Waits until the run writing h5 has a checkpoint after ``outputs`` outputs (reading as it writes)."""
    from warpgut.output import open_h5

    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        assert proc.poll() is None, proc.communicate()
        try:
            with open_h5(str(h5)) as f:
                if "checkpoint" in f and json.loads(f["checkpoint"].attrs["extra"])["frame"] >= outputs:
                    return
        except Exception:  # not there yet, or caught between two writes
            pass
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"no {outputs} outputs in {timeout} s")


def test_kill_9_mid_run_then_resume_ends_as_the_uninterrupted_run(tiny_runs, eb_scene, tmp_path):
    from pxr import Usd, UsdGeom

    from warpgut.stomach.run import run_meal

    out = tmp_path / "run"
    code = ("import sys\nfrom warpgut.stomach.author import paper_scene\nfrom warpgut.stomach.run import run_meal\n"
            f"run_meal(paper_scene('eb_ts0025', dx={TINY_DX!r}), out=sys.argv[1], end_time=0.006, "
            f"log=lambda *a: None, **{TINY_RUN!r})\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    _wait_for_outputs(proc, out / "eb_ts0025.h5", 2)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    # what it wrote before the kill opens: the HDF5 with h5py, the USD with pxr
    with h5py.File(out / "eb_ts0025.h5", "r") as f:
        assert len(f["metrics/time"]) >= 2 and f["checkpoint/particle_x"].shape == (tiny_runs[0]["particles"], 3)
    stage = Usd.Stage.Open(str(out / "eb_ts0025.usd"))
    assert len(UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach")).GetPointsAttr().GetTimeSamples()) >= 2
    del stage
    run_meal(eb_scene, out=str(out), end_time=0.006, resume=True, log=lambda *a: None, **TINY_RUN)
    _same_final_state(str(out / "eb_ts0025.h5"), tiny_runs[0]["outputs"]["hdf5"])


def test_ctrl_c_stops_with_one_line_and_exit_130_and_resume_ends_as_the_uninterrupted_run(
        scene_file, cli_reference, tmp_path, capsys):
    out = tmp_path / "run"
    # the process sends itself SIGINT as its second checkpoint is written (a signal from outside, timed by polling
    # the file, came after the last output on a loaded machine)
    ctrl_c = ("import os, signal\nimport warpgut.output as o\nw = o.RunHDF5.write_checkpoint\n"
              "def ckpt(self, *a, **k):\n    w(self, *a, **k)\n    ckpt.n = getattr(ckpt, 'n', 0) + 1\n"
              "    if ckpt.n == 2:\n        os.kill(os.getpid(), signal.SIGINT)\no.RunHDF5.write_checkpoint = ckpt\n")
    cli = NO_SETTLE + ctrl_c + "from warpgut.cli import main\nsys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", cli, "run", scene_file, "--out", str(out), *FLAGS, "--json"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("warpgut:") and not ln.startswith("warpgut: t = ")]
    assert lines[-1].startswith("warpgut: interrupted: interrupted at t = ") and "continue with --resume" in lines[-1]
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["status"] == "interrupted" and res["exit_code"] == 130 and res["time"] >= 0.002
    assert main(["run", scene_file, "--out", str(out), *FLAGS, "--resume"]) == 0
    capsys.readouterr()
    _same_final_state(str(out / "eb_ts0025.h5"), cli_reference)


def test_an_unstable_run_prints_json_and_names_only_flags_run_has(tiny_runs, eb_scene, scene_file, tmp_path, capsys,
                                                                  monkeypatch):
    import shutil

    from warpgut.errors import InstabilityError
    from warpgut.stomach.run import run_meal

    _no_settle(monkeypatch)
    assert main(["run", scene_file, "--out", str(tmp_path / "run"), *FLAGS, "--json",
                 "--density-tolerance", "1e-9"]) == 3
    stdout, err = capsys.readouterr()
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["status"] == "unstable" and res["phase"] == "run" and res["exit_code"] == 3
    assert res["message"].startswith("simulation unstable at t = 0 s (step 0): density departs")
    # at its first output there is no checkpoint: it is started again, not resumed
    assert "start again with --overwrite --density-tolerance 0.2" in res["message"] and "--resume" not in res["message"]
    for absent in ("CFL", "reference speed", "Simulation."):
        assert absent not in res["message"]
    assert f"warpgut: unstable: {res['message']}" in err
    # one that has a checkpoint goes on from it
    shutil.copytree(Path(tiny_runs[0]["outputs"]["hdf5"]).parent, tmp_path / "resumed")
    with pytest.raises(InstabilityError) as e:
        run_meal(eb_scene, out=str(tmp_path / "resumed"), end_time=0.008, resume=True, log=lambda *a: None,
                 **{**TINY_RUN, "density_tolerance": 1e-9})
    msg = str(e.value)
    assert "the outputs up to t = 0.0061" in msg
    assert "go on from its checkpoint with --resume --density-tolerance 0.2" in msg
    assert not any(absent in msg for absent in ("CFL", "reference speed", "Simulation."))


@pytest.mark.parametrize("where", ["part-way", "settled state"])
def test_an_instability_in_the_settle_says_it_was_before_t_0_and_leaves_no_folder(where, scene_file, tmp_path, capsys,
                                                                                    monkeypatch):
    """The settle stopped part-way (its own bound, meal.SETTLE_DENSITY_TOLERANCE, lowered to nothing: its first
    health check fails) or its settled state outside the run's bound (the settle shortened to 2 ms, 10 steps):
    exit 3, JSON, a message that says it was in the settle before t = 0 and names run's flags only."""
    if where == "part-way":
        monkeypatch.setattr(meal, "SETTLE_DENSITY_TOLERANCE", 1e-9)
    else:
        monkeypatch.setattr(meal, "settle_time", lambda dx, gravity: 0.002)
    out = tmp_path / "new" / "run"
    assert main(["run", scene_file, "--out", str(out), *FLAGS, "--json", "--density-tolerance", "1e-9"]) == 3
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["status"] == "unstable" and res["phase"] == "settle"
    head = {"part-way": "unstable in the settle before t = 0, 0.0", "settled state":
            "unstable in the settle before t = 0: its settled state is outside the run's bounds: density departs"}
    assert res["message"].startswith(head[where]), res["message"]
    if where == "part-way":
        assert re.search(r" s into its [\d.]+ s \(step [1-9]\d*\): density departs", res["message"]), res["message"]
    assert "Nothing was written" in res["message"] and "--dx" in res["message"]
    for absent in ("CFL", "reference speed", "Simulation."):
        assert absent not in res["message"]
    assert not (tmp_path / "new").exists()  # the folders it made are gone again


def _synthetic_run(path: str, outputs: int = 4) -> None:
    """A RunHDF5 of ``outputs`` outputs 0.1 s apart: a metrics row, a snapshot and a checkpoint each."""
    from warpgut.output import RunHDF5

    with RunHDF5(path, {"scene": "s"}) as h:
        for i in range(outputs):
            h.write_metrics(0.1 * i, {"flow/x": float(i), "beads/b/c": np.arange(3.0) * i})
            h.write_snapshot(0.1 * i, {"x": np.full((5, 3), float(i))})
            h.write_checkpoint(0.1 * i, 10 * i, {"x": np.full(5, float(i))}, {"frame": i + 1})


def test_truncate_to_drops_a_partial_row_snapshot_and_checkpoint(tmp_path):
    """What a write that failed half-way leaves after the last checkpoint (t = 0.2 s, 3 snapshots): a metrics row
    whose series got their value but not its time, a snapshot group without its time attribute, a checkpoint_tmp
    without 'complete'. A resume drops them all and goes on; a complete checkpoint_tmp that lost its 'checkpoint'
    (a crash between delete and rename) becomes the checkpoint."""
    from warpgut.output import RunHDF5, read_checkpoint

    path = str(tmp_path / "run.h5")
    _synthetic_run(path, 3)
    with h5py.File(path, "a") as f:
        d = f["metrics/flow/x"]
        d.resize(4, axis=0)
        d[3] = 99.0  # its time never came
        f["snapshots"].create_group("000003").create_dataset("x", data=np.zeros(2))  # no time attribute
        f.create_group("checkpoint_tmp").create_dataset("x", data=np.zeros(5))  # never complete
    t0, step, arrays, extra, frames = read_checkpoint(path)
    assert (t0, step, frames) == (pytest.approx(0.2), 20, 3) and arrays["x"][0] == 2.0
    with RunHDF5(path, {}, mode="a") as h:
        assert h.rows == 3 and h.frames == 4
        h.truncate_to(t0, frames)
        assert h.rows == 3 and h.frames == 3 and "checkpoint_tmp" not in h.file
        h.write_metrics(0.3, {"flow/x": 3.0})
        assert h.write_snapshot(0.3, {"x": np.zeros((5, 3))}) == 3
        h.write_checkpoint(0.3, 30, {"x": np.full(5, 3.0)}, {"frame": 4})
    with h5py.File(path, "r") as f:
        assert f["metrics/flow/x"][()].tolist() == [0.0, 1.0, 2.0, 3.0] and sorted(f["snapshots"])[-1] == "000003"
    with h5py.File(path, "a") as f:  # deleted, not yet renamed
        f.move("checkpoint", "checkpoint_tmp")
    with RunHDF5(path, {}, mode="a") as h:
        h.truncate_to(0.3, 4)
        assert "checkpoint" in h.file and "checkpoint_tmp" not in h.file
    assert read_checkpoint(path)[1] == 30


def test_a_damaged_run_file_is_repaired_up_to_its_checkpoint(tmp_path):
    """repair_run_file copies what a resume needs into a fresh file (attributes, metrics rows up to the checkpoint,
    snapshots before its frame count, the checkpoint), and recover_truncated makes a file that a failed write left
    shorter than its own end address open again."""
    from warpgut.output import open_h5, read_checkpoint, recover_truncated, repair_run_file

    path = str(tmp_path / "run.h5")
    _synthetic_run(path, 4)
    with h5py.File(path, "a") as f:
        f.attrs["dx"] = 0.003
        f.create_group("geometry").create_dataset("faces", data=np.arange(6).reshape(2, 3))
        f["checkpoint"].attrs["frames"] = 2  # as if the checkpoint were that of the second output
        f["checkpoint"].attrs["time"] = 0.1
    repair_run_file(path)
    with h5py.File(path, "r") as f:
        assert f.attrs["dx"] == 0.003 and f["geometry/faces"].shape == (2, 3)
        assert f["metrics/time"][()].tolist() == [0.0, 0.1] and f["metrics/beads/b/c"].shape == (2, 3)
        assert sorted(f["snapshots"]) == ["000000", "000001"] and f["metrics/time"].maxshape == (None,)
    assert read_checkpoint(path)[0] == 0.1
    # a file cut short of its end address: it does not open, and opens once extended
    size = os.path.getsize(path)
    with h5py.File(path, "a") as f:
        f.create_dataset("late", data=np.arange(20000.0))
    with open(path, "r+b") as f:
        f.truncate(size + 1000)
    with pytest.raises(Exception):
        open_h5(path).close()
    assert recover_truncated(path) and not recover_truncated(path)
    assert read_checkpoint(path)[0] == 0.1


def test_a_usd_save_that_fails_on_a_full_disk_leaves_the_frames_before_it(tmp_path):
    """RunUSD on a small real disk (tmpfs; skipped where it cannot be mounted): the save of a frame that does not
    fit raises OutputError and the file keeps the frames before it (the crate save overwrites its table of
    contents in place: the file did not open again); once there is room a reopened RunUSD goes on."""
    import shutil

    from pxr import Usd, UsdGeom

    from warpgut.output import RunUSD

    with _tmpfs(tmp_path, "8m") as disk:
        rng = np.random.default_rng(0)
        path = str(disk / "r.usd")

        def frame(u, i):
            u.add_frame(0.01 * i, wall_points=rng.random((3000, 3)), point_width=1e-3, fluid_points=rng.random((2000, 3)),
                        beads={"b": {"points": rng.random((500, 3)), "damage": np.zeros(500),
                                     "plastic_strain": np.zeros(500), "fragment": np.zeros(500, int),
                                     "centroid": np.zeros(3)}})

        u = RunUSD(path, time_codes_per_second=100, wall_faces=np.array([[0, 1, 2]] * 2000), bead_names=["b"])
        for i in range(3):
            frame(u, i)
        with open(disk / "filler", "wb") as f:
            f.write(b"\0" * (shutil.disk_usage(disk).free - 20_000))
        with pytest.raises(OutputError, match="saving a frame failed .*No space left on device.*keeps the frames"):
            frame(u, 3)
        u.close()  # saves nothing more
        (disk / "filler").unlink()
        check = ("import sys\nfrom pxr import Usd, UsdGeom\nst = Usd.Stage.Open(sys.argv[1])\n"
                 "print(len(UsdGeom.Mesh(st.GetPrimAtPath('/Run/Stomach')).GetPointsAttr().GetTimeSamples()))")
        opened = subprocess.run([sys.executable, "-c", check, path], capture_output=True, text=True)
        assert opened.stdout.strip() == "3", opened.stderr  # in a fresh process: the file on disk
        u = RunUSD.reopen(path)
        frame(u, 3)
        u.close()
        stage = Usd.Stage.Open(path)
        assert UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach")).GetPointsAttr().GetTimeSamples() == [0, 1, 2, 3]


def test_a_resume_repairs_a_run_file_it_cannot_truncate_and_goes_on_bit_for_bit(tiny_runs, eb_scene, tmp_path,
                                                                                monkeypatch):
    """Where dropping what came after the checkpoint fails in the file's own structure (h5py: "Couldn't delete
    link" after a disk-full write), the resume copies the run up to its checkpoint into a fresh file and goes on
    from it to the uninterrupted run's final state."""
    from warpgut.output import RunHDF5
    from warpgut.stomach.run import run_meal

    out = str(tmp_path / "run")
    run_meal(eb_scene, out=out, end_time=0.002, log=lambda *a: None, **TINY_RUN)
    original, calls = RunHDF5.truncate_to, []

    def damaged(self, *args):
        calls.append(args)
        if len(calls) == 1:
            raise RuntimeError("Unable to delete attribute (Couldn't delete link)")
        return original(self, *args)

    monkeypatch.setattr(RunHDF5, "truncate_to", damaged)
    lines = []
    run_meal(eb_scene, out=out, end_time=0.006, resume=True, log=lines.append, **TINY_RUN)
    assert len(calls) == 2 and any("was damaged" in ln and "into a fresh file" in ln for ln in lines)
    _same_final_state(os.path.join(out, "eb_ts0025.h5"), tiny_runs[0]["outputs"]["hdf5"])


def test_a_checkpoint_every_n_outputs_and_at_the_last(eb_scene, tmp_path, monkeypatch):
    """checkpoint_every=2: of the outputs at 0, 2, 4 and 6 ms the checkpoint is written at 0 and 4 ms and at the
    last, 6 ms, which a resume continues from; 1 (the default) writes one at every output; 0 is refused."""
    from warpgut.errors import InputError
    from warpgut.stomach.recorder import Recorder, read_resume
    from warpgut.stomach.run import RunConfig, run_meal

    times = []
    write = Recorder.checkpoint

    def counted(self, t, *args, **kwargs):
        times.append(t)
        return write(self, t, *args, **kwargs)

    monkeypatch.setattr(Recorder, "checkpoint", counted)
    kw = {**TINY_RUN, "log": lambda *a: None}
    summary = run_meal(eb_scene, out=str(tmp_path / "every2"), end_time=0.006, checkpoint_every=2, **kw)
    assert times == pytest.approx([0.0, 0.004, 0.006], abs=3e-4)  # an output at the first step past its time
    assert summary["output_s"] > 0.0 and summary["output_s"] < summary["wall_s"]
    assert summary["neighbor_builds"] >= len(times)  # each checkpoint builds the lists afresh
    ckpt = read_resume(summary["outputs"]["hdf5"])[0]
    assert ckpt[0] == pytest.approx(times[-1])
    times.clear()
    run_meal(eb_scene, out=str(tmp_path / "every1"), end_time=0.004, **kw)
    assert times == pytest.approx([0.0, 0.002, 0.004], abs=3e-4)
    with pytest.raises(InputError, match="checkpoint_every"):
        RunConfig(scene=eb_scene, checkpoint_every=0).check()
