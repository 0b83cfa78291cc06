"""Command line: `warpgut run [SCENE]`, `warpgut author OUT ...`, `warpgut plot OUTDIR`, `warpgut xdmf RUN.h5 ...`,
`warpgut validate CASE ...`.

Exit codes: 0 done (a validation case passed); 1 a bug in warpgut (the traceback is printed); 2 bad input, refused
before any compute, or an output that could not be written (disk full, permissions); 3 the run went unstable;
4 a validation case ran and failed its tolerance; 130 interrupted (Ctrl-C). Every outcome but 0 prints one line
``warpgut: error: ...`` (``warpgut: unstable: ...``, ``warpgut: interrupted: ...``) on stderr that names the input
and the remedy; with ``--json`` stdout gets one JSON object with ``status`` and ``message`` for every outcome.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys

EXIT_OK, EXIT_BUG, EXIT_INPUT, EXIT_UNSTABLE, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
"""The exit codes (module docstring)."""

_NUMBER = re.compile(r"^-(\d+\.?\d*([eE][-+]?\d+)?|\.\d+([eE][-+]?\d+)?|inf|infinity|nan)(,.*)?$", re.IGNORECASE)
"""A command-line word that is a negative number (or a comma list starting with one), not an option: argparse's
own pattern misses scientific notation (-4e-3), -inf and -0.01,0,-0.05."""


class _UsageError(Exception):
    """A command line argparse cannot parse (reported as bad input, exit 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with negative numbers in any notation taken as values, and its errors raised as _UsageError (one
    line, JSON with --json) instead of its usage text and exit."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NUMBER

    def error(self, message):
        raise _UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def _number_list(text: str, count: int | None, what: str) -> list[float]:
    """Comma-separated numbers (exactly ``count`` of them, if given); InputError naming ``what`` otherwise."""
    from warpgut.errors import InputError

    try:
        values = [float(c) for c in text.split(",")]
    except ValueError:
        values = None
    if values is None or (count is not None and len(values) != count) or not all(math.isfinite(v) for v in values):
        need = f"{count} comma-separated numbers" if count else "comma-separated numbers"
        raise InputError(f"{what} {text!r}: needs {need}" + (" x,y,z [m], e.g. 0.05,0,-0.06" if count == 3 else ""))
    return values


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
    passed = bool(res["passed"])
    if args.json:
        print(json.dumps({"status": "ok" if passed else "failed",
                          "message": f"{res['case']}: {'PASSED' if passed else 'FAILED'}", **res}))
    else:
        print(f"{res['case']}: {'PASSED' if passed else 'FAILED'}")
        for key in ("error", "tolerance"):
            print(f"  {key}: {json.dumps(res[key])}")
        print(f"  wall time {res['wall_seconds']:.1f} s, {res.get('steps', '?')} steps, {res.get('particles', '?')} particles")
    return EXIT_OK if passed else EXIT_FAILED


def _run(args) -> int:
    from warpgut.stomach import run

    config = run.RunConfig(scene=args.scene, out=args.out, device=args.device, dx=args.dx, end_time=args.end_time,
                           output_interval=args.output_interval, resume=args.resume, overwrite=args.overwrite,
                           fluid_stride=args.fluid_stride, snapshot_every=args.snapshot_every,
                           checkpoint_every=args.checkpoint_every,
                           surface=not args.no_surface, progress=not args.json, min_gap=args.min_gap,
                           neck_gap=args.neck_gap, kernel=args.kernel, integrator=args.integrator,
                           wall_spacing=args.wall_spacing, wall_layers=args.wall_layers,
                           particle_order=args.particle_order, density_tolerance=args.density_tolerance,
                           solid_density_tolerance=args.solid_density_tolerance, graph=args.graph,
                           overlap_outputs=args.overlap_outputs)
    res = run.MealRun(config, log=(lambda *a: print(*a, file=sys.stderr)) if args.json else print).run()
    if args.json:
        print(json.dumps({"status": "ok", "message": f"{res['scene']} ran to t = {res['end_time']:.6g} s; outputs "
                                                     f"{res['outputs']['usd']}, {res['outputs']['hdf5']}", **res}))
    return EXIT_OK


def _author_path(out: str, overwrite: bool) -> str:
    """The scene file `warpgut author` writes, checked before anything is built (InputError naming it)."""
    from warpgut.errors import InputError

    if os.path.isdir(out):
        raise InputError(f"author: {out} is a folder: give the scene file to write, e.g. {os.path.join(out, 'meal.usda')}")
    if os.path.splitext(out)[1] not in (".usda", ".usd", ".usdc"):
        raise InputError(f"author: {out}: a scene file ends in .usda (text), .usd or .usdc")
    parent = os.path.dirname(os.path.abspath(out))
    p = parent
    while not os.path.exists(p):
        p = os.path.dirname(p)
    if not os.path.isdir(p):
        raise InputError(f"author: {out}: {p} is a file, so no folder can be made under it: give another path")
    if os.path.exists(out) and not overwrite:
        raise InputError(f"author: {out} exists: give another file name, or --overwrite to replace it")
    return out


def _author(args) -> int:
    from warpgut.errors import InputError
    from warpgut.stomach.author import author_scene, paper_scene
    from warpgut.stomach.scene import write_scene

    out = _author_path(args.out, args.overwrite)
    settings = {k: v for k, v in (("dx", args.dx), ("end_time", args.end_time),
                                  ("output_interval", args.output_interval)) if v is not None}
    name = args.name or os.path.splitext(os.path.basename(out))[0]
    motility = {}
    if args.motility:
        try:
            with open(args.motility) as f:
                motility = json.load(f)
        except OSError as e:
            raise InputError(f"--motility {args.motility}: cannot be read ({e.strerror})") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"--motility {args.motility}: not valid JSON ({e})") from None
        if not isinstance(motility, dict):
            raise InputError(f"--motility {args.motility}: must hold a JSON object of MotilityTable keys")
    if args.paper:
        scene = paper_scene(args.paper, **settings)
        scene.name = name
        if motility:
            scene.motility = motility
        from warpgut.stomach.scene import check_scene

        check_scene(scene)
    else:
        material = {"kind": args.kind}
        for key in ("yield_stress", "hardening", "threshold_strain", "weibull_modulus", "flaw_density", "crack_speed",
                    "bulk_modulus", "poisson_ratio", "density_solid", "tensile_correction"):
            val = getattr(args, key)
            if val is not None:
                material["density" if key == "density_solid" else key] = val
        positions = None
        if args.position:
            positions = [_number_list(p, 3, "--position") for p in args.position]
        scene = author_scene(name, beads=args.beads, diameter=args.diameter, material=material,
                             placement="explicit" if positions else args.placement, positions=positions,
                             seed=args.seed, fluid_volume=args.fluid_volume, fill_level=args.fill_level,
                             viscosity=args.viscosity, friction=args.friction, restitution=args.restitution,
                             motility=motility, **settings)
    try:
        path = write_scene(scene, out)
    except (OSError, RuntimeError) as e:  # pxr's Tf.ErrorException is a RuntimeError
        from warpgut.errors import OutputError

        raise OutputError(f"author: {out}: cannot be written ({str(e).strip().splitlines()[0] if str(e).strip() else e})",
                          out) from e
    print(f"wrote {path}: {len(scene.beads)} beads, fill level z = {scene.fill_level * 1e3:.1f} mm")
    return EXIT_OK


def _plot(args) -> int:
    from warpgut.errors import InputError
    from warpgut.plot import plot_run

    if not os.path.isdir(args.outdir):
        raise InputError(f"plot: {args.outdir} is not a folder: give the output folder of a run (--out of warpgut run)")
    times = _number_list(args.times, None, "--times") if args.times else None
    for p in plot_run(args.outdir, times=times, dest=args.dest):
        print(p)
    return EXIT_OK


def _xdmf(args) -> int:
    from warpgut.xdmf import write_xdmf

    for h5 in args.h5:
        print(write_xdmf(h5))
    return EXIT_OK


def _sweep(args) -> int:
    from warpgut.errors import InputError
    from warpgut.sweep import read_study, run_study, setting_value

    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InputError("sweep needs Dask distributed: pip install 'warpgut[sweep]' (or dask[distributed])") from None
    study = read_study(args.study)
    for item in args.set or []:  # --set KEY=VALUE over the study's [settings]
        key, sep, text = item.partition("=")
        if not sep:
            raise InputError(f"--set {item!r}: give KEY=VALUE (e.g. --set dx=0.004)")
        study.settings[key.strip()] = setting_value(text.strip())
    study = read_study(args.study, settings=study.settings)
    out = args.out or os.path.splitext(args.study)[0] + "_runs"
    if args.plot:  # the table of a study run before: a measure against a parameter, no run
        from warpgut.sweep import plot_study

        print(plot_study(out, args.plot, args.against))
        return EXIT_OK
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    if args.status_every <= 0:
        raise InputError(f"--status-every must be positive, got {args.status_every}")
    summaries = run_study(study, out, scheduler=args.scheduler, workers=args.workers, log=log,
                          status_every=args.status_every)
    unstable = [s for s in summaries if s["status"] != "done"]
    if args.json:
        print(json.dumps({"status": "ok" if not unstable else "unstable", "study": study.name, "out": out,
                          "runs": len(summaries), "unstable": [s["name"] for s in unstable],
                          "table": os.path.join(out, "study.csv")}))
    else:
        print(f"done: {len(summaries) - len(unstable)} of {len(summaries)} runs; table {os.path.join(out, 'study.csv')}"
              + (f"; unstable: {', '.join(s['name'] for s in unstable)}" if unstable else ""))
    return EXIT_UNSTABLE if unstable else EXIT_OK


def _add_run_parser(sub):
    """Adds `warpgut run [SCENE]` and its options (the RunConfig settings) to the subparsers ``sub``."""
    from warpgut.model import KERNELS
    from warpgut.solver import INTEGRATORS
    from warpgut.stomach.run import PARTICLE_ORDERS

    rp = sub.add_parser("run", help="run a meal scene in the moving antrum (default: the elastic-plastic baseline)")
    rp.add_argument("scene", nargs="?", default=None,
                    help="USD scene (default: ep_ys100 on the best device; a short coarse preset on CPU)")
    rp.add_argument("--out", default="out", help="output folder (<scene>.usd, <scene>.h5)")
    rp.add_argument("--device", default=None, help="Warp device (default: best present)")
    rp.add_argument("--dx", type=float, default=None, help="particle spacing [m] (default: the scene's; a resume's: "
                                                           "the run's)")
    rp.add_argument("--end-time", type=float, default=None, help="simulated time [s] (default: the scene's)")
    rp.add_argument("--output-interval", type=float, default=None, help="time between outputs [s]")
    rp.add_argument("--resume", action="store_true", help="continue from the checkpoint in the output folder")
    rp.add_argument("--overwrite", action="store_true",
                    help="replace a run of this scene in the output folder (refused without this or --resume)")
    rp.add_argument("--min-gap", type=float, default=None,
                    help="narrowest the wall closes [m], a diameter (default: 1.5 dx, meal.MIN_GAP; 0: fully)")
    rp.add_argument("--neck-gap", type=float, default=None,
                    help="narrowest every ring but the sphincter's closes [m] (the TAC's neck; default: --min-gap); "
                         "--resume may change it where the wall is then wider than the old and new gap")
    rp.add_argument("--density-tolerance", type=float, default=0.1,
                    help="largest |rho/rho0 - 1| of a liquid particle before the run stops as unstable (default 0.1)")
    rp.add_argument("--solid-density-tolerance", type=float, default=None,
                    help="the same for a bead particle (default 0.25, meal.SOLID_DENSITY_TOLERANCE)")
    rp.add_argument("--kernel", default=None, choices=KERNELS,
                    help="smoothing kernel (default: cubic_tc, the cubic spline with the Thomas-Couchman gradient)")
    rp.add_argument("--integrator", default=None, choices=INTEGRATORS,
                    help="the step's scheme: epec, the paper's two rate evaluations a step (default), or pec, one "
                         "(about half the cost; docs/model.md); a resume keeps the run's")
    rp.add_argument("--wall-spacing", type=float, default=None,
                    help="the wall mesh's longest refined edge in dx, 1 to 2 (default 1: nodes ~0.5 dx apart; 2: ~dx "
                         "apart, ~4 times fewer wall particles, but it leaks at dx 0.6 mm and in a TAC at 2.5 mm; 1.5 "
                         "starts at 0.6 mm; docs/performance.md); a resume keeps the run's")
    rp.add_argument("--wall-layers", type=int, default=None,
                    help="wall particle layers behind the surface, 1 to 4 (default 3); a resume keeps the run's")
    rp.add_argument("--particle-order", default=None, choices=PARTICLE_ORDERS,
                    help="cells: the liquid and the wall's nodes in Morton order, neighbours near in memory (default; "
                         "6 %% off the step at dx 0.6 mm); added: as built; sorted: cells, and the liquid sorted "
                         "again at every neighbour-list rebuild; a resume keeps the run's")
    rp.add_argument("--graph", action=argparse.BooleanOptionalAction, default=None,
                    help="each step's work after the neighbour lists as one launch of a captured graph "
                         "(docs/model.md, 'The step as a graph'; default: on a GPU, not on the CPU)")
    rp.add_argument("--overlap-outputs", action=argparse.BooleanOptionalAction, default=True,
                    help="write each output's files in a worker thread while the run steps on (default: on)")
    rp.add_argument("--fluid-stride", type=int, default=4, help="every n-th fluid particle in the USD (0: none)")
    rp.add_argument("--snapshot-every", type=int, default=1, help="outputs between HDF5 particle snapshots")
    rp.add_argument("--checkpoint-every", type=int, default=1,
                    help="outputs between checkpoints, which a resume continues from (and at the last output)")
    rp.add_argument("--no-surface", action="store_true", help="skip the bead surface areas (marching cubes)")
    rp.add_argument("--json", action="store_true", help="print the run summary (or the error) as JSON")


def _add_author_parser(sub):
    """Adds `warpgut author OUT` and its options (the scene, its beads' material and the run settings it keeps)
    to the subparsers ``sub``."""
    ap = sub.add_parser("author", help="write a meal scene (USD) from arguments, checked")
    ap.add_argument("out", help="scene file to write (.usda or .usd)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing scene file")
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


def _add_plot_parser(sub):
    """Adds `warpgut plot OUTDIR` and its options to the subparsers ``sub``."""
    pp = sub.add_parser("plot", help="paper-style PNG pictures of a run's HDF5 output")
    pp.add_argument("outdir", help="the run's output folder")
    pp.add_argument("--times", default=None, help="comma-separated snapshot times [s] for shapes and velocity slices")
    pp.add_argument("--dest", default=None, help="folder for the PNGs (default OUTDIR/plots)")


def _add_xdmf_parser(sub):
    """Adds `warpgut xdmf RUN.h5 ...` to the subparsers ``sub``."""
    xp = sub.add_parser("xdmf", help="write the XDMF files (ParaView) beside a run's HDF5 again (a run writes them "
                                     "itself; docs/outputs.md)")
    xp.add_argument("h5", nargs="+", help="the run's HDF5 file(s): RUN.h5 gets RUN.xdmf (XDMF 3) and RUN.xdmf2 "
                                          "(XDMF 2) beside it")


def _add_sweep_parser(sub):
    """Adds `warpgut sweep STUDY` and its options to the subparsers ``sub``."""
    sp = sub.add_parser("sweep", help="run a study of many meals (a TOML study file) on Dask distributed "
                                      "(docs/sweeps.md)")
    sp.add_argument("study", help="the study file (TOML: [study] scenes, [settings], [grid] and/or [[runs]])")
    sp.add_argument("--out", default=None, help="the study's folder, a subfolder a run (default: STUDY_runs beside "
                                                "the study file); a study run again finishes only what is unfinished")
    sp.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a LocalCluster)")
    sp.add_argument("--workers", type=int, default=None,
                    help="LocalCluster worker processes (default: one per GPU present, else one per CPU core)")
    sp.add_argument("--plot", default=None, metavar="MEASURE",
                    help="draw a final measure of the study's table (e.g. beads/bead1/peak_plastic_strain) against a "
                         "parameter into OUT/MEASURE.png, running nothing")
    sp.add_argument("--against", default=None, help="with --plot: the parameter on the x axis (default: the first "
                                                    "that varies)")
    sp.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                    help="a run setting over the study file's [settings] (repeat), e.g. --set dx=0.004")
    sp.add_argument("--status-every", type=float, default=60.0, metavar="SECONDS",
                    help="seconds between the study's progress lines (simulated seconds done, the runs ended and "
                         "under way) where stderr is not a terminal, which shows a bar instead (default 60)")
    sp.add_argument("--json", action="store_true", help="print the outcome as JSON")


def _parser():
    from warpgut import __version__

    parser = _Parser(prog="warpgut", description=__doc__.split("\n\n")[0],
                     epilog="exit codes: 0 done, 1 a bug, 2 bad input or an output that cannot be written, "
                            "3 unstable, 4 a validation case failed, 130 interrupted")
    parser.add_argument("--version", action="version", version=f"warpgut {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_case_parsers(sub)
    _add_run_parser(sub)
    _add_author_parser(sub)
    _add_plot_parser(sub)
    _add_xdmf_parser(sub)
    _add_sweep_parser(sub)
    return parser


def _report(status: str, message: str, code: int, as_json: bool, prefix: str = "error", **extra) -> int:
    """Prints the one line of an outcome that is not 'ok' on stderr (and its JSON object on stdout); returns code."""
    print(f"warpgut: {prefix}: {message}", file=sys.stderr)
    if as_json:
        print(json.dumps({"status": status, "message": message, "exit_code": code, **extra}, default=str))
    return code


def main(argv: list[str] | None = None) -> int:
    """The `warpgut` command; returns its exit code (module docstring)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    as_json = "--json" in argv
    try:
        return _main(argv, as_json)
    except KeyboardInterrupt:  # in the imports or the parser, before a command began
        return _report("interrupted", "interrupted before anything was done", EXIT_INTERRUPTED, as_json, "interrupted")


def _main(argv: list[str], as_json: bool) -> int:
    import warp as wp

    from warpgut.errors import InputError, InstabilityError, OutputError, RunInterrupted

    wp.config.log_level = wp.LOG_WARNING
    try:
        args = _parser().parse_args(argv)
    except _UsageError as exc:
        return _report("bad_input", str(exc), EXIT_INPUT, as_json)
    try:
        if args.command == "validate":
            return _validate(args)
        if args.command == "run":
            return _run(args)
        if args.command == "author":
            return _author(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "xdmf":
            return _xdmf(args)
        if args.command == "sweep":
            return _sweep(args)
    except InputError as exc:
        return _report("bad_input", str(exc), EXIT_INPUT, as_json)
    except OutputError as exc:
        return _report("write_error", str(exc), EXIT_INPUT, as_json, path=exc.path,
                       time=exc.time if math.isfinite(exc.time) else None)
    except InstabilityError as exc:
        return _report("unstable", str(exc), EXIT_UNSTABLE, as_json, "unstable", phase=exc.phase,
                       time=exc.time if math.isfinite(exc.time) else None, step=exc.step, report=exc.report)
    except RunInterrupted as exc:
        return _report("interrupted", str(exc), EXIT_INTERRUPTED, as_json, "interrupted",
                       time=exc.time if math.isfinite(exc.time) else None)
    except KeyboardInterrupt:
        return _report("interrupted", f"interrupted ({args.command})", EXIT_INTERRUPTED, as_json, "interrupted")
    except OSError as exc:  # a file or folder the command was given, or the disk it writes to
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return _report("write_error" if exc.errno in (28, 30, 13, 122) else "bad_input",
                       f"{where}{exc.strerror or exc}", EXIT_INPUT, as_json)
    except Exception as exc:  # a bug in warpgut: the traceback, then the line
        import traceback

        traceback.print_exc()
        return _report("bug", f"internal error ({type(exc).__name__}: {exc}); this is a bug in warpgut: please report "
                              f"it with the traceback above", EXIT_BUG, as_json)
    return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
