"""warpgut.plot: the PNG pictures of a run from a small synthetic HDF5 file of the output layout."""

import os
import re

import numpy as np
import pytest

from warpgut.errors import InputError
from warpgut.plot import nearest_snapshots, plot_run

h5py = pytest.importorskip("h5py")
pytest.importorskip("matplotlib")
trimesh = pytest.importorskip("trimesh")

DX = 1.0e-3
SNAP_TIMES = (0.0, 0.5, 1.0)
ALL_PNGS = {"area_fragments.png", "paths.png", "shapes.png", "velocity.png", "flow.png"}


def _write_run(path, beads=True):
    """A straight tube along z (radius 15 mm, length 190 mm), 2 beads of 50 particles, 3 snapshots, 5 metric rows."""
    rng = np.random.default_rng(0)
    tube = trimesh.creation.cylinder(radius=0.015, height=0.19, sections=24)
    fluid = np.stack(np.meshgrid(np.arange(-0.012, 0.0121, 2 * DX), [-DX, 0.0, DX],
                                 np.arange(0.03, 0.07, 2 * DX), indexing="ij"), -1).reshape(-1, 3)
    names = ("bead1", "bead2") if beads else ()
    t = np.linspace(0.0, 1.0, 5)
    with h5py.File(path, "w") as f:
        f.attrs.update(scene_name="synthetic tube", version="0.1.0", dx=DX, output_interval=0.5)
        g = f.create_group("geometry")
        g["rest_vertices"], g["faces"] = tube.vertices, tube.faces
        g["centreline"] = np.stack([np.zeros(20), np.zeros(20), np.linspace(-0.095, 0.095, 20)], -1)
        m = f.create_group("metrics")
        m["time"] = t
        m["flow/peak_speed"] = 0.01 + 0.005 * t
        m["flow/transpyloric_flux"] = 1e-6 * np.sin(4.0 * t)
        starts = {}
        for b, name in enumerate(names):
            f.create_group(f"beads/{name}").attrs.update(diameter=0.006, body=b)
            starts[name] = np.array([0.006 * (2 * b - 1), 0.0, 0.0])
            mb = m.create_group(f"beads/{name}")
            mb["centroid"] = starts[name] + np.outer(t, [0.0, 0.0, 0.04])
            mb["surface_area"] = 1.1e-4 * (1.0 + 0.1 * t * (b + 1))
            mb["fragments"] = np.array([1, 1, 1 + b, 2 + b, 2 + b])
            mb["debris_particles"] = np.array([0, 0, 0, 3, 5]) * b  # bead2 only
            mb["peak_plastic_strain"] = 0.2 * t
        for k, ts in enumerate(SNAP_TIMES):
            solid = [starts[n] + [0.0, 0.0, 0.04 * ts] + rng.uniform(-0.003, 0.003, (50, 3)) for n in names]
            x = np.concatenate([fluid, *solid]) if solid else fluid
            v = np.zeros_like(x)
            v[:, 2] = 0.01 * (1.0 + ts) * (1.0 - (x[:, 0] / 0.015) ** 2)
            s = f.create_group(f"snapshots/{k:06d}")
            s.attrs.update(time=ts, n_fluid=len(fluid))
            s["x"], s["v"] = x.astype(np.float32), v.astype(np.float32)
            if solid:
                s["body"] = np.repeat(np.arange(len(names)), 50)
                s["plastic_strain"] = rng.uniform(0.0, 0.2 * ts, 100)
                s["damage"] = np.zeros(100)
                s["fragment"] = np.zeros(100, int)


def _check_png(path):
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.shape[0] > 100 and img.shape[1] > 100, path
    assert len(np.unique(img[..., :3].reshape(-1, 3), axis=0)) > 10, f"{path} is a single colour"


def test_plot_run_writes_all_figures(tmp_path, capsys):
    _write_run(tmp_path / "run.h5")
    paths = plot_run(str(tmp_path), times=[0.1, 0.9])
    assert {os.path.basename(p) for p in paths} == ALL_PNGS
    assert all(os.path.dirname(p) == str(tmp_path / "plots") for p in paths)
    for p in paths:
        _check_png(p)
    assert capsys.readouterr().out == ""
    # default times and another destination
    paths = plot_run(str(tmp_path), dest=str(tmp_path / "other"), h5_name="run.h5")
    assert {os.path.basename(p) for p in paths} == ALL_PNGS


def test_nearest_snapshots(tmp_path):
    path = tmp_path / "run.h5"
    _write_run(path)
    assert nearest_snapshots(str(path), [0.1, 0.26, 0.74, 0.9, 5.0]) == ["000000", "000001", "000001",
                                                                           "000002", "000002"]
    with h5py.File(path, "r") as f:
        assert nearest_snapshots(f, [0.6]) == ["000001"]


def test_liquid_only_run(tmp_path):
    _write_run(tmp_path / "liquid.h5", beads=False)
    paths = plot_run(str(tmp_path))
    assert {os.path.basename(p) for p in paths} == {"velocity.png", "flow.png"}
    assert not (tmp_path / "plots" / "shapes.png").exists()
    for p in paths:
        _check_png(p)


def test_input_errors(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(InputError, match=re.escape(str(missing))):
        plot_run(str(missing))
    with pytest.raises(InputError, match=re.escape(str(tmp_path))):
        plot_run(str(tmp_path))
    with h5py.File(tmp_path / "empty.h5", "w") as f:
        f.attrs["scene_name"] = "empty"
    with pytest.raises(InputError, match="no metrics"):
        plot_run(str(tmp_path))


def test_fragment_panel_draws_the_debris_of_beads_that_have_some(tmp_path, monkeypatch):
    import warpgut.plot as wplot

    _write_run(tmp_path / "run.h5")
    figs = {}
    monkeypatch.setattr(wplot, "_save", lambda fig, path, paths: figs.setdefault(os.path.basename(path), fig))
    plot_run(str(tmp_path), times=[0.5])
    ax = figs["area_fragments.png"].axes[1]
    dashed = {ln.get_label(): ln.get_ydata() for ln in ax.get_lines() if ln.get_linestyle() == "--"}
    assert list(dashed) == ["bead2 debris particles"]  # bead1 has none
    assert np.array_equal(dashed["bead2 debris particles"], [0, 0, 0, 3, 5])
