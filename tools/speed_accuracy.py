"""Error against wall time: the validation cases over resolutions and over the switches that trade cost for
accuracy, on one device; JSON out and a log-log chart (one panel per case).

    python tools/speed_accuracy.py --device cpu --preset cpu --out docs/bench/speed_accuracy_cpu.json \
        --chart docs/speed_accuracy_cpu.png
    python tools/speed_accuracy.py --device cuda:0 --preset gpu --out sa_gpu.json        # on the GPU machine
    python tools/speed_accuracy.py --plot sa_gpu.json --chart docs/speed_accuracy_gpu.png  # chart here

Each point is one `warpgut validate` run (same JSON contract) timed end to end (build, kernel launches,
analysis; the first run of a case also pays Warp's kernel compilation, so every case starts with an untimed
warm-up run at its coarsest setting). Two series run at every resolution dx, drawn as lines: the paper's
predictor-corrector ("dx") and the one-evaluation integrator ("integrator=pec"). The switches, at the middle
resolution: the CFL factor on the eq-4 step, reuse of the Verlet neighbour lists (off = rebuilt every step), the
smoothing length h / dx (the kernel's support, i.e. the neighbour count), the kernel (cubic spline or Wendland C2),
for the plate the Bonet-Lok gradient correction, and for the peristaltic tube the liquid's fill and the wall's
sampling (material rings with and without the areas that follow the surface's stretch). The kernels are float32 only,
so there is no precision switch. A run that goes unstable is recorded with its message and drawn as a cross at
its wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

RESOLUTION_SERIES = {"dx": {}, "integrator=pec": {"integrator": "pec"}}
"""The series run at every resolution of a case, drawn as lines: the paper's scheme ("dx": two rate evaluations a
step) and the one-evaluation integrator (warpgut.solver.INTEGRATORS), each with its flags."""
KERNEL_SWITCHES = [{"kernel": "wendland_c2"}, {"kernel": "cubic_tc"}]
"""The kernels other than the cubic (warpgut.KERNELS), a switch of every fluid case and the plate."""
# case -> (primary error key, base flags, the switch variants run at the middle resolution)
CASES = {
    "poiseuille": ("centreline", {"gap": 2.0e-3, "viscosity": 4.0e-3, "force": 5.0e-4, "times": "0.045",
                                  "steady_decay_times": 0},
                   [{"cfl": 0.5}, {"neighbor_reuse": 0}, {"smoothing_ratio": 1.2}, {"smoothing_ratio": 1.5},
                    *KERNEL_SWITCHES]),
    "hydrostatic": ("pressure", {"depth": 0.02, "steps": 1500, "settle_time": 0.1},
                    [{"cfl": 0.5}, {"neighbor_reuse": 0}, {"smoothing_ratio": 1.5}, *KERNEL_SWITCHES]),
    "plate": ("period", {"length": 0.2, "thickness": 0.02, "periods": 1.2},
              [{"cfl": 0.5}, {"gradient_correction": 0}, *KERNEL_SWITCHES]),
    "peristalsis": ("theta", {"occlusion": 0.4, "periods": 1.2},
                    [{"cfl": 0.5}, {"neighbor_reuse": 0}, *KERNEL_SWITCHES, {"fill": "lattice"},
                     {"wall_sampling": "material"},
                     {"wall_sampling": "material", "wall_stretch": 0}]),
    "bounce": ("restitution", {"restitution": 0.6}, [{"cfl": 0.5}]),
}
# preset -> case -> (resolution flag values, base flags changed, further variants)
PRESET_GRIDS = {
    "cpu": {
        "poiseuille": ({"dx": [2.0e-3 / 10, 2.0e-3 / 15, 2.0e-3 / 20]}, {}, []),
        "hydrostatic": ({"dx": [0.02 / 10, 0.02 / 15, 0.02 / 20]}, {}, []),
        "plate": ({"dx": [0.02 / 4, 0.02 / 6]}, {}, []),
        "peristalsis": ({"dx": [0.005 / 3, 0.005 / 4, 0.005 / 5]}, {}, []),
        "bounce": ({"dx": [2.0e-3, 1.5e-3, 1.0e-3]}, {}, []),
    },
    "gpu": {
        "poiseuille": ({"dx": [2.0e-4, 1.0e-4, 5.0e-5]}, {}, []),
        "hydrostatic": ({"dx": [2.0e-3, 1.0e-3, 5.0e-4]}, {"steps": 3000}, []),
        "plate": ({"dx": [0.02 / 4, 0.02 / 6, 0.02 / 8, 0.02 / 12]}, {},
                  [{"smoothing_ratio": 1.5}, {"neighbor_reuse": 0}]),
        "peristalsis": ({"dx": [0.005 / 4, 0.005 / 6, 0.005 / 8]}, {}, []),
        "bounce": ({"dx": [2.0e-3, 1.0e-3, 5.0e-4]}, {}, []),
    },
}
# preset -> case -> (primary error key, base flags, resolution flag values, switch variants)
PRESETS = {
    name: {case: (CASES[case][0], {**CASES[case][1], **base}, res, CASES[case][2] + extra)
           for case, (res, base, extra) in grids.items()}
    for name, grids in PRESET_GRIDS.items()
}


def _point(case: str, key: str, flags: dict, series: str) -> dict:
    from warpgut.errors import InputError, InstabilityError
    from warpgut.validate import run_case

    t0 = time.perf_counter()
    try:
        res = run_case(case, flags)
        err = res["error"][key]
        out = {"error": float(abs(err)), "passed": res.get("passed"), "steps": res.get("steps"),
               "particles": res.get("particles"), "unstable": None}
    except InstabilityError as e:
        out = {"error": None, "passed": False, "steps": getattr(e, "step", None), "particles": None,
               "unstable": str(e)}
    except InputError as e:  # a switch this case's geometry does not allow (e.g. h / dx against a periodic width)
        out = {"error": None, "passed": False, "steps": None, "particles": None, "unstable": None, "invalid": str(e)}
    out.update({"case": case, "series": series, "flags": flags, "wall_s": time.perf_counter() - t0})
    return out


def run(preset: dict, device: str, cases: list[str], budget_s: float, out: str, series_only=()) -> list[dict]:
    import warp as wp

    name = wp.get_device(device).name  # in every partial JSON, so that a run cut short still names its card
    points: list[dict] = []
    start = time.perf_counter()
    for case in cases:
        key, base, res_grid, variants = preset[case]
        (res_key, res_values), = res_grid.items()
        base = {**base, "device": device}
        runs = [(series, {res_key: v, **flags}) for series, flags in RESOLUTION_SERIES.items() for v in res_values]
        mid = res_values[(len(res_values) - 1) // 2]  # the switches at the coarser middle resolution
        runs += [(",".join(f"{k}={v}" for k, v in var.items()), {res_key: mid, **var}) for var in variants]
        if series_only:
            runs = [r for r in runs if r[0] in series_only]
        if not runs:
            continue
        if time.perf_counter() - start > budget_s:
            print(f"{case}: skipped (budget {budget_s:.0f} s spent)", flush=True)
            continue
        _point(case, key, {**base, res_key: res_values[0]}, "warm-up")  # compile the case's kernels, untimed
        for series, extra in runs:
            if time.perf_counter() - start > budget_s:
                print(f"{case} {series}: skipped (budget spent)", flush=True)
                continue
            p = _point(case, key, {**base, **extra}, series)
            p["device"] = device
            points.append(p)
            e = ("invalid" if p.get("invalid") else "unstable") if p["error"] is None else f"{p['error']:.4g}"
            print(f"{case:12s} {series:22s} {res_key}={extra[res_key]:.4g}  error={e:>9s}  wall={p['wall_s']:.2f} s",
                  flush=True)
            if out:
                with open(out, "w") as f:
                    json.dump({"device": device, "device_name": name, "points": points}, f, indent=1)
    return points


def observed_orders(points: list[dict], series: str = "dx") -> dict:
    """Per case: the observed convergence order, the least-squares slope of log(error) against log(dx) over its
    resolution series (one of RESOLUTION_SERIES; and the order between each pair of successive resolutions)."""
    import numpy as np

    orders = {}
    for case in dict.fromkeys(p["case"] for p in points):
        res = sorted((p for p in points if p["case"] == case and p["series"] == series and p["error"]),
                     key=lambda p: -p["flags"]["dx"])
        if len(res) < 2:
            continue
        dx = np.log([p["flags"]["dx"] for p in res])
        err = np.log([p["error"] for p in res])
        orders[case] = {"dx": [p["flags"]["dx"] for p in res], "error": [p["error"] for p in res],
                        "order": float(np.polyfit(dx, err, 1)[0]),
                        "pairwise": [float((err[i + 1] - err[i]) / (dx[i + 1] - dx[i])) for i in range(len(res) - 1)]}
    return orders


def chart(data: dict, path: str, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, StrMethodFormatter

    points = data["points"]
    cases = list(dict.fromkeys(p["case"] for p in points))
    cols = min(3, len(cases))
    rows = math.ceil(len(cases) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    for ax, case in zip(axes.flat, cases):
        pts = [p for p in points if p["case"] == case]
        for series, style in zip(RESOLUTION_SERIES, ("o-k", "s--C1")):
            res = [p for p in pts if p["series"] == series and p["error"] is not None]
            if res:
                label = "dx, epec" if series == "dx" else f"dx, {series.split('=')[-1]}"
                ax.loglog([p["wall_s"] for p in res], [max(p["error"], 1e-6) for p in res], style, label=label)
                for p in res:
                    ax.annotate(f"{p['flags']['dx'] * 1e3:.3g} mm", (p["wall_s"], max(p["error"], 1e-6)),
                                fontsize=7, textcoords="offset points", xytext=(3, 3))
        for p in pts:
            if p["series"] in RESOLUTION_SERIES:
                continue
            if p.get("invalid"):
                continue
            if p["error"] is None:
                ax.plot([p["wall_s"]], [1.0], "x", ms=9, label=f"{p['series']} (unstable)")
            else:
                ax.loglog([p["wall_s"]], [max(p["error"], 1e-6)], "s", label=p["series"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):  # plain numbers at 1, 2 and 5 of each decade (no overlapping labels)
            axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
            axis.set_major_formatter(StrMethodFormatter("{x:g}"))
            axis.set_minor_formatter(StrMethodFormatter("{x:g}"))
        ax.set_title(case)
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel("relative error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(cases):]:
        ax.axis("off")
    fig.suptitle(title or f"error against wall time, {data.get('device_name', data.get('device', ''))}")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    print(f"chart: {path}")


def _orders(data: dict) -> None:
    """data["orders"] (the "dx" series) and data["orders_by_series"] (every RESOLUTION_SERIES) from its points,
    printed."""
    data["orders_by_series"] = {s: observed_orders(data["points"], s) for s in RESOLUTION_SERIES}
    data["orders"] = data["orders_by_series"]["dx"]
    for series, orders in data["orders_by_series"].items():
        for case, o in orders.items():
            errs = ", ".join(f"{d * 1e3:.4g} mm: {e:.3g}" for d, e in zip(o["dx"], o["error"]))
            print(f"{case:12s} {series:15s} observed order {o['order']:+.2f} ({errs})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    ap.add_argument("--cases", default="", help="comma-separated subset of the preset's cases")
    ap.add_argument("--series", action="append", default=[],
                    help="only this series (dx, cfl=0.5, kernel=wendland_c2, wall_sampling=material,wall_stretch=0, "
                         "...; repeat for more), e.g. to add a switch to an earlier run's JSON (--plot merges)")
    ap.add_argument("--budget", type=float, default=math.inf, help="skip remaining points after this many seconds")
    ap.add_argument("--out", default="", help="JSON of every point (written after each point)")
    ap.add_argument("--chart", default="", help="PNG chart (needs matplotlib)")
    ap.add_argument("--plot", default="", help="only draw the chart from this JSON (comma-separated: merged)")
    args = ap.parse_args(argv)

    if args.plot:
        parts = []
        for name in args.plot.split(","):
            with open(name) as f:
                parts.append(json.load(f))
        data = {**parts[0], "points": [p for d in parts for p in d["points"]]}
        _orders(data)
        if args.out:
            with open(args.out, "w") as f:
                json.dump(data, f, indent=1)
        chart(data, args.chart or args.plot.split(",")[0].replace(".json", ".png"))
        return 0
    import warp as wp

    wp.config.quiet = True
    wp.init()
    preset = PRESETS[args.preset]
    cases = [c for c in args.cases.split(",") if c] or list(preset)
    points = run(preset, args.device, cases, args.budget, args.out, tuple(args.series))
    data = {"device": args.device, "device_name": wp.get_device(args.device).name, "preset": args.preset,
            "points": points}
    _orders(data)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(data, f, indent=1)
    if args.chart:
        chart(data, args.chart)
    return 0


if __name__ == "__main__":
    sys.exit(main())
