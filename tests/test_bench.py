"""tools/bench.py on a meal scene: it times the run as `warpgut run` starts it (liquid settled at t = 0, the wall
moving), so the timed steps are those of a healthy run, not of a blow-up."""

import json
import pathlib

from _tools import load_tool

SCENE = pathlib.Path(__file__).resolve().parents[1] / "scenes" / "liquid_only.usda"


def test_scene_bench_times_a_healthy_run(capsys):
    bench = load_tool("bench")
    bench.main(["--scene", str(SCENE), "--dx", "0.004", "--steps", "20", "--warmup", "2", "--device", "cpu",
                "--advance", "0.002"])
    out = json.loads(capsys.readouterr().out)
    assert out["settle_s"] > 0.0
    assert out["timed_from_s"] >= 0.002 and out["advance_steps"] > 0
    assert out["final_density_error"] < 0.05  # the Tait liquid's bound; a blow-up is many orders beyond it
    assert out["final_max_speed_m_s"] < 0.5  # the antral flow is ~0.1 m/s
    assert out["particle_steps_per_second"] > 0.0 and out["neighbor_rebuilds"] < out["steps"]


def test_the_bench_suite_gathers_every_case_and_integrator_into_one_file(tmp_path):
    # pec makes half the rate evaluations, so on the same box its step is the cheaper one
    suite = load_tool("bench_suite")
    out = tmp_path / "suite.json"
    cases = {"box": ["--particles", "4000", "--steps", "30", "--warmup", "2"],
             "broken": ["--particles", "-5"]}
    entries = suite.run_suite(cases, ["epec", "pec"], "cpu", str(out), timeout=300, log=lambda *a: None)
    assert json.loads(out.read_text()) == entries and len(entries) == 4
    box = {e["integrator"]: e["result"] for e in entries if e["case"] == "box"}
    assert box["epec"]["integrator"] == "epec" and box["pec"]["integrator"] == "pec"
    assert box["pec"]["ms_per_step"] < box["epec"]["ms_per_step"]
    assert all("error" in e and "result" not in e for e in entries if e["case"] == "broken")
    assert "| box | cpu" in suite.table(entries)


def test_the_bench_times_captured_steps(capsys):
    # the tank's steps as graphs: the steps and their rebuilds counted, the liquid as still as eagerly
    bench = load_tool("bench")
    bench.main(["--particles", "2000", "--steps", "30", "--warmup", "2", "--device", "cpu", "--graph"])
    out = json.loads(capsys.readouterr().out)
    assert out["graph"] is True
    assert out["steps"] == 30 and out["particle_steps_per_second"] > 0.0
    assert out["final_density_error"] < 0.05 and out["final_max_speed_m_s"] < 0.5
