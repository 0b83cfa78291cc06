"""The step as a captured graph (Simulation.graph; SolverWCSPH.captured_step): on the CPU (Warp's CPU graphs) the
same arithmetic as the eager steps, the lists rebuilt inside the graph on the device's decision, and a list that a
rebuild inside a graph outgrew taken again eagerly."""

import numpy as np
import pytest

import warpgut as wg
from warpgut.stomach.author import paper_scene
from warpgut.stomach.meal import build_meal, open_to_min_gap


def _pair(scene_name, dx, integrator, graph=(False, True)):
    """Two simulations of one stomach scene built alike (no settle), the second with Simulation.graph as given."""
    scene = paper_scene(scene_name, dx=dx)
    sims = []
    for g in graph:
        model, info = build_meal(scene, dx=dx, device="cpu")
        sim = wg.Simulation(model, integrator=integrator, graph=g)
        open_to_min_gap(sim, info)
        sims.append(sim)
    return sims


@pytest.mark.parametrize("scene_name, dx, integrator", [("liquid_only", 5e-3, "epec"), ("ep_ys100", 4e-3, "pec")])
def test_captured_steps_are_the_eager_steps_bitwise(scene_name, dx, integrator):
    """After 20 eager steps (the lists grown to what the start needs), 40 more steps as graphs equal 40 eager steps
    bit for bit, the neighbour lists rebuilt inside the graphs (the ring table refilled between them, the liquid
    alone or with beads, the contact and the one-evaluation scheme), no step taken again."""
    eager, graphed = _pair(scene_name, dx, integrator, graph=(False, False))
    for sim in (eager, graphed):
        for _ in range(20):
            sim.step()
    graphed.graph = True
    device_builds = int(graphed.solver._device_rebuilds.numpy()[0])
    for sim in (eager, graphed):
        for _ in range(40):
            sim.step()
        sim.sync()
    assert graphed._graphs, "no step was captured"
    assert int(graphed.solver._device_rebuilds.numpy()[0]) - device_builds >= 3  # rebuilds inside the graphs
    assert graphed.graph_rollbacks == 0
    assert eager.solver.rebuilds == graphed.solver.rebuilds
    a, b = eager.state.numpy(), graphed.state.numpy()
    assert a["time"] == b["time"]
    for key, value in a.items():
        if key != "time":
            assert np.array_equal(value, b[key]), key


def test_a_list_outgrown_inside_a_graph_is_taken_again_eagerly():
    """From the lattice as built the liquid compresses and needs more fluid neighbours than the first build's 96
    slots by step 16 (the eager run grows the list there): the graphs' rebuild cannot grow it, so the sync at step
    20 takes steps 11-20 again eagerly after a rebuild at step 10, which grows it as the eager run did. The runs
    then differ only by the order of the neighbours in the lists (float32 sums in another order): after 30 steps
    within 1e-3 dx, 1e-5 rho0 and 1e-3 of the fastest speed."""
    eager, graphed = _pair("liquid_only", 5e-3, "epec")
    for _ in range(30):
        eager.step()
        graphed.step()
    graphed.sync()
    assert graphed.graph_rollbacks >= 1
    assert graphed.solver.list_capacities == eager.solver.list_capacities
    assert graphed.steps == eager.steps == 30
    a, b = eager.state.numpy(), graphed.state.numpy()
    assert a["time"] == b["time"]
    assert np.abs(a["particle_x"] - b["particle_x"]).max() < 1e-3 * 5e-3
    assert np.abs(a["particle_rho"] - b["particle_rho"]).max() < 1e-5 * 1000.0
    speed = np.linalg.norm(a["particle_v"], axis=1).max()
    assert np.abs(a["particle_v"] - b["particle_v"]).max() < 1e-3 * speed


def test_a_solver_with_host_work_in_its_step_steps_eagerly():
    """A kinematic rate hook runs host code at every rate evaluation: the solver refuses the capture, saying why,
    and a graph simulation then takes the eager steps."""
    (sim,) = _pair("liquid_only", 5e-3, "epec", graph=(True,))

    class Hook:
        calls = 0

        def before_rates(self, solver, x, v):
            Hook.calls += 1

    assert sim.solver.capture_refusal() is None
    sim.solver.rate_hooks.append(Hook())
    assert "rate hooks" in sim.solver.capture_refusal()
    for _ in range(3):
        sim.step()
    assert not sim._graphs
    assert Hook.calls == 6  # two evaluations a step, each from the host


def test_a_meal_run_of_captured_steps_is_the_eager_run(tiny_runs, eb_scene, tmp_path):
    """`warpgut run --graph` on the tiny EB run (outputs, their checks and checkpoints between the graphs), whole
    and stopped after its first output and resumed: each final checkpoint holds the eager run's state bit for
    bit."""
    from conftest import TINY_RUN

    from warpgut.output import read_checkpoint
    from warpgut.stomach.run import run_meal

    full = tiny_runs[0]
    kw = {**TINY_RUN, "log": lambda *a: None, "graph": True}
    graphed = run_meal(eb_scene, out=str(tmp_path / "graph"), end_time=0.006, **kw)
    # and stopped after its first output, then resumed (a restore between the graphs)
    run_meal(eb_scene, out=str(tmp_path / "cut"), end_time=0.002, **kw)
    resumed = run_meal(eb_scene, out=str(tmp_path / "cut"), end_time=0.006, resume=True, **kw)
    a = read_checkpoint(full["outputs"]["hdf5"])
    for run in (graphed, resumed):
        b = read_checkpoint(run["outputs"]["hdf5"])
        assert (a[0], a[1]) == (b[0], b[1])  # time and step
        assert a[2].keys() == b[2].keys()
        for key, value in a[2].items():
            assert np.array_equal(value, b[2][key]), key


def test_a_wall_moved_by_time_samples_steps_eagerly():
    """The sampled mesh motion picks its bracket of samples on the host each stage: refused, named, and a graph
    simulation of it takes the eager steps, the same bits as one without graph."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    sims = []
    for g in (False, True):
        b = wg.ModelBuilder(2e-3, gravity=(0.0, 0.0, -9.81), reference_speed=0.5)
        fluid = b.add_fluid_material(wg.FluidMaterial(1000.0, 0.01))
        b.add_fluid_block((-0.005, -0.005, -0.005), (0.005, 0.005, 0.005), fluid)
        b.add_wall_sampled_mesh(mesh, (0.0, 1.0), np.stack([mesh.vertices, 0.9 * mesh.vertices]))
        sims.append(wg.Simulation(b.finalize("cpu"), graph=g))
    assert "time samples" in sims[1].solver.capture_refusal()
    for sim in sims:
        for _ in range(5):
            sim.step()
    assert not sims[1]._graphs
    a, b_ = (s.state.numpy() for s in sims)
    assert all(np.array_equal(a[k], b_[k]) for k in a if k != "time")
