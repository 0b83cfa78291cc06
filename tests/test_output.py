"""Run output: RunHDF5 metrics, snapshots, checkpoints and resume; RunUSD time samples and append (synthetic data)."""

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from warpgut.errors import InputError
from warpgut.output import RunHDF5, RunUSD, read_checkpoint


def _metrics(i):
    return {"flow/peak_speed": 0.07 + i, "beads/bead1/centroid": np.array([i, 2.0 * i, 3.0 * i]),
            "beads/bead1/fragments": i + 1}


def test_metrics_rows_and_late_key(tmp_path):
    path = tmp_path / "run.h5"
    with RunHDF5(str(path), {"scene": "a: 1\nb: 2", "dx": 1e-3, "list": [1, 2], "opts": {"k": 1}}) as h:
        for i in range(3):
            m = _metrics(i)
            if i == 2:
                m["flow/transpyloric_flux"] = 1e-6
                del m["flow/peak_speed"]
            h.write_metrics(0.05 * i, m)
    with h5py.File(path, "r") as f:
        assert f.attrs["scene"] == "a: 1\nb: 2" and f.attrs["dx"] == 1e-3 and list(f.attrs["list"]) == [1, 2]
        assert f.attrs["opts"] == '{"k": 1}'
        assert f["metrics/time"][()].tolist() == [0.0, 0.05, 0.1]
        pk = f["metrics/flow/peak_speed"][()]
        assert pk.shape == (3,) and pk[:2].tolist() == [0.07, 1.07] and np.isnan(pk[2])
        c = f["metrics/beads/bead1/centroid"][()]
        assert c.shape == (3, 3) and c.tolist() == [[0, 0, 0], [1, 2, 3], [2, 4, 6]]
        assert f["metrics/beads/bead1/fragments"][()].tolist() == [1, 2, 3]
        flux = f["metrics/flow/transpyloric_flux"][()]
        assert np.isnan(flux[:2]).all() and flux[2] == 1e-6


def test_read_while_running(tmp_path):
    """A run's HDF5 reads in another process (open_h5 takes no file lock) while the run holds it open and writes."""
    path = str(tmp_path / "run.h5")
    read = ("import sys; from warpgut.output import open_h5\n"
            "with open_h5(sys.argv[1]) as f:\n"
            "    print(f['metrics/time'].shape[0], int(f['metrics/beads/bead1/fragments'][-1]))")
    with RunHDF5(path, {}) as h:
        for i in range(2):
            h.write_metrics(0.1 * i, _metrics(i))
            out = subprocess.run([sys.executable, "-c", read, path], capture_output=True, text=True, check=True)
            assert out.stdout.split() == [str(i + 1), str(i + 1)]


def test_geometry_beads_snapshots(tmp_path):
    path = tmp_path / "run.h5"
    rng = np.random.default_rng(0)
    x = rng.random((50, 3))
    with RunHDF5(str(path), {}) as h:
        h.write_geometry(x, np.array([[0, 1, 2], [1, 2, 3]]), x[:5], wall_rest_x=x[:7])
        h.write_bead_info(["bead1", "bead2"], [0.01, 0.012],
                          [{"E": 1e5, "nu": np.float64(0.45)}, {"E": 2e5, "brittle": True}])
        assert h.write_snapshot(0.0, {"x": x, "body": np.arange(50, dtype=np.int32), "d": x[:, 0]}) == 0
        assert h.write_snapshot(0.05, {"x": x}) == 1
    with h5py.File(path, "r") as f:
        assert np.array_equal(f["geometry/rest_vertices"][()], x) and f["geometry/faces"].shape == (2, 3)
        assert f["geometry/wall_rest_x"].shape == (7, 3) and f["geometry/centreline"].shape == (5, 3)
        assert list(f["beads"].attrs["names"]) == ["bead1", "bead2"]
        b = f["beads/bead2"].attrs
        assert b["diameter"] == 0.012 and b["body"] == 1 and b["material"] == '{"E": 200000.0, "brittle": true}'
        assert f["beads/bead1"].attrs["material"] == '{"E": 100000.0, "nu": 0.45}'  # numpy scalars as numbers
        s = f["snapshots/000000"]
        assert s.attrs["time"] == 0.0 and s["x"].dtype == np.float32 and s["d"].dtype == np.float32
        assert s["body"].dtype == np.int32 and s["body"][()].tolist() == list(range(50))
        assert s["x"].compression == "gzip" and np.allclose(s["x"][()], x, atol=1e-7)
        assert f["snapshots/000001"].attrs["time"] == 0.05


def test_snapshot_chunks_compressed_in_threads_read_back_exactly(tmp_path, monkeypatch):
    """The chunks that _gz shuffles and deflates itself read back bit for bit through HDF5's own filters, the edge
    chunk included, with the filters a reader expects (gzip, shuffle)."""
    import warpgut.output as output

    monkeypatch.setattr(output, "GZIP_CHUNK_BYTES", 1000)  # many chunks and a partial last one
    rng = np.random.default_rng(3)
    arrays = {"x": rng.standard_normal((1001, 3)), "rho": 1000.0 + rng.random(777), "body": rng.integers(-1, 6, 999,
              dtype=np.int32), "kind": rng.integers(0, 3, 10, dtype=np.int8), "one": np.ones(1),
              "big_endian": np.arange(1001, dtype=">i4")}
    path = tmp_path / "run.h5"
    with RunHDF5(str(path), {}) as h:
        h.write_snapshot(0.0, arrays)
    with h5py.File(path, "r") as f:
        s = f["snapshots/000000"]
        for k, a in arrays.items():
            want = a.astype(np.float32) if a.dtype.kind == "f" else a
            assert s[k].dtype == want.dtype.newbyteorder("=") and np.array_equal(s[k][()], want), k
            if a.size > 1:
                rows = min(len(a), 1000 // want[:1].nbytes)  # whole rows of GZIP_CHUNK_BYTES: 83 of x's float32
                assert s[k].compression == "gzip" and s[k].shuffle and s[k].chunks[0] == rows, k


def test_checkpoint_roundtrip_and_replace(tmp_path):
    path = str(tmp_path / "run.h5")
    rng = np.random.default_rng(1)
    a32, a64, ai = rng.random((10, 3)).astype(np.float32), rng.random(7), np.arange(5, dtype=np.int64) * 3
    with RunHDF5(path, {}) as h:
        h.write_snapshot(0.0, {"x": a64})
        h.write_checkpoint(0.1, 100, {"x": a32, "v": a64, "id": ai}, {"dt": 1e-4, "rng": [1, 2]})
        h.write_snapshot(0.1, {"x": a64})
        h.write_checkpoint(0.2, 200, {"x": a32 + 1, "v": a64}, {"dt": 2e-4})
        h.file.create_group("checkpoint_tmp")  # a crash while writing the next one: the previous stays valid
    t, step, arrays, extra, frames = read_checkpoint(path)
    assert (t, step, frames, extra) == (0.2, 200, 2, {"dt": 2e-4})
    assert sorted(arrays) == ["v", "x"] and arrays["x"].dtype == np.float32 and arrays["v"].dtype == np.float64
    assert np.array_equal(arrays["x"], a32 + 1) and np.array_equal(arrays["v"], a64)
    assert RunHDF5.read_checkpoint(path)[1] == 200
    with RunHDF5(path, {}) as h:
        h.write_checkpoint(0.3, 300, {"x": a32, "v": a64, "id": ai}, {"dt": 1e-4})
    t, step, arrays, extra, frames = read_checkpoint(path)
    assert (t, step) == (0.3, 300) and arrays["id"].dtype == np.int64
    assert all(np.array_equal(arrays[k], v) for k, v in {"x": a32, "v": a64, "id": ai}.items())
    with h5py.File(path, "a") as f:  # a crash after deleting the old one, before the rename: the new one is used
        f.move("checkpoint", "checkpoint_tmp")
    assert read_checkpoint(path)[1] == 300
    with h5py.File(path, "a") as f:  # ... unless it was not complete
        del f["checkpoint_tmp"].attrs["complete"]
    with pytest.raises(InputError, match="no checkpoint"):
        read_checkpoint(path)


def test_checkpoint_errors(tmp_path):
    missing = str(tmp_path / "nope.h5")
    with pytest.raises(InputError, match="nope.h5"):
        read_checkpoint(missing)
    with pytest.raises(InputError, match="nope.h5"):
        RunHDF5(missing, {}, mode="a")
    empty = str(tmp_path / "empty.h5")
    RunHDF5(empty, {}).close()
    with pytest.raises(InputError, match="empty.h5.*no checkpoint"):
        read_checkpoint(empty)


def test_resume_truncate_and_append(tmp_path):
    path = str(tmp_path / "run.h5")
    with RunHDF5(path, {"scene": "s"}) as h:
        for i in range(5):
            h.write_metrics(0.05 * i, _metrics(i))
            h.write_snapshot(0.05 * i, {"x": np.full((4, 3), i, np.float64)})
            if i == 2:
                h.write_checkpoint(0.1, 20, {"x": np.zeros(3)}, {})
    t, step, _, _, frames = read_checkpoint(path)
    assert (t, step, frames) == (0.1, 20, 3)  # checkpoint written after the snapshot at 0.1
    with RunHDF5(path, {"resumed": 1}, mode="a") as h:
        assert h.frames == 5 and h.rows == 5
        h.truncate_to(t)
        assert h.frames == 3 and h.rows == 3
        h.write_geometry(np.zeros((3, 3)), np.zeros((1, 3), int), np.zeros((2, 3)))  # absent: written
        h.write_metrics(0.15, _metrics(7))
        assert h.write_snapshot(0.15, {"x": np.full((4, 3), 7.0)}) == 3
    with h5py.File(path, "r") as f:
        assert f.attrs["scene"] == "s" and f.attrs["resumed"] == 1
        assert f["metrics/time"][()].tolist() == [0.0, 0.05, 0.1, 0.15]
        assert f["metrics/flow/peak_speed"][()].tolist() == [0.07, 1.07, 2.07, 7.07]
        assert f["metrics/beads/bead1/centroid"][3].tolist() == [7, 14, 21]
        assert sorted(f["snapshots"]) == ["000000", "000001", "000002", "000003"]
        assert f["snapshots/000003"].attrs["time"] == 0.15 and f["snapshots/000003/x"][0, 0] == 7.0


def _frame(i, nb=6):
    c = np.array([0.01 * i, 0.0, 0.002 * i])
    pts = c + np.linspace(0, 1e-3, nb * 3).reshape(nb, 3)
    return {"points": pts, "damage": np.full(nb, 0.1 * i), "plastic_strain": np.full(nb, 0.01 * i),
            "fragment": np.arange(nb) % 2, "centroid": c}


def _add(u, i, t, wall):
    u.add_frame(t, wall_points=wall + i, beads={"bead1": _frame(i), "bead2": _frame(i + 10)},
                fluid_points=np.full((8, 3), float(i)), point_width=5e-4)


def test_usd_frames_and_append(tmp_path):
    from pxr import Usd, UsdGeom

    path = str(tmp_path / "run.usdc")
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    wall = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float) * 0.01
    u = RunUSD(path, time_codes_per_second=100, wall_faces=faces, bead_names=["bead1", "bead2"])
    for i in range(3):
        _add(u, i, 0.05 * i, wall)
    u.close()

    st = Usd.Stage.Open(path)
    assert st.GetDefaultPrim().GetPath() == "/Run" and st.GetTimeCodesPerSecond() == 100
    assert (st.GetStartTimeCode(), st.GetEndTimeCode()) == (0.0, 10.0)
    mesh = UsdGeom.Mesh(st.GetPrimAtPath("/Run/Stomach"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [0.0, 5.0, 10.0]
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == [0, 1, 2, 0, 2, 3]
    assert mesh.GetFaceVertexCountsAttr().GetNumTimeSamples() == 0
    assert np.allclose(np.array(mesh.GetPointsAttr().Get(5.0)), wall + 1)
    for name, off in (("bead1", 0), ("bead2", 10)):
        p = UsdGeom.Points(st.GetPrimAtPath(f"/Run/Beads/{name}"))
        assert p.GetPointsAttr().GetTimeSamples() == [0.0, 5.0, 10.0]
        assert p.GetWidthsAttr().GetNumTimeSamples() == 0 and list(p.GetWidthsAttr().Get()) == [pytest.approx(5e-4)]
        assert p.GetWidthsInterpolation() == UsdGeom.Tokens.constant
        pv = UsdGeom.PrimvarsAPI(p.GetPrim())
        for v in ("damage", "plasticStrain", "fragment"):
            assert pv.GetPrimvar(v).GetTimeSamples() == [0.0, 5.0, 10.0]
            assert pv.GetPrimvar(v).GetInterpolation() == UsdGeom.Tokens.vertex
        assert np.allclose(np.array(pv.GetPrimvar("damage").Get(10.0)), 0.1 * (2 + off))
        assert list(pv.GetPrimvar("fragment").Get(10.0)) == [0, 1, 0, 1, 0, 1]
        c = UsdGeom.BasisCurves(st.GetPrimAtPath(f"/Run/Paths/{name}"))
        assert c.GetTypeAttr().Get() == UsdGeom.Tokens.linear
        path_pts = np.array(c.GetPointsAttr().Get(10.0))
        assert path_pts.shape == (3, 3) and np.allclose(path_pts, [_frame(i + off)["centroid"] for i in range(3)])
        assert list(c.GetCurveVertexCountsAttr().Get(10.0)) == [3]
    fluid = UsdGeom.Points(st.GetPrimAtPath("/Run/Fluid"))
    assert fluid.GetPointsAttr().GetTimeSamples() == [0.0, 5.0, 10.0]
    del st

    u = RunUSD.reopen(path)
    u.truncate_after(0.05)
    assert u.frames == 2 and u.stage.GetEndTimeCode() == 5.0
    _add(u, 7, 0.1, wall)
    u.close()
    st = Usd.Stage.Open(path)
    mesh = UsdGeom.Mesh(st.GetPrimAtPath("/Run/Stomach"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [0.0, 5.0, 10.0] and st.GetEndTimeCode() == 10.0
    assert np.allclose(np.array(mesh.GetPointsAttr().Get(10.0)), wall + 7)
    b1 = UsdGeom.Points(st.GetPrimAtPath("/Run/Beads/bead1"))
    assert b1.GetPointsAttr().GetTimeSamples() == [0.0, 5.0, 10.0]
    assert np.allclose(np.array(b1.GetPointsAttr().Get(10.0)), _frame(7)["points"], atol=1e-7)
    c = UsdGeom.BasisCurves(st.GetPrimAtPath("/Run/Paths/bead1"))
    assert np.allclose(np.array(c.GetPointsAttr().Get(10.0)), [_frame(i)["centroid"] for i in (0, 1, 7)])


def test_usd_looks_surfaces_exact_frame_codes_and_validators(tmp_path):
    """What a viewer needs: the stomach semi-transparent and a collider, the beads' points coloured by their field
    (damage for a brittle bead, plastic strain otherwise) on COLOUR_RAMP, their surfaces as meshes whose topology
    is sampled with them, the frames on the output times' codes with the state's time beside, kilograms per
    unit, and every validator of usd-core clean."""
    from pxr import Usd, UsdGeom, UsdPhysics, UsdValidation

    from warpgut.output import COLOUR_RAMP, colour_ramp

    path = str(tmp_path / "run.usdc")
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    wall = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float) * 0.01
    u = RunUSD(path, time_codes_per_second=20, wall_faces=faces, bead_names=["bead1", "bead2"],
               bead_colours={"bead1": (0.5, 0.2, 0.7)}, bead_fields={"bead2": "damage"}, wall_opacity=0.25)
    tet = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 1e-3, np.array([[0, 2, 1], [0, 1, 3]]))
    for i in range(3):
        beads = {"bead1": {**_frame(i), "surface": tet if i else None}, "bead2": _frame(i + 5)}
        u.add_frame(0.05 * i + 3e-4, wall_points=wall, beads=beads, point_width=5e-4, frame_time=0.05 * i)
    u.close()

    st = Usd.Stage.Open(path)
    assert UsdPhysics.GetStageKilogramsPerUnit(st) == 1.0 and UsdGeom.GetStageMetersPerUnit(st) == 1.0
    stomach = UsdGeom.Mesh(st.GetPrimAtPath("/Run/Stomach"))
    assert list(stomach.GetDisplayOpacityAttr().Get()) == [pytest.approx(0.25)]
    assert stomach.GetPrim().HasAPI(UsdPhysics.CollisionAPI)
    assert stomach.GetPointsAttr().GetTimeSamples() == [0.0, 1.0, 2.0]  # 0.05 s apart at 20 codes/s: integers
    clock = st.GetPrimAtPath("/Run").GetAttribute("warpgut:time")
    assert [clock.Get(c) for c in (0.0, 1.0, 2.0)] == pytest.approx([3e-4, 0.0503, 0.1003])
    for name, field, off in (("bead1", "plasticStrain", 0), ("bead2", "damage", 5)):
        p = UsdGeom.Points(st.GetPrimAtPath(f"/Run/Beads/{name}"))
        assert p.GetPrim().GetAttribute("warpgut:colourField").Get() == field
        colour = np.array(p.GetDisplayColorPrimvar().Get(2.0))
        value = _frame(2 + off)["damage" if field == "damage" else "plastic_strain"]
        assert p.GetDisplayColorPrimvar().GetInterpolation() == UsdGeom.Tokens.vertex
        np.testing.assert_allclose(colour, colour_ramp(value, 1.0), atol=1e-6)
    np.testing.assert_allclose(colour_ramp(np.array([0.0, 1.0, 7.0]), 1.0), COLOUR_RAMP[[0, -1, -1]])
    surf = UsdGeom.Mesh(st.GetPrimAtPath("/Run/BeadSurfaces/bead1"))
    assert surf.GetPointsAttr().GetTimeSamples() == [1.0, 2.0]  # none at the frame without a surface
    assert list(surf.GetFaceVertexIndicesAttr().Get(2.0)) == [0, 2, 1, 0, 1, 3]
    assert list(surf.GetFaceVertexCountsAttr().Get(1.0)) == [3, 3]
    assert np.allclose(np.array(surf.GetExtentAttr().Get(2.0)), [[0, 0, 0], [1e-3, 1e-3, 1e-3]])
    assert [tuple(c) for c in surf.GetDisplayColorAttr().Get()] == [pytest.approx((0.5, 0.2, 0.7))]
    assert surf.GetPrim().HasAPI(UsdPhysics.CollisionAPI)
    reg = UsdValidation.ValidationRegistry()
    validators = [reg.GetOrLoadValidatorByName(m.name) for m in reg.GetAllValidatorMetadata() if not m.isSuite]
    assert len(validators) >= 20
    errors = UsdValidation.ValidationContext(validators).Validate(st)
    assert not errors, [e.GetMessage() for e in errors]
    for bad, words in (({"wall_opacity": 1.5}, "opacity"), ({"bead_fields": {"bead1": "speed"}}, "colour field")):
        with pytest.raises(InputError, match=words):  # before the file is touched: the run's USD stays
            RunUSD(path, time_codes_per_second=20, wall_faces=faces, bead_names=["bead1"], **bad)
        assert Usd.Stage.Open(path).GetPrimAtPath("/Run/BeadSurfaces/bead1")


def test_units_integer_counts_and_their_fill(tmp_path):
    """Every dataset gets a ``unit`` (the tables of warpgut.output, or the writer's); an integer metric is an int64
    series whose rows without a value read INT_FILL, as does a NaN given to it; a float series reads NaN there."""
    from warpgut.output import INT_FILL

    path = str(tmp_path / "run.h5")
    with RunHDF5(path, {}) as h:
        h.write_geometry(np.zeros((3, 3)), np.array([[0, 1, 2]]), np.zeros((2, 3)), wall_rest_x=np.zeros((4, 3)))
        h.write_metrics(0.0, {"flow/peak_speed": 0.1, "beads/b/fragments": 1})
        h.write_metrics(0.1, {"flow/peak_speed": 0.2, "beads/b/fragments": 2, "flow/leaked_particles": 0,
                              "flow/odd": 3.0}, units={"flow/odd": "Pa"})
        h.write_metrics(0.2, {"beads/b/fragments": float("nan"), "flow/leaked_particles": np.int32(4)})
        with pytest.raises(InputError, match="beads/b/fragments.*integer series.*2.5"):
            h.write_metrics(0.3, {"beads/b/fragments": 2.5})
        h.write_snapshot(0.0, {"x": np.zeros((4, 3)), "v": np.ones((4, 3)), "body": np.zeros(2, np.int32),
                               "extra": np.zeros(4)}, attrs={"n_fluid": 2}, units={"extra": "J"})
        h.write_checkpoint(0.0, 0, {"particle_x": np.zeros((4, 3)), "solid_stress": np.zeros((2, 3, 3))})
    with h5py.File(path, "r") as f:
        m = f["metrics"]
        assert m["time"].attrs["unit"] == "s" and m["flow/peak_speed"].attrs["unit"] == "m/s"
        assert m["flow/odd"].attrs["unit"] == "Pa" and m["flow/leaked_particles"].attrs["unit"] == "count"
        frags = m["beads/b/fragments"]
        assert frags.dtype == np.int64 and frags.attrs["unit"] == "count" and frags[()].tolist() == [1, 2, INT_FILL]
        assert m["flow/leaked_particles"].dtype == np.int64 and m["flow/leaked_particles"][()].tolist() == [-1, 0, 4]
        assert m["flow/peak_speed"].dtype == np.float64 and np.isnan(m["flow/peak_speed"][2])
        assert np.isnan(m["flow/odd"][()][[0, 2]]).all()
        s = f["snapshots/000000"]
        assert s.attrs["n_fluid"] == 2 and s["extra"].attrs["unit"] == "J"
        assert [s[k].attrs["unit"] for k in ("x", "v", "body")] == ["m", "m/s", "-"]
        assert all(s[k].shuffle and s[k].compression == "gzip" for k in s)
        assert [f["geometry"][k].attrs["unit"] for k in ("rest_vertices", "faces", "centreline", "wall_rest_x")] == \
            ["m", "-", "m", "m"]
        assert f["checkpoint/particle_x"].attrs["unit"] == "m" and f["checkpoint/solid_stress"].attrs["unit"] == "Pa"


def test_provenance_in_the_root_attributes(tmp_path, monkeypatch):
    import json
    import sys

    import warp as wp

    import warpgut

    path = str(tmp_path / "run.h5")
    monkeypatch.setattr(sys, "argv", ["warpgut", "run", "my scene.usda", "--dx", "0.002"])
    RunHDF5(path, {"version": "x"}).close()
    monkeypatch.setattr(sys, "argv", ["warpgut", "run", "--resume"])
    RunHDF5(path, {}, mode="a").close()
    with h5py.File(path, "r") as f:
        a = f.attrs
        assert a["warpgut_version"] == warpgut.__version__ and a["warp_version"] == wp.config.version
        assert a["command_line"] == "warpgut run 'my scene.usda' --dx 0.002" and a["version"] == "x"
        assert json.loads(a["resumes"]) == [{"warpgut_version": warpgut.__version__, "warp_version": wp.config.version,
                                             "command_line": "warpgut run --resume"}]


def test_repair_keeps_dtypes_fill_values_and_units(tmp_path):
    from warpgut.output import repair_run_file

    path = str(tmp_path / "run.h5")
    with RunHDF5(path, {}) as h:
        for i in range(3):
            h.write_metrics(0.1 * i, {"flow/peak_speed": 0.1 * i, "beads/b/fragments": i + 1})
            h.write_snapshot(0.1 * i, {"x": np.full((3, 3), float(i))})
            if i == 1:
                h.write_checkpoint(0.1, 10, {"particle_x": np.zeros((3, 3))}, {})
    repair_run_file(path)
    with h5py.File(path, "r") as f:
        d = f["metrics/beads/b/fragments"]
        assert d.dtype == np.int64 and d.fillvalue == -1 and d.attrs["unit"] == "count" and d[()].tolist() == [1, 2]
        assert f["metrics/time"].attrs["unit"] == "s" and f["metrics/flow/peak_speed"].attrs["unit"] == "m/s"
        assert sorted(f["snapshots"]) == ["000000", "000001"] and f["snapshots/000001/x"].attrs["unit"] == "m"
        assert f["snapshots/000001/x"].shuffle and f["checkpoint/particle_x"].attrs["unit"] == "m"
    with RunHDF5(path, {}, mode="a") as h:  # and it goes on as an integer series
        h.write_metrics(0.2, {"beads/b/fragments": 5})
    with h5py.File(path, "r") as f:
        assert f["metrics/beads/b/fragments"][()].tolist() == [1, 2, 5]


def _usd_samples(path):
    """{(prim path, attribute): [(time code, value as a numpy array), ...]} of every time-sampled attribute of the
    composed stage at path."""
    from pxr import Usd

    st = Usd.Stage.Open(path)
    out = {}
    for prim in st.Traverse():
        for a in prim.GetAttributes():
            codes = a.GetTimeSamples()
            if codes:
                out[(str(prim.GetPath()), a.GetName())] = [(c, np.array(a.Get(c))) for c in codes]
    return out


def test_value_clips_hold_the_frames_of_one_file_and_resume_truncates_them(tmp_path):
    """frames_per_layer 2: five frames go to three clip layers of two, two and one frames, and the composed stage
    has the same samples as the one-file run; a reopen and truncate_after drop the later frames and clip layers,
    and frames written then make the same stage as an unbroken run; every validator of usd-core is clean."""
    from pxr import Sdf, Usd, UsdValidation

    faces = np.array([[0, 1, 2], [0, 2, 3]])
    wall = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float) * 0.01
    tet = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 1e-3, np.array([[0, 2, 1], [0, 1, 3]]))

    def frames(u, ks):
        for i in ks:
            u.add_frame(0.05 * i + 1e-4, wall_points=wall + i, beads={"bead1": {**_frame(i), "surface": tet},
                        "bead2": _frame(i + 10)}, fluid_points=np.full((3, 3), 0.001 * i), point_width=5e-4,
                        frame_time=0.05 * i)

    kw = {"time_codes_per_second": 20, "wall_faces": faces, "bead_names": ["bead1", "bead2"],
          "bead_fields": {"bead2": "damage"}}
    one, clipped = str(tmp_path / "one.usd"), str(tmp_path / "run.usd")
    u = RunUSD(one, **kw)
    frames(u, range(5))
    u.close()
    u = RunUSD(clipped, frames_per_layer=2, **kw)
    frames(u, range(5))
    u.close()
    folder = tmp_path / "run.clips"
    assert sorted(os.listdir(folder)) == ["00000.usdc", "00001.usdc", "00002.usdc"]
    assert Usd.Stage.Open(str(folder / "00001.usdc")).GetPrimAtPath("/Run/Stomach").GetAttribute(
        "points").GetTimeSamples() == [2.0, 3.0]
    assert not Sdf.Layer.FindOrOpen(clipped).ListAllTimeSamples()  # the file itself holds no frame

    def same(a, b):
        sa, sb = _usd_samples(a), _usd_samples(b)
        assert sa.keys() == sb.keys()
        for k in sa:
            assert [c for c, _ in sa[k]] == [c for c, _ in sb[k]], k
            assert all(np.array_equal(x, y) for (_, x), (_, y) in zip(sa[k], sb[k])), k

    same(one, clipped)
    reg = UsdValidation.ValidationRegistry()
    validators = [reg.GetOrLoadValidatorByName(m.name) for m in reg.GetAllValidatorMetadata() if not m.isSuite]
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(clipped))
    assert not errors, [e.GetMessage() for e in errors]
    u = RunUSD.reopen(clipped)
    u.truncate_after(0.05 * 2)
    assert u.frames == 3 and sorted(os.listdir(folder)) == ["00000.usdc", "00001.usdc"]
    frames(u, range(3, 5))
    u.close()
    same(one, clipped)
    os.remove(folder / "00001.usdc")
    with pytest.raises(InputError, match="clip layer"):
        RunUSD.reopen(clipped)
    RunUSD(clipped, **kw).close()  # a new run in the folder: the old clip layers go with the old file
    assert not folder.exists()
    with pytest.raises(InputError, match="frames_per_layer"):
        RunUSD(str(tmp_path / "bad.usd"), frames_per_layer=0, **kw)
