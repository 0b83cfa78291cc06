"""Issue 30's checks of the paper's seven simulations, read from the per-scene result files that
``tools/results_table.py --out-dir`` writes (``<folder>/<scene>.json``): each check met, not met, or without the
data it needs (a scene with no file, a run that has not reached the time the check reads), printed as a Markdown
table and, with --json, written as JSON.

    python tools/results_check.py docs/results
    python tools/results_check.py docs/results --json checks.json

The checks (the paper's figures: REFERENCE §6, tools/results_table.py PAPER):
- every one of the seven scenes has a result file whose run reached 60 s;
- the liquid alone: the 95th percentiles of the retrograde and forward axial speeds in the terminal antrum (9-12 s)
  within a factor 1.5 of the paper's ~70 and ~25 mm/s, the mean axial speed through the sphincter (2.5-3.5 s) within
  a factor 1.5 of its 10-20 mm/s, no leak and the fluid's mass exact;
- yield stress 100 > 250 > 500 Pa in bead 1's peak plastic strain and in its fragments (the paper's count: every
  piece off the bead, a fully damaged particle one) at the run's end;
- threshold strain 0.01 > 0.025 > 0.05 in bead 1's average damage at 10 s and in all beads' fragments at 60 s;
- the EB beads' total area (with their debris) at 60 s above the EP beads';
- the two baselines' bead-1 elongation, fragments, damage or plastic strain and area at 10 s within a factor 1.5
  of the paper's.

A scene may have runs at several resolutions (``<scene>.json`` and ``<scene>_<dx>mm.json``): the liquid's and the
baselines' checks read the finest; a trend reads the finest dx that all its scenes were run at; the 60 s check each
scene's longest run. Every figure names its dx.
"""

from __future__ import annotations

import argparse
import json
import os

SCENES = ("liquid_only", "ep_ys100", "ep_ys250", "ep_ys500", "eb_ts0025", "eb_ts001", "eb_ts005")
"""The paper's seven simulations, by scene name."""

FACTOR = 1.5
"""How far (a ratio either way) a figure may lie from the paper's and agree."""

END_TIME = 60.0
"""The paper's simulated time [s]."""

BASELINES = {
    # scene: [(measure in the result file, the paper's figure, what it is)]
    "ep_ys100": [("bead1_elongation_10.0", 1.44, "bead 1 elongation, 10 s"),
                 ("bead1_detached_fragments_10", 15, "bead 1 fragments, 10 s"),
                 ("bead1_peak_plastic_strain_10", 2.1, "bead 1 peak plastic strain, 10 s"),
                 ("total_area_with_debris_cm2_10", 41.0, "all beads' area, 10 s [cm^2]")],
    "eb_ts0025": [("bead1_elongation_10.0", 1.16, "bead 1 elongation, 10 s"),
                  ("bead1_detached_fragments_10", 235, "bead 1 fragments, 10 s"),
                  ("bead1_average_damage_10", 0.52, "bead 1 average damage, 10 s")],
}
"""The baselines' bead-1 figures at 10 s that the paper gives (REFERENCE §6)."""


def load(folder: str) -> dict:
    """The result files of ``folder`` by scene: ``{scene: [result, ...]}``, a scene's runs at several resolutions
    (``<scene>.json``, ``<scene>_1.5mm.json``: tools/results_table.py --dx-in-name) finest dx first, then the
    latest end; the scene is the file's ``scene`` (its name without .json where it has none)."""
    out = {}
    for name in sorted(os.listdir(folder)):
        if name.endswith(".json"):
            with open(os.path.join(folder, name)) as f:
                r = json.load(f)
            out.setdefault(r.get("scene", name[:-5]), []).append(r)
    for runs in out.values():
        runs.sort(key=lambda r: (r.get("dx_m") or 0.0, -round(r["end_time_s"], 2)))
    return out


def _mm(r: dict) -> str:
    return f"{1e3 * r['dx_m']:g} mm" if r.get("dx_m") else "dx not given"


def _best(results: dict, scene: str) -> dict | None:
    """The scene's run at the finest dx (of those, the longest), or None."""
    runs = results.get(scene)
    return runs[0] if runs else None


def _check(name: str, status: str, detail: str) -> dict:
    return {"check": name, "status": status, "detail": detail}


def _within(value: float, lo: float, hi: float | None = None) -> bool:
    """value within a factor FACTOR of lo (or of the range [lo, hi])."""
    hi = lo if hi is None else hi
    return lo / FACTOR <= value <= hi * FACTOR


def _measure(r: dict | None, key: str):
    return None if r is None else r["measures"].get(key)


def _order(results: dict, scenes: tuple, key: str, what: str, at: str) -> dict:
    """Whether ``key`` falls strictly along ``scenes``, read from their runs at the finest dx that all of them have
    (a trend is one resolution's: the same runs' measures move with dx)."""
    name = f"{what} falls along {', '.join(scenes)} ({at})"
    if any(s not in results for s in scenes):
        return _check(name, "no data", ", ".join(f"{s} no file" for s in scenes if s not in results))
    common = set.intersection(*({r.get("dx_m") for r in results[s]} for s in scenes))
    if not common:
        return _check(name, "no data", "no dx common to all: " + "; ".join(
            f"{s} at {', '.join(_mm(r) for r in results[s])}" for s in scenes))
    dx = min(common, key=lambda d: d or 0.0)
    runs = [next(r for r in results[s] if r.get("dx_m") == dx) for s in scenes]
    vals = [_measure(r, key) for r in runs]
    shown = ", ".join(f"{s} {v:.4g}" if v is not None else f"{s} -" for s, v in zip(scenes, vals))
    shown += f" (dx {_mm(runs[0])})"
    missing = [(s, r) for s, r, v in zip(scenes, runs, vals) if v is None]
    if missing:
        return _check(name, "no data", shown[:-1] + "; " + ", ".join(f"{s} to {r['end_time_s']:.4g} s"
                                                                    for s, r in missing) + ")")
    met = all(a > b for a, b in zip(vals, vals[1:]))
    return _check(name, "met" if met else "not met", shown)


def checks(results: dict) -> list:
    """Issue 30's checks (the module docstring) on ``results`` (load's dict): a list of {check, status ("met",
    "not met", "no data"), detail}."""
    out = []
    longest = {s: max(results[s], key=lambda r: (round(r["end_time_s"], 2), -(r.get("dx_m") or 0.0)))
               for s in SCENES if s in results}
    done = [s for s in SCENES if s in longest and longest[s]["end_time_s"] >= END_TIME - 0.05]
    out.append(_check(f"all seven scenes run to {END_TIME:g} s", "met" if len(done) == len(SCENES) else "not met",
                      ", ".join(f"{s} {longest[s]['end_time_s']:.4g} s ({_mm(longest[s])})" if s in longest
                                else f"{s} no file" for s in SCENES)))
    liq = _best(results, "liquid_only")
    if liq is None:
        out.append(_check("the liquid's jets and transpyloric flow within 1.5 times the paper's", "no data",
                          "no liquid_only result file"))
    else:
        m = liq["measures"]
        figures = [("retrograde_speed_p95_mm_s_max_9_12s", 70.0, None, "retrograde 95th percentile, 9-12 s"),
                   ("forward_speed_p95_mm_s_max_9_12s", 25.0, None, "forward 95th percentile, 9-12 s"),
                   ("sphincter_speed_mm_s_2.5_3.5s", 10.0, 20.0, "mean through the sphincter, 2.5-3.5 s")]
        have = [(k, lo, hi, what) for k, lo, hi, what in figures if m.get(k) is not None]
        detail = "; ".join(f"{what} {m[k]:.3g} mm/s" for k, _, _, what in have)
        mass = m.get("fluid_mass_kg") or [0.0, 1.0]
        sound = m.get("leaked_particles_max", 1) == 0 and mass[0] == mass[1]
        if len(have) < len(figures):
            out.append(_check("the liquid's jets and transpyloric flow within 1.5 times the paper's", "no data",
                              detail or "no flow measures"))
        else:
            met = all(_within(m[k], lo, hi) for k, lo, hi, _ in have) and sound
            out.append(_check("the liquid's jets and transpyloric flow within 1.5 times the paper's",
                              "met" if met else "not met",
                              f"{detail}; leaks {m.get('leaked_particles_max')}, "
                              f"mass {mass[0]:.6g} -> {mass[1]:.6g} kg; dx {_mm(liq)}"))
    ys = ("ep_ys100", "ep_ys250", "ep_ys500")
    ts = ("eb_ts001", "eb_ts0025", "eb_ts005")
    out.append(_order(results, ys, "bead1_peak_plastic_strain_end", "bead 1's peak plastic strain", "run's end"))
    out.append(_order(results, ys, "bead1_detached_fragments_end", "bead 1's fragments", "run's end"))
    out.append(_order(results, ts, "bead1_average_damage_10", "bead 1's average damage", "10 s"))
    out.append(_order(results, ts, "detached_fragments_60", "all beads' fragments", "60 s"))
    ep, eb = (_measure(_best(results, s), "total_area_with_debris_cm2_60") for s in ("ep_ys100", "eb_ts0025"))
    if ep is None or eb is None:
        out.append(_check("EB beads' total area above EP's (60 s)", "no data",
                          f"ep_ys100 {ep if ep is not None else '-'}, eb_ts0025 {eb if eb is not None else '-'}"))
    else:
        out.append(_check("EB beads' total area above EP's (60 s)", "met" if eb > ep else "not met",
                          f"eb_ts0025 {eb:.4g} cm^2, ep_ys100 {ep:.4g} cm^2"))
    for scene, figures in BASELINES.items():
        for key, paper, what in figures:
            r = _best(results, scene)
            v = _measure(r, key)
            name = f"{scene}: {what} within 1.5 times the paper's {paper:g}"
            if v is None:
                out.append(_check(name, "no data", "no such measure" if r is not None else "no result file"))
            else:
                out.append(_check(name, "met" if _within(float(v), paper) else "not met",
                                  f"{float(v):.4g} ({float(v) / paper:.3f} times; dx {_mm(r)})"))
    return out


def markdown(rows: list) -> str:
    """The checks as a Markdown table."""
    lines = ["| check | status | figures |", "|---|---|---|"]
    lines += [f"| {r['check']} | {r['status']} | {r['detail']} |" for r in rows]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", help="the result files' folder (tools/results_table.py --out-dir)")
    ap.add_argument("--json", default="", help="also write the checks here")
    args = ap.parse_args(argv)
    rows = checks(load(args.folder))
    print(markdown(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
