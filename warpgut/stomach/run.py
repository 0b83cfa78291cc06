"""`warpgut run`: a meal scene in the moving antrum, with time-sampled USD for playback and HDF5 for numbers
(metrics over time, particle snapshots, a checkpoint that --resume continues from).

Every input is checked before any compute (the settings, the device, the scene, the output folder, the files a
resume continues), and a run never replaces another's files unless told to (``overwrite``). An output is written
whole or not at all as far as a resume is concerned: Ctrl-C waits for the output being written, a disk that lacks
the room for the next output stops the run before it is begun, and a write that fails anyway leaves the files as
the last complete output left them (warpgut.output)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import tempfile
import threading
import time as _time

import numpy as np

from warpgut.errors import InputError, InstabilityError, OutputError, RunInterrupted

CPU_PRESET = {"dx": 2.5e-3, "end_time": 0.05, "output_interval": 0.01}
"""The default scene on a CPU: coarse (beads 5 particles across) and short, to show the pipeline in ~2 minutes."""

LEAK_TOLERANCE = 0.5
"""A fluid particle farther than this many dx outside the moving wall surface has gone through it."""


def _flow_metrics(model, info, x, v, dx, prev):
    """Peak speed, sphincter speeds (mean and largest axial velocity in the throat, + toward the duodenum) and
    volume flux, terminal-antrum jet speeds, duodenal volume and transpyloric flux [SI]."""
    nf = model.fluid_count
    xf, vf = x[:nf], v[:nf]
    speed = np.linalg.norm(vf, axis=1)
    rel = xf - info.pylorus_point
    along = rel @ info.pylorus_tangent
    radial = np.linalg.norm(rel - along[:, None] * info.pylorus_tangent, axis=1)
    vt = vf @ info.pylorus_tangent
    vol = dx**3  # fluid particle volume at rho0
    duo = float(np.count_nonzero(along > 0.0)) * vol
    throat = (np.abs(along) < 1.5 * dx) & (radial < info.geometry.rings[-1].rest_radius)
    terminal = (along < 0.0) & (along > -0.030) & (radial < 0.02)
    out = {
        "flow/peak_speed": float(speed.max()) if nf else 0.0,
        "flow/duodenal_volume": duo,
        "flow/sphincter_speed": float(vt[throat].mean()) if np.any(throat) else 0.0,
        # volume rate through the pylorus section: the throat slab's volume flux over its length 3 dx
        "flow/sphincter_flux": float(vt[throat].sum()) * vol / (3.0 * dx),
        "flow/sphincter_peak_speed": float(vt[throat][np.argmax(np.abs(vt[throat]))]) if np.any(throat) else 0.0,
        "flow/peak_retrograde_speed": float(max(0.0, -vt[terminal].min())) if np.any(terminal) else 0.0,
        "flow/peak_forward_speed": float(max(0.0, vt[terminal].max())) if np.any(terminal) else 0.0,
        # the table's opening, held at min_gap or wider as the run's wall is (AntralMotility.min_gap)
        "flow/sphincter_diameter": (max(float(info.motility.sphincter_diameter(prev["t"])), info.min_gap)
                                    if hasattr(info.motility, "sphincter_diameter") else math.nan),
    }
    out["flow/transpyloric_flux"] = (duo - prev["duo"]) / (prev["t"] - prev["t_prev"]) if prev["t"] > prev["t_prev"] else 0.0
    return out


class _LeakMeter:
    """Fluid particles outside the moving wall (wp.Mesh of the wall at the output time, signed distance)."""

    def __init__(self, model, info):
        import warp as wp

        from warpgut.walls import warp_mesh

        self.wp = wp
        self.info = info
        self.dev = model.device
        self.nf = model.fluid_count
        self.mesh, _ = warp_mesh(info.geometry.mesh.vertices, info.geometry.mesh.faces, self.dev)
        self.d = wp.zeros(self.nf, dtype=float, device=self.dev)

    def __call__(self, t, particle_x, dx):
        from warpgut.kernels import geometry as gk

        wp = self.wp
        self.mesh.points.assign(np.asarray(self.info.motility.node_positions(t), np.float32))
        self.mesh.refit()
        if self.nf == 0:
            return 0, 0.0
        wp.launch(gk.mesh_signed_distance, dim=self.nf, inputs=[self.mesh.id, particle_x[: self.nf], 0.05],
                  outputs=[self.d], device=self.dev)
        d = self.d.numpy()
        return int(np.count_nonzero(d > LEAK_TOLERANCE * dx)), float(d.max())


def _state_arrays(state) -> dict:
    return {k: v for k, v in state.numpy().items() if k != "time"}


def _usd_looks(scene) -> dict:
    """RunUSD's look arguments from a scene: the beads' colours, the colour field of their points (damage for a
    brittle bead, plastic strain otherwise) and the stomach's opacity."""
    kinds = {b.name: scene.materials[b.material].kind for b in scene.beads}
    return {"bead_colours": {b.name: b.color for b in scene.beads if b.color is not None},
            "bead_fields": {n: "damage" if k == "brittle" else "plasticStrain" for n, k in kinds.items()},
            "wall_opacity": scene.wall_opacity}


def _or_nan(value) -> float:
    """A metric that analysis.bead_metrics may leave None (nothing to measure) as NaN."""
    return math.nan if value is None else float(value)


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


def _check_settings(dx, end_time, output_interval, min_gap, neck_gap, fluid_stride, snapshot_every, kernel,
                    density_tolerance, solid_density_tolerance) -> None:
    """The run's own settings, before anything is read or built (InputError naming the first bad one)."""
    from warpgut.model import KERNELS
    from warpgut.stomach.motility import check_min_gap

    for value, name, flag, unit in ((dx, "dx", "--dx", "m"), (end_time, "end_time", "--end-time", "s"),
                                    (output_interval, "output_interval", "--output-interval", "s")):
        if value is not None:
            _positive(value, name, flag, unit)
    for value, name in ((min_gap, "min_gap"), (neck_gap, "neck_gap")):
        if value is not None:
            try:
                check_min_gap(value, name)
            except (InputError, TypeError, ValueError):
                raise InputError(f"{name} must be a finite diameter >= 0 [m], got {value!r}: give "
                                 f"--{name.replace('_', '-')} in metres (0: as the motility table closes it)") from None
    for value, name, lowest in ((snapshot_every, "snapshot_every", 1), (fluid_stride, "fluid_stride", 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest:
            raise InputError(f"{name} must be a whole number >= {lowest}, got {value!r} "
                             f"(--{name.replace('_', '-')})")
    if kernel is not None and kernel not in KERNELS:
        raise InputError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r} (--kernel)")
    for name, tol in (("density_tolerance", density_tolerance), ("solid_density_tolerance", solid_density_tolerance)):
        if tol is None:
            continue
        try:
            ok = 0.0 < float(tol) < 1.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"{name} must lie in (0, 1), got {tol!r}: give --{name.replace('_', '-')} a fraction "
                             f"such as 0.2")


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


@contextlib.contextmanager
def _whole_output():
    """Holds Ctrl-C (SIGINT) back while an output is written, then raises KeyboardInterrupt after it: the files then
    end with a complete output and its checkpoint. Outside the main thread (where no signal arrives) a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)
    if old is None:  # a handler installed outside Python: leave it alone
        yield
        return
    hit = []
    signal.signal(signal.SIGINT, lambda signum, frame: hit.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if hit:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _writing(path: str):
    """Turns the errors of a write to ``path`` (OSError, h5py's and pxr's RuntimeErrors) into OutputError."""
    try:
        yield
    except (OutputError, InstabilityError, InputError):
        raise
    except (OSError, RuntimeError) as e:
        from warpgut.output import _first_line

        raise OutputError(f"{path}: writing the output failed ({_first_line(e)})", path) from e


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


def run_meal(scene=None, *, out: str = "out", device=None, dx: float | None = None, end_time: float | None = None,
             output_interval: float | None = None, resume: bool = False, overwrite: bool = False,
             fluid_stride: int = 4, snapshot_every: int = 1, surface: bool = True, settle: bool = True,
             progress: bool = True, min_gap: float | None = None, neck_gap: float | None = None,
             kernel: str | None = None, density_tolerance: float = 0.1, solid_density_tolerance: float | None = None,
             log=print) -> dict:
    """Run a meal scene (a path to a USD stage, a MealScene, or None: the elastic-plastic baseline ep_ys100 on the
    best device, with CPU_PRESET on a CPU) and write <out>/<name>.usd, <out>/<name>.h5 and its XDMF sidecar
    <out>/<name>.xdmf (ParaView; warpgut.xdmf); returns a summary.

    Every output interval: the HDF5 metrics row (per bead: centroid, elongation, fragments, volume, surface area,
    average damage, peak plastic strain; flow: peak speed, sphincter and jet speeds, duodenal volume,
    transpyloric flux, fluid mass, leaks through the wall), a particle snapshot every ``snapshot_every`` outputs,
    a USD frame (wall, beads with damage / plastic strain / fragment primvars, centroid paths, every
    ``fluid_stride``-th fluid particle; 0 = no fluid), and the checkpoint. resume=True continues from the
    checkpoint in <out>/<name>.h5 (same scene; dx, min_gap, neck_gap, kernel and the output interval default to the
    run's, and another dx, min_gap, kernel or interval is refused), truncating what was written after it; the
    neighbour lists are rebuilt at every checkpoint so that a resumed run repeats an uninterrupted one. progress: a
    tqdm bar; without it, a ``log`` line each output (simulated time, step, steps/s). settle: damp the start
    before t = 0 (meal.settle_meal; False starts from the lattice as built). min_gap: the narrowest the wall
    closes [m] (default meal.MIN_GAP spacings; build_meal); neck_gap: the same for every ring but the sphincter's
    (the TAC's neck; default min_gap), the one setting of the wall a resume may change, where no ring is then
    narrower than the old or the new neck_gap (the wall does not move at the resume). kernel: the smoothing
    kernel (ModelBuilder; default meal.KERNEL). density_tolerance: the largest |rho / rho0 - 1| of a liquid
    particle before the run stops as unstable (Simulation.density_tolerance); solid_density_tolerance: the same for
    a bead particle (default meal.SOLID_DENSITY_TOLERANCE).

    Refused before any compute, with InputError naming the input and the remedy: a bad setting, a device that is
    not present, a scene that cannot be read or run, an output folder that is a file or cannot be written, a folder
    that already holds a run of this scene (unless ``resume`` or ``overwrite``: then it is replaced once the new
    run writes its first output), a resume without a readable checkpoint or USD, or to an end time not after its
    checkpoint. A refused run leaves nothing behind (a folder it made is removed). Raises InstabilityError (phase
    "settle" for the settle before t = 0) for a run gone unstable, OutputError where the outputs cannot be written
    (disk full: checked before each output, which is then not begun) and RunInterrupted for Ctrl-C; in each case
    the files keep every complete output, and a resume goes on from the last one.
    """
    # the settings, the device, the scene, the output folder: before anything is built or written
    _check_settings(dx, end_time, output_interval, min_gap, neck_gap, fluid_stride, snapshot_every, kernel,
                    density_tolerance, solid_density_tolerance)
    dev = _device(device)
    scene, scene_text = _load_scene(scene, dev)
    h5_path, usd_path = os.path.join(out, f"{scene.name}.h5"), os.path.join(out, f"{scene.name}.usd")
    made = _prepare_out(out, h5_path, usd_path, resume=resume, overwrite=overwrite)
    try:
        return _run_checked(scene, scene_text, out=out, h5_path=h5_path, usd_path=usd_path, dev=dev, dx=dx,
                            end_time=end_time, output_interval=output_interval, resume=resume,
                            fluid_stride=fluid_stride, snapshot_every=snapshot_every, surface=surface, settle=settle,
                            progress=progress, min_gap=min_gap, neck_gap=neck_gap, kernel=kernel,
                            density_tolerance=density_tolerance, solid_density_tolerance=solid_density_tolerance,
                            log=log)
    except KeyboardInterrupt as e:
        _remove_empty(made)
        if isinstance(e, RunInterrupted):
            raise
        raise RunInterrupted("interrupted before the first output was complete: start the run again (with "
                             "--overwrite if it wrote files)") from None
    except BaseException:
        _remove_empty(made)
        raise


def _run_checked(scene, scene_text, *, out, h5_path, usd_path, dev, dx, end_time, output_interval, resume,
                 fluid_stride, snapshot_every, surface, settle, progress, min_gap, neck_gap, kernel, density_tolerance,
                 solid_density_tolerance, log) -> dict:
    """run_meal once its settings, device, scene and output folder are checked (see there)."""
    import warpgut as wg
    from warpgut import analysis
    from warpgut.output import RunHDF5, RunUSD, open_h5, read_checkpoint, recover_truncated, repair_run_file
    from warpgut.stomach.meal import (KERNEL, SOLID_DENSITY_TOLERANCE, build_meal, open_to_min_gap, settle_meal,
                                      settle_time)
    from warpgut.stomach.scene import check_scene, with_overrides
    from warpgut.xdmf import xdmf_path_of

    ckpt = None
    usd_resume = None
    asked_gaps = (min_gap, neck_gap)  # as given (a resume fills in the run's)
    if resume:
        recover_truncated(h5_path)  # a disk-full write can leave the file shorter than its own end address
        try:
            ckpt = read_checkpoint(h5_path)
        except InputError as e:
            if "cannot open as HDF5" not in str(e):
                raise
            raise InputError(f"{e}: this run cannot be resumed; start it again with --overwrite, or give another "
                             f"--out") from None
        t0, extra = ckpt[0], ckpt[3]
        # the output frames go on where they stopped (frame * interval): a resumed run keeps its run's interval
        with open_h5(h5_path, "r") as f:
            run_interval = float(f.attrs.get("output_interval", 0.0)) or None
            neck_history = json.loads(f.attrs.get("neck_gap_from", "[]"))
        if output_interval is None:
            output_interval = run_interval
        elif run_interval is not None and abs(float(output_interval) - run_interval) > 1e-9 * run_interval:
            raise InputError(f"{h5_path}: this run writes an output every {run_interval:g} s; resume it with that "
                             f"interval (leave --output-interval out) or start a new run in another folder")
        # a resume keeps the run's spacing, gaps and kernel unless told otherwise (and refuses another dx, gap, kernel)
        run_dx = extra.get("dx")
        dx = run_dx if dx is None and run_dx is not None else dx
        given = {"dx": dx, "min_gap": min_gap, "kernel": kernel}
        for key, run_value in (("dx", run_dx), ("min_gap", extra.get("min_gap")), ("kernel", extra.get("kernel"))):
            value = given[key]
            if value is None or run_value is None:
                continue
            if key == "kernel":
                same = value == run_value
            else:
                same = abs(float(value) - float(run_value)) <= 1e-12 * float(run_dx or 1.0)
            if not same:
                raise InputError(f"{h5_path}: this run has {key} {run_value!r} and the resume asks for {value!r}; a "
                                 f"resume keeps the run's dx, min_gap or kernel: leave --{key.replace('_', '-')} out, "
                                 f"or start a new run in another folder")
        min_gap = extra.get("min_gap") if min_gap is None else min_gap
        neck_gap = extra.get("neck_gap") if neck_gap is None else neck_gap
        kernel = extra.get("kernel", "cubic") if kernel is None else kernel
        if os.path.isfile(usd_path):
            usd_resume = RunUSD.reopen(usd_path)  # InputError for a damaged USD, before the HDF5 is touched
    kernel = KERNEL if kernel is None else kernel
    scene = with_overrides(scene, dx=dx, end_time=end_time, output_interval=output_interval)
    dx, interval = float(scene.dx), float(scene.output_interval)
    if ckpt is not None and float(scene.end_time) <= ckpt[0] + 1e-9:
        raise InputError(f"{h5_path}: its checkpoint is at t = {ckpt[0]:.6g} s and the end time is "
                         f"{float(scene.end_time):.6g} s: give --end-time after the checkpoint to go on from it")
    solid_density_tolerance = SOLID_DENSITY_TOLERANCE if solid_density_tolerance is None else solid_density_tolerance
    check_scene(scene, dx=dx, device=dev)
    _check_dx_fits(scene, dx)
    _check_gaps(scene, *asked_gaps)
    t_build = _time.perf_counter()
    build_bar = None
    if progress:
        from tqdm import tqdm

        from warpgut.stomach.meal import BUILD_STAGES

        build_bar = tqdm(total=len(BUILD_STAGES), desc="build", leave=False, bar_format="{desc}: {n}/{total}{postfix}")

        def stage(name):
            build_bar.n = BUILD_STAGES.index(name)
            build_bar.set_postfix_str(name)
    try:
        model, info = build_meal(scene, dx=dx, device=dev, min_gap=min_gap, neck_gap=neck_gap, kernel=kernel,
                                 stage=stage if progress else None)
    except KeyboardInterrupt:
        raise RunInterrupted("interrupted while building the model, before any output: nothing was written") from None
    finally:
        if build_bar is not None:
            build_bar.close()
    sim = wg.Simulation(model, density_tolerance=density_tolerance,
                        solid_density_tolerance=float(solid_density_tolerance))
    nf, ns = model.fluid_count, model.solid_count
    body_solid = model.particle_body_np[nf:]
    names = info.bead_names
    d0 = {b: d for b, d in zip(info.bead_bodies, info.bead_diameters)}
    solid_volume = model.particle_mass.numpy()[nf:] / model.particle_rho0[nf:]
    rho0 = model.material_rho0.numpy()[model.particle_material.numpy()]  # each particle's reference density
    leak = _LeakMeter(model, info)
    gap, neck = info.min_gap, info.neck_gap
    attrs = {"scene_name": scene.name, "version": wg.__version__, "dx": dx, "device": str(dev),
             "output_interval": interval, "end_time": float(scene.end_time), "particles": model.particle_count,
             "min_gap": gap, "neck_gap": neck, "kernel": kernel, "wall_crowding": bool(model.wall_crowding),
             "fluid_particles": nf, "solid_particles": ns, "wall_particles": model.wall_count, "scene_usda": scene_text,
             "scene": json.dumps({"name": scene.name, "fill_level": scene.fill_level, "beads": [
                 {"name": b.name, "center": list(b.center), "diameter": b.diameter, "material": b.material}
                 for b in scene.beads], "motility": scene.motility_table().to_dict()})}
    # the room an output takes on disk, at most (checkpoint in full precision beside the last one, a float32
    # snapshot, the USD frame and the part of the USD its save rewrites, a margin): checked before each output
    state_bytes = sum(a.nbytes for a in sim.state.numpy().values() if isinstance(a, np.ndarray))
    snapshot_bytes = 28 * model.particle_count + 16 * ns + 12 * len(info.geometry.mesh.vertices)
    frame_bytes = 12 * (len(info.geometry.mesh.vertices) + 2 * ns + (nf // fluid_stride if fluid_stride else 0))
    geometry_bytes = 24 * (len(info.geometry.mesh.vertices) + len(info.geometry.mesh.faces) + model.wall_count)

    def room(snapshot: bool, t_last: float, start: bool = False) -> None:
        usd_bytes = os.path.getsize(usd_path) if os.path.isfile(usd_path) else 0
        need = int(1.1 * (state_bytes + 4 * nf + (snapshot_bytes if snapshot else 0) + frame_bytes
                          + (geometry_bytes if start else 0) + min(usd_bytes, 16 << 20) + (1 << 20)))
        free = shutil.disk_usage(out).free
        if free < need:
            if math.isfinite(t_last):
                kept = f"the outputs up to t = {t_last:.6g} s are kept: free some space and continue with --resume"
            elif os.path.exists(h5_path):
                kept = "no output was complete: free some space and run again with --overwrite"
            else:
                kept = "nothing was written: free some space and run again"
            raise OutputError(f"the disk holding {out} has {free / 1e6:.3g} MB free and the next output needs about "
                              f"{need / 1e6:.3g} MB; {kept}", out, t_last)

    t_ckpt = math.nan  # the time of the last complete output (its checkpoint)
    if ckpt is not None:
        t0, step0, arrays, extra, ck_frames = ckpt
        if extra.get("particles") != model.particle_count:
            raise InputError(f"{h5_path}: its checkpoint holds {extra.get('particles')} particles and this scene at "
                             f"dx {dx:g} m builds {model.particle_count}: the checkpoint is of another scene, dx, "
                             f"min_gap or kernel; resume needs the same")
        if "particle_mass" in arrays:  # the masses as the run's start left them (equalize_duodenum)
            model.particle_mass.assign(arrays.pop("particle_mass"))
        old_neck = extra.get("neck_gap", gap)
        if abs(old_neck - neck) > 1e-12 * dx:
            _check_neck_change(info, t0, old_neck, neck, dx, h5_path)
            neck_history = (neck_history or [[0.0, old_neck]]) + [[t0, neck]]
        room(True, t0)
        sim.restore(arrays, t0, step0, extra["dt"])
        frame = int(extra["frame"])
        prev = extra["prev"]
        h5_attrs = {**attrs, "neck_gap_from": json.dumps(neck_history) if neck_history else None}
        try:
            h5 = RunHDF5(h5_path, h5_attrs, mode="a", xdmf=True)
            h5.truncate_to(t0, ck_frames)
        except (KeyError, OSError, RuntimeError, ValueError) as e:  # damaged by a failed write or a kill
            with contextlib.suppress(NameError):
                h5.close(quiet=True)
            log(f"warpgut: {h5_path} was damaged ({str(e).splitlines()[0] if str(e) else type(e).__name__}): "
                f"copying the run up to its checkpoint at t = {t0:.4g} s into a fresh file")
            repair_run_file(h5_path, ck_frames)
            h5 = RunHDF5(h5_path, h5_attrs, mode="a", xdmf=True)
            h5.truncate_to(t0, ck_frames)
        t_ckpt = t0
        if usd_resume is not None:
            usd = usd_resume
            with _writing(usd_path):
                usd.truncate_after(t0)
        else:  # the HDF5 alone (e.g. brought back from a GPU machine): the playback from here on
            usd = RunUSD(usd_path, time_codes_per_second=1.0 / interval, wall_faces=info.geometry.mesh.faces,
                         bead_names=names, fluid=fluid_stride > 0, **_usd_looks(scene))
            log(f"warpgut: no {usd_path}: a new one from t = {t0:.4g} s (the HDF5 keeps the run from t = 0)")
        log(f"warpgut: resuming {scene.name} at t = {t0:.4g} s (step {step0})")
    else:
        frame = 0
        prev = {"t": 0.0, "t_prev": 0.0, "duo": 0.0}
        room(True, math.nan, start=True)  # before the settle: a full disk is found before the compute
        if settle:
            t_settle = _time.perf_counter()
            span = settle_time(dx, scene.gravity)
            try:
                ts = settle_meal(sim, dx, scene.gravity, info, progress=progress)
            except KeyboardInterrupt:
                raise RunInterrupted("interrupted in the settle before t = 0: nothing was written") from None
            except InstabilityError as e:
                tol = ", or a larger --density-tolerance" if (e.report or {}).get("fluid_density_error", 0.0) > \
                    sim.density_tolerance else ""
                # step 0: the settle ran its course and its end state fails the run's own bounds (the clock
                # restarted at 0); otherwise it stopped part-way
                when = (": its settled state is outside the run's bounds" if e.step == 0 and sim.steps == 0 else
                        f", {e.time:.3g} s into its {span:.3g} s (step {e.step})")
                raise InstabilityError(
                    f"unstable in the settle before t = 0{when}: {_health_text(e, sim)}. Nothing was written: the "
                    f"start did not hold at dx = {dx * 1e3:.3g} mm; try another --dx{tol}", e.time, e.step, e.report,
                    phase="settle") from e
            log(f"warpgut: settled the start over {ts:.3g} s ({_time.perf_counter() - t_settle:.1f} s wall)")
        room(True, math.nan, start=True)
        with _writing(h5_path):
            h5 = RunHDF5(h5_path, attrs, xdmf=True)  # and <scene>.xdmf beside it (warpgut.xdmf)
            h5.write_geometry(info.geometry.mesh.vertices, info.geometry.mesh.faces, info.geometry.centreline.points,
                              model.wall_rest_x.numpy())
            h5.file["geometry"].attrs["pylorus_point"] = info.pylorus_point
            h5.file["geometry"].attrs["pylorus_tangent"] = info.pylorus_tangent
            mats = [{**vars(scene.materials[b.material]), "name": b.material} for b in scene.beads]
            h5.write_bead_info(names, info.bead_diameters, mats)
        try:
            usd = RunUSD(usd_path, time_codes_per_second=1.0 / interval, wall_faces=info.geometry.mesh.faces,
                         bead_names=names, fluid=fluid_stride > 0, **_usd_looks(scene))
        except BaseException:
            h5.close(quiet=True)
            raise
    open_to_min_gap(sim, info)  # the run's wall: no ring closed below min_gap (built and settled without it)
    masses = model.particle_mass.numpy().copy()  # fixed from t = 0 (after the settle's equalize_duodenum)
    fluid_mass = float(masses[:nf].astype(np.float64).sum())
    log(f"warpgut {wg.__version__}: {scene.name} on {dev}: {nf} fluid + {ns} solid + {model.wall_count} wall particles, "
        f"dx = {dx * 1e3:.2f} mm, dt = {sim.dt:.3g} s, to t = {scene.end_time} s (built in "
        f"{_time.perf_counter() - t_build:.1f} s)")

    def output():
        nonlocal frame, t_ckpt
        sim.check()  # an unstable state (non-finite, escaped, density) stops the run before it is written
        t = sim.time
        st = sim.state
        x, v = st.particle_x.numpy(), st.particle_v.numpy()
        prev["t_prev"], prev["t"] = prev["t"], t
        metrics = _flow_metrics(model, info, x, v, dx, prev)
        prev["duo"] = metrics["flow/duodenal_volume"]
        leaks, worst = leak(t, st.particle_x, dx)
        metrics.update({"flow/fluid_mass": fluid_mass, "flow/leaked_particles": leaks, "flow/max_outside_m": worst})
        beads_usd = {}
        wall_t = info.motility.node_positions(t)  # the wall mesh's vertices now (USD frame; snapshot for XDMF)
        snap = {"x": x, "v": v, "rho": st.particle_rho.numpy(), "wall_vertices": wall_t}
        ratio = snap["rho"] / rho0  # how far the health check's density bound is (the trapped liquid, a squeezed bead)
        metrics["flow/peak_density_ratio"] = float(ratio[:nf].max()) if nf else math.nan
        if ns:
            xs = x[nf:]
            dmg, eps = st.solid_damage.numpy(), st.solid_plastic_strain.numpy()
            frags = analysis.fragments(xs, body_solid, dx, damage=dmg, volume=solid_volume)
            bm = analysis.bead_metrics(xs, body_solid, dx, damage=dmg, plastic_strain=eps, initial_diameter=d0,
                                       volume=solid_volume, reference=model.particle_q0[nf:], surface=surface,
                                       device=str(dev), precomputed_fragments=frags, meshes=surface)
            for name, b in zip(names, info.bead_bodies):
                e = bm[b]
                key = f"beads/{name}/"
                metrics.update({key + "centroid": np.asarray(e["centroid"]), key + "elongation": e["elongation"],
                                key + "fragments": e["fragment_count"], key + "volume": e["volume"],
                                key + "surface_area": e["surface_area"] if surface else math.nan,
                                key + "average_damage": e["average_damage"],
                                key + "peak_plastic_strain": e["peak_plastic_strain"],
                                key + "debris_particles": e["debris_particles"],
                                # the paper's counts: the pieces off the bead, a fully damaged particle one of them
                                key + "detached_fragments": e["detached_fragments"],
                                key + "detached_volume_fraction": _or_nan(e["detached_volume_fraction"]),
                                key + "surface_area_with_debris": _or_nan(e["surface_area_with_debris"]),
                                key + "peak_density_ratio": float(ratio[nf:][body_solid == b].max()),
                                # the largest fragment's: a loose particle or two stretch the whole body's elongation
                                key + "largest_fragment_elongation": _or_nan(e["largest_fragment_elongation"])})
                sel = body_solid == b
                beads_usd[name] = {"points": xs[sel], "damage": dmg[sel], "plastic_strain": eps[sel],
                                   "fragment": frags.labels[sel].astype(np.int32), "centroid": np.asarray(e["centroid"]),
                                   "surface": e["surface_mesh"]}
            snap.update({"body": body_solid.astype(np.int32), "damage": dmg, "plastic_strain": eps,
                         "fragment": frags.labels.astype(np.int32)})
        with _whole_output():  # Ctrl-C waits for the output and its checkpoint
            room(frame % int(snapshot_every) == 0, t_ckpt)
            with _writing(h5_path):
                h5.write_metrics(t, metrics)
                if frame % int(snapshot_every) == 0:
                    h5.write_snapshot(t, snap, attrs={"n_fluid": nf})
            with _writing(usd_path):
                usd.add_frame(t, wall_points=wall_t, beads=beads_usd,
                              fluid_points=x[:nf:fluid_stride] if fluid_stride else None, point_width=dx,
                              frame_time=min(frame * interval, float(scene.end_time)))
            frame += 1
            # checkpoint: fresh neighbour lists here, in this run and in any run resumed from here
            sim.solver.update_neighbors(sim.state, force=True)
            with _writing(h5_path):
                h5.write_checkpoint(t, sim.steps, {**_state_arrays(sim.state), "particle_mass": masses},
                                    {"dt": sim.dt, "frame": frame, "prev": prev, "particles": model.particle_count,
                                     "dx": dx, "min_gap": gap, "neck_gap": neck, "kernel": kernel})
            t_ckpt = t
        if leaks:
            raise InstabilityError(f"{leaks} fluid particles went through the wall by t = {t:.4g} s (farthest "
                                   f"{worst * 1e3:.2f} mm outside); outputs kept in {out}", t, sim.steps)
        return metrics

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=float(scene.end_time), initial=sim.time, unit="s", bar_format=
                   "{l_bar}{bar}| {n:.3f}/{total:.3g} s [{elapsed}<{remaining}{postfix}]")
    wall0, steps0, last = _time.perf_counter(), sim.steps, {}

    def rates():  # wall seconds so far, steps/s and particle-steps/s of this call
        wall_now = max(_time.perf_counter() - wall0, 1e-9)
        return wall_now, (sim.steps - steps0) / wall_now, (sim.steps - steps0) * model.particle_count / wall_now

    def go_on(flags: str) -> str:  # how to continue with other flags: from the checkpoint, or from the start
        if math.isfinite(t_ckpt):
            return f"go on from its checkpoint with --resume {flags}"
        return f"start again with --overwrite {flags}"

    def kept() -> str:
        return (f"the outputs up to t = {t_ckpt:.6g} s are kept in {out}" if math.isfinite(t_ckpt)
                else f"no output was complete ({out} holds a partial one)")

    failed = True
    try:
        if ckpt is None:
            last = output()
        while sim.time < scene.end_time - 1e-9:
            t_next = min(frame * interval, float(scene.end_time))
            while sim.time < t_next - 1e-9:
                sim.step()
                if bar is not None and sim.steps % 50 == 0:
                    bar.n = min(sim.time, bar.total)
                    bar.set_postfix_str(f"dt {sim.dt:.2g} s, {rates()[2]:.3g} particle-steps/s")
            last = output()
            if bar is None:  # a line an output instead of the bar (logs of unattended runs show how far they got)
                wall_now, steps_s, psteps_s = rates()
                log(f"warpgut: t = {sim.time:.4f} s, step {sim.steps}, {steps_s:.4g} steps/s "
                    f"({psteps_s:.3g} particle-steps/s), {wall_now:.1f} s wall")
        failed = False
    except KeyboardInterrupt:
        resume_hint = ": continue with --resume" if math.isfinite(t_ckpt) else ""
        raise RunInterrupted(f"interrupted at t = {sim.time:.6g} s (step {sim.steps}); {kept()}{resume_hint}",
                             t_ckpt) from None
    except OutputError as e:
        if e.path == out:
            raise  # room(): the output was not begun, and its message says what is kept
        hint = (": free some space (or make the folder writable) and continue with --resume"
                if math.isfinite(t_ckpt) else ": free some space (or make the folder writable) and start again with "
                                              "--overwrite")
        raise OutputError(f"{e}; {kept()}{hint}", e.path, t_ckpt) from e
    except InstabilityError as e:
        rep = e.report or {}
        if not rep:
            if "time step" not in str(e):
                raise  # the run's own (leaks through the wall)
            raise InstabilityError(f"simulation unstable at t = {e.time:.6g} s (step {e.step}): {_health_text(e, sim)}; "
                                   f"{kept()}: refine --dx (a new run: --overwrite or another --out)", e.time, e.step,
                                   e.report) from e
        what = f"simulation unstable at t = {e.time:.6g} s (step {e.step}): {_health_text(e, sim)}"
        if rep.get("fluid_density_error", 0.0) > sim.density_tolerance:
            # in the stomach the liquid's bound trips where liquid is trapped between walls that close to the
            # narrowest passage (the TAC's neck beside the closed sphincter, docs/results.md, 2026-12-15,
            # commit 1c9bb70)
            raise InstabilityError(
                f"{what}. In a meal run this is most often liquid trapped where the wall closes to its narrowest passage "
                f"(a TAC neck beside the closed sphincter): {kept()}; {go_on('--density-tolerance 0.2')} (the "
                f"excursion is then in the snapshots), or refine --dx", e.time, e.step, e.report) from e
        if rep.get("solid_density_error", 0.0) > sim.solid_tolerance:
            # a bead squeezed in the TAC's neck (the EB baseline at dx 1.5 mm: one particle at 1.26 rho0, 9.49 s)
            raise InstabilityError(
                f"{what}. In a meal run this is most often a bead squeezed where the wall closes on it: {kept()}; "
                f"{go_on('--solid-density-tolerance 0.5')}, or refine --dx", e.time, e.step, e.report) from e
        raise InstabilityError(f"{what}; {kept()}: refine --dx (a new run: --overwrite or another --out)", e.time,
                               e.step, e.report) from e
    finally:
        if bar is not None:
            bar.n = min(sim.time, bar.total)
            bar.close()
        try:
            usd.close(save=not failed)
        finally:
            h5.close(quiet=failed)
    wall = _time.perf_counter() - wall0
    steps = sim.steps - steps0
    summary = {"scene": scene.name, "device": str(dev), "dx": dx, "end_time": sim.time, "steps": steps,
               "wall_s": wall, "particles": model.particle_count, "fluid": nf, "solid": ns, "walls": model.wall_count,
               "particle_steps_per_s": steps * model.particle_count / wall if wall > 0 else 0.0,
               "outputs": {"usd": usd_path, "hdf5": h5_path, "xdmf": xdmf_path_of(h5_path)},
               "last": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in last.items()}}
    log(f"done: {steps} steps in {wall:.1f} s ({summary['particle_steps_per_s']:.3g} particle-steps/s); "
        f"outputs {usd_path}, {h5_path}")
    return summary
