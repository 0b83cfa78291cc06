"""`warpgut run`: a meal scene in the moving antrum, with time-sampled USD for playback and HDF5 for numbers
(metrics over time, particle snapshots, a checkpoint that --resume continues from).

One run is a ``MealRun`` of a ``RunConfig`` (the settings that `warpgut run`, `warpgut sweep`, tools and Python
callers share): it checks every input before any compute (the settings, the device, the scene, the output folder,
the files a resume continues), builds or resumes, steps, measures (warpgut.stomach.probes) and records
(warpgut.stomach.recorder) each output. A run never replaces another's files unless told to (``overwrite``); an
output is written whole or not at all as far as a resume is concerned (see the recorder)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import time as _time

import numpy as np

from warpgut.errors import InputError, InstabilityError, OutputError, RunInterrupted
from warpgut.ordering import by_id
from warpgut.stomach.recorder import run_paths, whole_output

CPU_PRESET = {"dx": 2.5e-3, "end_time": 0.05, "output_interval": 0.01}
"""The default scene on a CPU: coarse (beads 5 particles across) and short, to show the pipeline in ~2 minutes."""

RUN_DEFAULTS = {"integrator": "epec", "wall_spacing": 1.0, "wall_layers": 3, "particle_order": "cells"}
"""The settings a run takes where neither the config nor a resume's run gives them (a run written before a setting
existed had its default, but for the particle order: OLD_RUN_DEFAULTS)."""

OLD_RUN_DEFAULTS = {**RUN_DEFAULTS, "particle_order": "added"}
"""What a run written before a setting existed had (its checkpoint does not name the setting): RUN_DEFAULTS, but
the particles in the order they were built."""

PARTICLE_ORDERS = ("cells", "added", "sorted")
"""A run's particle order: "cells", the liquid and the wall's nodes in Morton order (ModelBuilder.sort_particles;
6 % off the step at dx 0.6 mm, docs/performance.md), "added", the order they were built in, or "sorted", "cells"
with the liquid sorted again at every neighbour-list rebuild (SolverWCSPH.sort_liquid), so that the order stays
as the flow mixes the liquid."""

SETTINGS = {"dx": float, "end_time": float, "output_interval": float, "kernel": str, "integrator": str,
            "wall_spacing": float, "wall_layers": int, "particle_order": str,
            "min_gap": float, "neck_gap": float, "density_tolerance": float, "solid_density_tolerance": float,
            "settle": bool, "surface": bool, "fluid_stride": int, "snapshot_every": int, "checkpoint_every": int,
            "graph": bool, "overlap_outputs": bool}
"""The RunConfig fields that a study (warpgut sweep) may set or vary, and their types."""


@dataclasses.dataclass
class RunConfig:
    """The settings of one meal run.

    scene: a path to a USD stage, a MealScene, or None (the elastic-plastic baseline ep_ys100 on the best device,
    with CPU_PRESET on a CPU); out: the output folder, which gets <name>.usd, <name>.h5 and its XDMF sidecar
    <name>.xdmf (ParaView; warpgut.xdmf); device: a Warp device or its name (None: the best present). dx [m], end_time
    [s], output_interval [s]: the scene's unless given. resume: continue from the checkpoint in <out>/<name>.h5 (same
    scene; dx, min_gap, neck_gap, kernel and the output interval default to the run's, and another dx, min_gap, kernel
    or interval is refused), truncating what was written after it; overwrite: replace a run in ``out`` once the new one
    writes its first output. fluid_stride: every n-th fluid particle in the USD (0: none); snapshot_every: a particle
    snapshot every n outputs; checkpoint_every: the checkpoint (and the lists rebuilt with it) every n outputs and at
    the last, which a resume continues from; surface: measure the beads' surface areas and write their meshes; settle:
    damp the start before t = 0 (meal.settle_meal; False starts from the lattice as built); progress: tqdm bars (else a
    ``log`` line each output). min_gap: the narrowest the wall closes [m] (default meal.MIN_GAP spacings; build_meal);
    neck_gap: the same for every ring but the sphincter's (the TAC's neck; default min_gap), the one setting of the wall
    a resume may change, where no ring is then narrower than the old or the new neck_gap (the wall does not move at the
    resume). kernel: the smoothing kernel (ModelBuilder; default meal.KERNEL). density_tolerance: the largest |rho /
    rho0 - 1| of a liquid particle before the run stops as unstable (Simulation.density_tolerance);
    solid_density_tolerance: the same for a bead particle (default meal.SOLID_DENSITY_TOLERANCE). integrator: the step's
    scheme (warpgut.solver.INTEGRATORS; default "epec", the paper's, or a resume's run's; a resume keeps the run's).
    wall_spacing, wall_layers: the antral wall's sampling (build_meal; default 1 and 3, or a resume's run's; a resume
    keeps the run's). particle_order: one of PARTICLE_ORDERS (default "cells", or a resume's run's; a resume keeps the
    run's). graph: each step as one launch of a captured graph (Simulation.graph); None (the default): on a CUDA
    device, where it took the step at dx 1.5 mm from 2.87 to 1.01 ms (docs/performance.md), and not on the CPU, where
    it buys nothing. overlap_outputs: write each output's files (the snapshot's compression, the USD frame) in a
    worker thread while the run steps on to the next (Recorder.write); its measures and the checkpoint stay in line.
    """

    scene: object = None
    out: str = "out"
    device: object = None
    dx: float | None = None
    end_time: float | None = None
    output_interval: float | None = None
    resume: bool = False
    overwrite: bool = False
    fluid_stride: int = 4
    snapshot_every: int = 1
    checkpoint_every: int = 1
    surface: bool = True
    settle: bool = True
    progress: bool = True
    min_gap: float | None = None
    neck_gap: float | None = None
    kernel: str | None = None
    integrator: str | None = None
    wall_spacing: float | None = None
    wall_layers: int | None = None
    particle_order: str | None = None
    density_tolerance: float = 0.1
    solid_density_tolerance: float | None = None
    graph: bool | None = None
    overlap_outputs: bool = True

    def check(self) -> None:
        """InputError naming the first bad setting (before anything is read or built)."""
        from warpgut.builder import check_wall_layers, check_wall_spacing
        from warpgut.model import KERNELS
        from warpgut.solver import INTEGRATORS
        from warpgut.stomach.motility import check_min_gap

        for value, name, flag, unit in ((self.dx, "dx", "--dx", "m"), (self.end_time, "end_time", "--end-time", "s"),
                                        (self.output_interval, "output_interval", "--output-interval", "s")):
            if value is not None:
                _positive(value, name, flag, unit)
        for value, name in ((self.min_gap, "min_gap"), (self.neck_gap, "neck_gap")):
            if value is not None:
                try:
                    check_min_gap(value, name)
                except (InputError, TypeError, ValueError):
                    raise InputError(f"{name} must be a finite diameter >= 0 [m], got {value!r}: give "
                                     f"--{name.replace('_', '-')} in metres (0: as the motility table closes it)"
                                     ) from None
        if self.graph is not None and not isinstance(self.graph, (bool, np.bool_)):
            raise InputError(f"graph must be true or false, got {self.graph!r} (--graph / --no-graph)")
        if not isinstance(self.overlap_outputs, (bool, np.bool_)):
            raise InputError(f"overlap_outputs must be true or false, got {self.overlap_outputs!r} "
                             f"(--overlap-outputs / --no-overlap-outputs)")
        for value, name, lowest in ((self.snapshot_every, "snapshot_every", 1), (self.fluid_stride, "fluid_stride", 0),
                                    (self.checkpoint_every, "checkpoint_every", 1)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest:
                raise InputError(f"{name} must be a whole number >= {lowest}, got {value!r} "
                                 f"(--{name.replace('_', '-')})")
        if self.kernel is not None and self.kernel not in KERNELS:
            raise InputError(f"kernel must be one of {', '.join(KERNELS)}, got {self.kernel!r} (--kernel)")
        if self.particle_order is not None and self.particle_order not in PARTICLE_ORDERS:
            raise InputError(f"particle_order must be one of {', '.join(PARTICLE_ORDERS)}, got "
                             f"{self.particle_order!r} (--particle-order)")
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise InputError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r} "
                             f"(--integrator)")
        for value, name, check in ((self.wall_spacing, "wall_spacing", check_wall_spacing),
                                   (self.wall_layers, "wall_layers", check_wall_layers)):
            if value is not None:
                try:
                    check(value, name)
                except InputError as e:
                    raise InputError(f"{e} (--{name.replace('_', '-')})") from None
        for name, tol in (("density_tolerance", self.density_tolerance),
                          ("solid_density_tolerance", self.solid_density_tolerance)):
            if tol is None:
                continue
            try:
                ok = 0.0 < float(tol) < 1.0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise InputError(f"{name} must lie in (0, 1), got {tol!r}: give --{name.replace('_', '-')} a "
                                 f"fraction such as 0.2")


def _positive(value, name: str, flag: str, unit: str) -> float:
    """A finite positive setting as a float; InputError naming the setting and its flag otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise InputError(f"{name} must be a positive finite number [{unit}], got {value!r}: give {flag} a value "
                         f"such as {'0.002' if unit == 'm' else '0.05'}")
    return v


def _device(device):
    """The Warp device named (None: the best present); InputError naming the devices present for one that is not."""
    import warp as wp

    if device is None:
        return wp.get_preferred_device()
    if isinstance(device, wp.Device):
        return device
    names = [str(d) for d in wp.get_devices()]
    name = str(device)
    if name in names or (name == "cuda" and wp.is_cuda_available()):
        return wp.get_device(name)
    raise InputError(f"device {name!r} is not present on this machine (present: {', '.join(names)}): give "
                     f"--device one of those, or leave it out for the best one")


def _load_scene(scene, dev):
    """(MealScene, the .usda text or None) of a run's scene argument (see run_meal)."""
    from warpgut.stomach.author import paper_scene
    from warpgut.stomach.scene import MealScene, read_scene, with_overrides

    if scene is None:
        scene = paper_scene("ep_ys100")
        return (with_overrides(scene, **CPU_PRESET) if dev.is_cpu else scene), None
    if isinstance(scene, MealScene):
        return scene, None
    path = os.fspath(scene)
    out = read_scene(path)  # InputError for a missing, unreadable or bad scene
    text = None
    if path.endswith(".usda"):
        with open(path, encoding="utf-8", errors="replace") as f:
            text = f.read()  # the scene as authored, kept in the HDF5 attributes
    return out, text


def _prepare_out(out: str, h5_path: str, usd_path: str, *, resume: bool, overwrite: bool) -> list[str]:
    """Refuses an output folder that cannot take this run (InputError): a file, under a file, not writable, holding
    another run of this scene when neither ``resume`` nor ``overwrite`` is given, or lacking the run that ``resume``
    continues. Creates the folder if needed and returns the folders it created (deepest first), which the caller
    removes again if the run stops before writing into them."""
    if resume and overwrite:
        raise InputError("--resume continues the run in the output folder and --overwrite replaces it: give one")
    out_abs = os.path.abspath(out)
    if os.path.exists(out_abs) and not os.path.isdir(out_abs):
        raise InputError(f"output folder {out}: is a file, not a folder: give --out a folder (it is made if missing)")
    missing, p = [], out_abs
    while not os.path.exists(p):
        missing.append(p)
        p = os.path.dirname(p)
    if not os.path.isdir(p):
        raise InputError(f"output folder {out}: {p} is a file, so no folder can be made under it: give --out "
                         f"another folder")
    existing = [f for f in (h5_path, usd_path) if os.path.exists(f)]
    if resume:
        if not os.path.isfile(h5_path):
            raise InputError(f"--resume: no {h5_path} to continue (the run's HDF5 holds its checkpoint): start the run "
                             f"without --resume, or give the --out of the run to continue")
    elif existing and not overwrite:
        raise InputError(f"output folder {out} already holds a run of this scene ({', '.join(existing)}): continue it "
                         f"with --resume, replace it with --overwrite, or give another --out")
    try:
        os.makedirs(out_abs, exist_ok=True)
    except OSError as e:
        raise InputError(f"output folder {out}: cannot be made ({e.strerror}): give --out a folder you can write "
                         f"to") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".warpgut-write-test-", dir=out_abs)
        os.close(fd)
        os.remove(probe)
        for f in existing:
            with open(f, "r+b"):
                pass
    except OSError as e:
        _remove_empty(missing)
        raise InputError(f"output folder {out}: cannot be written ({e.strerror}): give --out a folder you can write "
                         f"to") from None
    return missing


def _remove_empty(folders: list[str]) -> None:
    """Removes the folders a refused or failed run made (deepest first), where they are still empty."""
    for d in folders:
        try:
            os.rmdir(d)
        except OSError:
            break


def _check_gaps(scene, min_gap, neck_gap) -> None:
    """Refuses a --min-gap or --neck-gap the wall cannot honour: on a wall driven by time-sampled points (which have
    no rings to hold open), or one that would stop the wall's motion altogether: a min_gap wider than the sphincter
    at rest (it would never close), a neck_gap wider than the widest antral ring at rest (no contraction wave would
    narrow any ring)."""
    if min_gap is None and neck_gap is None:
        return
    if scene.wall_samples is not None:
        raise InputError(f"scene {scene.name!r}: its wall is driven by time-sampled points, which --min-gap and "
                         f"--neck-gap do not change: leave them out")
    geom = scene.geometry()
    rest = np.array([2.0 * r.rest_radius for r in geom.rings])
    k = int(geom.sphincter_ring)
    antral = np.delete(rest, k)
    for value, name, widest, what in (
            (min_gap, "min_gap", rest[k], "the sphincter at rest ({:.3g} mm across): it would never close"),
            (neck_gap, "neck_gap", antral.max() if antral.size else math.inf,
             "the widest antral ring at rest ({:.3g} mm across): no contraction wave would narrow any ring")):
        if value is not None and float(value) > widest * (1.0 + 1e-12):
            raise InputError(f"{name} {float(value) * 1e3:.4g} mm is wider than {what.format(widest * 1e3)}; give "
                             f"--{name.replace('_', '-')} in metres, at most {widest:.4g}")


def _check_dx_fits(scene, dx: float) -> None:
    """Refuses a dx over half the narrowest ring of the wall at rest (the sphincter's, 10 mm across in the paper's
    antrum): no liquid could pass it, and the lattice would hold a handful of particles."""
    rings = scene.geometry().rings
    if not rings:
        return
    narrowest = min(2.0 * r.rest_radius for r in rings)
    if dx > 0.5 * narrowest:
        raise InputError(f"dx {dx * 1e3:.4g} mm is over half the narrowest passage of the wall at rest "
                         f"({narrowest * 1e3:.3g} mm across): give --dx at most {0.5 * narrowest:.4g} m")


def _check_neck_change(info, t0: float, old: float, new: float, dx: float, h5_path: str) -> None:
    """InputError unless a resume at t0 [s] from neck_gap old to new [m] leaves every ring where it is (no ring
    then narrower than either gap): a wall that jumps at the resume would push or open the liquid at once."""
    mot = info.motility
    if not hasattr(mot, "with_min_gap"):
        raise InputError(f"{h5_path}: neck_gap applies to a wall moved by the motility table; this scene's is not")
    r_old = mot.with_min_gap(info.min_gap, old).ring_radii(t0)
    r_new = mot.with_min_gap(info.min_gap, new).ring_radii(t0)
    k = int(np.argmax(np.abs(r_new - r_old)))
    if abs(r_new[k] - r_old[k]) > 1e-3 * dx:
        raise InputError(
            f"{h5_path}: a neck_gap of {new * 1e3:.3g} mm instead of the run's {old * 1e3:.3g} mm would move the wall "
            f"at the resume (t = {t0:.4g} s): the ring {mot.ring_distance[k] * 1e3:.1f} mm before the pylorus is "
            f"{2 * r_old[k] * 1e3:.3g} mm across and would be {2 * r_new[k] * 1e3:.3g}; resume with the run's "
            f"neck_gap, or change it from a checkpoint where every ring is wider than both")


def _health_text(e: InstabilityError, sim) -> str:
    """What an instability was, in the words of run's flags (Simulation's advice names settings run has no flags
    for): non-finite or escaped particles, the liquid's or a bead's density bound with its worst particle, or a
    time step gone non-positive."""
    rep = e.report or {}
    parts = []
    if rep.get("nonfinite"):
        parts.append(f"{rep['nonfinite']} particles have non-finite position, velocity or density")
    if rep.get("escaped"):
        parts.append(f"{rep['escaped']} particles left the domain")
    for key, where, tol, flag, worst in (
            ("fluid_density_error", "in the liquid", sim.density_tolerance, "--density-tolerance", "worst_fluid"),
            ("solid_density_error", "in a solid", sim.solid_tolerance, "--solid-density-tolerance", "worst_solid")):
        if rep.get(key, 0.0) > tol:
            parts.append(f"density departs {100 * rep[key]:.1f}% from the reference {where} (limit {100 * tol:.3g}%, "
                         f"{flag})" + (f"; {rep[worst]}" if worst in rep else ""))
    if not parts:
        parts.append("the time step (eq 4) became non-positive or non-finite: a density went non-positive or "
                     "non-finite" if "time step" in str(e) else str(e))
    return "; ".join(parts)


class MealRun:
    """One meal run of a RunConfig: ``run()`` builds (or resumes), steps to the end time, measures and records
    every output interval, and returns a summary (scene, device, dx, end time, steps, wall seconds and the part of
    them spent in the outputs, neighbour-list builds, particles, particle-steps/s, output paths, the last metrics
    row; all of this call's, a resumed run's since its checkpoint; and ``run_wall_s``, the stepping and outputs'
    wall seconds of the whole run from t = 0, over every call that ran it: each checkpoint holds the sum up to it,
    so the steps an interrupted call made after its last checkpoint, which the resume makes again, count once).

    Every output interval: the HDF5 metrics row (per bead: centroid, elongation, fragments, volume, surface area,
    average damage, peak plastic strain; flow: peak speed, sphincter and jet speeds, duodenal volume, transpyloric
    flux, fluid mass, leaks through the wall; warpgut.stomach.probes), a particle snapshot every
    ``snapshot_every`` outputs, a USD frame (wall, beads with damage / plastic strain / fragment primvars, centroid
    paths, fluid points), and every ``checkpoint_every`` outputs (and at the last) the checkpoint; the neighbour
    lists are rebuilt at every checkpoint so that a resumed run repeats an uninterrupted one.

    Refused at construction, before any compute, with InputError naming the input and the remedy: a bad setting, a
    device that is not present, a scene that cannot be read, an output folder that is a file or cannot be written,
    a folder that already holds a run of this scene (unless resume or overwrite); and in ``run`` before the build:
    a scene that cannot run at its dx, a resume without a readable checkpoint or USD, or to an end time not after
    its checkpoint. A refused run leaves nothing behind (a folder it made is removed). ``run`` raises
    InstabilityError (phase "settle" for the settle before t = 0) for a run gone unstable, OutputError where the
    outputs cannot be written (disk full: checked before each output, which is then not begun) and RunInterrupted
    for Ctrl-C; in each case the files keep every complete output, and a resume goes on from the last one."""

    def __init__(self, config: RunConfig | None = None, log=print, on_output=None):
        """log: called with each line the run reports; on_output: called as on_output(t [s], step, end_time [s])
        after each output is written (a caller's progress display; warpgut.sweep)."""
        self.config = cfg = config if config is not None else RunConfig()
        self.log = log
        self.on_output = on_output
        cfg.check()
        self.device = _device(cfg.device)
        self.graph = bool(self.device.is_cuda if cfg.graph is None else cfg.graph)
        self.scene, self.scene_text = _load_scene(cfg.scene, self.device)
        self.h5_path, self.usd_path = run_paths(cfg.out, self.scene.name)
        self._made = _prepare_out(cfg.out, self.h5_path, self.usd_path, resume=cfg.resume, overwrite=cfg.overwrite)
        self.ckpt = self.model = self.info = self.sim = self.recorder = self.probes = None

    def run(self) -> dict:
        """The run to its end time (see the class); its summary."""
        try:
            self._prepare()
            self._build()
            if self.ckpt is None:
                self._start()
            else:
                self._resume()
            return self._loop()
        except KeyboardInterrupt as e:
            _remove_empty(self._made)
            if isinstance(e, RunInterrupted):
                raise
            raise RunInterrupted("interrupted before the first output was complete: start the run again (with "
                                 "--overwrite if it wrote files)") from None
        except BaseException:
            _remove_empty(self._made)
            raise

    # --- before the build: the settings a resume keeps, the scene's checks --------------------------------------

    def _prepare(self) -> None:
        """The run's settings (a resume's from its checkpoint) and scene, checked against each other."""
        from warpgut.stomach.meal import KERNEL, SOLID_DENSITY_TOLERANCE
        from warpgut.stomach.scene import check_scene, with_overrides

        cfg = self.config
        dx, interval = cfg.dx, cfg.output_interval
        self.min_gap, self.neck_gap, kernel = cfg.min_gap, cfg.neck_gap, cfg.kernel
        self.usd_resume, self.neck_history = None, []
        if cfg.resume:
            dx, interval, kernel = self._resume_settings()
        self.kernel = KERNEL if kernel is None else kernel
        run = self.ckpt[3] if cfg.resume else RUN_DEFAULTS  # _resume_settings filled in the defaults
        self.integrator = cfg.integrator or run["integrator"]
        self.wall_spacing = float(cfg.wall_spacing or run["wall_spacing"])
        self.wall_layers = int(cfg.wall_layers or run["wall_layers"])
        self.particle_order = cfg.particle_order or run["particle_order"]
        self.scene = scene = with_overrides(self.scene, dx=dx, end_time=cfg.end_time, output_interval=interval)
        self.dx, self.interval, self.end_time = float(scene.dx), float(scene.output_interval), float(scene.end_time)
        if self.ckpt is not None and self.end_time <= self.ckpt[0] + 1e-9:
            raise InputError(f"{self.h5_path}: its checkpoint is at t = {self.ckpt[0]:.6g} s and the end time is "
                             f"{self.end_time:.6g} s: give --end-time after the checkpoint to go on from it")
        self.solid_tolerance = float(SOLID_DENSITY_TOLERANCE if cfg.solid_density_tolerance is None
                                     else cfg.solid_density_tolerance)
        check_scene(scene, dx=self.dx, device=self.device)
        _check_dx_fits(scene, self.dx)
        _check_gaps(scene, cfg.min_gap, cfg.neck_gap)  # as given (a resume fills in the run's)

    def _resume_settings(self) -> tuple:
        """(dx, output interval, kernel) of a resume: the run's where not given, InputError where another is; sets
        the checkpoint, the gaps, the neck-gap history and the reopened USD."""
        from warpgut.output import RunUSD
        from warpgut.stomach.recorder import read_resume

        cfg = self.config
        self.ckpt, run_interval, self.neck_history, run_motility = read_resume(self.h5_path)
        if run_motility is not None and self.scene.wall_samples is None \
                and run_motility != json.loads(json.dumps(self.scene.motility_table().to_dict())):
            raise InputError(f"{self.h5_path}: this run's wall moved by another motility table than the scene's "
                             f"(the run's is in the file's 'scene' attribute; the default table's TAC changed on "
                             f"2026-12-25, the former one is scenes/motility_near_occlusion.json): resume it with "
                             f"a scene of the run's table, or start a new run in another folder")
        interval = cfg.output_interval
        if interval is None:
            interval = run_interval
        elif run_interval is not None and abs(float(interval) - run_interval) > 1e-9 * run_interval:
            raise InputError(f"{self.h5_path}: this run writes an output every {run_interval:g} s; resume it with "
                             f"that interval (leave --output-interval out) or start a new run in another folder")
        extra = self.ckpt[3]
        run_dx = extra.get("dx")
        dx = run_dx if cfg.dx is None and run_dx is not None else cfg.dx
        given = {"dx": dx, "min_gap": cfg.min_gap, "kernel": cfg.kernel, "integrator": cfg.integrator,
                 "wall_spacing": cfg.wall_spacing, "wall_layers": cfg.wall_layers,
                 "particle_order": cfg.particle_order}
        for key, default in OLD_RUN_DEFAULTS.items():  # a run written before the setting existed (_prepare reads them)
            extra.setdefault(key, default)
        for key, value in given.items():
            run_value = extra.get(key)
            if value is None or run_value is None:
                continue
            same = abs(float(value) - float(run_value)) <= 1e-12 * float(run_dx or 1.0) if key in ("dx", "min_gap") \
                else value == run_value
            if not same:
                raise InputError(f"{self.h5_path}: this run has {key} {run_value!r} and the resume asks for {value!r}; "
                                 f"a resume keeps the run's dx, min_gap, kernel, integrator, wall sampling and "
                                 f"particle order: leave "
                                 f"--{key.replace('_', '-')} out, or start a new run in another folder")
        self.min_gap = extra.get("min_gap") if cfg.min_gap is None else cfg.min_gap
        self.neck_gap = extra.get("neck_gap") if cfg.neck_gap is None else cfg.neck_gap
        if os.path.isfile(self.usd_path):
            self.usd_resume = RunUSD.reopen(self.usd_path)  # InputError for a damaged USD, before the HDF5 is touched
        return dx, interval, extra.get("kernel", "cubic") if cfg.kernel is None else cfg.kernel

    # --- the build, the start or the resume ----------------------------------------------------------------------

    def _build(self) -> None:
        """The model (build_meal, with a progress bar of its stages), the Simulation and the recorder."""
        import warpgut as wg
        from warpgut.stomach.meal import BUILD_STAGES, build_meal
        from warpgut.stomach.recorder import Recorder, state_bytes

        self._t_build = _time.perf_counter()
        bar = stage = None
        if self.config.progress:
            from tqdm import tqdm

            bar = tqdm(total=len(BUILD_STAGES), desc="build", leave=False, bar_format="{desc}: {n}/{total}{postfix}")

            def stage(name):
                bar.n = BUILD_STAGES.index(name)
                bar.set_postfix_str(name)
        try:
            self.model, self.info = build_meal(self.scene, dx=self.dx, device=self.device, min_gap=self.min_gap,
                                               neck_gap=self.neck_gap, kernel=self.kernel,
                                               wall_spacing=self.wall_spacing, wall_layers=self.wall_layers,
                                               sort_particles=self.particle_order != "added", stage=stage)
        except KeyboardInterrupt:
            raise RunInterrupted("interrupted while building the model, before any output: nothing was written") \
                from None
        finally:
            if bar is not None:
                bar.close()
        self.sim = wg.Simulation(self.model, density_tolerance=self.config.density_tolerance,
                                 solid_density_tolerance=self.solid_tolerance, integrator=self.integrator,
                                 graph=self.graph)
        self.sim.solver.sort_liquid = self.particle_order == "sorted"
        self.recorder = Recorder(self.config.out, self.scene.name, model=self.model, info=self.info,
                                 scene=self.scene, fluid_stride=self.config.fluid_stride,
                                 snapshot_every=self.config.snapshot_every, state_bytes=state_bytes(self.sim.state),
                                 log=self.log)

    def _attrs(self) -> dict:
        """The HDF5 root attributes of the run."""
        import warp as wp

        import warpgut as wg

        model, scene, info = self.model, self.scene, self.info
        return {"scene_name": scene.name, "version": wg.__version__, "dx": self.dx, "device": str(self.device),
                "device_name": wp.get_device(self.device).name, "output_interval": self.interval,
                "end_time": self.end_time, "particles": model.particle_count,
                "min_gap": info.min_gap, "neck_gap": info.neck_gap, "kernel": self.kernel,
                "integrator": self.integrator, "wall_spacing": self.wall_spacing, "wall_layers": self.wall_layers,
                "particle_order": self.particle_order, "wall_crowding": bool(model.wall_crowding),
                "graph": self.graph,
                "fluid_particles": model.fluid_count, "solid_particles": model.solid_count,
                "wall_particles": model.wall_count, "scene_usda": self.scene_text,
                "scene": json.dumps({"name": scene.name, "fill_level": scene.fill_level, "beads": [
                    {"name": b.name, "center": list(b.center), "diameter": b.diameter, "material": b.material}
                    for b in scene.beads], "motility": scene.motility_table().to_dict()})}

    def _start(self) -> None:
        """A new run: the settle before t = 0 (unless config.settle is off), then the files."""
        self.recorder.room(True, start=True)  # before the settle: a full disk is found before the compute
        if self.config.settle:
            self._settle()
        self.recorder.start(self._attrs())
        self._ready({"t": 0.0, "t_prev": 0.0, "duo": 0.0})

    def _settle(self) -> None:
        """meal.settle_meal, its instability told in run's words (InstabilityError, phase "settle")."""
        from warpgut.stomach.meal import settle_meal, settle_time

        sim, dx = self.sim, self.dx
        t_settle = _time.perf_counter()
        span = settle_time(dx, self.scene.gravity)
        try:
            ts = settle_meal(sim, dx, self.scene.gravity, self.info, progress=self.config.progress)
        except KeyboardInterrupt:
            raise RunInterrupted("interrupted in the settle before t = 0: nothing was written") from None
        except InstabilityError as e:
            tol = ", or a larger --density-tolerance" if (e.report or {}).get("fluid_density_error", 0.0) > \
                sim.density_tolerance else ""
            # step 0: the settle ran its course and its end state fails the run's own bounds (the clock restarted
            # at 0); otherwise it stopped part-way
            when = (": its settled state is outside the run's bounds" if e.step == 0 and sim.steps == 0 else
                    f", {e.time:.3g} s into its {span:.3g} s (step {e.step})")
            raise InstabilityError(
                f"unstable in the settle before t = 0{when}: {_health_text(e, sim)}. Nothing was written: the start "
                f"did not hold at dx = {dx * 1e3:.3g} mm; try another --dx{tol}", e.time, e.step, e.report,
                phase="settle") from e
        self.log(f"warpgut: settled the start over {ts:.3g} s ({_time.perf_counter() - t_settle:.1f} s wall)")

    def _resume(self) -> None:
        """The state and the files of a resume from its checkpoint (InputError for a checkpoint of another build)."""
        from warpgut.stomach.meal import open_to_min_gap

        t0, step0, arrays, extra, ck_frames = self.ckpt
        model, dx = self.model, self.dx
        if extra.get("particles") != model.particle_count:
            raise InputError(f"{self.h5_path}: its checkpoint holds {extra.get('particles')} particles and this scene "
                             f"at dx {dx:g} m builds {model.particle_count}: the checkpoint is of another scene, dx, "
                             f"min_gap or kernel; resume needs the same")
        if "particle_mass" in arrays:  # the masses as the run's start left them (equalize_duodenum)
            model.particle_mass.assign(arrays.pop("particle_mass"))
        history, neck = self.neck_history, self.info.neck_gap
        old_neck = extra.get("neck_gap", self.info.min_gap)
        if abs(old_neck - neck) > 1e-12 * dx:
            _check_neck_change(self.info, t0, old_neck, neck, dx, self.h5_path)
            history = (history or [[0.0, old_neck]]) + [[t0, neck]]
        # the wall at min_gap before restore puts it at t0 and builds the lists on it, as the checkpoint's output did
        open_to_min_gap(self.sim, self.info)
        self.sim.restore(arrays, t0, step0, extra["dt"])
        attrs = {**self._attrs(), "neck_gap_from": json.dumps(history) if history else None}
        self.recorder.reopen(attrs, t0, int(extra["frame"]), ck_frames, self.usd_resume)
        self.log(f"warpgut: resuming {self.scene.name} at t = {t0:.4g} s (step {step0})")
        self._ready(extra["prev"])

    def _ready(self, prev: dict) -> None:
        """The run's wall (no ring closed below min_gap) and probes, once the start or the resume is in place."""
        import warpgut as wg
        from warpgut.stomach.meal import open_to_min_gap
        from warpgut.stomach.probes import MealProbes

        open_to_min_gap(self.sim, self.info)  # built and settled without it
        ids = self.sim.state.particle_id.numpy()
        # fixed from t = 0 (after equalize_duodenum), in id order (a resume assigns them before the order's restore)
        self.masses = by_id(self.model.particle_mass.numpy(), ids).copy()
        self.probes = MealProbes(self.model, self.info, self.dx, surface=self.config.surface, prev=prev, ids=ids)
        m = self.model
        self.log(f"warpgut {wg.__version__}: {self.scene.name} on {self.device}: {m.fluid_count} fluid + "
                 f"{m.solid_count} solid + {m.wall_count} wall particles, dx = {self.dx * 1e3:.2f} mm, dt = "
                 f"{self.sim.dt:.3g} s, to t = {self.scene.end_time} s (built in "
                 f"{_time.perf_counter() - self._t_build:.1f} s)")

    # --- stepping and outputs ------------------------------------------------------------------------------------

    def output(self) -> dict:
        """Measures and records the state now: the metrics row, snapshot and USD frame, then (every
        config.checkpoint_every outputs and at the last) the checkpoint, with fresh neighbour lists here and in any
        run resumed from here; InstabilityError for an unstable state (before it is written) or fluid through the
        wall (after). Returns the metrics row. Its wall time adds to self.output_s."""
        t_out = _time.perf_counter()
        try:
            return self._output()
        finally:
            self.output_s += _time.perf_counter() - t_out

    def _output(self) -> dict:
        sim, rec = self.sim, self.recorder
        sim.check()
        m = self.probes.measure(sim.time, sim.state)
        with whole_output():  # Ctrl-C waits for the output and its checkpoint
            rec.write(m, point_width=self.dx, overlap=self.config.overlap_outputs)
            if (rec.frame - 1) % self.config.checkpoint_every and not self._ended():
                return self._leaks(m)
            sim.solver.update_neighbors(sim.state, force=True)
            rec.checkpoint(m.time, sim.steps, {**_state_arrays(sim.state), "particle_mass": self.masses,
                                               **sim.solver.lagged_rates()},
                           {"dt": sim.dt, "prev": self.probes.prev, "particles": self.model.particle_count,
                            "wall_s": self._wall_prior + _time.perf_counter() - self._wall0,
                            "dx": self.dx, "min_gap": self.info.min_gap, "neck_gap": self.info.neck_gap,
                            "kernel": self.kernel, "integrator": self.integrator,
                            "wall_spacing": self.wall_spacing, "wall_layers": self.wall_layers,
                            "particle_order": self.particle_order})
        return self._leaks(m)

    def _reported(self) -> None:
        """The output just written, to the caller's on_output."""
        if self.on_output is not None:
            self.on_output(self.sim.time, self.sim.steps, self.end_time)

    def _ended(self) -> bool:
        """Whether the run has reached its end time (the loop's end, and the output that always checkpoints)."""
        return self.sim.time >= self.end_time - 1e-9

    def _leaks(self, m) -> dict:
        """The metrics row of the output m just written, or InstabilityError for fluid through the wall."""
        if m.leaks:
            raise InstabilityError(f"{m.leaks} fluid particles went through the wall by t = {m.time:.4g} s "
                                   f"(farthest {m.farthest_leak * 1e3:.2f} mm outside); outputs kept in "
                                   f"{self.config.out}", m.time, self.sim.steps)
        return m.metrics

    def _rates(self) -> tuple:
        """(wall seconds, steps/s, particle-steps/s) of this call's stepping."""
        wall = max(_time.perf_counter() - self._wall0, 1e-9)
        steps = self.sim.steps - self._steps0
        return wall, steps / wall, steps * self.model.particle_count / wall

    def _loop(self) -> dict:
        """Steps to the end time with an output every interval; the summary (see the class)."""
        sim, bar, last, failed = self.sim, None, {}, True
        if self.config.progress:
            from tqdm import tqdm

            bar = tqdm(total=self.end_time, initial=sim.time, unit="s", bar_format=
                       "{l_bar}{bar}| {n:.3f}/{total:.3g} s [{elapsed}<{remaining}{postfix}]")
        self._wall0, self._steps0, self.output_s = _time.perf_counter(), sim.steps, 0.0
        # the whole run's wall seconds before this call: its checkpoint's (0 for one written before they were kept)
        self._wall_prior = float(self.ckpt[3].get("wall_s", 0.0)) if self.ckpt is not None else 0.0
        try:
            if self.ckpt is None:
                last = self.output()
                self._reported()
            while not self._ended():
                t_next = min(self.recorder.frame * self.interval, self.end_time)
                while sim.time < t_next - 1e-9:
                    sim.step()
                    if bar is not None and sim.steps % 50 == 0:
                        bar.n = min(sim.time, bar.total)
                        bar.set_postfix_str(f"dt {sim.dt:.2g} s, {self._rates()[2]:.3g} particle-steps/s")
                last = self.output()
                self._reported()
                if bar is None:  # a line an output instead of the bar (logs of unattended runs show how far they got)
                    wall, steps_s, psteps_s = self._rates()
                    self.log(f"warpgut: t = {sim.time:.4f} s, step {sim.steps}, {steps_s:.4g} steps/s "
                             f"({psteps_s:.3g} particle-steps/s), {wall:.1f} s wall ({self.output_s:.1f} s of it in "
                             f"outputs), {sim.solver.rebuilds} neighbour-list builds")
            failed = False
        except KeyboardInterrupt:
            hint = ": continue with --resume" if math.isfinite(self.recorder.t_ckpt) else ""
            raise RunInterrupted(f"interrupted at t = {sim.time:.6g} s (step {sim.steps}); {self._kept()}{hint}",
                                 self.recorder.t_ckpt) from None
        except (OutputError, InstabilityError) as e:
            told = self._output_failed(e) if isinstance(e, OutputError) else self._unstable(e)
            if told is e:
                raise
            raise told from e
        finally:
            if bar is not None:
                bar.n = min(sim.time, bar.total)
                bar.close()
            self.recorder.close(failed)
        return self._summary(last)

    def _summary(self, last: dict) -> dict:
        wall, _, psteps_s = self._rates()
        model, steps = self.model, self.sim.steps - self._steps0
        summary = {"scene": self.scene.name, "device": str(self.device), "dx": self.dx, "end_time": self.sim.time,
                   "steps": steps, "wall_s": wall, "run_wall_s": self._wall_prior + wall, "output_s": self.output_s,
                   "neighbor_builds": self.sim.solver.rebuilds, "particles": model.particle_count,
                   "fluid": model.fluid_count,
                   "solid": model.solid_count, "walls": model.wall_count, "particle_steps_per_s": psteps_s,
                   "outputs": self.recorder.paths,
                   "last": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in last.items()}}
        self.log(f"done: {steps} steps in {wall:.1f} s ({psteps_s:.3g} particle-steps/s; {self.output_s:.1f} s of it "
                 f"in outputs); outputs {self.usd_path}, {self.h5_path}")
        return summary

    # --- what a failed run says ----------------------------------------------------------------------------------

    def _kept(self) -> str:
        t = self.recorder.t_ckpt
        return (f"the outputs up to t = {t:.6g} s (the last checkpoint) are kept in {self.config.out}"
                if math.isfinite(t) else f"no output was complete ({self.config.out} holds a partial one)")

    def _go_on(self, flags: str) -> str:
        """How to continue with other flags: from the checkpoint, or from the start."""
        if math.isfinite(self.recorder.t_ckpt):
            return f"go on from its checkpoint with --resume {flags}"
        return f"start again with --overwrite {flags}"

    def _output_failed(self, e: OutputError) -> OutputError:
        if e.path == self.config.out:
            return e  # Recorder.room: the output was not begun, and its message says what is kept
        hint = (": free some space (or make the folder writable) and continue with --resume"
                if math.isfinite(self.recorder.t_ckpt) else
                ": free some space (or make the folder writable) and start again with --overwrite")
        return OutputError(f"{e}; {self._kept()}{hint}", e.path, self.recorder.t_ckpt)

    def _unstable(self, e: InstabilityError) -> InstabilityError:
        """The run's message for an instability in the stepping: what it was, what is kept, what to try."""
        sim, rep = self.sim, e.report or {}
        what = f"simulation unstable at t = {e.time:.6g} s (step {e.step}): {_health_text(e, sim)}"
        refine = f"{self._kept()}: refine --dx (a new run: --overwrite or another --out)"
        if not rep:
            return e if "time step" not in str(e) else \
                InstabilityError(f"{what}; {refine}", e.time, e.step, e.report)  # else: leaks through the wall
        if rep.get("fluid_density_error", 0.0) > sim.density_tolerance:
            # in the stomach the liquid's bound trips where liquid is trapped between walls that close to the
            # narrowest passage (the TAC's neck beside the closed sphincter, docs/results.md, 2026-12-15,
            # commit 1c9bb70)
            return InstabilityError(
                f"{what}. In a meal run this is most often liquid trapped where the wall closes to its narrowest "
                f"passage (a TAC neck beside the closed sphincter): {self._kept()}; "
                f"{self._go_on('--density-tolerance 0.2')} (the excursion is then in the snapshots), or refine --dx",
                e.time, e.step, e.report)
        if rep.get("solid_density_error", 0.0) > sim.solid_tolerance:
            # a bead squeezed in the TAC's neck (the EB baseline at dx 1.5 mm: one particle at 1.26 rho0, 9.49 s)
            return InstabilityError(
                f"{what}. In a meal run this is most often a bead squeezed where the wall closes on it: "
                f"{self._kept()}; {self._go_on('--solid-density-tolerance 0.5')}, or refine --dx", e.time, e.step,
                e.report)
        return InstabilityError(f"{what}; {refine}", e.time, e.step, e.report)


def _state_arrays(state) -> dict:
    return {k: v for k, v in state.numpy().items() if k != "time"}


def run_meal(scene=None, *, log=print, **settings) -> dict:
    """A meal run of ``scene`` with the RunConfig ``settings`` (keywords as its fields), as `warpgut run` makes it:
    ``MealRun(RunConfig(scene, **settings), log).run()``; its summary. See RunConfig and MealRun."""
    return MealRun(RunConfig(scene=scene, **settings), log=log).run()
