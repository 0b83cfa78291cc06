"""The start of a meal run at any dx (docs/model.md, "The start"): no liquid particle begins inside a wall node's
penalty, and scenes that stopped ~0.015 s after their settle at dx 4 mm now hold."""

import numpy as np
import pytest

from _tools import load_tool

SCENES = __import__("pathlib").Path(__file__).resolve().parents[1] / "scenes"


def _first_step_accelerations(model, strength_factor: float) -> np.ndarray:
    import warpgut as wg

    base = model.wall_strength
    model.wall_strength = base * strength_factor
    try:
        sim = wg.Simulation(model, check_interval=0)
        sim.step()
        return sim.state.particle_v.numpy()[: model.fluid_count] / sim.dt
    finally:
        model.wall_strength = base


def test_no_liquid_particle_starts_inside_a_wall_penalty(device):
    from warpgut.stomach.meal import build_meal
    from warpgut.stomach.scene import read_scene

    model, _ = build_meal(read_scene(SCENES / "liquid_only.usda"), dx=4.0e-3, device=device)
    # the penalty's strength D scales every penalty force: a fill clear of its reach steps the same with 2 D, to
    # within the penalty at its edge (builder.REACH_TOLERANCE: at 0.999 r0, D ((1/0.999)^4 - (1/0.999)^2) / r0 =
    # 0.002 D / r0 a node) and what the midpoint's half step moves particles lying at r0; the old fill, at 0.9 dx
    # from every wall particle, started them at 0.29 D / (0.9 r0) and more
    a1, a2 = _first_step_accelerations(model, 1.0), _first_step_accelerations(model, 2.0)
    assert np.max(np.abs(a2 - a1)) < 0.004 * model.wall_strength / model.wall_r0


@pytest.mark.parametrize("scene", ["liquid_only", "ep_ys100"])
def test_a_scene_that_stopped_after_its_settle_at_dx_4mm_holds(device, scene, capsys):
    # before the fill's penalty check, the wall's fill limit and the 1.5 dx neck, both stopped at t = 0.0148 s
    # (the sphincter opened to 1 dx shot its first particles through at 8-15 m/s)
    sweep = load_tool("resolution_sweep")
    row = sweep.run_case(str(SCENES / f"{scene}.usda"), 4.0e-3, hold=0.025, device=device, check_every=10, watch=50)
    assert row["held"], row.get("message")
    assert row["end_s"] >= 0.025
    assert row["peak_fluid_ratio"] < 1.1
    assert row["settled_wall_gap_dx"] > 0.9
    # stderr: each phase as it starts, then a line every 50 steps of the run (the settle's count restarts at 0)
    err = capsys.readouterr().err.splitlines()
    phases = [line.rsplit(": ", 1)[1].split()[0] for line in err if " from " in line and "step" not in line]
    assert phases == ["build", "settle", "run"]
    run_lines = [line for line in err[err.index(next(x for x in err if ": run from" in x)):] if ": step " in line]
    assert [int(line.split(": step ")[1].split(",")[0]) for line in run_lines] == list(range(50, row["steps"] + 1, 50))
