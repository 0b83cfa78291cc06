"""Every output of a meal run behind one interface: the HDF5 file (metrics, snapshots, checkpoint; warpgut.output),
its XDMF sidecar (warpgut.xdmf) and the time-sampled USD stage. An output is written whole or not at all as far as
a resume is concerned: Ctrl-C waits for the output being written (whole_output), a disk that lacks the room for
the next output stops the run before it is begun (Recorder.room), and a write that fails anyway leaves the files as
the last complete output left them."""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import shutil
import signal
import threading

import numpy as np

from warpgut.errors import InputError, InstabilityError, OutputError

LAYER_BYTES = 1 << 30
"""The most a run's USD holds in one layer [bytes]: a longer run writes its frames as value clips of at most this."""


def frames_per_layer(frame_bytes: int, frames: int, layer_bytes: int = LAYER_BYTES) -> int | None:
    """RunUSD's frames_per_layer for a run of ``frames`` frames of ``frame_bytes`` bytes each: None (one file) where
    they fit in ``layer_bytes``, else the most frames a layer of that size holds (at least 1)."""
    if frame_bytes * frames <= layer_bytes:
        return None
    return max(1, int(layer_bytes // max(frame_bytes, 1)))


def run_paths(out: str, name: str) -> tuple[str, str]:
    """(HDF5 path, USD path) of the run of scene ``name`` in the folder ``out``: <out>/<name>.h5, <out>/<name>.usd."""
    return os.path.join(out, f"{name}.h5"), os.path.join(out, f"{name}.usd")


@contextlib.contextmanager
def whole_output():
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
def writing(path: str):
    """Turns the errors of a write to ``path`` (OSError, h5py's and pxr's RuntimeErrors) into OutputError."""
    try:
        yield
    except (OutputError, InstabilityError, InputError):
        raise
    except (OSError, RuntimeError) as e:
        from warpgut.output import _first_line

        raise OutputError(f"{path}: writing the output failed ({_first_line(e)})", path) from e


def usd_looks(scene) -> dict:
    """RunUSD's look arguments from a scene: the beads' colours, the colour field of their points (damage for a
    brittle bead, plastic strain otherwise) and the stomach's opacity."""
    kinds = {b.name: scene.materials[b.material].kind for b in scene.beads}
    return {"bead_colours": {b.name: b.color for b in scene.beads if b.color is not None},
            "bead_fields": {n: "damage" if k == "brittle" else "plasticStrain" for n, k in kinds.items()},
            "wall_opacity": scene.wall_opacity}


class Recorder:
    """The outputs of one meal run in the folder ``out``: <name>.h5 (with <name>.xdmf) and <name>.usd (whose frames
    go to value clips in <name>.clips/ where the run's frames would make it over LAYER_BYTES: frames_per_layer).

    ``start`` makes them for a new run, ``reopen`` continues a run's from its checkpoint; then each output is
    ``write`` (metrics row, a snapshot every ``snapshot_every`` outputs, a USD frame with every ``fluid_stride``-th
    fluid particle), followed by ``checkpoint`` where the run writes one (every ``checkpoint_every`` outputs and at
    the last); ``close`` ends them. ``t_ckpt`` is the time of the last checkpoint [s], which a resume continues from
    (NaN before the first), ``frame`` the number of outputs written. model, info: build_meal's;
    state_bytes: the size of the run's state (the checkpoint's)."""

    def __init__(self, out: str, name: str, *, model, info, scene, fluid_stride: int, snapshot_every: int,
                 state_bytes: int, log=print):
        self.out, self.scene, self.model, self.info, self.log = out, scene, model, info, log
        self.h5_path, self.usd_path = run_paths(out, name)
        self.fluid_stride, self.snapshot_every = int(fluid_stride), int(snapshot_every)
        self.h5 = self.usd = None
        self.t_ckpt, self.frame = math.nan, 0
        self._pool = self._pending = None  # write's worker thread and the output it is writing
        nf, ns, nv = model.fluid_count, model.solid_count, len(info.geometry.mesh.vertices)
        # the room an output takes on disk, at most (checkpoint in full precision beside the last one, a float32
        # snapshot, the USD frame and the part of the USD its save rewrites, a margin): checked before each output
        self._state_bytes = state_bytes + 4 * nf
        self._snapshot_bytes = 28 * model.particle_count + 16 * ns + 12 * nv
        self._frame_bytes = 12 * (nv + 2 * ns + (nf // self.fluid_stride if self.fluid_stride else 0))
        self._geometry_bytes = 24 * (nv + len(info.geometry.mesh.faces) + model.wall_count)
        # a USD frame: the wall's points, a bead particle's point, three primvars and colour, about as much again for
        # the bead surfaces, the fluid's points
        self._usd_frame_bytes = 12 * nv + 48 * ns + 12 * (nf // self.fluid_stride if self.fluid_stride else 0)

    @property
    def paths(self) -> dict:
        from warpgut.xdmf import xdmf_path_of

        return {"usd": self.usd_path, "hdf5": self.h5_path, "xdmf": xdmf_path_of(self.h5_path)}

    def snapshot_due(self) -> bool:
        """Whether the next output writes a particle snapshot."""
        return self.frame % self.snapshot_every == 0

    def room(self, snapshot: bool, start: bool = False) -> None:
        """OutputError (path ``out``, saying what is kept) where the disk lacks the room for the next output."""
        usd_bytes = os.path.getsize(self.usd_path) if os.path.isfile(self.usd_path) else 0
        need = int(1.1 * (self._state_bytes + (self._snapshot_bytes if snapshot else 0) + self._frame_bytes
                          + (self._geometry_bytes if start else 0) + min(usd_bytes, 16 << 20) + (1 << 20)))
        free = shutil.disk_usage(self.out).free
        if free >= need:
            return
        if math.isfinite(self.t_ckpt):
            kept = f"the outputs up to t = {self.t_ckpt:.6g} s are kept: free some space and continue with --resume"
        elif os.path.exists(self.h5_path):
            kept = "no output was complete: free some space and run again with --overwrite"
        else:
            kept = "nothing was written: free some space and run again"
        raise OutputError(f"the disk holding {self.out} has {free / 1e6:.3g} MB free and the next output needs about "
                          f"{need / 1e6:.3g} MB; {kept}", self.out, self.t_ckpt)

    def _new_usd(self):
        from warpgut.output import RunUSD

        frames = math.ceil(float(self.scene.end_time) / float(self.scene.output_interval)) + 1
        per_layer = frames_per_layer(self._usd_frame_bytes, frames, LAYER_BYTES)
        return RunUSD(self.usd_path, time_codes_per_second=1.0 / float(self.scene.output_interval),
                      wall_faces=self.info.geometry.mesh.faces, bead_names=self.info.bead_names,
                      fluid=self.fluid_stride > 0, frames_per_layer=per_layer, **usd_looks(self.scene))

    def start(self, attrs: dict) -> None:
        """A new run's files (replacing a run there): the HDF5 with ``attrs``, the wall's geometry and the beads'
        materials, and the USD stage."""
        from warpgut.output import RunHDF5

        geom, scene = self.info.geometry, self.scene
        self.room(True, start=True)
        with writing(self.h5_path):
            self.h5 = RunHDF5(self.h5_path, attrs, xdmf=True)  # and <scene>.xdmf beside it (warpgut.xdmf)
            self.h5.write_geometry(geom.mesh.vertices, geom.mesh.faces, geom.centreline.points,
                                   self.model.wall_rest_x.numpy())
            self.h5.file["geometry"].attrs["pylorus_point"] = self.info.pylorus_point
            self.h5.file["geometry"].attrs["pylorus_tangent"] = self.info.pylorus_tangent
            mats = [{**vars(scene.materials[b.material]), "name": b.material} for b in scene.beads]
            self.h5.write_bead_info(self.info.bead_names, self.info.bead_diameters, mats)
        try:
            self.usd = self._new_usd()
        except BaseException:
            self.h5.close(quiet=True)
            raise

    def reopen(self, attrs: dict, t0: float, frame: int, frames: int, usd_resume) -> None:
        """A run's files continued from its checkpoint at t0 [s] (output ``frame`` next, ``frames`` snapshots
        kept): what was written after it removed; an HDF5 damaged by a failed write or a kill copied into a fresh
        file up to the checkpoint; usd_resume: the run's reopened RunUSD, or None for a new stage from t0."""
        from warpgut.output import RunHDF5, repair_run_file

        self.t_ckpt, self.frame = t0, int(frame)
        self.room(True)
        try:
            self.h5 = RunHDF5(self.h5_path, attrs, mode="a", xdmf=True)
            self.h5.truncate_to(t0, frames)
        except (KeyError, OSError, RuntimeError, ValueError) as e:  # damaged by a failed write or a kill
            if self.h5 is not None:
                self.h5.close(quiet=True)
            self.log(f"warpgut: {self.h5_path} was damaged ({str(e).splitlines()[0] if str(e) else type(e).__name__})"
                     f": copying the run up to its checkpoint at t = {t0:.4g} s into a fresh file")
            repair_run_file(self.h5_path, frames)
            self.h5 = RunHDF5(self.h5_path, attrs, mode="a", xdmf=True)
            self.h5.truncate_to(t0, frames)
        if usd_resume is not None:
            self.usd = usd_resume
            with writing(self.usd_path):
                self.usd.truncate_after(t0)
        else:  # the HDF5 alone (e.g. brought back from a GPU machine): the playback from here on
            self.usd = self._new_usd()
            self.log(f"warpgut: no {self.usd_path}: a new one from t = {t0:.4g} s (the HDF5 keeps the run from t = 0)")

    def write(self, m, point_width: float, overlap: bool = False) -> None:
        """One output of the Measurement m (warpgut.stomach.probes): its metrics row, a snapshot where due, the USD
        frame at the output's exact time (frame x interval, at most the end time); point_width [m]. With overlap
        the writing goes to a worker thread, on a copy of m, and this returns once the room is checked: the run
        steps on while the snapshot is compressed and the frame written. What such a write raises comes out of the
        next write, flush or checkpoint (each waits for the last write first), so a checkpoint follows its
        outputs on disk."""
        self.flush()
        snapshot = self.snapshot_due()
        self.room(snapshot)
        frame = self.frame
        self.frame += 1
        if not overlap:
            self._write(m, point_width, snapshot, frame)
            return
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="warpgut-output")
        self._pending = self._pool.submit(self._write, copy.deepcopy(m), point_width, snapshot, frame)

    def flush(self) -> None:
        """Waits for the output being written in the background (write with overlap), raising what it raised."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def _write(self, m, point_width: float, snapshot: bool, frame: int) -> None:
        """write's files: output number ``frame`` of m, with its snapshot where ``snapshot``."""
        nf = self.model.fluid_count
        with writing(self.h5_path):
            self.h5.write_metrics(m.time, m.metrics)
            if snapshot:
                self.h5.write_snapshot(m.time, m.snapshot, attrs={"n_fluid": nf})
        x = m.snapshot["x"]
        with writing(self.usd_path):
            self.usd.add_frame(m.time, wall_points=m.wall_vertices, beads=m.beads,
                               fluid_points=x[:nf:self.fluid_stride] if self.fluid_stride else None,
                               point_width=point_width,
                               frame_time=min(frame * float(self.scene.output_interval),
                                              float(self.scene.end_time)))

    def checkpoint(self, t: float, steps: int, arrays: dict, extra: dict) -> None:
        """The checkpoint of the output just written (state ``arrays``; ``extra`` with the next frame added), after
        that output's files (flush)."""
        self.flush()
        with writing(self.h5_path):
            self.h5.write_checkpoint(t, steps, arrays, {**extra, "frame": self.frame})
        self.t_ckpt = t

    def close(self, failed: bool) -> None:
        """Waits for the output being written (flush; what it raised is raised here unless the run failed, whose own
        error stands), saves the USD (unless the run failed: it keeps its last save) and closes the HDF5."""
        error = None
        try:
            self.flush()
        except Exception as e:  # the files are closed first; a failed run's own error stands
            error = None if failed else e
            failed = True
        finally:
            if self._pool is not None:
                self._pool.shutdown()
                self._pool = None
        try:
            if self.usd is not None:
                self.usd.close(save=not failed)
        finally:
            if self.h5 is not None:
                self.h5.close(quiet=failed)
        if error is not None:
            raise error


def read_resume(h5_path: str) -> tuple:
    """(checkpoint as output.read_checkpoint returns it, the run's output interval [s] or None, its neck-gap
    history [[t, neck_gap], ...], its motility table as MotilityTable.to_dict or None where the file does not hold
    it) of the run file a resume continues; InputError for one that cannot be resumed."""
    from warpgut.output import open_h5, read_checkpoint, recover_truncated

    recover_truncated(h5_path)  # a disk-full write can leave the file shorter than its own end address
    try:
        ckpt = read_checkpoint(h5_path)
    except InputError as e:
        if "cannot open as HDF5" not in str(e):
            raise
        raise InputError(f"{e}: this run cannot be resumed; start it again with --overwrite, or give another "
                         f"--out") from None
    # the output frames go on where they stopped (frame * interval): a resumed run keeps its run's interval
    with open_h5(h5_path, "r") as f:
        interval = float(f.attrs.get("output_interval", 0.0)) or None
        neck_history = json.loads(f.attrs.get("neck_gap_from", "[]"))
        try:
            motility = json.loads(f.attrs.get("scene", "{}")).get("motility")
        except (TypeError, ValueError):
            motility = None
    return ckpt, interval, neck_history, motility


def state_bytes(state) -> int:
    """The bytes of a State's arrays (a checkpoint's size)."""
    return sum(a.nbytes for a in state.numpy().values() if isinstance(a, np.ndarray))
