"""The flow the wall forces (warpgut.stomach.kinematics): a shrinking tube against its analytic flow, and the
calibrated TAC table against the paper's jets."""

import json
import math
import pathlib

import numpy as np
import pytest

SCENES = pathlib.Path(__file__).resolve().parents[1] / "scenes"


def test_a_shrinking_tube_forces_its_analytic_flow():
    """A closed polygonal tube of radius R(t) = R0 (1 - a t): the lumen between a section and a plane L beyond it
    is A(t) L (L = 30 and 10 mm) with A the n-gon's area (n / 2) R^2 sin(2 pi / n), so the flow out through the
    section is -dA/dt L = 2 a A L / (1 - a t) and its mean speed 2 a L / (1 - a t)."""
    import trimesh

    from warpgut.stomach.kinematics import forced_section_flow

    r0, a, n = 0.01, 0.1, 48
    tube = trimesh.creation.cylinder(radius=r0, height=0.08, sections=n)
    rest = tube.vertices.copy()

    def positions(t):
        v = rest.copy()
        v[:, :2] *= 1.0 - a * t
        return v

    times = np.array([0.0, 1.0, 2.5])
    z = np.array([[0.0, 0.0, -0.01], [0.0, 0.0, 0.01]])
    end = 0.02  # the closed plane, 30 and 10 mm beyond the sections
    f = forced_section_flow(positions, tube.faces, times, z, [[0, 0, 1.0]] * 2, [0.0, 0.0, end], [0, 0, 1.0])
    area = 0.5 * n * (r0 * (1.0 - a * times)) ** 2 * math.sin(2.0 * math.pi / n)
    length = end - z[:, 2]
    assert np.allclose(f.area, area[:, None], rtol=1e-6)
    assert np.allclose(f.speed, 2.0 * a * length[None, :] / (1.0 - a * times[:, None]), rtol=1e-5)


@pytest.mark.parametrize("table, retro, forward", [
    ("motility_near_occlusion.json", (200.0, 400.0), (50.0, 100.0)),  # the former default: 3-6 times the
    # paper's jets retrograde, 2-4 times forward
    (None, (70.0 / 2.0, 70.0), (25.0 / 1.5, 25.0)),  # the calibrated default: at or below the paper's fastest
])
def test_the_tac_jets_the_wall_demands(table, retro, forward):
    """tools/tac_flow.py at dx 0.6 mm: the fastest section-mean retrograde speed in 10-11 s and forward speed in
    11.25-11.75 s through the terminal 30 mm. The default (calibrated) table's lie at or below the paper's
    fastest jets (70 and 25 mm/s), a section's mean being below its fastest liquid (the liquid-only runs' 95th
    percentile, 1.3-1.4 times the section mean retrograde and 1.5-1.9 forward at dx 1.0-1.5 mm:
    docs/results.md); the former default's far above."""
    from _tools import load_tool

    from warpgut.stomach.meal import MIN_GAP
    from warpgut.stomach.motility import AntralMotility, MotilityTable
    from warpgut.stomach.scene import read_scene

    tool = load_tool("tac_flow")
    scene = read_scene(SCENES / "liquid_only.usda")
    tab = MotilityTable.from_dict(json.loads((SCENES / table).read_text())) if table else scene.motility_table()
    out = tool.summarize(AntralMotility(scene.geometry(), tab, min_gap=MIN_GAP * 6e-4), step=0.05)
    assert retro[0] <= out["retrograde_10_11s"]["mm_s"] <= retro[1]
    assert forward[0] <= out["forward_11.25_11.75s"]["mm_s"] <= forward[1]
    assert out["tac"] is not None and 10.5 <= out["tac"]["peak_s"] <= 11.5 and out["tac"]["relaxed_s"] <= 12.75
