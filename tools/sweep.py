"""Run one validation case over a grid of flag values and print a table (and JSON) of its errors and cost.

    python tools/sweep.py plate --set device=cuda:0 --grid dx=0.0025,0.00125 --grid length=0.2,0.3 --out sweep.json

Each grid point is one `warpgut validate` run (same JSON contract); the table lists the flags that vary, every
error the case reports, passed, and the wall time. --pair-with scales one flag with another per point
(e.g. --pair dx:thickness/16 sets dx = thickness / 16)."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time


def main(argv=None) -> int:
    from warpgut.sweep import setting_value as _value
    from warpgut.validate import CASES, run_case

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=sorted(CASES))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a flag for every run")
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2", help="a flag to vary")
    ap.add_argument("--pair", action="append", default=[], metavar="KEY:OTHER/N",
                    help="set KEY = OTHER / N at each point (e.g. dx:thickness/16)")
    ap.add_argument("--out", default="", help="write the list of results as JSON here")
    args = ap.parse_args(argv)

    fixed = {k.replace("-", "_"): _value(v) for k, v in (s.split("=", 1) for s in args.set)}
    grid = [(k.replace("-", "_"), [_value(x) for x in v.split(",")]) for k, v in (g.split("=", 1) for g in args.grid)]
    pairs = []
    for spec in args.pair:
        key, rhs = spec.split(":", 1)
        other, div = rhs.split("/", 1)
        pairs.append((key.replace("-", "_"), other.replace("-", "_"), float(div)))
    defaults = CASES[args.case].resolve({k: v for k, v in fixed.items()})
    results = []
    for combo in itertools.product(*[vals for _, vals in grid]) if grid else [()]:
        flags = {**fixed, **{k: v for (k, _), v in zip(grid, combo)}}
        for key, other, div in pairs:
            flags[key] = flags.get(other, defaults[other]) / div
        t0 = time.perf_counter()
        res = run_case(args.case, flags)
        res["sweep_flags"] = flags
        res["sweep_wall_s"] = time.perf_counter() - t0
        results.append(res)
        errs = " ".join(f"{k}={v:.4g}" for k, v in res.get("error", {}).items() if isinstance(v, (int, float)))
        shown = {k: flags[k] for k, _ in grid} | {k: flags[k] for k, _, _ in pairs}
        print(f"{shown}  {errs}  passed={res.get('passed')}  wall={res['sweep_wall_s']:.1f}s", flush=True)
        if args.out:  # after each point, so that a cut-off sweep keeps what it ran
            with open(args.out, "w") as f:
                json.dump(results, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
