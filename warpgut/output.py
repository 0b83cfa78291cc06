"""Output of a run: HDF5 metrics, snapshots and checkpoints, and time-sampled USD for playback, flushed as they go
(h5py and pxr imported inside the functions only).

A failed write (disk full, permissions) leaves both files as they were after the last complete output: the HDF5's
checkpoint is written beside the previous one and takes its name only when complete, a metrics row counts once its
time is written, and :meth:`RunHDF5.truncate_to` drops a partial row, snapshot or checkpoint, falling back to
:func:`repair_run_file` where the file's own structure was damaged; the USD's incremental save is undone if it
fails (:meth:`RunUSD.add_frame`). Write failures are raised as :class:`~warpgut.errors.OutputError`."""

from __future__ import annotations

import json
import os
import threading

import numpy as np

from warpgut.errors import InputError, OutputError

UNITS = {
    # snapshots/<frame> (per particle: fluid first, then the beads; bead-only arrays per bead particle)
    "x": "m", "v": "m/s", "rho": "kg/m^3", "body": "-", "damage": "1", "plastic_strain": "1", "fragment": "-",
    "kind": "-", "wall_vertices": "m",
    # geometry
    "rest_vertices": "m", "faces": "-", "centreline": "m", "wall_rest_x": "m",
    # checkpoint (warpgut.state.State's arrays, and the particle masses)
    "particle_x": "m", "particle_v": "m/s", "particle_rho": "kg/m^3", "particle_rho_residual": "kg/m^3",
    "particle_pressure": "Pa", "particle_id": "-", "particle_mass": "kg", "solid_stress": "Pa",
    "solid_plastic_strain": "1", "solid_damage": "1", "solid_yield_stress": "Pa", "contact_partner": "-",
    "contact_xi": "m", "wall_x": "m", "wall_v": "m/s", "wall_normal": "1", "wall_area": "m^2", "wall_volume": "m^3",
    # checkpoint of a "pec" run: the last corrector's rates (SolverWCSPH.lagged_rates)
    "rate_acc": "m/s^2", "rate_drho": "kg/(m^3 s)", "rate_dS": "Pa/s",
}
"""The ``unit`` attribute of each dataset a run writes, by dataset name: SI units as text (``m``, ``m/s``,
``kg/m^3``, ``Pa``), ``"1"`` for a dimensionless quantity, ``"-"`` for an index or label (not a quantity),
``"count"`` for a number of things. A name not listed here, nor given to the writer, gets ``"unknown"``."""

METRIC_UNITS = {
    "time": "s",
    "peak_speed": "m/s", "duodenal_volume": "m^3", "sphincter_speed": "m/s", "sphincter_flux": "m^3/s",
    "sphincter_peak_speed": "m/s", "peak_retrograde_speed": "m/s", "peak_forward_speed": "m/s",
    "retrograde_speed_median": "m/s", "retrograde_speed_p95": "m/s", "forward_speed_median": "m/s",
    "forward_speed_p95": "m/s",
    "sphincter_diameter": "m", "transpyloric_flux": "m^3/s", "fluid_mass": "kg", "leaked_particles": "count",
    "max_outside_m": "m", "peak_density_ratio": "1",
    "centroid": "m", "elongation": "1", "fragments": "count", "volume": "m^3", "surface_area": "m^2",
    "average_damage": "1", "peak_plastic_strain": "1", "plastic_strain_p95": "1", "debris_particles": "count",
    "largest_fragment_elongation": "1", "detached_fragments": "count", "detached_volume_fraction": "1",
    "surface_area_with_debris": "m^2",
}
"""The units of the metric series (``metrics/flow/<name>``, ``metrics/beads/<bead>/<name>``) by their last name
(as UNITS)."""

INT_FILL = -1
"""What an integer metric series (a count, stored as int64) reads in the rows that have no value for it (written
before it first appeared, lacking it, or given NaN); float series read NaN there."""


def unit_of(name: str, metric: bool = False) -> str:
    """The unit of a dataset by its name (a metric's by its key's last part; UNITS, METRIC_UNITS), or "unknown"."""
    leaf = name.rsplit("/", 1)[-1]
    return (METRIC_UNITS if metric else UNITS).get(leaf, "unknown")


def _provenance() -> dict:
    """The software and command line that write a run file: versions of warpgut and Warp, ``sys.argv``."""
    import shlex
    import sys

    import warpgut

    try:
        import warp

        warp_version = str(warp.config.version)
    except Exception:  # noqa: BLE001 (a broken Warp install still gets its file written)
        warp_version = "unknown"
    return {"warpgut_version": warpgut.__version__, "warp_version": warp_version,
            "command_line": shlex.join(str(a) for a in sys.argv)}


def _attr(v):
    """An HDF5-storable attribute value: dicts become JSON strings, the rest as given."""
    return json.dumps(v, default=_json_default) if isinstance(v, dict) else v


def _json_default(o):
    return o.tolist() if hasattr(o, "tolist") else str(o)


GZIP_CHUNK_BYTES = 1 << 18
"""Raw bytes per chunk (whole rows along the first axis) of a compressed dataset: a snapshot's 659 154 positions at
dx 0.6 mm are 31 chunks, compressed side by side (_gz)."""

GZIP_LEVEL = 4
"""The deflate level of the compressed datasets (HDF5's and h5py's default)."""

_POOL = None
_POOL_LOCK = threading.Lock()


def _compression_pool():
    """The thread pool that shuffles and deflates chunks (zlib releases the GIL while it compresses), made at first
    use with one thread per CPU core this process may use, up to 16."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            from concurrent.futures import ThreadPoolExecutor

            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
            _POOL = ThreadPoolExecutor(max_workers=max(1, min(16, cores)), thread_name_prefix="warpgut-gzip")
        return _POOL


def _shuffle_deflate(chunk: np.ndarray) -> bytes:
    """One chunk (C-contiguous, the whole chunk's shape) as HDF5's shuffle then deflate filters store it: the bytes
    of equal rank in each element gathered (byte j of element i at j * n + i), then zlib at GZIP_LEVEL."""
    import zlib

    raw = chunk.reshape(-1).view(np.uint8)
    size = chunk.dtype.itemsize
    if size > 1:
        raw = np.ascontiguousarray(raw.reshape(-1, size).T)
    return zlib.compress(raw.tobytes(), GZIP_LEVEL)


def _gz(group, name: str, a: np.ndarray, store_f32: bool = False, unit: str | None = None):
    """A dataset of ``a`` with the shuffle filter and gzip (shuffle puts the bytes of equal rank together: the
    float32 positions of a snapshot then compress to about 0.76 of raw instead of 0.90, the densities to 0.58
    instead of 0.71) and its ``unit`` attribute. The chunks (GZIP_CHUNK_BYTES of whole rows) are filtered in a
    thread pool and written as they are (h5py write_direct_chunk), so that a snapshot's compression takes the
    machine's cores instead of one; the file is the one HDF5's own filters would write, read by any HDF5 reader."""
    a = np.asarray(a)
    if store_f32 and a.dtype.kind == "f":
        a = a.astype(np.float32)
    if a.size <= 1:
        d = group.create_dataset(name, data=a)
    elif a.dtype.kind not in "biuf":  # text and records: HDF5's own filters
        d = group.create_dataset(name, data=a, compression="gzip", compression_opts=GZIP_LEVEL, shuffle=True)
    else:
        a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("="))  # native order: the chunks' bytes as stored
        row_bytes = max(1, a[:1].nbytes)
        rows = int(max(1, min(len(a), GZIP_CHUNK_BYTES // row_bytes)))
        d = group.create_dataset(name, shape=a.shape, dtype=a.dtype, chunks=(rows,) + a.shape[1:],
                                 compression="gzip", compression_opts=GZIP_LEVEL, shuffle=True)
        pieces = []
        for start in range(0, len(a), rows):
            piece = a[start:start + rows]
            if len(piece) < rows:  # the edge chunk is stored whole, its rows past the end as the fill value 0
                piece = np.concatenate([piece, np.zeros((rows - len(piece),) + a.shape[1:], a.dtype)])
            pieces.append(piece)
        zero = (0,) * (a.ndim - 1)
        for k, blob in enumerate(_compression_pool().map(_shuffle_deflate, pieces)):
            d.id.write_direct_chunk((k * rows,) + zero, blob)
    d.attrs["unit"] = unit or unit_of(name)
    return d


def open_h5(path: str, mode: str = "r"):
    """An HDF5 file with a clear error for a missing or unreadable one; read mode takes no file lock, so the
    outputs of a run still being written can be read."""
    import h5py

    if mode != "w" and not os.path.isfile(path):
        raise InputError(f"{path}: no such HDF5 file")
    try:
        return h5py.File(path, mode, locking=False) if mode == "r" else h5py.File(path, mode)
    except OSError as e:
        raise InputError(f"{path}: cannot open as HDF5 ({e})") from e


def read_checkpoint(path: str):
    """Reads the last checkpoint of a run file.

    Returns ``(time [s], step, arrays, extra, frames)``: the arrays bit-exact as written, ``extra`` the dict given
    to :meth:`RunHDF5.write_checkpoint`, ``frames`` the snapshot count at the checkpoint.
    Raises :class:`InputError` naming the file if it is missing, unreadable or holds no complete checkpoint.
    """
    with open_h5(path, "r") as f:
        last_error = None
        # "checkpoint" first; a crash between deleting the old checkpoint and renaming the new one leaves only a
        # complete "checkpoint_tmp"
        for name in ("checkpoint", "checkpoint_tmp"):
            g = f.get(name)
            if g is None or (name == "checkpoint_tmp" and not g.attrs.get("complete", False)):
                continue
            try:
                arrays = {k: d[()] for k, d in g.items()}
                a = g.attrs
                return float(a["time"]), int(a["step"]), arrays, json.loads(a["extra"]), int(a["frames"])
            except (KeyError, OSError, RuntimeError, ValueError) as e:  # a damaged group: try the other
                last_error = e
        if last_error is not None:
            raise InputError(f"{path}: its checkpoint cannot be read ({last_error}); the run cannot be resumed from "
                             f"this file")
        raise InputError(f"{path}: no checkpoint in this file (the run stopped before its first output was complete); "
                         f"start the run again with --overwrite")


def run_wall_seconds(f) -> float | None:
    """The run's wall seconds of stepping and outputs from t = 0 to its last checkpoint, over every call that ran it
    (warpgut.stomach.run.MealRun keeps them in the checkpoint), of an open run file f: its checkpoint's, or the
    attribute ``run_wall_s`` a copy without the checkpoint keeps (tools/compact_run.py); None for a run written
    before they were kept."""
    if "run_wall_s" in f.attrs:
        return float(f.attrs["run_wall_s"])
    if "checkpoint" in f:
        value = json.loads(f["checkpoint"].attrs.get("extra", "{}")).get("wall_s")
        return None if value is None else float(value)
    return None


def recover_truncated(path: str) -> bool:
    """Makes an HDF5 file that a failed write left shorter than its own end-of-file address openable again: extends
    it with zeros to that address (the bytes that never reached the disk belong to the output being written when the
    write failed, which a resume drops). Returns True if the file was extended; a file that opens, or fails to open
    for another reason, is left as it is."""
    import re

    import h5py

    try:
        h5py.File(path, "r", locking=False).close()
        return False
    except OSError as e:
        m = re.search(r"truncated file: eof = (\d+).*stored_eof = (\d+)", str(e))
        if not m or int(m.group(2)) <= int(m.group(1)) or int(m.group(1)) != os.path.getsize(path):
            return False
        with open(path, "r+b") as f:
            f.truncate(int(m.group(2)))
        return True


def repair_run_file(path: str, frames: int | None = None) -> str:
    """Rewrites a run's HDF5 whose structure a failed write or a kill damaged, keeping what a resume needs and every
    output up to its checkpoint: the attributes, ``geometry``, ``beads``, the metrics rows up to the checkpoint's time,
    the snapshots before its frame count (``frames``, default the checkpoint's; an unreadable one is left out) and
    the checkpoint, copied into ``<path>.repair`` and then moved over ``path``. Returns ``path``; InputError (the file
    left as it was) if the checkpoint itself cannot be read, OutputError if the copy cannot be written."""
    import h5py
    import numpy as np

    t0, _, _, _, ck_frames = read_checkpoint(path)
    frames = ck_frames if frames is None else int(frames)
    tmp = path + ".repair"
    try:
        with h5py.File(path, "r", locking=False) as src, h5py.File(tmp, "w") as dst:
            for k, v in src.attrs.items():
                dst.attrs[k] = v
            for name in src:
                if name not in ("metrics", "snapshots", "checkpoint", "checkpoint_tmp"):
                    try:
                        src.copy(src[name], dst, name=name)
                    except (KeyError, OSError, RuntimeError, ValueError):
                        pass  # geometry and beads are written again by nothing; plots then skip them
            g = src.get("checkpoint")
            ok = g is not None and "time" in g.attrs and float(g.attrs["time"]) == t0
            src.copy(g if ok else src["checkpoint_tmp"], dst, name="checkpoint")
            m = dst.create_group("metrics")
            if "metrics" in src and "time" in src["metrics"]:
                t = src["metrics/time"][()]
                later = np.nonzero(t > t0)[0]
                n = int(later[0]) if later.size else t.shape[0]
                series = {}

                def collect(k, o):  # returns None: visititems stops at the first callback that returns a value
                    if isinstance(o, h5py.Dataset):
                        series[k] = o

                src["metrics"].visititems(collect)
                for k, d in series.items():  # each as it was: its dtype, fill value and unit
                    fill = d.fillvalue if d.fillvalue is not None else np.nan
                    data = np.full((n,) + d.shape[1:], fill, dtype=d.dtype)
                    k_rows = min(n, d.shape[0])
                    data[:k_rows] = d[:k_rows]
                    r = m.create_dataset(k, data=data, maxshape=(None,) + d.shape[1:], chunks=(1024,) + d.shape[1:],
                                         dtype=d.dtype, fillvalue=fill)
                    for a, v in d.attrs.items():
                        r.attrs[a] = v
            s = dst.create_group("snapshots")
            for i in range(frames):
                name = f"{i:06d}"
                if "snapshots" in src and name in src["snapshots"]:
                    try:
                        src.copy(src["snapshots"][name], s, name=name)
                    except (KeyError, OSError, RuntimeError, ValueError):
                        if name in s:
                            del s[name]
    except InputError:
        raise
    except (KeyError, RuntimeError, ValueError) as e:
        _remove_quietly(tmp)
        raise InputError(f"{path}: damaged beyond repair ({e}); the run cannot be resumed from this file") from e
    except OSError as e:
        _remove_quietly(tmp)
        raise OutputError(f"{path}: repairing it failed while writing {tmp} ({e}); free some space and resume again",
                          tmp) from e
    os.replace(tmp, path)
    return path


def _metric_row(key: str, v: np.ndarray, dtype) -> np.ndarray:
    """One row's value of metric ``key`` as its series stores it: float64, or int64 with NaN as INT_FILL."""
    if dtype.kind == "f":
        return v.astype(np.float64)
    if v.dtype.kind in "iub":
        return v.astype(np.int64)
    f = v.astype(np.float64)
    finite = np.isfinite(f)
    if np.any(finite & (f != np.round(f))):
        raise InputError(f"metric {key!r} is an integer series (a count) and got the non-integral value {v.tolist()}")
    return np.where(finite, np.where(finite, f, 0.0).astype(np.int64), INT_FILL)


def _remove_quietly(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


class RunHDF5:
    """One HDF5 file for a run: attributes, ``geometry``, ``beads``, ``metrics/<key>`` time series,
    ``snapshots/<frame:06d>`` and one ``checkpoint`` (replaced each time). Every write is flushed. Every dataset
    carries a ``unit`` attribute (UNITS, METRIC_UNITS, or the writer's ``units``); the root attributes hold
    ``warpgut_version``, ``warp_version`` and ``command_line`` (``sys.argv``, shell-quoted) of the run that made the
    file, and ``resumes`` (JSON: a list of the same three for each reopening with ``mode="a"``).

    ``mode="a"`` reopens an existing file to continue it (resume): metrics append to the existing datasets and
    snapshot frames continue from the existing count. ``xdmf=True`` keeps the file's XDMF sidecars
    (warpgut.xdmf: ``<name>.xdmf`` and ``<name>.xdmf2`` beside it) up to date: written when the file is made,
    after :meth:`write_geometry`, after each snapshot, after :meth:`truncate_to` and on :meth:`close`.
    """

    read_checkpoint = staticmethod(read_checkpoint)

    def __init__(self, path: str, attrs: dict | None = None, *, mode: str = "w", xdmf: bool = False):
        import h5py

        if mode not in ("w", "a"):
            raise InputError(f"RunHDF5 mode must be 'w' or 'a', got {mode!r}")
        if mode == "w":
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path = path
        try:
            self.file = open_h5(path, mode)
        except InputError:
            raise
        except OSError as e:
            raise OutputError(f"{path}: cannot be written ({e})", path) from e
        made = _provenance()
        if mode == "w":
            for k, v in made.items():
                self.file.attrs[k] = v
        else:
            resumes = json.loads(self.file.attrs.get("resumes", "[]"))
            self.file.attrs["resumes"] = json.dumps(resumes + [made])
        for k, v in (attrs or {}).items():
            if v is not None:
                self.file.attrs[k] = _attr(v)
        self.metrics = self.file.require_group("metrics")
        self.snapshots = self.file.require_group("snapshots")
        if "time" not in self.metrics:
            self.metrics.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(1024,), dtype="f8")
        self._time = self.metrics["time"]
        if "unit" not in self._time.attrs:
            self._time.attrs["unit"] = "s"
        self._series = {}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name != "time":
                self._series[name] = obj

        self.metrics.visititems(visit)
        self.rows = self._time.shape[0]
        for d in self._series.values():  # a crash in the middle of a row leaves some series one longer
            d.resize(self.rows, axis=0)
        self.frames = len(self.snapshots)
        self.file.flush()
        self._xdmf = None
        if xdmf:
            from warpgut.xdmf import XdmfSidecar

            self._xdmf = XdmfSidecar(path)
            if mode == "w":
                self._xdmf.refresh(self.file)

    def _refresh_xdmf(self) -> None:
        if self._xdmf is not None:
            self._xdmf.refresh(self.file)

    def write_geometry(self, rest_vertices: np.ndarray, faces: np.ndarray, centreline: np.ndarray,
                       wall_rest_x: np.ndarray | None = None) -> None:
        """Writes group ``geometry`` once: rest wall mesh vertices [V,3] [m], faces [F,3] (vertex indices),
        centreline [C,3] [m] and optionally the rest wall particle positions [W,3] [m]; skipped if already
        present."""
        if "geometry" in self.file:
            return
        g = self.file.create_group("geometry")
        _gz(g, "rest_vertices", rest_vertices)
        _gz(g, "faces", faces)
        _gz(g, "centreline", centreline)
        if wall_rest_x is not None:
            _gz(g, "wall_rest_x", wall_rest_x)
        self.file.flush()
        self._refresh_xdmf()

    def write_bead_info(self, names: list[str], diameters, materials: list[dict]) -> None:
        """Writes group ``beads`` (attrs ``names``, ``diameters`` [m]) with a subgroup per bead (attrs ``diameter``
        [m], ``material`` as JSON, ``body`` index); replaces an earlier one."""
        if "beads" in self.file:
            del self.file["beads"]
        g = self.file.create_group("beads")
        g.attrs["names"] = list(names)
        g.attrs["diameters"] = np.asarray(diameters, dtype=np.float64)
        for i, (n, d, m) in enumerate(zip(names, diameters, materials, strict=True)):
            b = g.create_group(n)
            b.attrs["diameter"] = float(d)
            b.attrs["material"] = json.dumps(m, default=_json_default)
            b.attrs["body"] = i
        self.file.flush()

    def write_metrics(self, time: float, metrics: dict, units: dict | None = None) -> None:
        """Appends one row at ``time`` [s]: each value (float, int or 1-D array) to ``metrics/<key>`` ([T] or
        [T,k]). A series is made at the key's first value: int64 for an integer value (a count), float64 for any
        other, with attribute ``unit`` (``units[key]``, else METRIC_UNITS by the key's last part). Rows before a
        key first appears, and rows that lack a known key, read NaN in a float series and INT_FILL (-1) in an
        integer one, as does a NaN given to an integer series; a non-integral value for one is refused
        (InputError)."""
        n = self.rows
        row = {}
        for k, v in metrics.items():  # every value checked before any is written
            if k == "time":
                raise InputError("metric key 'time' is reserved for metrics/time")
            v = np.asarray(v)
            d = self._series.get(k)
            dtype = d.dtype if d is not None else np.dtype("i8" if v.dtype.kind in "iub" else "f8")
            row[k] = _metric_row(k, v, dtype)
        for k, v in row.items():
            d = self._series.get(k)
            if d is None:
                integer = v.dtype.kind == "i"
                d = self.metrics.create_dataset(k, shape=(n,) + v.shape, maxshape=(None,) + v.shape,
                                                chunks=(1024,) + v.shape, dtype=v.dtype,
                                                fillvalue=INT_FILL if integer else np.nan)
                d.attrs["unit"] = (units or {}).get(k) or unit_of(k, metric=True)
                self._series[k] = d
            d.resize(n + 1, axis=0)
            d[n] = v
        for d in self._series.values():
            if d.shape[0] == n:
                d.resize(n + 1, axis=0)  # unwritten rows read the NaN fill value
        self._time.resize((n + 1,))  # last: a row counts once its time is there
        self._time[n] = time
        self.rows = n + 1
        self.file.flush()

    def write_snapshot(self, time: float, arrays: dict, attrs: dict | None = None, units: dict | None = None) -> int:
        """Writes ``snapshots/<frame:06d>`` (attr ``time`` [s], and ``attrs``) with each array shuffled and
        gzip-compressed, floats as float32, integers kept, each with attribute ``unit`` (``units[name]``, else
        UNITS); returns the frame index."""
        g = self.snapshots.create_group(f"{self.frames:06d}")
        g.attrs["time"] = float(time)
        for k, v in (attrs or {}).items():
            g.attrs[k] = _attr(v)
        for k, a in arrays.items():
            _gz(g, k, a, store_f32=True, unit=(units or {}).get(k))
        self.frames += 1
        self.file.flush()
        self._refresh_xdmf()
        return self.frames - 1

    def write_checkpoint(self, time: float, step: int, arrays: dict, extra: dict | None = None,
                         units: dict | None = None) -> None:
        """Replaces group ``checkpoint``: arrays in full precision (each with attribute ``unit``: ``units[name]``,
        else UNITS), attrs ``time`` [s], ``step``, ``frames`` and ``extra`` (JSON). Written under a temporary name
        first, so a crash leaves the previous one valid."""
        f = self.file
        if "checkpoint_tmp" in f:
            del f["checkpoint_tmp"]
        g = f.create_group("checkpoint_tmp")
        for k, a in arrays.items():
            g.create_dataset(k, data=np.asarray(a)).attrs["unit"] = (units or {}).get(k) or unit_of(k)
        g.attrs["time"] = float(time)
        g.attrs["step"] = int(step)
        g.attrs["frames"] = self.frames
        g.attrs["extra"] = json.dumps(extra or {}, default=_json_default)
        g.attrs["complete"] = True
        f.flush()
        if "checkpoint" in f:
            del f["checkpoint"]
        f.move("checkpoint_tmp", "checkpoint")
        f.flush()

    def truncate_to(self, time: float, frames: int | None = None) -> None:
        """Drops what was written after the checkpoint a resume goes on from: metric rows later than ``time`` [s],
        snapshots from frame ``frames`` on (default: those later than ``time``, or without a time: a partial one) and
        an incomplete ``checkpoint_tmp``; a complete ``checkpoint_tmp`` without a ``checkpoint`` (a crash between the
        two steps of :meth:`write_checkpoint`) takes the checkpoint's name. Raises what h5py raises where the file's
        structure is damaged (see :func:`repair_run_file`)."""
        f = self.file
        if "checkpoint" not in f and "checkpoint_tmp" in f and f["checkpoint_tmp"].attrs.get("complete", False):
            f.move("checkpoint_tmp", "checkpoint")
        if "checkpoint_tmp" in f:
            del f["checkpoint_tmp"]
        t = self._time[()]
        later = np.nonzero(t > time)[0]
        n = int(later[0]) if later.size else t.shape[0]
        for d in (self._time, *self._series.values()):
            if d.shape[0] != n:
                d.resize(n, axis=0)
        self.rows = n
        drop = [k for k, g in self.snapshots.items()
                if (int(k) >= frames if frames is not None and k.isdigit() else
                    "time" not in g.attrs or g.attrs["time"] > time)]
        for name in drop:
            del self.snapshots[name]
        self.frames = max((int(k) + 1 for k in self.snapshots if k.isdigit()), default=0)
        self.file.flush()
        self._refresh_xdmf()

    def close(self, *, quiet: bool = False) -> None:
        """Closes the file (OutputError if its last flush fails); ``quiet`` (after a failed write) swallows the errors
        of closing it instead: the write's error is the one reported, and what reached the disk before it stays."""
        if self.file:
            try:
                if not quiet:
                    self._refresh_xdmf()
            finally:
                f, self.file = self.file, None
                try:
                    f.close()
                except (OSError, RuntimeError) as e:
                    if not quiet:
                        raise OutputError(f"{self.path}: closing it failed ({e})", self.path) from e

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close(quiet=exc[0] is not None)


COLOUR_RAMP = np.array([[0.267, 0.005, 0.329], [0.230, 0.322, 0.546], [0.128, 0.567, 0.551],
                        [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]], np.float32)
"""The bead points' displayColor ramp (viridis at 0, 1/4, 1/2, 3/4, 1; linear between): dark purple at 0 to yellow
at the field's top of scale (COLOUR_SCALE)."""

COLOUR_SCALE = {"damage": 1.0, "plasticStrain": 1.0}
"""The value of each colour field drawn at the ramp's top [-]: damage 1 (fully damaged), plastic strain 1 (and
above). docs/outputs.md has the legend."""

WALL_OPACITY = 0.3
"""The stomach mesh's displayOpacity in a run's USD where the scene sets none: the beads inside stay visible."""


def colour_ramp(value: np.ndarray, top: float) -> np.ndarray:
    """RGB [n, 3] float32 of COLOUR_RAMP for ``value`` [n] over [0, top] (clamped)."""
    q = np.clip(np.nan_to_num(np.asarray(value, np.float64) / top), 0.0, 1.0) * (len(COLOUR_RAMP) - 1)
    k = np.minimum(q.astype(np.int64), len(COLOUR_RAMP) - 2)
    f = (q - k)[:, None].astype(np.float32)
    return (1.0 - f) * COLOUR_RAMP[k] + f * COLOUR_RAMP[k + 1]


class RunUSD:
    """Time-sampled USD of a run for playback: ``/Run/Stomach`` (wall mesh, semi-transparent, with
    ``PhysicsCollisionAPI``), ``/Run/Beads/<name>`` (points with primvars ``damage``, ``plasticStrain``, ``fragment``
    and a vertex ``displayColor`` of the bead's colour field, ``warpgut:colourField``: damage for a brittle bead,
    plastic strain otherwise, on COLOUR_RAMP), ``/Run/BeadSurfaces/<name>`` (the surfaces the area measure computes,
    a ``UsdGeom.Mesh`` whose topology is sampled with its points, in the bead's scene colour, with
    ``PhysicsCollisionAPI``), ``/Run/Paths/<name>`` (centroid path so far, linear curve) and ``/Run/Fluid``
    (points). A frame for the output time ``frame_time`` [s] gets time code ``frame_time * time_codes_per_second``
    (rounded to 1e-6), so that the frames of a run at a fixed output interval fall on integer codes, and ``/Run``'s
    ``warpgut:time`` holds the simulated time of its state (at most one step later); only changing attributes are
    sampled, and the stage is saved after each frame. The stage states metres and kilograms per unit (1).

    ``frames_per_layer`` N (default None: every frame in the one file) writes the time samples as USD value clips
    instead: frames kN .. kN + N - 1 in the layer ``<stem>.clips/<k:05d>.usdc`` beside the file, which keeps the
    prims, the static attributes and the clip set of ``/Run`` (identity time mapping, clip k active from its first
    frame's code): a viewer opens the one file, and no layer grows past N frames.

    ``RunUSD.reopen(path)`` opens an existing file to continue it (resume; see :meth:`truncate_after`). A save that
    fails (disk full) is undone on the file, which then holds the frames before it, and raises OutputError; the
    stage is not saved again.
    """

    def __init__(self, path: str, *, time_codes_per_second: float, wall_faces: np.ndarray, bead_names: list[str],
                 fluid: bool = True, up_axis: str = "Z", meters_per_unit: float = 1.0,
                 bead_colours: dict | None = None, bead_fields: dict | None = None,
                 wall_opacity: float = WALL_OPACITY, frames_per_layer: int | None = None):
        """bead_colours: per bead name its RGB in [0, 1] (the scene's displayColor; default grey); bead_fields: per
        bead name the colour field of its points, "damage" or "plasticStrain" (default plasticStrain);
        wall_opacity: the stomach's displayOpacity in [0, 1]; frames_per_layer: see the class (an int >= 1)."""
        from pxr import Usd, UsdGeom, UsdPhysics

        from warpgut import schema

        schema.register()
        if not 0.0 <= float(wall_opacity) <= 1.0:  # the arguments before the file is touched
            raise InputError(f"the stomach's opacity must lie in [0, 1], got {wall_opacity!r}")
        for name, field in (bead_fields or {}).items():
            if field not in COLOUR_SCALE:
                raise InputError(f"bead {name!r}: the colour field must be one of {sorted(COLOUR_SCALE)}, got {field!r}")
        if frames_per_layer is not None and (isinstance(frames_per_layer, bool) or int(frames_per_layer) < 1
                                             or int(frames_per_layer) != frames_per_layer):
            raise InputError(f"frames_per_layer must be a whole number >= 1 (or None), got {frames_per_layer!r}")
        try:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            if os.path.exists(path):
                os.remove(path)
            _remove_clips(path)
            stage = Usd.Stage.CreateNew(path)
        except (OSError, RuntimeError) as e:
            raise OutputError(f"{path}: cannot be created ({_first_line(e)})", path) from e
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis.upper() == "Z" else UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
        UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(time_codes_per_second)
        stage.SetFramesPerSecond(time_codes_per_second)
        stage.SetStartTimeCode(0.0)
        stage.SetEndTimeCode(0.0)
        _define_sampled(stage, bead_names, fluid)
        _define_looks(stage, wall_faces, bead_names, bead_colours or {}, bead_fields or {}, wall_opacity)
        run = stage.GetPrimAtPath("/Run")
        stage.SetDefaultPrim(run)
        if frames_per_layer is not None:
            run.SetCustomDataByKey("warpgut:framesPerLayer", int(frames_per_layer))
            clips = Usd.ClipsAPI(run)
            clips.SetClipPrimPath("/Run")
            clips.SetClipAssetPaths([])
            clips.SetClipActive([])
        self.path, self.stage = path, stage
        self._clip = None
        self._save()
        self._bind(path, stage)

    @classmethod
    def reopen(cls, path: str) -> RunUSD:
        """Opens an existing run USD to append to it; bead names, fluid, time codes and clip layers come from the
        file."""
        from pxr import Usd

        if not os.path.isfile(path):
            raise InputError(f"{path}: no such USD file")
        damaged = (f"{path}: damaged or not a warpgut run USD ({{}}); move it away and resume again: the resume "
                   f"then writes a new one from the checkpoint (the HDF5 keeps the run from t = 0)")
        try:
            stage = Usd.Stage.Open(path)
        except RuntimeError as e:  # pxr's Tf.ErrorException: not a USD file, truncated, damaged
            raise InputError(damaged.format(_first_line(e))) from None
        if stage is None or not stage.GetPrimAtPath("/Run/Stomach") or not stage.GetPrimAtPath("/Run/Beads"):
            raise InputError(damaged.format("no /Run/Stomach or /Run/Beads"))
        self = cls.__new__(cls)
        self._clip = None
        try:
            self._bind(path, stage)
            missing = [p for p in self._clip_paths() if not os.path.isfile(p)]
            if missing:
                raise RuntimeError(f"its clip layer {missing[0]} is missing")
        except RuntimeError as e:
            raise InputError(damaged.format(_first_line(e))) from None
        return self

    def _bind(self, path: str, stage) -> None:
        """Handles on the composed stage: the sampled prims (``self.view``), the beads' colour fields, the clip
        layout, the frame count and the centroid histories."""
        self.path, self.stage = path, stage
        self.time_codes_per_second = stage.GetTimeCodesPerSecond()
        self.view = _Sampled(stage)
        self._fields = {n: p.GetPrim().GetAttribute("warpgut:colourField").Get() for n, p in self.view.beads.items()}
        run = stage.GetPrimAtPath("/Run")
        self.frames_per_layer = run.GetCustomDataByKey("warpgut:framesPerLayer")
        self._load_history()

    def _load_history(self) -> None:
        """Centroid histories [m] and frame count from the file's last samples."""
        from pxr import Usd

        codes = self.view.mesh.GetPointsAttr().GetTimeSamples()
        self.frames = len(codes)
        self._history = {}
        for n, c in self.view.paths.items():
            pts = c.GetPointsAttr().Get(Usd.TimeCode(codes[-1])) if codes else None
            self._history[n] = [tuple(p) for p in pts] if pts else []

    def _clip_paths(self) -> list[str]:
        """Absolute paths of the clip layers, in order ([] without clips)."""
        from pxr import Usd

        if not self.frames_per_layer:
            return []
        assets = Usd.ClipsAPI(self.stage.GetPrimAtPath("/Run")).GetClipAssetPaths() or []
        base = os.path.dirname(os.path.abspath(self.path))
        return [os.path.normpath(os.path.join(base, a.path)) for a in assets]

    def _target(self, code: float):
        """The _Sampled handles a frame at time code ``code`` writes to: the stage's own, or those of the clip layer
        of frame ``self.frames`` (opened, or made and added to ``/Run``'s clip set, as it begins)."""
        from pxr import Sdf, Usd

        if not self.frames_per_layer:
            return self.view
        k = self.frames // int(self.frames_per_layer)
        if self._clip is not None and self._clip[0] == k:
            return self._clip[2]
        paths = self._clip_paths()
        if k < len(paths):
            clip_path = paths[k]
            stage = Usd.Stage.Open(clip_path)
        else:
            stem = os.path.splitext(os.path.basename(self.path))[0]
            rel = f"./{stem}.clips/{k:05d}.usdc"
            clip_path = os.path.join(os.path.dirname(os.path.abspath(self.path)), rel)
            os.makedirs(os.path.dirname(clip_path), exist_ok=True)
            if os.path.exists(clip_path):
                os.remove(clip_path)
            stage = Usd.Stage.CreateNew(clip_path)
            _define_sampled(stage, list(self.view.beads), self.view.fluid is not None)
            stage.GetRootLayer().Save()
            clips = Usd.ClipsAPI(self.stage.GetPrimAtPath("/Run"))
            clips.SetClipAssetPaths([*(clips.GetClipAssetPaths() or []), Sdf.AssetPath(rel)])
            clips.SetClipActive([*[tuple(a) for a in (clips.GetClipActive() or [])], (float(code), float(k))])
        self._clip = (k, clip_path, _Sampled(stage), stage)
        return self._clip[2]

    def time_code(self, time: float) -> float:
        """The time code of a frame at ``time`` [s]."""
        return round(time * self.time_codes_per_second, 6)

    def add_frame(self, time: float, *, wall_points: np.ndarray, beads: dict, fluid_points: np.ndarray | None = None,
                  point_width: float, frame_time: float | None = None) -> None:
        """Writes one frame of the state at ``time`` [s] for the output time ``frame_time`` [s] (default ``time``):
        wall vertices [V,3] [m]; per bead name a dict of ``points`` [n,3] [m], ``damage`` [n], ``plastic_strain``
        [n], ``fragment`` [n] (int), ``centroid`` [3] [m] and optionally ``surface``, (vertices [V,3] [m],
        triangles [F,3]); fluid particle positions [m,3] [m]; ``point_width`` [m] (set once, not sampled). Saves
        the stage (and the frame's clip layer)."""
        from pxr import Sdf, Usd, UsdGeom, Vt

        tc = Usd.TimeCode(self.time_code(time if frame_time is None else frame_time))
        first = self.frames == 0
        out = self._target(tc.GetValue())
        with Sdf.ChangeBlock():
            if out.run_time:
                out.run_time.Set(float(time), tc)
            _set_points(out.mesh, wall_points, tc)
            for name, b in beads.items():
                self._add_bead(out, name, b, tc)
            if out.fluid is not None and fluid_points is not None:
                _set_points(out.fluid, fluid_points, tc)
        view = self.view
        for g in [view.beads[n] for n in beads] + [view.paths[n] for n in beads] + [view.fluid]:
            if g is not None and not g.GetWidthsAttr().HasAuthoredValue():  # constant: one default, no samples
                g.CreateWidthsAttr(Vt.FloatArray([point_width]))
                g.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        if first:
            self.stage.SetStartTimeCode(tc.GetValue())
        self.stage.SetEndTimeCode(max(self.stage.GetEndTimeCode(), tc.GetValue()))
        self.frames += 1
        self._save()

    def _add_bead(self, out, name: str, b: dict, tc) -> None:
        """One bead's samples at time code tc into the _Sampled handles ``out`` (add_frame's ``beads[name]``)."""
        from pxr import UsdGeom, Vt

        p = out.beads[name]
        _set_points(p, b["points"], tc)
        pv = UsdGeom.PrimvarsAPI(p.GetPrim())
        fields = {"damage": np.asarray(b["damage"], np.float32),
                  "plasticStrain": np.asarray(b["plastic_strain"], np.float32)}
        for key, val in fields.items():
            pv.GetPrimvar(key).Set(Vt.FloatArray.FromNumpy(val), tc)
        pv.GetPrimvar("fragment").Set(Vt.IntArray.FromNumpy(np.asarray(b["fragment"], np.int32)), tc)
        field = self._fields.get(name)
        if field in COLOUR_SCALE:
            p.GetDisplayColorPrimvar().Set(Vt.Vec3fArray.FromNumpy(colour_ramp(fields[field], COLOUR_SCALE[field])), tc)
        if b.get("surface") is not None and name in out.surfaces:
            verts, tris = b["surface"]
            tris = np.ascontiguousarray(tris, np.int32).reshape(-1, 3)
            m = out.surfaces[name]
            _set_points(m, verts, tc)
            m.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(tris), 3, np.int32)), tc)
            m.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(tris.reshape(-1)), tc)
        hist = self._history[name]
        hist.append(tuple(float(x) for x in b["centroid"]))
        c = out.paths[name]
        _set_points(c, np.array(hist), tc)
        c.GetCurveVertexCountsAttr().Set(Vt.IntArray([len(hist)]), tc)

    def truncate_after(self, time: float) -> None:
        """Removes every time sample later than ``time`` [s] (frames written after the checkpoint resumed), and the
        clip layers left without a frame."""
        from pxr import Usd

        tc = self.time_code(time)
        self._clip = None
        layers = [self.stage]
        if self.frames_per_layer:  # the clip layers of later frames go; the others lose their later samples
            clips = Usd.ClipsAPI(self.stage.GetPrimAtPath("/Run"))
            active = [tuple(a) for a in (clips.GetClipActive() or [])]
            keep = sum(1 for a in active if a[0] <= tc)
            paths = self._clip_paths()
            for p in paths[keep:]:
                os.remove(p)
            clips.SetClipAssetPaths(list(clips.GetClipAssetPaths())[:keep])
            clips.SetClipActive(active[:keep])
            layers += [Usd.Stage.Open(p) for p in paths[:keep]]
        end = self.stage.GetStartTimeCode()
        for st in layers:
            for prim in st.Traverse():
                for a in prim.GetAttributes():
                    for t in a.GetTimeSamples():
                        if t > tc:
                            a.ClearAtTime(t)
                        else:
                            end = max(end, t)
        for st in layers[1:]:
            st.GetRootLayer().Save()
        self.stage.SetEndTimeCode(end)
        self._load_history()
        self._save()

    def _save(self) -> None:
        """Saves the frame's clip layer (if any) and the stage; if a save fails, puts that file back as the last
        save left it (the crate format saves in place: it overwrites its table of contents and the sections after
        its value data, which are kept here first) and raises OutputError. Nothing is saved after a failure."""
        if self.stage is None:
            return
        files = ([(self._clip[1], self._clip[3])] if self._clip is not None else []) + [(self.path, self.stage)]
        for path, stage in files:
            backup = _crate_tail(path)
            try:
                error = None if stage.GetRootLayer().Save() else "the layer was not saved"
            except RuntimeError as e:  # pxr's Tf.ErrorException (disk full, permissions)
                error = _first_line(e)
            if error is not None:
                self.stage = None
                restored = _restore_crate_tail(path, backup)
                raise OutputError(f"{path}: saving a frame failed ({error})"
                                  + ("; the file keeps the frames before it" if restored else ""), self.path) from None

    def close(self, *, save: bool = True) -> None:
        """Saves (unless ``save`` is False: after a failed write elsewhere) and lets go of the stage; nothing is
        saved after a failed save."""
        if self.stage is not None:
            if save:
                self._save()
            self.stage = None
            self._clip = None


class _Sampled:
    """Handles on the time-sampled prims of a run stage (or of one of its clip layers): ``run_time`` (/Run's
    warpgut:time), ``mesh`` (/Run/Stomach), ``beads``, ``surfaces``, ``paths`` (by bead name) and ``fluid`` (or
    None)."""

    def __init__(self, stage):
        from pxr import UsdGeom

        self.run_time = stage.GetPrimAtPath("/Run").GetAttribute("warpgut:time")
        self.mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach"))
        self.beads = {p.GetName(): UsdGeom.Points(p) for p in stage.GetPrimAtPath("/Run/Beads").GetChildren()}
        surfaces = stage.GetPrimAtPath("/Run/BeadSurfaces")  # absent in a run written before they were
        self.surfaces = {p.GetName(): UsdGeom.Mesh(p) for p in surfaces.GetChildren()} if surfaces else {}
        self.paths = {n: UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/Run/Paths/{n}")) for n in self.beads}
        fluid = stage.GetPrimAtPath("/Run/Fluid")
        self.fluid = UsdGeom.Points(fluid) if fluid else None


def _define_sampled(stage, bead_names: list[str], fluid: bool) -> None:
    """The prims and (unvalued) attributes of a run stage that frames sample: /Run with warpgut:time, the stomach's
    points, each bead's points and primvars, surface mesh and path, the fluid's points (if ``fluid``)."""
    from pxr import Sdf, UsdGeom

    run = UsdGeom.Xform.Define(stage, "/Run").GetPrim()
    run.ApplyAPI("WarpgutRunAPI")
    run.CreateAttribute("warpgut:time", Sdf.ValueTypeNames.Double, False)
    UsdGeom.Mesh.Define(stage, "/Run/Stomach").CreatePointsAttr()
    for scope in ("Beads", "BeadSurfaces", "Paths"):
        UsdGeom.Scope.Define(stage, f"/Run/{scope}")
    for name in bead_names:
        p = UsdGeom.Points.Define(stage, f"/Run/Beads/{name}")
        p.CreatePointsAttr()
        pv = UsdGeom.PrimvarsAPI(p.GetPrim())
        pv.CreatePrimvar("damage", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        pv.CreatePrimvar("plasticStrain", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        pv.CreatePrimvar("fragment", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.vertex)
        p.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
        surf = UsdGeom.Mesh.Define(stage, f"/Run/BeadSurfaces/{name}")
        surf.CreatePointsAttr()
        surf.CreateFaceVertexCountsAttr()
        surf.CreateFaceVertexIndicesAttr()
        c = UsdGeom.BasisCurves.Define(stage, f"/Run/Paths/{name}")
        c.CreatePointsAttr()
        c.CreateCurveVertexCountsAttr()
    if fluid:
        UsdGeom.Points.Define(stage, "/Run/Fluid").CreatePointsAttr()


def _define_looks(stage, wall_faces, bead_names: list[str], bead_colours: dict, bead_fields: dict,
                  wall_opacity: float) -> None:
    """The static attributes of a run stage (after _define_sampled): the stomach's triangles, colour, opacity and
    collider; each bead's colour field and its surface's colour and collider; the paths' curve type."""
    from pxr import Gf, Sdf, UsdGeom, UsdPhysics, Vt

    faces = np.ascontiguousarray(wall_faces, dtype=np.int32)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach"))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(faces.shape[0], faces.shape[1], np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(True)
    mesh.CreateDisplayColorAttr([Gf.Vec3f(0.85, 0.55, 0.5)])
    mesh.CreateDisplayOpacityAttr([float(wall_opacity)])
    UsdPhysics.CollisionAPI.Apply(mesh.GetPrim())
    for name in bead_names:
        p = stage.GetPrimAtPath(f"/Run/Beads/{name}")
        p.ApplyAPI("WarpgutColourFieldAPI")
        p.CreateAttribute("warpgut:colourField", Sdf.ValueTypeNames.Token, False).Set(
            bead_fields.get(name, "plasticStrain"))
        surf = UsdGeom.Mesh(stage.GetPrimAtPath(f"/Run/BeadSurfaces/{name}"))
        surf.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        surf.CreateDisplayColorAttr([Gf.Vec3f(*(float(c) for c in bead_colours.get(name, (0.6,) * 3)))])
        UsdPhysics.CollisionAPI.Apply(surf.GetPrim())
        UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/Run/Paths/{name}")).CreateTypeAttr(UsdGeom.Tokens.linear)


def _remove_clips(path: str) -> None:
    """Removes the clip layers of an earlier run USD at path (``<stem>.clips/*.usdc``) and their folder."""
    folder = os.path.join(os.path.dirname(os.path.abspath(path)), os.path.splitext(os.path.basename(path))[0] + ".clips")
    if os.path.isdir(folder):
        for f in os.listdir(folder):
            if f.endswith(".usdc"):
                os.remove(os.path.join(folder, f))
        if not os.listdir(folder):
            os.rmdir(folder)


def _first_line(e: BaseException) -> str:
    """The first non-empty line of an error's message, without pxr's "Error in 'function' at line N in file F : "
    prefix (pxr's messages run over several lines); an OSError with an errno: its system message."""
    import re

    if isinstance(e, OSError) and e.errno:
        return os.strerror(e.errno)
    for line in str(e).splitlines():
        line = re.sub(r"^Error in '.*?' at line \d+ in file \S+ : ", "", line.strip()).strip("'")
        if line:
            return line
    return type(e).__name__


def _crate_tail(path: str):
    """What a save of a USD crate file overwrites in place: (file size, the 88-byte header, the offset of its first
    structural section, the bytes from there to the end); None for a file that is not crate or cannot be read."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(88)
            if len(head) < 88 or head[:8] != b"PXR-USDC":
                return None
            toc = int.from_bytes(head[16:24], "little")
            if not 88 <= toc < size:
                return None
            f.seek(toc)
            n = int.from_bytes(f.read(8), "little")
            if not 0 < n < 64:
                return None
            records = f.read(32 * n)
            starts = [int.from_bytes(records[32 * k + 16:32 * k + 24], "little") for k in range(n)]
            start = min(min(starts), toc)
            if not 88 <= start <= toc:
                return None
            f.seek(start)
            return size, head, start, f.read()
    except OSError:
        return None


def _restore_crate_tail(path: str, backup) -> bool:
    """Writes a _crate_tail backup back over the file (the same bytes where they were, the size it had): no space is
    needed beyond what the file held. Returns True if the file was restored."""
    if backup is None:
        return False
    size, head, start, tail = backup
    try:
        with open(path, "r+b") as f:
            f.truncate(size)
            f.seek(start)
            f.write(tail)
            f.seek(0)
            f.write(head)
            f.flush()
            os.fsync(f.fileno())
        return True
    except OSError:
        return False


def _set_points(geom, pts: np.ndarray, tc) -> None:
    """Samples a point-based prim's points [m] and extent at time code ``tc``."""
    from pxr import Vt

    pts = np.ascontiguousarray(pts, dtype=np.float32).reshape(-1, 3)
    geom.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts), tc)
    if pts.shape[0]:
        geom.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(0), pts.max(0)])), tc)
