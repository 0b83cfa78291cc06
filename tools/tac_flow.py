"""The TAC's jets that the wall motion alone demands: the section-mean axial speed through each ring of the terminal
antrum (warpgut.stomach.kinematics.antrum_section_flow), beside the paper's jets (REFERENCE §6), as JSON.

    python tools/tac_flow.py                                            # the default motility, dx 0.6 mm
    python tools/tac_flow.py --table scenes/motility_near_occlusion.json --dx 0.0015 --out tac.json
    python tools/tac_flow.py --plot docs/tac_flow.png                   # the speed at the neck over time

No SPH: while the sphincter is closed, the liquid between a ring and the sphincter leaves through that ring as fast
as the wall shrinks its lumen. The run's narrowest neck (meal.MIN_GAP dx, unless --neck-gap) bounds the TAC's
contraction, so the speeds depend on dx only where the TAC would close a ring further. Reports, over the TAC
(--start to --end), the largest retrograde and forward section-mean speeds, when and where, the narrowest section,
the same within the paper's windows (retrograde 10-11 s, forward 11.25-11.75 s) and the TAC's timing
(motility.timing_summary). The paper's figures are the fastest liquid, which in a section exceeds its mean."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

PAPER_MM_S = {"retrograde_10_11s": 70.0, "forward_11.25_11.75s": 25.0}
"""The paper's TAC jets [mm/s] (REFERENCE §6: retrograde up to 70 mm/s at 10-11 s, forward up to 25 mm/s at
11.25-11.75 s)."""


def summarize(motility, *, start: float = 9.0, end: float = 12.5, step: float = 0.025, within: float = 0.03) -> dict:
    """The JSON summary of the module docstring for an AntralMotility (its min_gap / neck_gap applied)."""
    from warpgut.stomach.kinematics import antrum_section_flow
    from warpgut.stomach.motility import timing_summary

    t = np.arange(start, end + 0.5 * step, step)
    f = antrum_section_flow(motility, t, within=within)
    u = f.speed * 1e3  # [mm/s]

    def peak(sign, mask):
        w = np.where(mask[:, None], sign * u, -np.inf)
        i, k = np.unravel_index(int(np.argmax(w)), w.shape)
        return {"mm_s": float(w[i, k]), "t_s": float(t[i]), "ring_distance_mm": float(1e3 * f.distance[k]),
                "area_mm2": float(1e6 * f.area[i, k])}

    every = np.ones(len(t), bool)
    i, k = np.unravel_index(int(np.argmin(f.area)), f.area.shape)
    tac = timing_summary(motility)["tac"]
    return {
        "table": motility.table.name, "min_gap_mm": 1e3 * motility.min_gap, "neck_gap_mm": 1e3 * motility.neck_gap,
        "times_s": [float(start), float(end), float(step)], "within_mm": 1e3 * within,
        "retrograde": peak(1.0, every), "forward": peak(-1.0, every),
        "retrograde_10_11s": peak(1.0, (t >= 10.0) & (t <= 11.0)),
        "forward_11.25_11.75s": peak(-1.0, (t >= 11.25) & (t <= 11.75)),
        "narrowest": {"area_mm2": float(1e6 * f.area[i, k]), "t_s": float(t[i]),
                      "ring_distance_mm": float(1e3 * f.distance[k])},
        "tac": tac[0] if tac else None, "paper_mm_s": PAPER_MM_S,
        "series": {"t_s": t.tolist(), "retrograde_mm_s": u.max(axis=1).tolist(),
                   "forward_mm_s": (-u.min(axis=1)).tolist()},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=None,
                    help="a MotilityTable as JSON (MotilityTable.to_dict); default: the scene's table")
    ap.add_argument("--scene", default="scenes/liquid_only.usda", help="the scene whose antrum moves (its table "
                    "unless --table)")
    ap.add_argument("--dx", type=float, default=6.0e-4, help="particle spacing [m] that sets the run's gaps")
    ap.add_argument("--neck-gap", type=float, default=None, help="narrowest antral ring [m] (default MIN_GAP dx)")
    ap.add_argument("--start", type=float, default=9.0)
    ap.add_argument("--end", type=float, default=12.5)
    ap.add_argument("--step", type=float, default=0.025)
    ap.add_argument("--within", type=float, default=0.03, help="rings this close to the pylorus [m]")
    ap.add_argument("--out", default=None, help="JSON file (default: stdout only)")
    ap.add_argument("--plot", default=None, help="PNG of the fastest retrograde and forward section means over time")
    args = ap.parse_args(argv)

    from warpgut.errors import InputError
    from warpgut.stomach.meal import MIN_GAP
    from warpgut.stomach.motility import AntralMotility, MotilityTable
    from warpgut.stomach.scene import read_scene

    try:
        scene = read_scene(args.scene)
        table = scene.motility_table()
        if args.table:
            with open(args.table) as fh:
                table = MotilityTable.from_dict(json.load(fh))
        gap = MIN_GAP * args.dx
        mot = AntralMotility(scene.geometry(), table, min_gap=gap, neck_gap=args.neck_gap)
    except (InputError, OSError, ValueError) as e:
        print(f"tac_flow: {e}", file=sys.stderr)
        return 2
    out = summarize(mot, start=args.start, end=args.end, step=args.step, within=args.within)
    out.update(scene=args.scene, dx_m=args.dx)
    brief = {k: v for k, v in out.items() if k != "series"}
    print(json.dumps(brief, indent=1))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        s = out["series"]
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(s["t_s"], s["retrograde_mm_s"], label="retrograde, fastest section mean")
        ax.plot(s["t_s"], s["forward_mm_s"], label="forward, fastest section mean")
        ax.axhline(PAPER_MM_S["retrograde_10_11s"], ls="--", c="C0", lw=0.8, label="paper: retrograde jet")
        ax.axhline(PAPER_MM_S["forward_11.25_11.75s"], ls="--", c="C1", lw=0.8, label="paper: forward jet")
        ax.set(xlabel="t [s]", ylabel="speed [mm/s]", title=f"{table.name}: terminal {1e3 * args.within:g} mm, "
               f"dx {1e3 * args.dx:g} mm")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
