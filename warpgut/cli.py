"""Command line: `warpgut run [SCENE]`, `warpgut author OUT ...`, `warpgut plot OUTDIR`, `warpgut validate CASE ...`."""

from __future__ import annotations

import argparse
import json
import os
import sys


def _add_case_parsers(sub):
    from warpgut.validate import CASES

    vp = sub.add_parser("validate", help="run a validation case against its analytic reference")
    cases = vp.add_subparsers(dest="case", metavar="CASE", required=True)
    for case in CASES.values():
        cp = cases.add_parser(case.name, help=case.summary, description=case.summary)
        for p in case.params:
            flag = "--" + p.name.replace("_", "-")
            help_text = p.help + (f" [{p.unit}]" if p.unit else "") + f" (default {p.default})"
            kw = {"default": None, "help": help_text.replace("%", "%%")}  # argparse formats help with %
            kw["type"] = p.kind
            if p.choices:
                kw["choices"] = p.choices
            cp.add_argument(flag, **kw)
        cp.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _validate(args) -> int:
    from warpgut.validate import CASES, run_case

    case = CASES[args.case]
    overrides = {p.name: getattr(args, p.name) for p in case.params}
    res = run_case(args.case, overrides)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['case']}: {'PASSED' if res['passed'] else 'FAILED'}")
        for key in ("error", "tolerance"):
            print(f"  {key}: {json.dumps(res[key])}")
        print(f"  wall time {res['wall_seconds']:.1f} s, {res.get('steps', '?')} steps, {res.get('particles', '?')} particles")
    return 0 if res["passed"] else 1


def _run(args) -> int:
    from warpgut.stomach.run import run_meal

    res = run_meal(args.scene, out=args.out, device=args.device, dx=args.dx, end_time=args.end_time,
                   output_interval=args.output_interval, resume=args.resume, fluid_stride=args.fluid_stride,
                   snapshot_every=args.snapshot_every, surface=not args.no_surface, progress=not args.json,
                   min_gap=args.min_gap, neck_gap=args.neck_gap, kernel=args.kernel,
                   density_tolerance=args.density_tolerance, solid_density_tolerance=args.solid_density_tolerance,
                   log=(lambda *a: print(*a, file=sys.stderr)) if args.json else print)
    if args.json:
        print(json.dumps(res))
    return 0


def _author(args) -> int:
    from warpgut.stomach.author import author_scene, paper_scene
    from warpgut.stomach.scene import write_scene

    settings = {k: v for k, v in (("dx", args.dx), ("end_time", args.end_time),
                                  ("output_interval", args.output_interval)) if v is not None}
    name = args.name or os.path.splitext(os.path.basename(args.out))[0]
    if args.paper:
        scene = paper_scene(args.paper, **settings)
        scene.name = name
    else:
        material = {"kind": args.kind}
        for key in ("yield_stress", "hardening", "threshold_strain", "weibull_modulus", "flaw_density", "crack_speed",
                    "bulk_modulus", "poisson_ratio", "density_solid", "tensile_correction"):
            val = getattr(args, key)
            if val is not None:
                material["density" if key == "density_solid" else key] = val
        motility = {}
        if args.motility:
            with open(args.motility) as f:
                motility = json.load(f)
        positions = None
        if args.position:
            positions = [[float(c) for c in p.split(",")] for p in args.position]
        scene = author_scene(name, beads=args.beads, diameter=args.diameter, material=material,
                             placement="explicit" if positions else args.placement, positions=positions,
                             seed=args.seed, fluid_volume=args.fluid_volume, fill_level=args.fill_level,
                             viscosity=args.viscosity, friction=args.friction, restitution=args.restitution,
                             motility=motility, **settings)
    path = write_scene(scene, args.out)
    print(f"wrote {path}: {len(scene.beads)} beads, fill level z = {scene.fill_level * 1e3:.1f} mm")
    return 0


def _plot(args) -> int:
    from warpgut.plot import plot_run

    times = [float(t) for t in args.times.split(",")] if args.times else None
    for p in plot_run(args.outdir, times=times, dest=args.dest):
        print(p)
    return 0


def main(argv: list[str] | None = None) -> int:
    import warp as wp

    from warpgut.model import KERNELS

    wp.config.log_level = wp.LOG_WARNING
    parser = argparse.ArgumentParser(prog="warpgut", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_case_parsers(sub)
    rp = sub.add_parser("run", help="run a meal scene in the moving antrum (default: the elastic-plastic baseline)")
    rp.add_argument("scene", nargs="?", default=None,
                    help="USD scene (default: ep_ys100 on the best device; a short coarse preset on CPU)")
    rp.add_argument("--out", default="out", help="output folder (<scene>.usd, <scene>.h5)")
    rp.add_argument("--device", default=None, help="Warp device (default: best present)")
    rp.add_argument("--dx", type=float, default=None, help="particle spacing [m] (default: the scene's)")
    rp.add_argument("--end-time", type=float, default=None, help="simulated time [s] (default: the scene's)")
    rp.add_argument("--output-interval", type=float, default=None, help="time between outputs [s]")
    rp.add_argument("--resume", action="store_true", help="continue from the checkpoint in the output folder")
    rp.add_argument("--min-gap", type=float, default=None,
                    help="narrowest the wall closes [m], a diameter (default: one spacing dx; 0: fully)")
    rp.add_argument("--neck-gap", type=float, default=None,
                    help="narrowest every ring but the sphincter's closes [m] (the TAC's neck; default: --min-gap); "
                         "--resume may change it where the wall is then wider than the old and new gap")
    rp.add_argument("--density-tolerance", type=float, default=0.1,
                    help="largest |rho/rho0 - 1| of a liquid particle before the run stops as unstable (default 0.1)")
    rp.add_argument("--solid-density-tolerance", type=float, default=None,
                    help="the same for a bead particle (default 0.25, meal.SOLID_DENSITY_TOLERANCE)")
    rp.add_argument("--kernel", default=None, choices=KERNELS,
                    help="smoothing kernel (default: cubic_tc, the cubic spline with the Thomas-Couchman gradient)")
    rp.add_argument("--fluid-stride", type=int, default=4, help="every n-th fluid particle in the USD (0: none)")
    rp.add_argument("--snapshot-every", type=int, default=1, help="outputs between HDF5 particle snapshots")
    rp.add_argument("--no-surface", action="store_true", help="skip the bead surface areas (marching cubes)")
    rp.add_argument("--json", action="store_true", help="print the run summary as JSON")

    ap = sub.add_parser("author", help="write a meal scene (USD) from arguments, checked")
    ap.add_argument("out", help="scene file to write (.usda or .usd)")
    ap.add_argument("--name", default=None, help="scene name (default: the file name)")
    ap.add_argument("--paper", default=None, help="one of the paper's sets: liquid_only, ep_ys100, ep_ys250, ep_ys500, "
                                                  "eb_ts0025, eb_ts001, eb_ts005 (other bead flags ignored)")
    ap.add_argument("--beads", type=int, default=6, help="number of beads (0: liquid only)")
    ap.add_argument("--diameter", type=float, default=0.0127, help="bead diameter [m]")
    ap.add_argument("--kind", default="plastic", choices=("elastic", "plastic", "brittle"), help="bead rheology")
    for flag, unit in (("yield-stress", "Pa"), ("hardening", "Pa"), ("threshold-strain", "-"), ("weibull-modulus", "-"),
                       ("flaw-density", "1/m^3"), ("crack-speed", "m/s"), ("bulk-modulus", "Pa"), ("poisson-ratio", "-"),
                       ("density-solid", "kg/m^3"), ("tensile-correction", "-")):
        ap.add_argument("--" + flag, type=float, default=None, help=f"bead material [{unit}] (default Table 1 / design)")
    ap.add_argument("--placement", default="paper", choices=("paper", "random"), help="bead placement")
    ap.add_argument("--position", action="append", default=None, metavar="X,Y,Z",
                    help="explicit bead centre [m] (repeat per bead)")
    ap.add_argument("--seed", type=int, default=0, help="random placement seed")
    ap.add_argument("--fluid-volume", type=float, default=None, help="digesta volume [m^3] (sets the fill level)")
    ap.add_argument("--fill-level", type=float, default=None, help="height z of the free surface [m] (default 0)")
    ap.add_argument("--viscosity", type=float, default=0.2, help="digesta viscosity [Pa s]")
    ap.add_argument("--friction", type=float, default=0.25, help="contact friction [-]")
    ap.add_argument("--restitution", type=float, default=0.6, help="contact restitution [-]")
    ap.add_argument("--motility", default=None, help="JSON file of motility-table overrides (MotilityTable.to_dict keys)")
    ap.add_argument("--dx", type=float, default=None, help="run spacing [m] (default 1e-3)")
    ap.add_argument("--end-time", type=float, default=None, help="run end time [s] (default 12)")
    ap.add_argument("--output-interval", type=float, default=None, help="output interval [s] (default 0.05)")

    pp = sub.add_parser("plot", help="paper-style PNG pictures of a run's HDF5 output")
    pp.add_argument("outdir", help="the run's output folder")
    pp.add_argument("--times", default=None, help="comma-separated snapshot times [s] for shapes and velocity slices")
    pp.add_argument("--dest", default=None, help="folder for the PNGs (default OUTDIR/plots)")
    args = parser.parse_args(argv)

    from warpgut.errors import InputError, InstabilityError

    try:
        if args.command == "validate":
            return _validate(args)
        if args.command == "run":
            return _run(args)
        if args.command == "author":
            return _author(args)
        if args.command == "plot":
            return _plot(args)
    except InputError as exc:
        print(f"warpgut: error: {exc}", file=sys.stderr)
        return 2
    except InstabilityError as exc:
        print(f"warpgut: unstable: {exc}", file=sys.stderr)
        return 3
    return 1


if __name__ == "__main__":
    sys.exit(main())
