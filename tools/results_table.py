"""The paper's measures from run outputs, beside the paper's figures (REFERENCE §6), as JSON and a Markdown table.

    python tools/results_table.py runs/liquid_only/liquid_only.h5 runs/ep_ys100/ep_ys100.h5 runs/eb_ts0025/eb_ts0025.h5
    python tools/results_table.py runs/*/*.h5 --out-dir docs/results      # one <scene>.json a run as well
    python tools/results_table.py ys/*/ep_ys100.h5 --out-dir docs/results --names ep_ys100,ep_ys250,ep_ys500
    python tools/results_table.py runs/ep_*mm/ep_ys100.h5 --resolution res.md --resolution-figure res.png

Liquid: the mean axial speed through the sphincter section around 3 s (paper 10-20 mm/s), the peak retrograde
and forward axial speeds in the terminal 30 mm during the TAC, 9-12 s (paper ~70 and ~25 mm/s), the largest
median and 95th percentile of each way's axial speed there over 9-12 s (runs written since 2026-12-24), the leaks
through the wall and the fluid mass. Beads: bead 1's elongation at 9.5, 9.75, 10 s and its peak, its fragments,
area change, average damage and debris (fully damaged particles, in no fragment: the paper's one-particle fragments
would be among them) at the end; all beads' total area. From the particle snapshots: the elongation of bead 1's
largest fragment (a particle or two that came loose stretch the elongation of the whole body), against the same
particles in the first snapshot, where the run's metrics do not have it (runs written before commit 1b2d133,
2026-12-15). The paper's counts (docs/analysis.md: the pieces off the beads, each fully damaged particle one of
them; their volume share; the area with them) at 10, 20, 40 and 60 s where the run reached them."""

import argparse
import json

import numpy as np

from warpgut import analysis
from warpgut.output import open_h5, run_wall_seconds

PAPER = {
    "ep": {"elongation_9.5": 1.40, "elongation_9.75": 1.60, "elongation_10": 1.44, "fragments_bead1": 15,
           "peak_plastic_strain": 2.1, "total_area_cm2": "39 -> 41 (first TAC)"},
    "eb": {"elongation": 1.16, "average_damage": "0 -> 0.52 (9-10 s)", "fragments_bead1": 235},
    "liquid": {"sphincter_speed_mm_s_3s": "10-20", "retrograde_jet_mm_s": "~70", "forward_jet_mm_s": "~25"},
}


def _at(t, y, when):
    k = int(np.argmin(np.abs(t - when)))
    return float(y[k]), float(t[k])


def largest_fragment_elongation(f, bead: str = "bead1") -> list:
    """[(t [s], elongation [-])] of the bead's largest fragment (fragment label 0 in the snapshots) at every
    snapshot, measured against the same particles in the first snapshot (analysis.elongation with reference);
    the bead's body is the one whose particles lie nearest its scene centre at the first snapshot."""
    snaps = f.get("snapshots")
    keys = sorted(snaps) if snaps is not None else []
    if not keys or "body" not in snaps[keys[0]]:
        return []
    scene = json.loads(f.attrs["scene"])
    spec = next((b for b in scene.get("beads", []) if b["name"] == bead), None)
    if spec is None:
        return []
    dx = float(f.attrs["dx"])
    first = snaps[keys[0]]
    nf = int(first.attrs["n_fluid"])
    body, x0 = first["body"][()], first["x"][nf:]
    ids = np.unique(body)
    dist = [np.linalg.norm(x0[body == b].mean(axis=0) - np.asarray(spec["center"])) for b in ids]
    sel = body == ids[int(np.argmin(dist))]
    out = []
    for k in keys:
        g = snaps[k]
        largest = sel & (g["fragment"][()] == 0)
        if largest.sum() < 4:
            continue
        x = g["x"][int(g.attrs["n_fluid"]):]
        out.append((float(g.attrs["time"]), analysis.elongation(x[largest], float(spec["diameter"]), dx=dx,
                                                                reference=x0[largest])))
    return out


def _flow_measures(t, flow) -> dict:
    """The liquid's measures of the module docstring from a run's ``metrics/flow`` group, times t [s]."""
    out = {}
    win = (t >= 2.5) & (t <= 3.5)
    if np.any(win):
        out["sphincter_speed_mm_s_2.5_3.5s"] = 1e3 * float(np.mean(flow["sphincter_speed"][()][win]))
        out["sphincter_speed_mm_s_max_2.5_3.5s"] = 1e3 * float(np.max(flow["sphincter_speed"][()][win]))
        if "sphincter_flux" in flow:  # runs written since commit 3f5671a (2026-12-14)
            out["sphincter_flux_mL_s_2.5_3.5s"] = 1e6 * float(np.mean(flow["sphincter_flux"][()][win]))
            v = flow["sphincter_peak_speed"][()][win]
            out["sphincter_peak_speed_mm_s_max_2.5_3.5s"] = 1e3 * float(v[np.argmax(np.abs(v))])
    tac = (t >= 9.0) & (t <= 12.0)
    if np.any(tac):
        rs, fs = flow["peak_retrograde_speed"][()], flow["peak_forward_speed"][()]
        k = int(np.argmax(np.where(tac, rs, -1)))
        out["retrograde_jet_mm_s"] = 1e3 * float(rs[k])
        out["retrograde_jet_at_s"] = float(t[k])
        k = int(np.argmax(np.where(tac, fs, -1)))
        out["forward_jet_mm_s"] = 1e3 * float(fs[k])
        out["forward_jet_at_s"] = float(t[k])
        for name in ("retrograde_speed_median", "retrograde_speed_p95", "forward_speed_median",
                     "forward_speed_p95"):  # runs written since 2026-12-24: the jets as distributions
            if name in flow:
                out[f"{name}_mm_s_max_9_12s"] = 1e3 * float(np.nanmax(flow[name][()][tac]))
    out["peak_speed_mm_s_max"] = 1e3 * float(np.max(flow["peak_speed"][()]))
    out["leaked_particles_max"] = int(np.max(flow["leaked_particles"][()]))
    fm = flow["fluid_mass"][()]
    out["fluid_mass_kg"] = [float(fm[0]), float(fm[-1])]
    return out


def _bead_measures(f, t, beads) -> dict:
    """The beads' measures of the module docstring from a run's ``metrics/beads`` group, times t [s] (f: the open
    HDF5 file, whose snapshots older runs need)."""
    out = {}
    area0 = sum(float(beads[b]["surface_area"][0]) for b in beads)
    area1 = sum(float(beads[b]["surface_area"][-1]) for b in beads)
    out["total_area_cm2"] = [1e4 * area0, 1e4 * area1]
    b1 = beads["bead1"]
    el = b1["elongation"][()]
    for when in (4.0, 9.5, 9.75, 10.0, 11.0):
        if t[-1] >= when - 0.05:
            out[f"bead1_elongation_{when}"] = _at(t, el, when)[0]
    k = int(np.argmax(el))
    out["bead1_elongation_peak"] = [float(el[k]), float(t[k])]
    es = b1["largest_fragment_elongation"][()] if "largest_fragment_elongation" in b1 else None
    if es is not None and np.all(np.isfinite(es)):  # in the metrics since commit 1b2d133 (2026-12-15)
        ts = t
    else:  # older runs: from the snapshots
        pairs = largest_fragment_elongation(f)
        ts, es = np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
    if ts.size:
        for when in (9.5, 9.75, 10.0, 11.0):
            if ts[-1] >= when - 0.1:
                e, tw = _at(ts, es, when)
                out[f"bead1_largest_fragment_elongation_{when}"] = [e, tw]
        k = int(np.argmax(es))
        out["bead1_largest_fragment_elongation_peak"] = [float(es[k]), float(ts[k])]
    out["bead1_fragments_end"] = int(b1["fragments"][-1])
    out["bead1_fragments_max"] = int(np.max(b1["fragments"][()]))
    a = b1["surface_area"][()]
    out["bead1_area_change_pct"] = 100.0 * (float(a[-1]) / float(a[0]) - 1.0)
    out["bead1_average_damage_end"] = float(b1["average_damage"][-1])
    out["bead1_peak_plastic_strain_end"] = float(b1["peak_plastic_strain"][-1])
    if t[-1] >= 10.0 - 0.05:  # the first TAC's end (the paper's Fig. 8 and 15 times)
        out["bead1_average_damage_10"] = _at(t, b1["average_damage"][()], 10.0)[0]
        out["bead1_peak_plastic_strain_10"] = _at(t, b1["peak_plastic_strain"][()], 10.0)[0]
        if "plastic_strain_p95" in b1:  # runs written since 2026-12-25
            out["bead1_plastic_strain_p95_10"] = _at(t, b1["plastic_strain_p95"][()], 10.0)[0]
    c = b1["centroid"][()]
    out["bead1_path_mm"] = {"start": (1e3 * c[0]).round(2).tolist(), "end": (1e3 * c[-1]).round(2).tolist()}
    out["fragments_end"] = {b: int(beads[b]["fragments"][-1]) for b in beads}
    if "debris_particles" in b1:  # fully damaged particles, in no fragment (analysis.py): one-particle pieces
        out["bead1_debris_particles_end"] = int(b1["debris_particles"][-1])
        out["debris_particles_end"] = {b: int(beads[b]["debris_particles"][-1]) for b in beads}
    if "detached_fragments" in b1:  # the paper's counts (docs/analysis.md), in runs since commit f2541aa
        for when in (10.0, 20.0, 40.0, 60.0):
            if t[-1] >= when - 0.05:
                out[f"bead1_detached_fragments_{when:g}"] = int(_at(t, b1["detached_fragments"][()], when)[0])
                out[f"bead1_detached_volume_fraction_{when:g}"] = _at(
                    t, b1["detached_volume_fraction"][()], when)[0]
                out[f"total_area_with_debris_cm2_{when:g}"] = 1e4 * sum(
                    _at(t, beads[b]["surface_area_with_debris"][()], when)[0] for b in beads)
                out[f"detached_fragments_{when:g}"] = sum(
                    int(_at(t, beads[b]["detached_fragments"][()], when)[0]) for b in beads)
        out["bead1_detached_fragments_end"] = int(b1["detached_fragments"][-1])
        out["detached_fragments_end"] = sum(int(beads[b]["detached_fragments"][-1]) for b in beads)
        out["total_area_with_debris_cm2"] = [1e4 * sum(float(beads[b]["surface_area_with_debris"][k])
                                                       for b in beads) for k in (0, -1)]
    return out


def summarize(path: str) -> dict:
    with open_h5(path) as f:
        m = f["metrics"]
        t = m["time"][()]
        out = {"file": path, "scene": f.attrs.get("scene_name", ""), "dx_mm": 1e3 * float(f.attrs["dx"]),
               "device": f.attrs.get("device", ""), "device_name": f.attrs.get("device_name", ""),
               "t_end_s": float(t[-1]), "outputs": len(t),
               "run_wall_s": run_wall_seconds(f)}
        out.update(_flow_measures(t, m["flow"]))
        if "beads" in m:
            out.update(_bead_measures(f, t, m["beads"]))
    return out


def write_scene_files(rows: list, folder: str, names: list | None = None, device_names: list | None = None,
                      dx_in_name: bool = False) -> list:
    """One JSON file a run, ``<folder>/<scene>.json``: its summary (summarize), the file it came from, its end time,
    dx and wall seconds (warpgut.output.run_wall_seconds), and the paper's figures of its kind (PAPER) beside them,
    for tables and checks to read (tools/results_check.py). Runs of one scene (a study's, `warpgut sweep`) are named
    by their folders instead, ``<folder>/<run folder>.json``, so that none overwrites another; ``names``, one a
    row, names them instead (e.g. the paper's scene that a study's run of the baseline scene with one attribute
    changed is: ``ep_ys250``), the file's own scene kept as ``run_scene``; ``device_names``, one a row, the card each
    ran on where its file does not name it (runs written before the ``device_name`` attribute); ``dx_in_name``:
    ``<folder>/<scene>_<dx>mm.json`` (e.g. ``ep_ys100_1.5mm.json``), a scene's run at another resolution beside its
    best run's ``<scene>.json``, the ``scene`` inside either the same (tools/results_check.py groups by it). Returns
    the paths."""
    import os
    from collections import Counter

    os.makedirs(folder, exist_ok=True)
    shared = {k for k, n in Counter(r["scene"] for r in rows).items() if n > 1}
    if names is not None and len(names) != len(rows):
        raise SystemExit(f"--names: {len(names)} names for {len(rows)} files")
    if device_names is not None and len(device_names) != len(rows):
        raise SystemExit(f"--device-names: {len(device_names)} names for {len(rows)} files")
    given = names is not None
    names = names or [os.path.basename(os.path.dirname(os.path.abspath(r["file"]))) if r["scene"] in shared
                      else r["scene"] for r in rows]
    if len(set(names)) < len(names):
        raise SystemExit(f"--out-dir: two of the runs would write one file ({sorted(names)}): give them apart")
    paths = []
    for k, (r, name) in enumerate(zip(rows, names)):
        kind = "liquid" if "bead1_elongation_peak" not in r else ("eb" if r["scene"].startswith("eb") else "ep")
        path = os.path.join(folder, f"{name}_{r['dx_mm']:g}mm.json" if dx_in_name else f"{name}.json")
        with open(path, "w") as f:
            json.dump({"scene": name if given else r["scene"], "run_scene": r["scene"], "dx_m": 1e-3 * r["dx_mm"],
                       "device": r["device"],
                       "device_name": r["device_name"] or (device_names[k] if device_names else ""),
                       "end_time_s": r["t_end_s"], "wall_s": r["run_wall_s"], "measures": r, "paper": PAPER[kind]},
                      f, indent=1)
        paths.append(path)
    return paths


RESOLUTION = {
    "bead1_elongation_9.5": ("bead 1 elongation, 9.5 s", {"ep": 1.40}),
    "bead1_elongation_9.75": ("bead 1 elongation, 9.75 s", {"ep": 1.60}),
    "bead1_elongation_10.0": ("bead 1 elongation, 10 s", {"ep": 1.44}),
    "bead1_elongation_peak": ("bead 1 peak elongation", {"eb": 1.16}),
    "bead1_peak_plastic_strain_10": ("bead 1 peak plastic strain, 10 s", {"ep": 2.1}),
    "bead1_plastic_strain_p95_10": ("bead 1 plastic strain, 95th percentile, 10 s", {}),
    "bead1_average_damage_10": ("bead 1 average damage, 10 s", {"eb": 0.52}),
    "bead1_detached_fragments_10": ("bead 1 fragments (the paper's count), 10 s", {"ep": 15, "eb": 235}),
    "total_area_with_debris_cm2_10": ("all beads' area with debris, 10 s [cm^2]", {"ep": 41}),
    "bead1_peak_plastic_strain_end": ("bead 1 peak plastic strain, end", {}),
    "bead1_average_damage_end": ("bead 1 average damage, end", {}),
    "bead1_detached_fragments_end": ("bead 1 fragments (the paper's count), end", {}),
}
"""The first TAC's bead-1 measures of issue 30's resolution table: summarize's key -> (label, the paper's figure
by scene kind, "ep" or "eb", where REFERENCE §6 gives one: elongation Fig. 8 and 14, plastic strain, damage Fig. 15,
fragments Fig. 10 and 15, the area at the first TAC's end Fig. 10B)."""


def _value(v):
    """A summary's measure as one number (of a [value, time] pair, the value)."""
    return float(v[0] if isinstance(v, (list, tuple)) else v)


def resolution_rows(rows: list) -> dict:
    """{scene: {measure key: [(dx [mm], value), ...] from coarse to fine}} of summarize's rows, for RESOLUTION's
    measures each run has."""
    out: dict = {}
    for r in sorted(rows, key=lambda r: -r["dx_mm"]):
        for key in RESOLUTION:
            if key in r:
                out.setdefault(r["scene"], {}).setdefault(key, []).append((r["dx_mm"], _value(r[key])))
    return out


def _kind(scene: str) -> str:
    return "eb" if scene.startswith("eb") else "ep"


def resolution_table(rows: list) -> str:
    """Markdown: a table a scene, a row a first-TAC measure (RESOLUTION), a column a dx from coarse to fine and one
    for the paper's figure (at dx 0.6 mm)."""
    lines = []
    for scene, measures in resolution_rows(rows).items():
        dxs = sorted({dx for series in measures.values() for dx, _ in series}, reverse=True)
        lines += [f"### {scene}", "", "| measure | " + " | ".join(f"dx {dx:.2f} mm" for dx in dxs) + " | paper |",
                  "|---|" + "---|" * (len(dxs) + 1)]
        for key, series in measures.items():
            label, paper = RESOLUTION[key]
            got = dict(series)
            cells = [f"{got[dx]:.4g}" if dx in got else "" for dx in dxs]
            ref = paper.get(_kind(scene))
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {'' if ref is None else f'{ref:g}'} |")
        lines.append("")
    return "\n".join(lines)


def resolution_figure(rows: list, path: str) -> None:
    """PNG at path: each first-TAC measure (RESOLUTION) against dx, a line a scene, the paper's figure a dashed
    line where it gives one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = resolution_rows(rows)
    keys = [k for k in RESOLUTION if any(k in m for m in data.values())]
    cols = min(3, max(1, len(keys)))
    nrows = max(1, -(-len(keys) // cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.2 * nrows), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        label, paper = RESOLUTION[key]
        for scene, measures in data.items():
            if key in measures:
                dx, y = zip(*measures[key])
                ax.plot(dx, y, "o-", label=scene)
                ref = paper.get(_kind(scene))
                if ref is not None:
                    ax.axhline(ref, ls="--", lw=0.8, color=ax.lines[-1].get_color())
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("dx [mm]")
        ax.invert_xaxis()  # coarse to fine
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+")
    ap.add_argument("--json", default="", help="also write the summaries here")
    ap.add_argument("--out-dir", default="", help="also write one <scene>.json a run here (e.g. docs/results)")
    ap.add_argument("--names", default="", help="with --out-dir: the files' names there, comma-separated, one a run "
                                                "(default: each run's scene, or its folder for runs of one scene)")
    ap.add_argument("--device-names", default="", help="with --out-dir: the card each run ran on, comma-separated, "
                                                       "one a run, for files that do not name it")
    ap.add_argument("--dx-in-name", action="store_true", help="with --out-dir: name the files <scene>_<dx>mm.json, "
                    "a run at another resolution than the scene's best (<scene>.json)")
    ap.add_argument("--resolution", default="", help="also write the first TAC's bead-1 measures of the runs, a "
                                                     "column a dx, as Markdown here (issue 30's resolution table)")
    ap.add_argument("--resolution-figure", default="", help="and as a PNG here, each measure against dx")
    args = ap.parse_args(argv)
    rows = [summarize(p) for p in args.files]
    if args.resolution:
        with open(args.resolution, "w") as f:
            f.write(resolution_table(rows) + "\n")
    if args.resolution_figure:
        resolution_figure(rows, args.resolution_figure)
    if args.out_dir:
        for path in write_scene_files(rows, args.out_dir, args.names.split(",") if args.names else None,
                                      args.device_names.split(",") if args.device_names else None,
                                      args.dx_in_name):
            print(path)
    for r in rows:
        print(f"\n### {r['scene']} (dx {r['dx_mm']:.2f} mm, {r['device']}, to t = {r['t_end_s']:.2f} s)")
        for k, v in r.items():
            if k not in ("file", "scene", "dx_mm", "device", "t_end_s"):
                print(f"- {k}: {json.dumps(v) if not isinstance(v, float) else f'{v:.4g}'}")
    print("\npaper (REFERENCE §6):", json.dumps(PAPER))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": rows, "paper": PAPER}, f, indent=1)


if __name__ == "__main__":
    main()
