"""Bad input gets a clear error that names the problem, before any compute."""

import subprocess
import sys

import pytest

import warpgut as wg


@pytest.mark.parametrize(
    "kwargs, message",
    [({"density": -1.0}, "density"), ({"viscosity": -0.1}, "viscosity"), ({"density": float("nan")}, "density")],
)
def test_bad_fluid_material(kwargs, message):
    with pytest.raises(wg.InputError, match=message):
        wg.FluidMaterial(**kwargs)


@pytest.mark.parametrize("dx", [0.0, -1e-3, float("inf")])
def test_bad_dx(dx):
    with pytest.raises(wg.InputError, match="dx"):
        wg.ModelBuilder(dx, reference_speed=1.0)


def test_open_mesh_where_closed_is_needed():
    import trimesh

    box = trimesh.creation.box((0.02, 0.02, 0.02))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    with pytest.raises(wg.InputError, match="not watertight"):
        wg.sample_mesh(open_box, 1e-3, closed=True)
    assert len(wg.sample_mesh(open_box, 1e-3, closed=False, fluid_side="front")) > 0


def test_missing_mesh_file(tmp_path):
    b = wg.ModelBuilder(1e-3, reference_speed=1.0)
    with pytest.raises(wg.InputError, match="not found"):
        b.add_wall_mesh(tmp_path / "nope.stl")


def test_cli_reports_bad_parameter_without_computing():
    # the installed entry point (python -m warpgut) exits with the code: 2 for bad input, one line, no traceback
    out = subprocess.run([sys.executable, "-m", "warpgut", "validate", "poiseuille", "--viscosity", "-1"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].startswith("warpgut: error: ")
    assert "viscosity" in out.stderr and "positive" in out.stderr


@pytest.mark.parametrize("flags, message", [(["--min-gap", "-0.001"], "min_gap"), (["--neck-gap", "nan"], "neck_gap"),
                                           (["--solid-density-tolerance", "1.5"], "solid_density_tolerance"),
                                           (["--kernel", "gaussian"], "kernel")])
def test_run_refuses_a_bad_gap_or_kernel_before_computing(tmp_path, flags, message, capsys):
    from warpgut.cli import main

    out = tmp_path / "out"
    assert main(["run", "--device", "cpu", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())  # nothing written, not even the folder
