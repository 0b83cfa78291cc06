"""Every bad input gets exit code 2 and one line `warpgut: error: ...` naming it, before any compute, with no
traceback, and leaves every file as it was (issue 28): scene files, meshes, materials, flags of run, author and
plot, and the files a resume continues. In-process (warpgut.cli.main) with the output captured; each case is
refused within a couple of seconds."""

import hashlib
import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from warpgut.cli import main

RUN = ["--device", "cpu", "--dx", "0.003", "--end-time", "0.006", "--output-interval", "0.002"]
"""The tiny run's flags (conftest.TINY_RUN)."""


@pytest.fixture(scope="module")
def world(tmp_path_factory, eb_scene, tiny_runs):
    """Shared inputs, read and never written by the cases: the EB scene at dx 3 mm as a .usda file
    (eb_ts0025.usda), its text, the liquid-only scene, and the folder of a finished tiny run of the EB scene (4
    outputs to t = 6 ms)."""
    from warpgut.stomach.author import paper_scene
    from warpgut.stomach.scene import write_scene

    root = tmp_path_factory.mktemp("world")
    scene = Path(write_scene(eb_scene, root / "eb_ts0025.usda"))
    liquid = Path(write_scene(paper_scene("liquid_only", dx=3e-3), root / "liquid_only.usda"))
    full, _ = tiny_runs
    return {"root": root, "scene": scene, "text": scene.read_text(), "liquid": liquid,
            "run": Path(full["outputs"]["hdf5"]).parent}


def _tree(root: Path) -> dict:
    """Every file (its bytes' hash) and folder under root."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in filenames:
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, root)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
    return out


class Ctx:
    """What a case builds its command line from: its own folder, the shared inputs, helpers."""

    def __init__(self, tmp: Path, world: dict, request):
        self.tmp, self.world, self.request = tmp, world, request

    def scene_file(self, name: str, text: str) -> str:
        p = self.tmp / name
        p.write_text(text)
        return str(p)

    def edited(self, old: str, new: str, name: str = "eb_ts0025.usda") -> str:
        """The scene's text with one edit (the edit must apply)."""
        text = self.world["text"]
        assert old in text, old
        return self.scene_file(name, text.replace(old, new, 1))

    def mesh_edit(self, edit) -> str:
        """The scene with its stomach mesh's faces changed by edit(faces [F, 3]) -> (counts, indices); the
        procedural marker kept."""
        from pxr import Usd, UsdGeom

        stage = Usd.Stage.Open(str(self.world["scene"]))
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Stomach"))
        faces = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        counts, idx = edit(faces)
        mesh.GetFaceVertexCountsAttr().Set([int(c) for c in counts])
        mesh.GetFaceVertexIndicesAttr().Set([int(i) for i in idx])
        path = str(self.tmp / "eb_ts0025.usda")
        stage.Export(path)
        return path

    def run_copy(self) -> Path:
        """A copy of the finished tiny run's folder (this case's to keep unchanged)."""
        dst = self.tmp / "run"
        shutil.copytree(self.world["run"], dst)
        return dst

    def read_only_folder(self) -> Path:
        """A read-only tmpfs (root ignores chmod); skips the case where it cannot be mounted."""
        ro = self.tmp / "ro"
        ro.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], capture_output=True)
        if r.returncode != 0:
            pytest.skip("cannot mount a read-only tmpfs here (root ignores chmod): " + r.stderr.decode().strip())
        self.request.addfinalizer(lambda: subprocess.run(["umount", "-l", str(ro)], capture_output=True))
        return ro


def _scene(c):
    return str(c.world["scene"])


def _out(c):
    return str(c.tmp / "out")


CASES = [
    # scene files
    ("scene missing", lambda c: ["run", str(c.tmp / "nope.usda"), "--out", _out(c)], r"scene file not found"),
    ("scene empty", lambda c: ["run", c.scene_file("e.usda", ""), "--out", _out(c)],
     r"not a readable USD stage|no /World"),
    ("scene text", lambda c: ["run", c.scene_file("t.usda", "this is not a USD file\n"), "--out", _out(c)],
     r"not a readable USD stage"),
    ("scene truncated .usda", lambda c: ["run", c.scene_file("cut.usda", c.world["text"][:len(c.world["text"]) // 2]),
                                         "--out", _out(c)], r"not a readable USD stage"),
    ("scene garbage .usd", lambda c: ["run", c.scene_file("g.usd", "PXR-USDC\x00\x01garbage" * 20), "--out", _out(c)],
     r"not a readable USD stage"),
    ("scene a folder", lambda c: ["run", str(c.tmp), "--out", _out(c)], r"is a folder, not a USD file"),
    ("scene not in metres", lambda c: ["run", c.edited("metersPerUnit = 1", "metersPerUnit = 0.01"), "--out", _out(c)],
     r"metersPerUnit"),
    ("scene dx not a number", lambda c: ["run", c.edited("double warpgut:dx = 0.003",
                                                         'string warpgut:dx = "fine"'), "--out", _out(c)],
     r"warpgut:dx must be a number"),
    ("scene unknown world attribute", lambda c: ["run", c.edited("warpgut:endTime", "warpgut:endtime"),
                                                 "--out", _out(c)], r"unknown attribute 'warpgut:endtime'"),
    ("gravity NaN", lambda c: ["run", c.edited("physics:gravityMagnitude = 9.81", "physics:gravityMagnitude = nan"),
                               "--out", _out(c)], r"gravity magnitude"),
    ("fill level 1 m", lambda c: ["run", c.edited("warpgut:fillLevel = 0", "warpgut:fillLevel = 1"), "--out", _out(c)],
     r"fill level z = 1000 mm lies outside the stomach wall"),
    ("digesta density 0", lambda c: ["run", c.edited("double warpgut:density = 1000",
                                                     "double warpgut:density = 0"), "--out", _out(c)],
     r"fluid material 'digesta': density"),
    # meshes (the procedural marker kept: the mesh is the user's once its faces differ, and is checked)
    ("mesh open", lambda c: ["run", c.mesh_edit(lambda f: ([3] * (len(f) - 1), f[1:].ravel())), "--out", _out(c)],
     r"not watertight"),
    ("mesh inverted", lambda c: ["run", c.mesh_edit(lambda f: ([3] * len(f), f[:, ::-1].ravel())), "--out", _out(c)],
     r"non-positive volume.*inwards"),
    ("mesh of quads", lambda c: ["run", c.mesh_edit(lambda f: ([4] * (len(f) * 3 // 4), f.ravel()[:len(f) * 3])),
                                 "--out", _out(c)], r"non-empty triangle mesh"),
    # materials
    ("material negative modulus", lambda c: ["run", c.edited("warpgut:bulkModulus = 21000",
                                                             "warpgut:bulkModulus = -21000"), "--out", _out(c)],
     r"bulk_modulus K must be a positive"),
    ("material density 0", lambda c: ["run", c.edited("float physics:density = 1005", "float physics:density = 0"),
                                      "--out", _out(c)], r"solid material 'eb_ts0025': density must be a positive"),
    ("material unknown attribute", lambda c: ["run", c.edited("warpgut:thresholdStrain", "warpgut:thresholdStrian"),
                                              "--out", _out(c)], r"unknown attribute 'warpgut:thresholdStrian'"),
    ("material kind", lambda c: ["run", c.edited('warpgut:kind = "brittle"', 'warpgut:kind = "rubber"'),
                                 "--out", _out(c)], r"kind must be one of"),
    # run's flags
    ("dx negative", lambda c: ["run", _scene(c), "--out", _out(c), "--device", "cpu", "--dx", "-0.004"],
     r"^dx must be a positive finite number \[m\], got -0.004"),
    ("dx nan", lambda c: ["run", _scene(c), "--out", _out(c), "--device", "cpu", "--dx", "nan"],
     r"^dx must be a positive finite number \[m\], got nan"),
    ("dx -4e-3", lambda c: ["run", _scene(c), "--out", _out(c), "--device", "cpu", "--dx", "-4e-3"],
     r"^dx must be a positive finite number \[m\], got -0.004"),
    ("dx 1 m", lambda c: ["run", _scene(c), "--out", _out(c), "--device", "cpu", "--dx", "1.0"],
     r"under 3 particle spacings \(dx 1000"),
    ("dx 1 m liquid only", lambda c: ["run", str(c.world["liquid"]), "--out", _out(c), "--device", "cpu", "--dx", "1.0"],
     r"dx 1000 mm is over half the narrowest passage of the wall at rest \(10 mm across\)"),
    ("dx not a number", lambda c: ["run", _scene(c), "--out", _out(c), "--dx", "fine"], r"invalid float value: 'fine'"),
    ("device cuda:7", lambda c: ["run", _scene(c), "--out", _out(c), "--device", "cuda:7"],
     r"device 'cuda:7' is not present"),
    ("end time negative", lambda c: ["run", _scene(c), "--out", _out(c), "--end-time", "-1"], r"^end_time must be"),
    ("output interval 0", lambda c: ["run", _scene(c), "--out", _out(c), "--output-interval", "0"],
     r"^output_interval must be"),
    ("min gap 1 m", lambda c: ["run", _scene(c), "--out", _out(c), *RUN, "--min-gap", "1.0"],
     r"min_gap 1000 mm is wider than the sphincter at rest"),
    ("min gap -1e-3", lambda c: ["run", _scene(c), "--out", _out(c), "--min-gap", "-1e-3"], r"^min_gap must be"),
    ("neck gap 1 m", lambda c: ["run", _scene(c), "--out", _out(c), *RUN, "--neck-gap", "1"],
     r"neck_gap 1000 mm is wider than the widest antral ring"),
    ("snapshot every 0", lambda c: ["run", _scene(c), "--out", _out(c), "--snapshot-every", "0"],
     r"^snapshot_every must be a whole number >= 1"),
    ("fluid stride -1", lambda c: ["run", _scene(c), "--out", _out(c), "--fluid-stride", "-1"],
     r"^fluid_stride must be a whole number >= 0"),
    ("density tolerance 1.5", lambda c: ["run", _scene(c), "--out", _out(c), "--density-tolerance", "1.5"],
     r"^density_tolerance must lie in \(0, 1\)"),
    ("kernel unknown", lambda c: ["run", _scene(c), "--out", _out(c), "--kernel", "gaussian"],
     r"invalid choice: 'gaussian'"),
    ("integrator unknown", lambda c: ["run", _scene(c), "--out", _out(c), "--integrator", "rk4"],
     r"invalid choice: 'rk4'"),
    ("wall spacing 3", lambda c: ["run", _scene(c), "--out", _out(c), "--wall-spacing", "3"],
     r"^wall_spacing must lie in \[1, 2\]"),
    ("wall layers 0", lambda c: ["run", _scene(c), "--out", _out(c), "--wall-layers", "0"],
     r"^wall_layers must be a whole number from 1 to 4"),
    ("unknown flag", lambda c: ["run", _scene(c), "--out", _out(c), "--speed", "2"], r"unrecognized arguments: --speed"),
    ("resume and overwrite", lambda c: ["run", _scene(c), "--out", _out(c), "--resume", "--overwrite"],
     r"--resume .* --overwrite .*give one"),
    ("out an existing file", lambda c: ["run", _scene(c), "--out", c.scene_file("taken.txt", "x")],
     r"is a file, not a folder"),
    ("out under a file", lambda c: ["run", _scene(c), "--out", os.path.join(c.scene_file("taken.txt", "x"), "out")],
     r"is a file, so no folder can be made under it"),
    ("out unwritable (/proc)", lambda c: ["run", _scene(c), "--out", "/proc/warpgut-out"], r"cannot be made"),
    ("out read-only", lambda c: ["run", _scene(c), "--out", str(c.read_only_folder()), *RUN],
     r"cannot be (written|made) \(Read-only file system\)"),
    ("out holds a finished run", lambda c: ["run", _scene(c), "--out", str(c.run_copy()), *RUN],
     r"already holds a run of this scene .*--resume.*--overwrite"),
    # the files a resume continues
    ("resume nothing there", lambda c: ["run", _scene(c), "--out", _out(c), *RUN, "--resume"],
     r"--resume: no .*eb_ts0025.h5 to continue"),
    ("resume damaged usd", lambda c: ["run", _scene(c), "--out", str(_damage(c.run_copy() / "eb_ts0025.usd")), *RUN,
                                      "--end-time", "0.01", "--resume"], r"eb_ts0025.usd: damaged .*move it away"),
    ("resume damaged h5", lambda c: ["run", _scene(c), "--out", str(_damage(c.run_copy() / "eb_ts0025.h5")), *RUN,
                                     "--end-time", "0.01", "--resume"], r"eb_ts0025.h5: cannot open as HDF5"),
    ("resume h5 without checkpoint", lambda c: ["run", _scene(c), "--out", str(_no_checkpoint(c.run_copy())), *RUN,
                                                "--end-time", "0.01", "--resume"], r"no checkpoint in this file"),
    ("resume end time below checkpoint", lambda c: ["run", _scene(c), "--out", str(c.run_copy()), *RUN,
                                                    "--end-time", "0.004", "--resume"],
     r"checkpoint is at t = 0.0061\d* s and the end time is 0.004 s: give --end-time after"),
    ("resume another dx", lambda c: ["run", _scene(c), "--out", str(c.run_copy()), "--device", "cpu", "--dx", "0.004",
                                     "--end-time", "0.01", "--resume"], r"this run has dx 0.003 .*leave --dx out"),
    ("resume another interval", lambda c: ["run", _scene(c), "--out", str(c.run_copy()), "--device", "cpu",
                                           "--output-interval", "0.001", "--end-time", "0.01", "--resume"],
     r"every 0.002 s; resume it with that interval"),
    # author
    ("author beads -1", lambda c: ["author", str(c.tmp / "m.usda"), "--beads", "-1"],
     r"^beads must be a whole number >= 0"),
    ("author position 1,2", lambda c: ["author", str(c.tmp / "m.usda"), "--beads", "1", "--position", "1,2"],
     r"--position '1,2': needs 3 comma-separated numbers"),
    ("author out a folder", lambda c: ["author", str(c.tmp)], r"is a folder: give the scene file to write"),
    ("author out exists", lambda c: ["author", _scene(c)], r"exists: give another file name, or --overwrite"),
    ("author out not USD", lambda c: ["author", str(c.tmp / "meal.txt")], r"ends in .usda"),
    ("author fill level 1 m", lambda c: ["author", str(c.tmp / "m.usda"), "--beads", "0", "--fill-level", "1.0"],
     r"fill level z = 1000 mm lies outside the stomach wall"),
    ("author fluid volume nan", lambda c: ["author", str(c.tmp / "m.usda"), "--fluid-volume", "nan"],
     r"fluid volume .*must be finite"),
    ("author seed -1", lambda c: ["author", str(c.tmp / "m.usda"), "--placement", "random", "--seed", "-1"],
     r"^seed must be a whole number >= 0"),
    ("author motility missing", lambda c: ["author", str(c.tmp / "m.usda"), "--motility", str(c.tmp / "no.json")],
     r"--motility .*no.json: cannot be read"),
    ("author diameter negative", lambda c: ["author", str(c.tmp / "m.usda"), "--diameter", "-0.01"],
     r"diameter \[m\] must be a positive"),
    # plot, validate, the command itself
    ("plot missing folder", lambda c: ["plot", str(c.tmp / "none")], r"is not a folder"),
    ("plot bad times", lambda c: ["plot", str(c.run_copy()), "--times", "1,x"], r"--times '1,x': needs"),
    ("validate negative viscosity", lambda c: ["validate", "poiseuille", "--viscosity", "-1"], r"viscosity.*positive"),
    ("no command", lambda c: [], r"the following arguments are required"),
]


def _damage(path: Path) -> Path:
    """Overwrites the middle of a file with junk (a disk error, a copy cut short); returns its folder."""
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[: 64] = b"\x00" * 64
    data[mid: mid + 4096] = b"\xff" * 4096
    path.write_bytes(bytes(data))
    return path.parent


def _no_checkpoint(folder: Path) -> Path:
    import h5py

    with h5py.File(folder / "eb_ts0025.h5", "a") as f:
        del f["checkpoint"]
    return folder


def test_the_table_holds_at_least_30_bad_inputs():
    assert len(CASES) >= 30 and len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("as_json", [False, True], ids=["text", "json"])
@pytest.mark.parametrize("name, argv, pattern", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_with_exit_2_and_one_line(name, argv, pattern, as_json, world, tmp_path, capsys,
                                                         monkeypatch, request):
    ctx = Ctx(tmp_path, world, request)
    args = argv(ctx)
    if as_json:
        if not args or args[0] != "run":
            pytest.skip("--json is a flag of run and validate")
        args = [*args, "--json"]
    monkeypatch.chdir(tmp_path)  # a default --out would land here, and be seen
    import warpgut.stomach.meal as meal

    for name_ in ("build_meal", "settle_meal"):  # refused before any compute: neither may run
        monkeypatch.setattr(meal, name_, lambda *a, _n=name_, **k: pytest.fail(f"{_n} ran before the refusal"))
    before, shared = _tree(tmp_path), _tree(world["root"])
    t0 = time.perf_counter()
    code = main(args)
    wall = time.perf_counter() - t0
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.startswith("warpgut:")]
    assert code == 2, (code, err)
    assert "Traceback" not in err and len(lines) == 1 and lines[0].startswith("warpgut: error: "), err
    assert re.search(pattern, lines[0][len("warpgut: error: "):]), lines[0]
    assert _tree(tmp_path) == before and _tree(world["root"]) == shared  # nothing written, nothing overwritten
    if as_json:
        res = json.loads(out.strip().splitlines()[-1])
        assert res["status"] in ("bad_input", "write_error") and res["message"] == lines[0][len("warpgut: error: "):]
    assert wall < 5.0, f"{name}: refused after {wall:.1f} s"


def test_version_and_a_negative_number_list_reach_their_checks(capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and re.fullmatch(r"warpgut \d+\.\d+\.\d+\n", capsys.readouterr().out)
    # -0.01,0,-0.05 is a value of --position, not an option (argparse's pattern knows only plain negatives)
    code = main(["author", str(tmp_path / "m.usda"), "--beads", "1", "--position", "-0.01,0,-0.05,7"])
    err = capsys.readouterr().err
    assert code == 2 and "--position '-0.01,0,-0.05,7': needs 3 comma-separated numbers" in err
    assert not list(tmp_path.iterdir())


def test_a_bug_exits_1_with_its_traceback_and_json(monkeypatch, capsys, tmp_path):
    import warpgut.stomach.run as run

    monkeypatch.setattr(run.MealRun, "run", lambda self: 1 / 0)
    assert main(["run", "--out", str(tmp_path), "--json"]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" in err and "ZeroDivisionError" in err
    assert err.strip().splitlines()[-1].startswith("warpgut: error: internal error (ZeroDivisionError")
    assert json.loads(out)["status"] == "bug"
