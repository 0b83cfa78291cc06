"""Studies of many meals: a grid or a list of runs, each a scene with some of its attributes and run settings
changed, run through `MealRun` (the same run object as `warpgut run`) as tasks on Dask distributed.

A study file (TOML)::

    [study]
    name = "yield_stress"
    scenes = ["scenes/ep_ys100.usda"]       # files or globs, relative to the study file
    [settings]                              # run settings of every run (RunConfig fields)
    dx = 0.0025
    end_time = 1.0
    [grid]                                  # every combination of these values (a cartesian product)
    "materials.ep_ys100.yield_stress" = [100.0, 250.0, 500.0]
    # or [[runs]] tables, one run each, instead of (or besides) the grid; a run's ``scene = "..."`` (a file or
    # glob) makes it a run of that scene alone, where the others run over every scene of [study]

A parameter is a run setting (SETTINGS: dx, end_time, output_interval, kernel, integrator, wall_spacing, wall_layers,
particle_order, min_gap, neck_gap, density tolerances, settle, surface, fluid_stride, snapshot_every, checkpoint_every,
graph), a scene field
(fill_level, friction, restitution, contact_stiffness, wall_opacity), ``fluid.<field>`` of the liquid, ``materials.<name>.<field>`` of a bead
material (warpgut.materials.SolidMaterial's fields) or ``motility.<key>`` of the motility table
(MotilityTable.to_dict()'s keys, e.g. ``motility.birth_period_s``, ``motility.sphincter.open_diameter_m``). Every
run is checked (its scene edits applied, check_scene) before any starts.

Each run writes into ``<out>/<run name>/`` (the name made of the scene's and the parameters' values) its run's
files and ``summary.json`` (status "done" with the final measures, or "unstable" with the message); a run whose
summary exists is not run again, a run with a checkpoint and no summary goes on from it (a worker killed
mid-run loses only the steps since its last output), so that running a study again finishes only what is
unfinished. ``<out>/study.csv`` and ``<out>/study.json`` hold the table of every run.

dask and distributed are imported inside the functions that need them (optional extra ``warpgut[sweep]``).
"""

from __future__ import annotations

import csv
import dataclasses
import glob
import itertools
import json
import logging
import math
import os
import re
import time

from warpgut.errors import InputError, InstabilityError, RunInterrupted
from warpgut.stomach.run import SETTINGS  # the run settings a study may set or vary (RunConfig's fields)

SCENE_FIELDS = {"fill_level": float, "friction": float, "restitution": float, "contact_stiffness": float,
                "wall_opacity": float}
"""The scene fields a study may vary by name (warpgut.stomach.scene.MealScene)."""

SUMMARY = "summary.json"
"""A run's result file in its folder: written when the run ends (done or unstable)."""
WORKER = "worker.json"
"""The process that runs (or last ran) a run, in its folder: pid, host, start time."""
PROGRESS = "progress.json"
"""How far a run is, in its folder, rewritten after each output: time and end_time [s], step, written (Unix s)."""
RUN_LOG = "run.log"
"""A run's log lines, in its folder (each call that runs it appends its own)."""


@dataclasses.dataclass
class RunSpec:
    """One run of a study: its folder name, scene file and parameters (names as in the study file)."""

    name: str
    scene: str
    params: dict


@dataclasses.dataclass
class Study:
    """A study read from its file (read_study)."""

    name: str
    runs: list
    """RunSpec list."""
    settings: dict
    """Run settings shared by every run (a run's own parameters override them)."""
    path: str = ""


def setting_value(text: str):
    """A value given as text on a command line (``--set KEY=VALUE``): true/false, an integer, a number, else the
    text itself."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _value_text(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def run_name(scene_path: str, params: dict) -> str:
    """The folder name of a run: the scene file's stem, then each parameter's last name and value."""
    parts = [os.path.splitext(os.path.basename(scene_path))[0]]
    parts += [f"{k.split('.')[-1]}={_value_text(v)}" for k, v in params.items()]
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", "__".join(parts))


def _scene_files(path: str, base: str, pattern) -> list[str]:
    """The scene files matching ``pattern`` (a file or glob relative to the study file's folder ``base``), sorted;
    InputError naming the study ``path`` where none does."""
    found = sorted(glob.glob(os.path.join(base, str(pattern))))
    if not found:
        raise InputError(f"study {path}: no scene file matches {pattern!r}")
    return found


def read_study(path: str, settings: dict | None = None) -> Study:
    """The study of a TOML file (module docstring), every run listed and checked for unknown parameters; InputError
    naming the file and the problem otherwise. settings: the run settings in place of the file's [settings] (the
    CLI's --set over them)."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    if not os.path.isfile(path):
        raise InputError(f"study {path}: no such file")
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"study {path}: not a TOML file ({e})") from None
    unknown = set(data) - {"study", "settings", "grid", "runs"}
    if unknown:
        raise InputError(f"study {path}: unknown table(s) {sorted(unknown)} (known: study, settings, grid, runs)")
    head = data.get("study", {})
    base = os.path.dirname(os.path.abspath(path))
    scenes = [s for pattern in head.get("scenes", []) for s in _scene_files(path, base, pattern)]
    scoped = [r for r in data.get("runs", []) if "scene" in r]
    if not scenes and not scoped:
        raise InputError(f"study {path}: [study] scenes lists no scene file")
    settings = dict(data.get("settings", {}) if settings is None else settings)
    for k in settings:
        _check_param(path, k)
    grid = data.get("grid", {})
    for k, values in grid.items():
        _check_param(path, k)
        if not isinstance(values, list) or not values:
            raise InputError(f"study {path}: grid parameter {k!r} needs a non-empty list of values, got {values!r}")
    combos = [dict(zip(grid, vals)) for vals in itertools.product(*grid.values())] if grid else []
    own = []  # (scene, params) of the runs that name their scene
    for r in data.get("runs", []):
        params = {k: v for k, v in r.items() if k != "scene"}
        for k in params:
            _check_param(path, k)
        if "scene" in r:
            own += [(s, params) for s in _scene_files(path, base, r["scene"])]
        else:
            combos.append(params)
    if combos and not scenes:
        raise InputError(f"study {path}: [study] scenes lists no scene file for the runs without a scene")
    runs = [RunSpec(run_name(s, p), s, p) for s in scenes for p in (combos or ([] if own else [{}]))]
    runs += [RunSpec(run_name(s, p), s, p) for s, p in own]
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise InputError(f"study {path}: two runs have the same parameters ({sorted(n for n in names if names.count(n) > 1)[0]})")
    return Study(head.get("name", os.path.splitext(os.path.basename(path))[0]), runs, settings, path)


def _check_param(path: str, key: str) -> None:
    if key in SETTINGS or key in SCENE_FIELDS or key == "device":
        return
    head = key.split(".")[0]
    if head in ("materials", "fluid", "motility") and len(key.split(".")) >= 2:
        return
    raise InputError(f"study {path}: unknown parameter {key!r} (a run setting {sorted(SETTINGS)}, a scene field "
                     f"{sorted(SCENE_FIELDS)}, fluid.<field>, materials.<name>.<field> or motility.<key>)")


def apply_params(scene, params: dict) -> tuple:
    """(the scene with the parameters' edits, RunConfig keywords of the run settings among them); InputError for
    an edit the scene does not have (a material it lacks, a field a material has not, a wrong type)."""
    from warpgut.stomach.scene import with_overrides

    run_kw, edits, mats, fluid = {}, {}, dict(scene.materials), scene.fluid
    motility = json.loads(json.dumps(scene.motility_table().to_dict()))  # a deep copy of the whole table
    table = json.dumps(motility)
    for key, value in params.items():
        parts = key.split(".")
        if key == "device":
            run_kw["device"] = value
        elif key in SETTINGS:
            run_kw[key] = SETTINGS[key](value)
        elif key in SCENE_FIELDS:
            edits[key] = SCENE_FIELDS[key](value)
        elif parts[0] == "materials" and len(parts) == 3:
            name, field = parts[1], parts[2]
            if name not in mats:
                raise InputError(f"scene {scene.name!r} has no material {name!r} (known: {sorted(mats)})")
            mats[name] = _replace(mats[name], field, value, f"material {name!r}")
        elif parts[0] == "fluid" and len(parts) == 2:
            fluid = _replace(fluid, parts[1], value, "the liquid")
        elif parts[0] == "motility" and len(parts) >= 2:
            d = motility
            for p in parts[1:-1]:
                if not isinstance(d.get(p), dict):
                    raise InputError(f"the motility table has no {'.'.join(parts[1:])!r} (its keys: {sorted(motility)})")
                d = d[p]
            if parts[-1] not in d:
                raise InputError(f"the motility table has no {'.'.join(parts[1:])!r} (known here: {sorted(d)})")
            d[parts[-1]] = value
        else:
            raise InputError(f"unknown parameter {key!r}")
    out = with_overrides(scene)
    out.beads = list(scene.beads)
    for k, v in edits.items():
        setattr(out, k, v)
    out.materials, out.fluid = mats, fluid
    if json.dumps(motility) != table:
        out.motility = motility
    return out, run_kw


def _replace(obj, field: str, value, owner: str):
    names = {f.name: f for f in dataclasses.fields(obj)}
    if field not in names:
        raise InputError(f"{owner} has no field {field!r} (known: {sorted(names)})")
    current = getattr(obj, field)
    try:
        value = type(current)(value) if current is not None and not isinstance(current, bool) else value
    except (TypeError, ValueError):
        raise InputError(f"{owner}: {field} must be a {type(current).__name__}, got {value!r}") from None
    return dataclasses.replace(obj, **{field: value})


def _last_row(h5_path: str) -> dict:
    """The final metrics row of a run's HDF5: {"time": t, "<group>/<name>": value} (lists for vectors)."""
    import h5py
    import numpy as np

    out = {}
    with h5py.File(h5_path, "r") as f:
        m = f["metrics"]
        out["time"] = float(m["time"][-1])

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name != "time" and len(obj):
                v = obj[-1]
                out[name] = np.asarray(v).tolist() if np.ndim(v) else (float(v) if np.isfinite(v) else None)

        m.visititems(visit)
    return out


def run_one(spec: RunSpec, out_root: str, settings: dict) -> dict:
    """Run (or go on with, or skip) one run of a study in ``<out_root>/<spec.name>``: skipped where its summary
    exists; resumed from its checkpoint where its HDF5 has one; otherwise started (over a partial first output).
    Writes and returns the summary: name, params, status ("done", "unstable"), message, wall_s, and for a done run
    its final metrics row and the device, particles, steps and particle-steps/s of its stepping (since the
    checkpoint for a resumed run) and run_wall_s, the whole run's stepping and outputs' wall seconds over every
    call (MealRun). A task of run_study; on a GPU worker the device is the worker's card."""
    import warp as wp

    from warpgut.output import read_checkpoint
    from warpgut.stomach.recorder import run_paths
    from warpgut.stomach.run import MealRun, RunConfig
    from warpgut.stomach.scene import read_scene

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING  # as the CLI's: the worker shares the study's stdout (its --json)
    folder = os.path.join(out_root, spec.name)
    summary_path = os.path.join(folder, SUMMARY)
    if os.path.isfile(summary_path):
        with open(summary_path) as f:
            return {**json.load(f), "skipped": True}
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, WORKER), "w") as f:  # who runs it (a study's log, and the kill test)
        json.dump({"pid": os.getpid(), "host": os.uname().nodename, "started": time.time()}, f)
    scene, run_kw = apply_params(read_scene(spec.scene), {**settings, **spec.params})
    run_kw.setdefault("device", _worker_device())
    h5 = run_paths(folder, scene.name)[0]
    t_ckpt = None
    if os.path.isfile(h5):
        try:
            t_ckpt = read_checkpoint(h5)[0]
        except (InputError, OSError):  # a file killed before its first checkpoint: started again over it
            t_ckpt = None
    end = float(run_kw.get("end_time", scene.end_time))
    t0 = time.perf_counter()
    lines = []

    def log(line, *_):
        lines.append(line)
        with open(os.path.join(folder, RUN_LOG), "a") as f:
            print(line, file=f)

    def on_output(t, step, end_time):
        _write_json(os.path.join(folder, PROGRESS), {"time": t, "end_time": end_time, "step": step,
                                                     "written": time.time()})

    out = {"name": spec.name, "scene": spec.scene, "params": spec.params, "resumed": t_ckpt is not None}
    try:
        if t_ckpt is None or t_ckpt < end - 1e-9:  # else: killed between its last checkpoint and its summary
            config = RunConfig(scene, out=folder, resume=t_ckpt is not None, overwrite=t_ckpt is None,
                               progress=False, **run_kw)
            res = MealRun(config, log=log, on_output=on_output).run()
            # the stepping of this call (a resumed run's: since its checkpoint)
            out.update({k: res[k] for k in ("device", "particles", "steps", "particle_steps_per_s", "run_wall_s")})
        out.update(status="done", message="", metrics=_last_row(h5))
    except InstabilityError as e:
        out.update(status="unstable", message=str(e))
    out["wall_s"] = time.perf_counter() - t0
    out["log"] = lines[-5:]
    _write_json(summary_path, out)
    return out


def _write_json(path: str, obj) -> None:
    """obj as JSON at path, whole or not at all (written beside it, then moved over it)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, default=str)
    os.replace(tmp, path)


def _worker_device():
    """The device of this process's run: on a machine with GPUs the card numbered by the digits that end this Dask
    worker's name (run_study's LocalCluster names its workers 0, 1, ...; "node7-2" takes card 2; no digits: card
    0), modulo the cards present; else the CPU."""
    import warp as wp

    wp.init()
    n = wp.get_cuda_device_count()
    if not n:
        return "cpu"
    try:
        from distributed import get_worker

        digits = re.search(r"(\d+)$", str(get_worker().name))
        k = int(digits.group(1)) if digits else 0
    except (ImportError, ValueError):  # not in a Dask worker
        k = 0
    return f"cuda:{k % n}"


def default_workers() -> int:
    """One worker per GPU present, else one per CPU core."""
    import warp as wp

    wp.init()
    return wp.get_cuda_device_count() or (os.cpu_count() or 1)


def check_runs(study: Study) -> dict:
    """Every run's scene read and its edits applied and checked (check_scene), and its run settings checked
    (RunConfig.check), before any run starts. Returns each run's end time [s] by name."""
    from warpgut.stomach.run import RunConfig
    from warpgut.stomach.scene import check_scene, read_scene

    scenes, ends = {}, {}
    for r in study.runs:
        if r.scene not in scenes:
            scenes[r.scene] = read_scene(r.scene)
        params = {**study.settings, **r.params}
        scene, kw = apply_params(scenes[r.scene], params)
        RunConfig(**kw).check()
        check_scene(scene, dx=kw.get("dx"))
        ends[r.name] = float(kw.get("end_time", scene.end_time))
    return ends


def local_cluster(workers: int):
    """A Dask LocalCluster of ``workers`` processes of one thread each, its workers' logs at ERROR, no dashboard, and
    the scheduler's own HTTP server (health and metrics routes) on a free port of this host, so that two studies on
    one machine do not both reach for port 8787."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        silence_logs=logging.ERROR, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})


def run_study(study: Study, out: str, *, scheduler: str | None = None, workers: int | None = None,
              log=print, status_every: float = 60.0) -> list:
    """Every run of the study as a task on Dask distributed: a LocalCluster of ``workers`` processes (default
    default_workers(), one thread each) or the cluster at ``scheduler``; a worker that dies has its run started
    again on another, which goes on from the run's checkpoint. Returns the summaries (run_one's) in the study's
    order and writes ``<out>/study.csv`` and ``<out>/study.json``. While the runs go on, StudyProgress shows how
    far they are: a bar on a terminal, else a line through ``log`` every ``status_every`` seconds."""
    from distributed import Client, as_completed

    ends = check_runs(study)
    os.makedirs(out, exist_ok=True)
    todo = [r for r in study.runs if not os.path.isfile(os.path.join(out, r.name, SUMMARY))]
    log(f"warpgut sweep: {study.name}: {len(study.runs)} runs, {len(study.runs) - len(todo)} already ended "
        "(their summary.json: done or unstable)")
    results = {}
    if todo:
        cluster = None
        if scheduler is None:
            # the workers' own logs at ERROR: a worker stopped mid-run (Ctrl-C) warns of its cancelled task after
            # the study's last line otherwise; each run reports its own outcome
            cluster = local_cluster(workers or default_workers())
        client = Client(scheduler or cluster)
        _drop_sync_cancel_errors()
        progress = StudyProgress(out, ends, log, status_every)
        try:
            futures = {client.submit(run_one, r, os.path.abspath(out), study.settings, key=f"run-{r.name}",
                                     pure=False): r for r in todo}
            progress.start()
            for k, fut in enumerate(as_completed(futures), 1):
                s = fut.result()
                results[s["name"]] = s
                progress.write(f"warpgut sweep: [{k}/{len(todo)}] {s['name']}: {s['status']}"
                               + (f" ({s['message'][:120]})" if s["message"] else f", {s['wall_s']:.1f} s"))
        except KeyboardInterrupt:
            _quiet_dask()  # the workers are stopped mid-run: their shutdown's warnings are no news
            # the runs whose summary is written, reported to this process yet or not
            ended = sum(os.path.isfile(os.path.join(out, r.name, SUMMARY)) for r in study.runs)
            raise RunInterrupted(f"{ended} of {len(study.runs)} runs ended; the others go on from their last "
                                 f"checkpoints when the study runs again (warpgut sweep {study.path} --out {out})"
                                 ) from None
        finally:
            progress.stop()
            client.close()
            if cluster is not None:
                cluster.close()
    summaries = [results.get(r.name) or run_one(r, out, study.settings) for r in study.runs]
    write_table(study, summaries, out)
    return summaries


class StudyProgress:
    """How far a study's runs are, from each run's PROGRESS file (run_one rewrites it after every output): on a
    terminal (stderr) a tqdm bar of the simulated seconds, all runs together; elsewhere (a log) a line through
    ``log`` every ``every`` seconds: the seconds simulated of the study's total, the runs ended, the time of each
    run under way (started, here or on an earlier call, and not ended). ``ends``: every run's end time [s] by
    name."""

    def __init__(self, out: str, ends: dict, log, every: float = 60.0, tty: bool | None = None):
        import sys
        import threading

        self.out, self.ends, self.log, self.every = out, ends, log, max(float(every), 0.05)
        self.tty = sys.stderr.isatty() if tty is None else tty
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._bar = None

    def status(self) -> tuple:
        """(simulated seconds done over all runs (an ended run's end time), their total, runs ended, {run under way:
        (time, end_time)})."""
        done, ended, running = 0.0, 0, {}
        for name, end in self.ends.items():
            folder = os.path.join(self.out, name)
            if os.path.isfile(os.path.join(folder, SUMMARY)):
                ended += 1
                done += end
                continue
            try:
                with open(os.path.join(folder, PROGRESS)) as f:
                    t = min(float(json.load(f)["time"]), end)
            except (OSError, ValueError, KeyError):  # not started, or caught between two writes
                continue
            done += t
            running[name] = (t, end)
        return done, sum(self.ends.values()), ended, running

    def line(self) -> str:
        done, total, ended, running = self.status()
        now = ", ".join(f"{n} t = {t:.3g} / {e:.3g} s" for n, (t, e) in running.items()) or "none"
        return (f"warpgut sweep: {done:.4g} of {total:.4g} simulated s ({100 * done / max(total, 1e-30):.0f} %); "
                f"{ended} of {len(self.ends)} runs ended; under way: {now}")

    def start(self) -> None:
        if self.tty:
            from tqdm import tqdm

            self._bar = tqdm(total=sum(self.ends.values()), unit="s", bar_format=
                             "{l_bar}{bar}| {n:.3g}/{total:.3g} simulated s [{elapsed}<{remaining}{postfix}]")
        self._thread.start()

    def write(self, line: str) -> None:
        """A line of the study's log, above the bar where there is one."""
        if self._bar is not None:
            self._bar.write(line)
        else:
            self.log(line)

    def _watch(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(min(1.0, self.every)):
            if self._bar is not None:
                done, _, ended, running = self.status()
                self._bar.n = done
                self._bar.set_postfix_str(f"{ended}/{len(self.ends)} ended, {len(running)} under way")
            elif time.monotonic() - last >= self.every:
                last = time.monotonic()
                self.log(self.line())

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        if self._bar is not None:
            self._bar.n = self.status()[0]
            self._bar.close()


class _SyncCancelFilter(logging.Filter):
    """Drops tornado's record of distributed's ``sync`` cancel callback failing: on Ctrl-C in a blocking call (the
    study's wait) that callback can run before its future exists and raise NameError in the IO loop's thread,
    racing the study's own shutdown (distributed 2026.11); anything else passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "sync.<locals>.cancel" not in record.getMessage()


def _drop_sync_cancel_errors() -> None:
    """_SyncCancelFilter on tornado's application logger, once."""
    log = logging.getLogger("tornado.application")
    if not any(isinstance(f, _SyncCancelFilter) for f in log.filters):
        log.addFilter(_SyncCancelFilter())


def _quiet_dask() -> None:
    """Only distributed's and tornado's critical log records from here on (a cluster shut down under Ctrl-C)."""
    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


RUN_COLUMNS = ("status", "end_time", "device", "wall_s", "run_wall_s", "particle_steps_per_s")
"""The study table's columns of a run's record (between its name, scene and parameters and its final measures)."""


def write_table(study: Study, summaries: list, out: str) -> None:
    """``<out>/study.json`` (the summaries) and ``<out>/study.csv``: a row a run, its parameters, status, end time,
    device, wall time [s] (this call's, and run_wall_s: the whole run's), particle-steps/s and every final metric
    (``beads/<bead>/<measure>``, ``flow/<measure>``; vectors left out)."""
    rows, keys = [], []
    for s in summaries:
        record = {**{k: s.get(k) for k in RUN_COLUMNS}, "end_time": (s.get("metrics") or {}).get("time")}
        row = {"name": s["name"], "scene": os.path.basename(s["scene"]), **s["params"], **record}
        row.update({k: v for k, v in (s.get("metrics") or {}).items() if not isinstance(v, list) and k != "time"})
        rows.append(row)
        keys += [k for k in row if k not in keys]
    with open(os.path.join(out, "study.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None or (isinstance(r.get(k), float) and math.isnan(r[k])) else r[k])
                        for k in keys})
    with open(os.path.join(out, "study.json"), "w") as f:
        json.dump({"study": study.name, "file": study.path, "runs": summaries}, f, indent=1, default=str)


def plot_study(out: str, measure: str, against: str | None = None, dest: str | None = None) -> str:
    """A PNG of a final ``measure`` (a study.csv column, e.g. ``beads/bead1/peak_plastic_strain``) against a
    parameter (default: the first column that varies; with several scenes and no varying parameter, the scene), a
    line for each combination of the other varying parameters; runs not done left out. Returns the PNG's path
    (default ``<out>/<measure with / as _>.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = os.path.join(out, "study.csv")
    if not os.path.isfile(path):
        raise InputError(f"{path}: no study table here (run the sweep first, with this --out)")
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f)]
    if not rows or measure not in rows[0]:
        known = [k for k in (rows[0] if rows else {}) if "/" in k]
        raise InputError(f"{path}: no measure {measure!r} (known: {', '.join(known[:12])}, ...)")
    fixed = {"name", *RUN_COLUMNS} | {k for k in rows[0] if "/" in k}
    params = [k for k in rows[0] if k not in fixed and len({r[k] for r in rows}) > 1]
    against = against or (params[0] if params else "scene")
    if against not in rows[0]:
        raise InputError(f"{path}: no parameter {against!r} (varying: {params or ['scene']})")
    others = [p for p in params if p != against]

    def num(v):
        try:
            return float(v)
        except ValueError:
            return v

    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    groups = {}
    for r in rows:
        if r["status"] == "done" and r[measure] != "":
            groups.setdefault(tuple(r[p] for p in others), []).append((num(r[against]), float(r[measure])))
    for key, pts in sorted(groups.items()):
        pts.sort(key=lambda p: (isinstance(p[0], str), p[0]))
        label = ", ".join(f"{p.split('.')[-1]}={v}" for p, v in zip(others, key)) or None
        ax.plot([str(p[0]) if isinstance(p[0], str) else p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
    ax.set_xlabel(against)
    ax.set_ylabel(measure)
    ax.grid(True, alpha=0.3)
    if others:
        ax.legend(fontsize=7)
    fig.tight_layout()
    dest = dest or os.path.join(out, measure.replace("/", "_") + ".png")
    fig.savefig(dest, dpi=130)
    plt.close(fig)
    return dest
