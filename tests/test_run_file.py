"""A run's HDF5 file as a reader meets it (issue 31 item 4): every dataset carries a unit, the snapshots are shuffled
and gzip-compressed, counts are integers, and the root attributes name the software and the command that wrote
it. The runs are conftest's tiny EB runs (uninterrupted, and stopped after one output and resumed)."""

import json

import h5py
import numpy as np
import warp as wp

import warpgut


def _datasets(f) -> dict:
    out = {}

    def visit(name, obj):  # returns None: visititems stops at the first callback that returns a value
        if isinstance(obj, h5py.Dataset):
            out[name] = obj

    f.visititems(visit)
    return out


def test_every_dataset_of_a_run_file_has_a_unit(tiny_runs):
    for run in tiny_runs:
        with h5py.File(run["outputs"]["hdf5"], "r") as f:
            datasets = _datasets(f)
            assert {"metrics/time", "geometry/faces", "checkpoint/particle_x", "snapshots/000003/v",
                    "xdmf/vertex_ids"} <= set(datasets)
            units = {k: d.attrs.get("unit") for k, d in datasets.items()}
            assert not [k for k, u in units.items() if u is None], "datasets without a unit"
            assert not [k for k, u in units.items() if u == "unknown"], "datasets of a name warpgut.output lacks"
            for key, unit in (("metrics/time", "s"), ("metrics/flow/peak_speed", "m/s"),
                              ("metrics/flow/sphincter_flux", "m^3/s"), ("metrics/beads/bead1/volume", "m^3"),
                              ("metrics/beads/bead1/fragments", "count"), ("metrics/beads/bead1/elongation", "1"),
                              ("snapshots/000000/x", "m"), ("snapshots/000000/rho", "kg/m^3"),
                              ("snapshots/000000/body", "-"), ("snapshots/000000/damage", "1"),
                              ("snapshots/000000/wall_vertices", "m"), ("checkpoint/particle_pressure", "Pa"),
                              ("checkpoint/wall_area", "m^2"), ("geometry/rest_vertices", "m")):
                assert units[key] == unit, key


def test_snapshots_are_shuffled_and_counts_are_integers(tiny_runs):
    with h5py.File(tiny_runs[0]["outputs"]["hdf5"], "r") as f:
        for g in f["snapshots"].values():
            for k, d in g.items():
                assert d.compression == "gzip" and d.shuffle, k
        x = f["snapshots/000003/x"]
        assert x.id.get_storage_size() < 0.85 * x.nbytes  # 0.90 of raw without the shuffle filter
        m = f["metrics"]
        for key in ("flow/leaked_particles", "beads/bead1/fragments", "beads/bead6/debris_particles"):
            assert m[key].dtype == np.int64 and m[key].fillvalue == -1, key
        assert m["beads/bead1/fragments"][()].tolist() == [1, 1, 1, 1]
        assert m["flow/peak_speed"].dtype == np.float64


def test_the_root_attributes_name_the_software_and_the_command(tiny_runs):
    full, resumed = tiny_runs
    for run in tiny_runs:
        with h5py.File(run["outputs"]["hdf5"], "r") as f:
            a = f.attrs
            assert a["warpgut_version"] == warpgut.__version__ and a["warp_version"] == wp.config.version
            assert isinstance(a["command_line"], str) and a["command_line"]
    with h5py.File(resumed["outputs"]["hdf5"], "r") as f:  # the resume is recorded beside the first run's command
        (entry,) = json.loads(f.attrs["resumes"])
        assert entry["warpgut_version"] == warpgut.__version__ and entry["command_line"] == f.attrs["command_line"]
    with h5py.File(full["outputs"]["hdf5"], "r") as f:
        assert "resumes" not in f.attrs
