"""HDF5 output of a run: metrics over time and particle snapshots, flushed as they go (h5py imported here only)."""

from __future__ import annotations

import os

import numpy as np


class HDF5Recorder:
    """Writes ``metrics/<name>`` time series and ``snapshots/<k>/{x,v,rho,p}`` groups to one HDF5 file.

    Every write is flushed, so a run that stops keeps everything up to its last output.
    """

    def __init__(self, path: str, attrs: dict | None = None):
        import h5py

        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path = path
        self.file = h5py.File(path, "w")
        for k, v in (attrs or {}).items():
            self.file.attrs[k] = v
        self.metrics = self.file.create_group("metrics")
        self.snapshots = self.file.create_group("snapshots")
        self._frames = 0

    def _append(self, name: str, value: float):
        if name not in self.metrics:
            self.metrics.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8")
        d = self.metrics[name]
        d.resize((d.shape[0] + 1,))
        d[-1] = value

    def write(self, time: float, metrics: dict, state=None) -> None:
        """Append one row of metrics at ``time`` [s] and, if given, a snapshot of the state's particles."""
        self._append("time", time)
        for k, v in metrics.items():
            self._append(k, float(v))
        if state is not None:
            g = self.snapshots.create_group(f"{self._frames:06d}")
            g.attrs["time"] = time
            g.create_dataset("x", data=state.particle_x.numpy().astype(np.float32), compression="gzip")
            g.create_dataset("v", data=state.particle_v.numpy().astype(np.float32), compression="gzip")
            g.create_dataset("rho", data=state.particle_rho.numpy().astype(np.float32), compression="gzip")
            g.create_dataset("p", data=state.particle_pressure.numpy().astype(np.float32), compression="gzip")
        self._frames += 1
        self.file.flush()

    def close(self) -> None:
        self.file.close()
