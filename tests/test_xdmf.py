"""The XDMF sidecars of a run (warpgut.xdmf): the tiny EB runs of conftest (4 snapshots 2 ms apart, uninterrupted
and resumed) open in VTK's XDMF reader (vtkXdmfReader, pip's vtk: ParaView's legacy "XDMF Reader") with the time
steps, grids and fields of the HDF5; every DataItem of both dialects resolves to an HDF5 dataset of the declared
dimensions; ParaView's own XDMF 3 readers open the XDMF 3 file where ParaView is installed (pvpython on PATH)."""

import json
import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from warpgut.cli import main
from warpgut.output import RunHDF5
from warpgut.xdmf import write_xdmf, xdmf_path_of


def _read_vtk(path: str) -> list[tuple[float, dict]]:
    """Every time step of an XDMF file through vtkXdmfReader: (time, {grid name: (points, cells, point arrays)})."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as Pipeline
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    r = vtkXdmfReader()
    r.SetFileName(path)
    r.UpdateInformation()
    info = r.GetOutputInformation(0)
    times = list(info.Get(Pipeline.TIME_STEPS())) if info.Has(Pipeline.TIME_STEPS()) else [None]
    out = []
    for t in times:
        if t is None:
            r.Update()
        else:
            r.UpdateTimeStep(t)
        data = r.GetOutputDataObject(0)
        blocks = data.GetNumberOfBlocks() if data.IsA("vtkMultiBlockDataSet") else 0
        grids = {}
        for i in range(blocks):
            b = data.GetBlock(i)
            name = re.sub(r"\[\d+\]$", "", data.GetMetaData(i).Get(vtkCompositeDataSet.NAME()))  # "liquid[2]"
            pd = b.GetPointData()
            arrays = {pd.GetArrayName(k): vtk_to_numpy(pd.GetArray(k)) for k in range(pd.GetNumberOfArrays())}
            grids[name] = (vtk_to_numpy(b.GetPoints().GetData()), b.GetNumberOfCells(), arrays)
        if not blocks:
            grids[""] = (vtk_to_numpy(data.GetPoints().GetData()), data.GetNumberOfCells(), {})
        out.append((t, grids))
    return out


def _check_against_h5(steps, h5: str) -> None:
    """The reader's steps are the HDF5's snapshots: their times, and in each the liquid, bead and wall points and
    fields, value for value."""
    with h5py.File(h5, "r") as f:
        snaps = [f["snapshots"][k] for k in sorted(f["snapshots"])]
        assert len(steps) == len(snaps) == 4
        faces = f["geometry/faces"].shape[0]
        for (t, grids), g in zip(steps, snaps):
            assert t == g.attrs["time"]
            nf, x, v, rho = int(g.attrs["n_fluid"]), g["x"][()], g["v"][()], g["rho"][()]
            assert sorted(grids) == ["beads", "liquid", "wall"]
            pts, cells, a = grids["liquid"]
            assert cells == nf and np.array_equal(pts, x[:nf])
            assert sorted(a) == ["density [kg/m^3]", "velocity [m/s]"]
            assert np.array_equal(a["velocity [m/s]"], v[:nf]) and np.array_equal(a["density [kg/m^3]"], rho[:nf])
            pts, cells, a = grids["beads"]
            assert cells == x.shape[0] - nf and np.array_equal(pts, x[nf:])
            assert sorted(a) == ["body", "damage [-]", "density [kg/m^3]", "fragment", "plastic strain [-]",
                                 "velocity [m/s]"]
            assert np.array_equal(a["velocity [m/s]"], v[nf:]) and np.array_equal(a["damage [-]"], g["damage"][()])
            assert np.array_equal(a["plastic strain [-]"], g["plastic_strain"][()])
            assert np.array_equal(a["body"], g["body"][()]) and np.array_equal(a["fragment"], g["fragment"][()])
            pts, cells, _ = grids["wall"]
            assert cells == faces and np.array_equal(pts, g["wall_vertices"][()])


def test_the_run_writes_xdmf_that_vtk_reads_as_its_hdf5(tiny_runs):
    pytest.importorskip("vtkmodules.vtkIOXdmf2")
    for run in tiny_runs:  # uninterrupted, and stopped after its first output and resumed
        h5 = run["outputs"]["hdf5"]
        assert run["outputs"]["xdmf"] == xdmf_path_of(h5) and os.path.isfile(xdmf_path_of(h5))
        _check_against_h5(_read_vtk(xdmf_path_of(h5, "xdmf2")), h5)
    a, b = (Path(xdmf_path_of(r["outputs"]["hdf5"])).read_text() for r in tiny_runs)
    assert a.count("<Time ") == b.count("<Time ") == 4  # the resume rewrote the steps its truncation dropped


def _selection(text: str):
    """(file, dataset, (start, stride, count, shape) or None) of an HDF DataItem's text."""
    path, _, sel = text.strip().partition("|")
    file, dataset = path.split(":", 1)
    if not sel:
        return file, dataset, None
    return file, dataset, tuple(tuple(int(w) for w in part.split()) for part in sel.split(":"))


def _check_items(xdmf: str, dialect: str) -> int:
    """Every HDF DataItem of an XDMF file resolves to a dataset of the HDF5 beside it with the declared dimensions
    (through its selection or HyperSlab); returns how many there are."""
    root = ET.parse(xdmf).getroot()
    folder = os.path.dirname(xdmf)
    parents = {c: p for p in root.iter() for c in p}
    n = 0
    files = {}
    try:
        for item in root.iter("DataItem"):
            if item.get("Format") != "HDF":
                continue
            file, dataset, sel = _selection(item.text)
            assert not os.path.isabs(file) and "/" not in file  # beside the XDMF file, by a relative path
            f = files.setdefault(file, h5py.File(os.path.join(folder, file), "r"))
            d = f[dataset]
            dims = tuple(int(w) for w in item.get("Dimensions").split())
            assert int(item.get("Precision")) == d.dtype.itemsize
            parent = parents[item]
            if parent.get("ItemType") == "HyperSlab":
                assert dialect == "xdmf2" and sel is None and dims == d.shape
                start, stride, count = np.array(parent[0].text.split(), int).reshape(3, -1)
                assert tuple(count) == tuple(int(w) for w in parent.get("Dimensions").split())
            elif sel is not None:
                assert dialect == "xdmf3"
                start, stride, count, shape = (np.array(s) for s in sel)
                assert tuple(shape) == d.shape and tuple(count) == dims
            else:
                assert dims == d.shape
                continue
            assert np.all(stride == 1) and np.all(start + count <= np.array(d.shape))
            n += 1
    finally:
        for f in files.values():
            f.close()
    return n


def test_every_dataitem_of_both_dialects_resolves_in_the_hdf5(tiny_runs):
    h5 = tiny_runs[0]["outputs"]["hdf5"]
    for dialect in ("xdmf3", "xdmf2"):
        path = xdmf_path_of(h5, dialect)
        assert _check_items(path, dialect) > 0
        root = ET.parse(path).getroot()
        assert root.get("Version") == ("3.0" if dialect == "xdmf3" else "2.0")
        (temporal,) = root.find("Domain").findall("Grid")
        assert temporal.get("CollectionType") == "Temporal" and len(temporal) == 4
        with h5py.File(h5, "r") as f:
            times = [f["snapshots"][k].attrs["time"] for k in sorted(f["snapshots"])]
        assert [float(s.find("Time").get("Value")) for s in temporal] == times
        for step in temporal:
            assert [g.get("Name") for g in step.findall("Grid")] == ["liquid", "beads", "wall"]
            beads = step.findall("Grid")[1]
            assert beads.find("Information").get("Value") == ", ".join(f"{i}: bead{i + 1}" for i in range(6))
            for a in step.iter("Attribute"):
                assert a.get("Center") == "Node" and a.find("Information").get("Name") == "unit"
            if dialect == "xdmf3":  # vertex cells from xdmf/vertex_ids
                for g in step.findall("Grid")[:2]:
                    assert "/xdmf/vertex_ids" in g.find("Topology/DataItem").text


def test_warpgut_xdmf_writes_the_same_files_again(tiny_runs, tmp_path, capsys):
    folder = tmp_path / "run"
    shutil.copytree(Path(tiny_runs[0]["outputs"]["hdf5"]).parent, folder)
    h5 = folder / "eb_ts0025.h5"
    written = {p: Path(xdmf_path_of(h5, p)).read_text() for p in ("xdmf3", "xdmf2")}
    for p in written:
        os.remove(xdmf_path_of(h5, p))
    assert main(["xdmf", str(h5)]) == 0
    assert capsys.readouterr().out.strip() == str(folder / "eb_ts0025.xdmf")
    assert {p: Path(xdmf_path_of(h5, p)).read_text() for p in written} == written
    assert main(["xdmf", str(tmp_path / "nope.h5")]) == 2
    assert "nope.h5: no such HDF5 file" in capsys.readouterr().err


def test_a_liquid_only_run_and_a_run_without_snapshots(tmp_path):
    pytest.importorskip("vtkmodules.vtkIOXdmf2")
    rng = np.random.default_rng(0)
    verts, faces = rng.random((4, 3)), np.array([[0, 1, 2], [1, 2, 3]])
    # no snapshots and no geometry: a placeholder point; then the wall at rest; then a liquid-only step (read once
    # the file is closed: its writer holds HDF5's file lock, which VTK's HDF5 library honours)
    path = str(tmp_path / "liquid.h5")
    RunHDF5(path, {"scene_name": "liquid"}, xdmf=True).close()
    text = Path(tmp_path / "liquid.xdmf").read_text()
    assert "no snapshots yet" in text and "<Time " not in text
    assert [s[1][""][0].shape for s in _read_vtk(str(tmp_path / "liquid.xdmf2"))] == [(1, 3)]
    with RunHDF5(path, {}, mode="a", xdmf=True) as h:
        h.write_geometry(verts, faces, verts[:2])
    (step,) = _read_vtk(str(tmp_path / "liquid.xdmf2"))
    assert step[0] is None and np.array_equal(step[1][""][0], verts)  # the wall at rest, no time
    x, v = rng.random((10, 3)), rng.random((10, 3))
    with RunHDF5(path, {}, mode="a", xdmf=True) as h:
        h.write_snapshot(0.5, {"x": x, "v": v, "rho": np.full(10, 1000.0), "wall_vertices": verts + 1},
                         attrs={"n_fluid": 10})
    (t, grids), = _read_vtk(str(tmp_path / "liquid.xdmf2"))
    assert t == 0.5 and sorted(grids) == ["liquid", "wall"]
    assert np.allclose(grids["liquid"][0], x) and np.allclose(grids["liquid"][2]["velocity [m/s]"], v)
    assert np.allclose(grids["wall"][0], verts + 1) and grids["wall"][1] == 2
    assert _check_items(str(tmp_path / "liquid.xdmf"), "xdmf3") == 0  # no part of an array: no selection
    # a file without units (written before they were) still names the fields with theirs
    with h5py.File(tmp_path / "liquid.h5", "a") as f:
        del f["snapshots/000000/v"].attrs["unit"]
    assert 'Name="velocity [m/s]"' in Path(write_xdmf(str(tmp_path / "liquid.h5"))).read_text()


PARAVIEW = r"""
import json, sys
from paraview import servermanager as sm
from paraview.simple import Xdmf3ReaderS, Xdmf3ReaderT
from paraview.vtk.util.numpy_support import vtk_to_numpy
out = {}
for reader in (Xdmf3ReaderS, Xdmf3ReaderT):
    r = reader(FileName=[sys.argv[1]])
    r.UpdatePipelineInformation()
    times = list(r.TimestepValues)
    r.UpdatePipeline(times[-1])
    d = sm.Fetch(r)
    it = d.NewIterator()
    it.InitTraversal()
    grids = []
    while not it.IsDoneWithTraversal():
        b = it.GetCurrentDataObject()
        pd = b.GetPointData()
        v = pd.GetArray("velocity [m/s]")
        grids.append({"points": b.GetNumberOfPoints(), "cells": b.GetNumberOfCells(),
                      "arrays": sorted(pd.GetArrayName(k) for k in range(pd.GetNumberOfArrays())),
                      "v": vtk_to_numpy(v).tolist() if v is not None else None})
        it.GoToNextItem()
    out[reader.__name__] = {"times": times, "grids": grids}
print(json.dumps(out))
"""


def test_paraview_xdmf3_readers_open_the_run(tiny_runs, tmp_path):
    """ParaView's XDMF 3 readers (Xdmf3ReaderS, Xdmf3ReaderT) on the XDMF 3 file, where pvpython is installed
    (Debian's paraview package); skipped elsewhere."""
    pvpython = shutil.which("pvpython")
    if pvpython is None:
        pytest.skip("ParaView's pvpython is not installed")
    h5 = tiny_runs[0]["outputs"]["hdf5"]
    script = tmp_path / "read.py"
    script.write_text(PARAVIEW)
    out = subprocess.run([pvpython, str(script), xdmf_path_of(h5)], capture_output=True, text=True, timeout=120,
                         check=False)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert sorted(res) == ["Xdmf3ReaderS", "Xdmf3ReaderT"]
    with h5py.File(h5, "r") as f:
        snaps = [f["snapshots"][k] for k in sorted(f["snapshots"])]
        g = snaps[-1]
        nf, n = int(g.attrs["n_fluid"]), g["x"].shape[0]
        for read in res.values():
            assert read["times"] == [s.attrs["time"] for s in snaps]
            liquid, beads, wall = read["grids"]
            assert (liquid["points"], liquid["cells"], beads["points"], beads["cells"]) == (nf, nf, n - nf, n - nf)
            assert np.array_equal(np.array(liquid["v"], np.float32), g["v"][:nf])
            assert np.array_equal(np.array(beads["v"], np.float32), g["v"][nf:])
            assert "damage [-]" in beads["arrays"] and wall["cells"] == f["geometry/faces"].shape[0]
