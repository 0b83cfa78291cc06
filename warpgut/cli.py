"""Command line: `warpgut validate CASE ...`, `warpgut run`, `warpgut bench`."""

from __future__ import annotations

import argparse
import json
import sys


def _add_case_parsers(sub):
    from warpgut.validate import CASES

    vp = sub.add_parser("validate", help="run a validation case against its analytic reference")
    cases = vp.add_subparsers(dest="case", metavar="CASE", required=True)
    for case in CASES.values():
        cp = cases.add_parser(case.name, help=case.summary, description=case.summary)
        for p in case.params:
            flag = "--" + p.name.replace("_", "-")
            kw = {"default": None, "help": f"{p.help}" + (f" [{p.unit}]" if p.unit else "") + f" (default {p.default})"}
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
    from warpgut.scenes import run_default

    return run_default(out=args.out, device=args.device, dx=args.dx, end_time=args.end_time)


def main(argv: list[str] | None = None) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    parser = argparse.ArgumentParser(prog="warpgut", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_case_parsers(sub)
    rp = sub.add_parser("run", help="run a scene (until the stomach scenes land: the piston tank demo)")
    rp.add_argument("scene", nargs="?", default=None, help="scene (default: the built-in demo)")
    rp.add_argument("--out", default="out", help="output folder")
    rp.add_argument("--device", default=None, help="Warp device (default: best present)")
    rp.add_argument("--dx", type=float, default=None, help="particle spacing [m]")
    rp.add_argument("--end-time", type=float, default=None, help="simulated time [s]")
    args = parser.parse_args(argv)

    from warpgut.errors import InputError, InstabilityError

    try:
        if args.command == "validate":
            return _validate(args)
        if args.command == "run":
            if args.scene is not None:
                raise InputError(f"scene {args.scene!r}: USD scenes are not supported yet; run with no scene")
            return _run(args)
    except InputError as exc:
        print(f"warpgut: error: {exc}", file=sys.stderr)
        return 2
    except InstabilityError as exc:
        print(f"warpgut: unstable: {exc}", file=sys.stderr)
        return 3
    return 1


if __name__ == "__main__":
    sys.exit(main())
