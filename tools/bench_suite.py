"""The benchmarks of issue 29 in one call: tools/bench.py on each case with each integrator, one after another on the
same device, gathered into one JSON file (written after each case, so that a call stopped by its time limit keeps
what it ran) and a markdown table.

    python tools/bench_suite.py --device cuda:0 --out bench_suite.json
    python tools/bench_suite.py --device cuda:0 --cases ep_0.6mm --integrators epec,pec --timeout 120 --out b.json

Each case runs in its own process (`python tools/bench.py ARGS --integrator I --device D`, JSON on stdout), so
that one case's GPU memory is freed before the next and a case that hangs is stopped at --timeout seconds; its
entry then holds the error. One file of results, not one per case: a device call returns a limited number of
files.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CASES = {
    "ep_0.6mm": ["--scene", "scenes/ep_ys100.usda", "--dx", "0.0006", "--steps", "100", "--advance", "0.01"],
    "ep_0.6mm_wall2x2": ["--scene", "scenes/ep_ys100.usda", "--dx", "0.0006", "--steps", "100", "--advance", "0.01",
                         "--wall-spacing", "2", "--wall-layers", "2"],
    "ep_0.6mm_wall1.5x2": ["--scene", "scenes/ep_ys100.usda", "--dx", "0.0006", "--steps", "100", "--advance", "0.01",
                           "--wall-spacing", "1.5", "--wall-layers", "2"],
    "ep_1.5mm": ["--scene", "scenes/ep_ys100.usda", "--dx", "0.0015", "--steps", "100", "--advance", "0.01"],
    "tank_1M": ["--particles", "1000000", "--steps", "300"],
    "ep_0.6mm_graph": ["--scene", "scenes/ep_ys100.usda", "--dx", "0.0006", "--steps", "100", "--advance", "0.01",
                       "--graph"],
    "ep_1.5mm_graph": ["--scene", "scenes/ep_ys100.usda", "--dx", "0.0015", "--steps", "300", "--advance", "0.01",
                       "--graph"],
    "tank_1M_graph": ["--particles", "1000000", "--steps", "300", "--graph"],
}
"""The cases of issue 29's bars: the EP baseline at the paper's dx (also with the wall sampled at spacing 2 and 1.5
with 2 layers, docs/model.md "The wall's spacing") and at 1.5 mm, timed after 0.01 s of the moving antrum, and the
1M tank of still liquid (tools/bench.py's arguments); "_graph": the same with each step one captured graph
(Simulation.graph)."""


def run_suite(cases: dict, integrators: list[str], device: str, out: str | None = None, timeout: float = 600.0,
              log=print) -> list[dict]:
    """tools/bench.py on every case (name -> its arguments) with every integrator on ``device``; the list of
    entries {case, integrator, args, seconds, result (bench.py's JSON) or error}, written to ``out`` after each."""
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    entries: list[dict] = []
    for name, args in cases.items():
        for integrator in integrators:
            cmd = [sys.executable, os.path.join(here, "bench.py"), *args, "--integrator", integrator,
                   "--device", device]
            t0 = time.perf_counter()
            entry = {"case": name, "integrator": integrator, "args": args}
            try:
                proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout)
                if proc.returncode == 0:
                    start = proc.stdout.rfind("\n{") + 1  # bench.py's JSON object, after any log lines
                    entry["result"] = json.loads(proc.stdout[start:])
                else:
                    tail = proc.stderr.strip().splitlines() or [""]
                    entry["error"] = f"exit {proc.returncode}: {tail[-1]}"  # the exception's line
                    entry["stderr"] = proc.stderr[-4000:]
            except subprocess.TimeoutExpired:
                entry["error"] = f"stopped after {timeout:g} s"
            entry["seconds"] = time.perf_counter() - t0
            entries.append(entry)
            res = entry.get("result")
            log(f"{name} {integrator}: " + (f"{res['ms_per_step']:.3f} ms/step, {res['particle_steps_per_second']:.3g} "
                                            f"particle-steps/s" if res else entry["error"].splitlines()[0]))
            if out:
                with open(out, "w") as f:
                    json.dump(entries, f, indent=1)
    return entries


def table(entries: list[dict]) -> str:
    """Markdown: a row per case, ms / step per integrator (or the error's first words)."""
    integrators = list(dict.fromkeys(e["integrator"] for e in entries))
    lines = ["| case | device | " + " | ".join(f"ms / step, {i}" for i in integrators) + " |",
             "|---|---|" + "---|" * len(integrators)]
    for case in dict.fromkeys(e["case"] for e in entries):
        cells, device = [], ""
        for i in integrators:
            e = next((e for e in entries if e["case"] == case and e["integrator"] == i), None)
            res = e.get("result") if e else None
            device = device or (res["device"] if res else "")
            cells.append(f"{res['ms_per_step']:.3f}" if res else (e["error"][:40] if e else ""))
        lines.append(f"| {case} | {device} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--integrators", default="epec,pec", help="comma-separated (warpgut.solver.INTEGRATORS)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds a case may run before it is stopped")
    ap.add_argument("--out", default=None, help="JSON file of every entry")
    args = ap.parse_args(argv)
    names = [c for c in args.cases.split(",") if c]
    unknown = [c for c in names if c not in CASES]
    if unknown:
        ap.error(f"unknown case {unknown[0]!r}: one of {', '.join(CASES)}")
    entries = run_suite({c: CASES[c] for c in names}, args.integrators.split(","), args.device, args.out,
                        args.timeout)
    print(table(entries))
    return 0 if all("result" in e for e in entries) else 1


if __name__ == "__main__":
    sys.exit(main())
