"""The step's advance as a captured graph (Simulation.graph; SolverWCSPH.advance): on the CPU (Warp's CPU graphs)
the same arithmetic as the eager steps, whole runs included, and eager steps where the solver refuses the capture."""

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
    """60 steps from the lattice as built, each advance a graph launch, equal 60 eager steps bit for bit: the lists
    rebuilt between the launches as eagerly (grown from the start's 96 fluid slots at step 16 of the liquid, which
    captures the graphs anew), the ring table refilled between them, the liquid alone or with beads, the contact
    and the one-evaluation scheme."""
    eager, graphed = _pair(scene_name, dx, integrator)
    generation = graphed.solver.generation
    for sim in (eager, graphed):
        for _ in range(60):
            sim.step()
    assert graphed._graphs, "no step was captured"
    assert eager.solver.rebuilds == graphed.solver.rebuilds >= 4
    assert graphed.solver.list_capacities == eager.solver.list_capacities
    if scene_name == "liquid_only":
        assert graphed.solver.generation > generation and len(graphed._graphs) > 2  # grown, captured again
    a, b = eager.state.numpy(), graphed.state.numpy()
    assert a["time"] == b["time"]
    for key, value in a.items():
        if key != "time":
            assert np.array_equal(value, b[key]), key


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
    """`warpgut run --graph` on the tiny EB run (outputs, checks and checkpoints between the graph launches, the settle
    skipped), whole and stopped after its first output and resumed: each final checkpoint holds the eager run's state
    bit for bit."""
    from conftest import TINY_RUN

    from warpgut.output import read_checkpoint
    from warpgut.stomach.run import run_meal

    full = tiny_runs[0]
    kw = {**TINY_RUN, "log": lambda *a: None, "graph": True}
    graphed = run_meal(eb_scene, out=str(tmp_path / "graph"), end_time=0.006, **kw)
    # and stopped after its first output, then resumed (a restore between the graphs)
    run_meal(eb_scene, out=str(tmp_path / "cut"), end_time=0.002, **kw)
    resumed = run_meal(eb_scene, out=str(tmp_path / "cut"), end_time=0.006, resume=True, **kw)
    import h5py

    for run, captured in ((full, False), (graphed, True)):  # the default (graph None) on the CPU: eager steps
        with h5py.File(run["outputs"]["hdf5"], "r") as f:
            assert bool(f.attrs["graph"]) is captured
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


def test_a_graph_captured_on_a_step_that_refills_the_ring_table_holds_later():
    """A step whose corrector stage refills the ring motion's table, captured anew there (as a grown list or the
    first graph step would have it): its graph must not keep that moment's table upload, which it would replay at
    every later launch, past the old table's rows 0.02 s on. 0.045 s of graph steps equal the eager steps."""
    import math

    eager, graphed = _pair("liquid_only", 4e-3, "epec")
    mo = graphed.model.wall_ring_motion
    recaptured = False
    while graphed.time < 0.045:
        dt = graphed.dt if graphed.steps % graphed.dt_interval else graphed.solver.time_step(graphed.state)
        row = math.floor((graphed.time + dt) / mo.table_step)
        if not recaptured and not (mo._table[0] <= row <= mo._table[0] + mo.TABLE_ROWS - 2):
            graphed._graphs.clear()  # this step captures anew
            recaptured = True
        eager.step()
        graphed.step()
    assert recaptured
    a, b = eager.state.numpy(), graphed.state.numpy()
    assert a["time"] == b["time"]
    for key, value in a.items():
        if key != "time":
            assert np.array_equal(value, b[key]), key
