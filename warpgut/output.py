"""Output of a run: HDF5 metrics, snapshots and checkpoints, and time-sampled USD for playback, flushed as they go
(h5py and pxr imported inside the functions only)."""

from __future__ import annotations

import json
import os

import numpy as np

from warpgut.errors import InputError


def _attr(v):
    """An HDF5-storable attribute value: dicts become JSON strings, the rest as given."""
    return json.dumps(v, default=_json_default) if isinstance(v, dict) else v


def _json_default(o):
    return o.tolist() if hasattr(o, "tolist") else str(o)


def _gz(group, name: str, a: np.ndarray, store_f32: bool = False):
    a = np.asarray(a)
    if store_f32 and a.dtype.kind == "f":
        a = a.astype(np.float32)
    return group.create_dataset(name, data=a, compression="gzip" if a.size > 1 else None)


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
        g = f.get("checkpoint")
        if g is None:  # a crash between deleting the old checkpoint and renaming the new one leaves it here
            g = f.get("checkpoint_tmp")
            g = g if g is not None and g.attrs.get("complete", False) else None
        if g is None:
            raise InputError(f"{path}: no checkpoint in this file")
        arrays = {k: d[()] for k, d in g.items()}
        a = g.attrs
        return float(a["time"]), int(a["step"]), arrays, json.loads(a["extra"]), int(a["frames"])


class RunHDF5:
    """One HDF5 file for a run: attributes, ``geometry``, ``beads``, ``metrics/<key>`` time series,
    ``snapshots/<frame:06d>`` and one ``checkpoint`` (replaced each time). Every write is flushed.

    ``mode="a"`` reopens an existing file to continue it (resume): metrics append to the existing datasets and
    snapshot frames continue from the existing count.
    """

    read_checkpoint = staticmethod(read_checkpoint)

    def __init__(self, path: str, attrs: dict | None = None, *, mode: str = "w"):
        import h5py

        if mode not in ("w", "a"):
            raise InputError(f"RunHDF5 mode must be 'w' or 'a', got {mode!r}")
        if mode == "w":
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path = path
        self.file = open_h5(path, mode)
        for k, v in (attrs or {}).items():
            if v is not None:
                self.file.attrs[k] = _attr(v)
        self.metrics = self.file.require_group("metrics")
        self.snapshots = self.file.require_group("snapshots")
        if "time" not in self.metrics:
            self.metrics.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(1024,), dtype="f8")
        self._time = self.metrics["time"]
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

    def write_geometry(self, rest_vertices: np.ndarray, faces: np.ndarray, centreline: np.ndarray,
                       wall_rest_x: np.ndarray | None = None) -> None:
        """Writes group ``geometry`` once: rest wall mesh vertices [V,3] [m], faces [F,3], centreline [C,3] [m]
        and optionally the rest wall particle positions [W,3] [m]; skipped if already present."""
        if "geometry" in self.file:
            return
        g = self.file.create_group("geometry")
        _gz(g, "rest_vertices", rest_vertices)
        _gz(g, "faces", faces)
        _gz(g, "centreline", centreline)
        if wall_rest_x is not None:
            _gz(g, "wall_rest_x", wall_rest_x)
        self.file.flush()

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

    def write_metrics(self, time: float, metrics: dict) -> None:
        """Appends one row at ``time`` [s]: each value (float, int or 1-D array) to ``metrics/<key>`` ([T] or
        [T,k], float64). Rows before a key first appears, and rows that lack a known key, read NaN."""
        n = self.rows
        for k, v in metrics.items():
            if k == "time":
                raise InputError("metric key 'time' is reserved for metrics/time")
            v = np.asarray(v, dtype=np.float64)
            d = self._series.get(k)
            if d is None:
                d = self.metrics.create_dataset(k, shape=(n,) + v.shape, maxshape=(None,) + v.shape,
                                                chunks=(1024,) + v.shape, dtype="f8", fillvalue=np.nan)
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

    def write_snapshot(self, time: float, arrays: dict) -> int:
        """Writes ``snapshots/<frame:06d>`` (attr ``time`` [s]) with each array gzip-compressed, floats as float32,
        integers kept; returns the frame index."""
        g = self.snapshots.create_group(f"{self.frames:06d}")
        g.attrs["time"] = float(time)
        for k, a in arrays.items():
            _gz(g, k, a, store_f32=True)
        self.frames += 1
        self.file.flush()
        return self.frames - 1

    def write_checkpoint(self, time: float, step: int, arrays: dict, extra: dict | None = None) -> None:
        """Replaces group ``checkpoint``: arrays in full precision, attrs ``time`` [s], ``step``, ``frames`` and
        ``extra`` (JSON). Written under a temporary name first, so a crash leaves the previous one valid."""
        f = self.file
        if "checkpoint_tmp" in f:
            del f["checkpoint_tmp"]
        g = f.create_group("checkpoint_tmp")
        for k, a in arrays.items():
            g.create_dataset(k, data=np.asarray(a))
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

    def truncate_to(self, time: float) -> None:
        """Drops metric rows and snapshots later than ``time`` [s] (those written after the checkpoint resumed)."""
        t = self._time[()]
        later = np.nonzero(t > time)[0]
        n = int(later[0]) if later.size else t.shape[0]
        for d in (self._time, *self._series.values()):
            d.resize(n, axis=0)
        self.rows = n
        for name in [k for k, g in self.snapshots.items() if g.attrs["time"] > time]:
            del self.snapshots[name]
        self.frames = max((int(k) + 1 for k in self.snapshots), default=0)
        self.file.flush()

    def close(self) -> None:
        if self.file:
            self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RunUSD:
    """Time-sampled USD of a run for playback: ``/Run/Stomach`` (wall mesh), ``/Run/Beads/<name>`` (points with
    primvars ``damage``, ``plasticStrain``, ``fragment``), ``/Run/Paths/<name>`` (centroid path so far, linear
    curve) and ``/Run/Fluid`` (points). A frame at ``time`` [s] gets time code ``time * time_codes_per_second``
    (rounded to 1e-6); only changing attributes are sampled, and the stage is saved after each frame.

    ``RunUSD.reopen(path)`` opens an existing file to continue it (resume; see :meth:`truncate_after`).
    """

    def __init__(self, path: str, *, time_codes_per_second: float, wall_faces: np.ndarray, bead_names: list[str],
                 fluid: bool = True, up_axis: str = "Z", meters_per_unit: float = 1.0):
        from pxr import Sdf, Usd, UsdGeom, Vt

        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        if os.path.exists(path):
            os.remove(path)
        stage = Usd.Stage.CreateNew(path)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis.upper() == "Z" else UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
        stage.SetTimeCodesPerSecond(time_codes_per_second)
        stage.SetFramesPerSecond(time_codes_per_second)
        stage.SetStartTimeCode(0.0)
        stage.SetEndTimeCode(0.0)
        stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Run").GetPrim())
        faces = np.ascontiguousarray(wall_faces, dtype=np.int32)
        mesh = UsdGeom.Mesh.Define(stage, "/Run/Stomach")
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(faces.shape[0], faces.shape[1], np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        mesh.CreatePointsAttr()
        UsdGeom.Scope.Define(stage, "/Run/Beads")
        UsdGeom.Scope.Define(stage, "/Run/Paths")
        for name in bead_names:
            p = UsdGeom.Points.Define(stage, f"/Run/Beads/{name}")
            p.CreatePointsAttr()
            pv = UsdGeom.PrimvarsAPI(p.GetPrim())
            pv.CreatePrimvar("damage", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
            pv.CreatePrimvar("plasticStrain", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
            pv.CreatePrimvar("fragment", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.vertex)
            c = UsdGeom.BasisCurves.Define(stage, f"/Run/Paths/{name}")
            c.CreateTypeAttr(UsdGeom.Tokens.linear)
            c.CreatePointsAttr()
            c.CreateCurveVertexCountsAttr()
        if fluid:
            UsdGeom.Points.Define(stage, "/Run/Fluid").CreatePointsAttr()
        stage.Save()
        self._bind(path, stage)

    @classmethod
    def reopen(cls, path: str) -> RunUSD:
        """Opens an existing run USD to append to it; bead names, fluid and time codes come from the file."""
        from pxr import Usd

        if not os.path.isfile(path):
            raise InputError(f"{path}: no such USD file")
        stage = Usd.Stage.Open(path)
        if stage is None or not stage.GetPrimAtPath("/Run/Stomach"):
            raise InputError(f"{path}: not a warpgut run USD (no /Run/Stomach)")
        self = cls.__new__(cls)
        self._bind(path, stage)
        return self

    def _bind(self, path: str, stage) -> None:
        from pxr import UsdGeom

        self.path, self.stage = path, stage
        self.time_codes_per_second = stage.GetTimeCodesPerSecond()
        self.mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Run/Stomach"))
        self.beads = {p.GetName(): UsdGeom.Points(p) for p in stage.GetPrimAtPath("/Run/Beads").GetChildren()}
        self.paths = {n: UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/Run/Paths/{n}")) for n in self.beads}
        fluid = stage.GetPrimAtPath("/Run/Fluid")
        self.fluid = UsdGeom.Points(fluid) if fluid else None
        self._load_history()

    def _load_history(self) -> None:
        """Centroid histories [m] and frame count from the file's last samples."""
        from pxr import Usd

        codes = self.mesh.GetPointsAttr().GetTimeSamples()
        self.frames = len(codes)
        self._history = {}
        for n, c in self.paths.items():
            pts = c.GetPointsAttr().Get(Usd.TimeCode(codes[-1])) if codes else None
            self._history[n] = [tuple(p) for p in pts] if pts else []

    def time_code(self, time: float) -> float:
        """The time code of a frame at ``time`` [s]."""
        return round(time * self.time_codes_per_second, 6)

    def add_frame(self, time: float, *, wall_points: np.ndarray, beads: dict, fluid_points: np.ndarray | None = None,
                  point_width: float) -> None:
        """Writes one frame at ``time`` [s]: wall vertices [V,3] [m]; per bead name a dict of ``points`` [n,3] [m],
        ``damage`` [n], ``plastic_strain`` [n], ``fragment`` [n] (int) and ``centroid`` [3] [m]; fluid particle
        positions [m,3] [m]; ``point_width`` [m] (set once, not sampled). Saves the stage."""
        from pxr import Sdf, Usd, UsdGeom, Vt

        tc = Usd.TimeCode(self.time_code(time))
        first = self.frames == 0
        with Sdf.ChangeBlock():
            _set_points(self.mesh, wall_points, tc)
            for name, b in beads.items():
                p = self.beads[name]
                _set_points(p, b["points"], tc)
                pv = UsdGeom.PrimvarsAPI(p.GetPrim())
                pv.GetPrimvar("damage").Set(Vt.FloatArray.FromNumpy(np.asarray(b["damage"], np.float32)), tc)
                pv.GetPrimvar("plasticStrain").Set(
                    Vt.FloatArray.FromNumpy(np.asarray(b["plastic_strain"], np.float32)), tc)
                pv.GetPrimvar("fragment").Set(Vt.IntArray.FromNumpy(np.asarray(b["fragment"], np.int32)), tc)
                hist = self._history[name]
                hist.append(tuple(float(x) for x in b["centroid"]))
                c = self.paths[name]
                _set_points(c, np.array(hist), tc)
                c.GetCurveVertexCountsAttr().Set(Vt.IntArray([len(hist)]), tc)
            if self.fluid is not None and fluid_points is not None:
                _set_points(self.fluid, fluid_points, tc)
        for g in [self.beads[n] for n in beads] + [self.paths[n] for n in beads] + [self.fluid]:
            if g is not None and not g.GetWidthsAttr().HasAuthoredValue():  # constant: one default, no samples
                g.CreateWidthsAttr(Vt.FloatArray([point_width]))
                g.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        if first:
            self.stage.SetStartTimeCode(tc.GetValue())
        self.stage.SetEndTimeCode(max(self.stage.GetEndTimeCode(), tc.GetValue()))
        self.frames += 1
        self.stage.Save()

    def truncate_after(self, time: float) -> None:
        """Removes every time sample later than ``time`` [s] (frames written after the checkpoint resumed)."""
        tc = self.time_code(time)
        end = self.stage.GetStartTimeCode()
        for prim in self.stage.Traverse():
            for a in prim.GetAttributes():
                for t in a.GetTimeSamples():
                    if t > tc:
                        a.ClearAtTime(t)
                    else:
                        end = max(end, t)
        self.stage.SetEndTimeCode(end)
        self._load_history()
        self.stage.Save()

    def close(self) -> None:
        if self.stage is not None:
            self.stage.Save()
            self.stage = None


def _set_points(geom, pts: np.ndarray, tc) -> None:
    """Samples a point-based prim's points [m] and extent at time code ``tc``."""
    from pxr import Vt

    pts = np.ascontiguousarray(pts, dtype=np.float32).reshape(-1, 3)
    geom.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts), tc)
    if pts.shape[0]:
        geom.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(0), pts.max(0)])), tc)
