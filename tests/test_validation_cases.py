"""The fluid validation cases, small, on the CPU device, against their analytic references."""

import json
import subprocess
import sys

import numpy as np
import pytest

from warpgut.validate import run_case
from warpgut.validate.poiseuille import morris_series


def test_morris_series_tends_to_the_parabola():
    y = np.linspace(0, 1e-3, 11)
    u = morris_series(y, 50.0, 1e-3, 1e-6, 1e-4)
    np.testing.assert_allclose(u, 1e-4 / (2e-6) * y * (1e-3 - y), atol=1e-12)


@pytest.mark.parametrize(
    "flags",
    [
        {},  # Morris et al.'s classic case, 20 particles across the gap
        {"gap": 2.0e-3, "viscosity": 4.0e-3, "force": 5.0e-4, "dx": 1.0e-4},
    ],
)
def test_poiseuille_transient_within_3_percent(device, flags):
    res = run_case("poiseuille", {**flags, "times": "0.0225,0.045", "steady_decay_times": 0, "device": str(device)})
    assert res["particles_across_gap"] >= 20
    assert set(res["error"]["by_time"]) == {"0.0225", "0.045"}
    assert res["error"]["centreline"] < 0.03, res["error"]


def test_poiseuille_steady_state_other_gap_viscosity_force(device):
    res = run_case("poiseuille", {"gap": 2.0e-3, "viscosity": 4.0e-3, "force": 5.0e-4, "dx": 1.0e-4, "times": "0.0225",
                                  "steady_decay_times": 6, "device": str(device)})
    assert set(res["error"]["by_time"]) == {"0.0225", "steady"}
    assert res["error"]["by_time"]["steady"] < 0.03, res["error"]
    assert res["measured"]["steady_profile_rms_error"] < 0.03


def test_hydrostatic_column_interior_pressure_and_density(device):
    res = run_case("hydrostatic", {"depth": 0.02, "steps": 3000, "settle_time": 0.1, "device": str(device)})
    # every layer below the top two, the one resting on the wall included, follows rho g (H - z) within 2 %
    assert res["error"]["pressure"] < 0.02, res["measured"]["pressure_by_layer_Pa"]
    assert res["error"]["density"] < 0.01
    assert res["measured"]["mean_density_drift"] < 1e-3


def test_validate_cli_json_contract(device):
    out = subprocess.run(
        [sys.executable, "-m", "warpgut", "validate", "poiseuille", "--times", "0.0225", "--steady-decay-times", "0",
         "--device", str(device), "--json"],
        capture_output=True, text=True, timeout=600,
    )
    res = json.loads(out.stdout)
    for key in ("case", "params", "measured", "reference", "error", "tolerance", "passed"):
        assert key in res
    assert res["params"]["gap"] == 1e-3 and res["params"]["viscosity"] == 1e-3
    assert out.returncode == (0 if res["passed"] else 4)  # 4: a case that ran and failed (warpgut.cli)


def test_every_case_help_renders_and_names_every_flag(capsys):
    """`warpgut validate CASE --help` lists every parameter of the case (a '%' in a help text once broke argparse)."""
    from warpgut.cli import main
    from warpgut.validate import CASES

    for name, case in CASES.items():
        with pytest.raises(SystemExit) as stop:
            main(["validate", name, "--help"])
        assert stop.value.code == 0
        usage = capsys.readouterr().out
        missing = [p.name for p in case.params if "--" + p.name.replace("_", "-") not in usage]
        assert not missing, f"{name}: flags missing from --help: {missing}"
