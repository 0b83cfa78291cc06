"""The antral wall sampled about dx apart (ModelBuilder wall_spacing, mesh_wall_layers; `warpgut run --wall-spacing
--wall-layers`): fewer wall particles, the same liquid start, and a resume that keeps the run's sampling."""

import h5py
import pytest
from conftest import TINY_DX

from warpgut.errors import InputError
from warpgut.stomach.author import paper_scene
from warpgut.stomach.meal import build_meal
from warpgut.stomach.run import RunConfig, run_meal


def test_an_even_wall_has_fewer_particles_and_the_same_liquid():
    scene = paper_scene("liquid_only", dx=TINY_DX)
    dense, _ = build_meal(scene, device="cpu")
    even, _ = build_meal(scene, device="cpu", wall_spacing=2.0, wall_layers=2)
    # the mesh's nodes about 4 times fewer, and two layers of three
    assert even.wall_count <= 0.4 * (2 / 3) * dense.wall_count
    # the liquid fills the same lumen, out of every node's penalty reach: a few more lattice points clear of the
    # sparser nodes
    assert dense.fluid_count <= even.fluid_count <= 1.01 * dense.fluid_count
    # the same wall surface: the first layer's areas sum to the same mesh area
    assert float(even.wall_area.numpy().sum()) == pytest.approx(float(dense.wall_area.numpy().sum()), rel=1e-5)


def test_a_resume_keeps_the_wall_sampling_of_its_run(tmp_path):
    scene = paper_scene("liquid_only", dx=TINY_DX)
    kw = {"device": "cpu", "output_interval": 0.002, "settle": False, "progress": False, "density_tolerance": 0.2,
          "log": lambda *a: None}
    res = run_meal(scene, out=str(tmp_path), end_time=0.002, wall_spacing=2.0, wall_layers=2, **kw)
    with h5py.File(res["outputs"]["hdf5"], "r") as f:
        assert f.attrs["wall_spacing"] == 2.0 and f.attrs["wall_layers"] == 2
        walls = int(f.attrs["wall_particles"])
    resumed = run_meal(scene, out=str(tmp_path), end_time=0.004, resume=True, **kw)
    with h5py.File(resumed["outputs"]["hdf5"], "r") as f:
        assert int(f.attrs["wall_particles"]) == walls and f["checkpoint"].attrs["time"] >= 0.004 - 1e-9
    with pytest.raises(InputError, match="wall_spacing 2.0 and the resume asks for 1.0"):
        run_meal(scene, out=str(tmp_path), end_time=0.006, resume=True, wall_spacing=1.0, **kw)


@pytest.mark.parametrize("field, value", [("wall_spacing", 0.5), ("wall_spacing", "x"), ("wall_layers", 0),
                                          ("wall_layers", 2.5)])
def test_a_bad_wall_sampling_is_refused_naming_its_flag(field, value):
    with pytest.raises(InputError, match=f"--{field.replace('_', '-')}"):
        RunConfig(**{field: value}).check()
