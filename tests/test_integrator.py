"""The "pec" integrator (warpgut.solver.INTEGRATORS): one rate evaluation a step, the validation answers of the
paper's predictor-corrector, and a resume that goes on bitwise."""

import numpy as np
import pytest
from _tools import load_tool
from conftest import TINY_DX

import warpgut as wg


class _CountEvaluations:
    """A rate hook that counts the rate evaluations (SolverWCSPH.rate_hooks)."""

    def __init__(self):
        self.count = 0

    def before_rates(self, solver, x, v):
        self.count += 1


@pytest.mark.parametrize("integrator, evaluations", [("epec", 2 * 20), ("pec", 20 + 1)])
def test_pec_evaluates_the_rates_once_a_step(device, integrator, evaluations):
    # the first pec step has no last corrector to take its predictor's rates from, so it evaluates them
    model = load_tool("bench").build(1000, 1.0e-3, device, 1.3, "adami")
    sim = wg.Simulation(model, integrator=integrator)
    hook = _CountEvaluations()
    sim.solver.rate_hooks.append(hook)
    for _ in range(20):
        sim.step()
    assert hook.count == evaluations
    with pytest.raises(ValueError, match="integrator"):
        wg.SolverWCSPH(model, integrator="rk4")


def test_the_solver_takes_its_choices_as_one_config(device):
    """SolverWCSPH(model, config, **choices): the config's fields with the choices replacing them, one object that
    the solver's integrator, cfl, neighbor_reuse and sort_liquid read and, set, replace (checked again); a bad value
    or an unknown choice is refused."""
    model = load_tool("bench").build(200, 1.0e-3, device, 1.3, "adami")
    solver = wg.SolverWCSPH(model, wg.SolverConfig(integrator="pec", cfl=0.5), neighbor_reuse=False)
    assert solver.config == wg.SolverConfig(integrator="pec", cfl=0.5, neighbor_reuse=False, sort_liquid=False)
    assert (solver.integrator, solver.cfl, solver.neighbor_reuse, solver.sort_liquid) == ("pec", 0.5, False, False)
    solver.sort_liquid = True
    assert solver.config.sort_liquid and solver.config.integrator == "pec"
    sim = wg.Simulation(model, cfl=0.25, integrator="pec")
    assert sim.solver.config == wg.SolverConfig(integrator="pec", cfl=0.25)
    with pytest.raises(ValueError, match="integrator"):
        solver.integrator = "rk4"
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="cfl"):
            wg.SolverConfig(cfl=bad)
    with pytest.raises(TypeError):
        wg.SolverWCSPH(model, kernel="wendland")


@pytest.mark.parametrize("case, key, flags", [
    ("poiseuille", "centreline", {"dx": 2.0e-4, "times": "0.045", "steady_decay_times": 0}),
    ("hydrostatic", "pressure", {"dx": 2.0e-3, "steps": 600, "settle_time": 0.05}),
    ("bounce", "restitution", {"dx": 2.0e-3}),
])
def test_pec_gives_the_validation_answers_of_the_paper_scheme(device, case, key, flags):
    # the predictor's rates lag by half a step, an O(dt^2) change of the midpoint state: the analytic errors of
    # the two schemes differ by far less than the cases' tolerances
    from warpgut.validate import run_case

    res = {i: run_case(case, {**flags, "device": str(device), "integrator": i}) for i in ("epec", "pec")}
    assert res["pec"]["passed"] and res["epec"]["passed"]
    tol = res["epec"]["tolerance"][key]
    assert abs(res["pec"]["error"][key] - res["epec"]["error"][key]) < 0.1 * tol


@pytest.mark.parametrize("name", ["eb_ts0025", "liquid_only"])
def test_a_pec_run_resumed_from_its_checkpoint_goes_on_bitwise(name, eb_scene, tmp_path):
    # with beads (the stress rates in the checkpoint) and without (none to hold)
    import h5py

    from warpgut.errors import InputError
    from warpgut.stomach.author import paper_scene
    from warpgut.stomach.run import run_meal

    scene = eb_scene if name == "eb_ts0025" else paper_scene(name, dx=TINY_DX)

    kw = {"device": "cpu", "output_interval": 0.002, "settle": False, "progress": False, "density_tolerance": 0.2,
          "integrator": "pec", "log": lambda *a: None}
    full = run_meal(scene, out=str(tmp_path / "full"), end_time=0.004, **kw)
    run_meal(scene, out=str(tmp_path / "cut"), end_time=0.002, **kw)
    with h5py.File(tmp_path / "cut" / f"{scene.name}.h5", "r") as f:
        assert f.attrs["integrator"] == "pec" and "rate_acc" in f["checkpoint"]
        assert ("rate_dS" in f["checkpoint"]) == (name != "liquid_only")
    resumed = run_meal(scene, out=str(tmp_path / "cut"), end_time=0.004, resume=True,
                       **{k: v for k, v in kw.items() if k != "integrator"})  # the run's integrator
    with h5py.File(full["outputs"]["hdf5"], "r") as a, h5py.File(resumed["outputs"]["hdf5"], "r") as b:
        assert a["checkpoint"].attrs["step"] == b["checkpoint"].attrs["step"]
        for k in ("particle_x", "particle_v", "particle_rho", "rate_acc", "rate_drho"):
            assert np.array_equal(a["checkpoint"][k][()], b["checkpoint"][k][()]), k
        if name != "liquid_only":
            for k in ("solid_stress", "contact_xi", "rate_dS"):
                assert np.array_equal(a["checkpoint"][k][()], b["checkpoint"][k][()]), k
    with pytest.raises(InputError, match="integrator 'pec' and the resume asks for 'epec'"):
        run_meal(scene, out=str(tmp_path / "cut"), end_time=0.006, resume=True, **{**kw, "integrator": "epec"})
