"""Paper-style PNG pictures of a run from its HDF5 output, for a reader without a USD viewer.

Figures after Ghosh, Harrison & Cleary (SPH of soft beads in a moving stomach antrum): surface area and
fragment count over time (Fig. 10/15), bead centroid paths (Fig. 6B/13B), bead shapes coloured by plastic
strain or damage (Fig. 6A/13A), the velocity field around the pylorus (Fig. 3/4) and the flow metrics.
Axes are in mm and s; the bend plane is x-z with gravity along -z. matplotlib and h5py are imported
inside the functions only; figures are drawn on an Agg canvas, without touching pyplot's global state.
"""

from __future__ import annotations

import glob
import os
import re

import numpy as np

from warpgut.errors import InputError

MM = 1.0e3  # m -> mm
PYLORUS_ARC_FRACTION = 142.0 / 190.0  # end of the antral part of the centreline (antral length / full length)
DEFAULT_SNAPSHOTS = 4
VELOCITY_WINDOW = 0.040  # side of the velocity window around the pylorus [m]
MAX_ARROWS = 2000


def _find_h5(out_dir: str, h5_name: str | None) -> str:
    if not os.path.isdir(out_dir):
        raise InputError(f"plot_run: output folder {out_dir!r} does not exist")
    if h5_name is not None:
        path = os.path.join(out_dir, h5_name)
        if not os.path.isfile(path):
            raise InputError(f"plot_run: HDF5 file {path!r} does not exist")
        return path
    found = sorted(glob.glob(os.path.join(out_dir, "*.h5")))
    if not found:
        raise InputError(f"plot_run: no .h5 file in {out_dir!r}")
    if len(found) > 1:
        names = ", ".join(os.path.basename(f) for f in found)
        raise InputError(f"plot_run: several .h5 files in {out_dir!r} ({names}); pass h5_name")
    return found[0]


def _snapshot_times(f) -> tuple[list[str], np.ndarray]:
    snaps = f.get("snapshots")
    names = sorted(snaps.keys()) if snaps is not None else []
    return names, np.array([float(snaps[n].attrs["time"]) for n in names])


def nearest_snapshots(h5file, times) -> list[str]:
    """Names of the ``snapshots/`` groups nearest in time to each of ``times`` [s], one per time, in order.

    ``h5file`` is an open h5py.File or a path to one.
    """
    import h5py

    from warpgut.output import open_h5

    if not isinstance(h5file, h5py.File):
        with open_h5(h5file) as f:
            return nearest_snapshots(f, times)
    names, t = _snapshot_times(h5file)
    if not names:
        raise InputError(f"nearest_snapshots: {h5file.filename!r} has no snapshots")
    return [names[int(np.argmin(np.abs(t - float(s))))] for s in times]


def _natural(name: str):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _pylorus(f) -> tuple[np.ndarray, np.ndarray]:
    """Pylorus point and unit tangent [m]: from the geometry attrs, else at 142/190 of the centreline."""
    g = f["geometry"]
    if "pylorus_point" in g.attrs:
        p = np.asarray(g.attrs["pylorus_point"], float)
        t = np.asarray(g.attrs.get("pylorus_tangent", (1.0, 0.0, 0.0)), float)
        return p, t / (np.linalg.norm(t) or 1.0)
    c = np.asarray(g["centreline"], float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    target = PYLORUS_ARC_FRACTION * s[-1]
    p = np.array([np.interp(target, s, c[:, k]) for k in range(3)])
    i = int(np.clip(np.searchsorted(s, target), 1, len(c) - 1))
    t = c[i] - c[i - 1]
    return p, t / (np.linalg.norm(t) or 1.0)


def _wall_section(f, y: float) -> np.ndarray:
    """Segments [n,2,2] (x, z in mm) of the rest wall mesh cut by the plane y = const."""
    import trimesh

    g = f["geometry"]
    mesh = trimesh.Trimesh(np.asarray(g["rest_vertices"], float), np.asarray(g["faces"], int), process=False)
    seg = trimesh.intersections.mesh_plane(mesh, plane_normal=[0.0, 1.0, 0.0], plane_origin=[0.0, y, 0.0])
    return np.asarray(seg).reshape(-1, 2, 3)[:, :, [0, 2]] * MM


def _n_fluid(snap) -> int:
    if "n_fluid" in snap.attrs:
        return int(snap.attrs["n_fluid"])
    if "kind" in snap:
        return int(np.count_nonzero(np.asarray(snap["kind"]) == 0))  # kind 0 = fluid, fluid particles first
    return int(snap["x"].shape[0])


def _beads(f) -> dict[str, dict]:
    """Bead name -> {"body", "diameter", metric arrays}, from the ``beads`` group and ``metrics/beads``."""
    names = set(f["beads"].keys()) if "beads" in f else set()
    mb = f["metrics"].get("beads")
    names |= set(mb.keys()) if mb is not None else set()
    out = {}
    for name in sorted(names, key=_natural):
        attrs = f["beads"][name].attrs if "beads" in f and name in f["beads"] else {}
        d = {"body": int(attrs["body"]) if "body" in attrs else None, "diameter": attrs.get("diameter")}
        if mb is not None and name in mb:
            d.update({k: np.asarray(v) for k, v in mb[name].items()})
        out[name] = d
    return out


def _grid(n: int, panel: float = 3.6):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ncols = min(n, 4)
    nrows = -(-n // ncols)
    fig = Figure(figsize=(panel * ncols + 1.2, panel * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, list(axes[:n])


def _save(fig, path: str, paths: list[str]) -> None:
    fig.savefig(path, dpi=120)
    paths.append(path)


def _xz_axes(ax, title: str) -> None:
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(title)


def _plot_area_fragments(f, t, beads, colours, path, paths):
    have = [k for k in ("surface_area", "fragments") if any(k in b for b in beads.values())]
    if not have:
        return
    fig, axes = _grid(len(have), panel=4.2)
    for ax, key in zip(axes, have):
        for name, b in beads.items():
            if key not in b:
                continue
            y = np.asarray(b[key], float)
            if key == "surface_area":
                ax.plot(t, 100.0 * y / (y[0] if y[0] else 1.0), color=colours[name], label=name)
            else:
                ax.step(t, y, where="post", color=colours[name], label=name)
                debris = np.asarray(b.get("debris_particles", []), float)
                if debris.size == t.size and np.any(debris > 0):  # fully damaged particles, in no fragment
                    ax.step(t, debris, where="post", color=colours[name], ls="--", label=f"{name} debris particles")
        ax.set_xlabel("time (s)")
        if key == "surface_area":
            ax.set_ylabel("surface area / initial (%)")
            ax.set_title("Bead surface area")
        else:
            ax.set_ylabel("fragments (dashed: debris particles)")
            ax.set_title("Fragment count")
            ax.yaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(f.attrs.get("scene_name", ""))
    _save(fig, path, paths)


def _plot_paths(f, beads, colours, pylorus, path, paths):
    cent = {n: np.asarray(b["centroid"], float) * MM for n, b in beads.items() if "centroid" in b}
    if not cent:
        return
    fig, (ax,) = _grid(1, panel=6.0)
    v = np.asarray(f["geometry/rest_vertices"], float) * MM
    ax.scatter(v[:, 0], v[:, 2], s=1, c="0.85", lw=0, label="wall vertices (rest)", rasterized=True)
    ax.add_collection(_segments(_wall_section(f, pylorus[1])))
    ax.plot([], [], c="0.6", label="wall at y = y_pylorus")
    for name, c in cent.items():
        ax.plot(c[:, 0], c[:, 2], color=colours[name], lw=1.2, label=name)
        ax.plot(*c[0, [0, 2]], "o", color=colours[name], mfc="white", ms=6)
        ax.plot(*c[-1, [0, 2]], "s", color=colours[name], ms=6)
    ax.plot(pylorus[0] * MM, pylorus[2] * MM, "kx", ms=8, label="pylorus")
    ax.plot([], [], "ko", mfc="white", label="start")
    ax.plot([], [], "ks", label="end")
    _xz_axes(ax, "Bead centroid paths (x-z)")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0))
    _save(fig, path, paths)


def _plot_shapes(f, snaps, beads, colours, pylorus, path, paths):
    from matplotlib.colors import Normalize

    bodies = {n: b["body"] for n, b in beads.items() if b["body"] is not None}
    data = []  # (time, x [n,3] mm, field or None, body)
    for name in snaps:
        s = f["snapshots"][name]
        xs = np.asarray(s["x"], float)[_n_fluid(s):] * MM
        body = np.asarray(s["body"]) if "body" in s else np.zeros(len(xs), int)
        keep = np.isin(body, list(bodies.values())) if bodies and "body" in s else np.ones(len(xs), bool)
        fields = {k: np.asarray(s[k], float)[keep] for k in ("damage", "plastic_strain") if k in s}
        data.append((float(s.attrs["time"]), xs[keep], fields, body[keep]))
    if not any(len(d[1]) for d in data):
        return
    damaged = any(np.any(d[2].get("damage", 0.0) != 0.0) for d in data)
    key = "damage" if damaged else "plastic_strain"
    label = "damage" if damaged else "plastic strain"
    vmax = max([float(np.max(d[2][key])) for d in data if key in d[2] and len(d[2][key])] or [1.0]) or 1.0
    norm = Normalize(0.0, vmax)
    wall = _wall_section(f, pylorus[1])
    fig, axes = _grid(len(data))
    sc = None
    for ax, (time, x, fields, body) in zip(axes, data):
        ax.add_collection(_segments(wall))
        if key in fields:
            sc = ax.scatter(x[:, 0], x[:, 2], c=fields[key], s=3, lw=0, cmap="viridis", norm=norm)
        else:
            ax.scatter(x[:, 0], x[:, 2], s=3, lw=0, c="tab:blue")
        for name, b in bodies.items():
            sel = body == b
            if np.any(sel):
                cx, cz = x[sel][:, [0, 2]].mean(axis=0)
                ax.annotate(name, (cx, cz), fontsize="x-small", color=colours[name], ha="center", va="center")
        if len(x):
            lo, hi = x[:, [0, 2]].min(axis=0) - 3.0, x[:, [0, 2]].max(axis=0) + 3.0
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
        _xz_axes(ax, f"t = {time:.2f} s")
    if sc is not None:
        fig.colorbar(sc, ax=axes, label=label, shrink=0.8)
    fig.suptitle(f"Bead shapes coloured by {label}")
    _save(fig, path, paths)


def _segments(seg_mm, colour="0.6"):
    from matplotlib.collections import LineCollection

    return LineCollection(seg_mm, colors=colour, linewidths=1.0, zorder=0)


def _plot_velocity(f, snaps, pylorus, path, paths):
    from matplotlib.colors import Normalize

    dx = float(f.attrs.get("dx", 1.0e-3))
    half = 0.5 * VELOCITY_WINDOW
    py = pylorus[1]
    frames = []
    for name in snaps:
        s = f["snapshots"][name]
        nf = _n_fluid(s)
        x, v = np.asarray(s["x"][:nf], float), np.asarray(s["v"][:nf], float)
        sel = np.flatnonzero((np.abs(x[:, 1] - py) < 1.5 * dx) & (np.abs(x[:, 0] - pylorus[0]) < half)
                             & (np.abs(x[:, 2] - pylorus[2]) < half))
        sel = sel[:: max(1, len(sel) // MAX_ARROWS)]
        wall = None
        if "wall_x" in s:
            w = np.asarray(s["wall_x"], float)
            wall = w[np.abs(w[:, 1] - py) < 1.5 * dx][:, [0, 2]] * MM
        frames.append((float(s.attrs["time"]), x[sel][:, [0, 2]] * MM, v[sel][:, [0, 2]] * MM, wall))
    speeds = [np.linalg.norm(fr[2], axis=1) for fr in frames]
    vmax = max([float(sp.max()) for sp in speeds if len(sp)] or [1.0]) or 1.0
    norm = Normalize(0.0, vmax)
    section = _wall_section(f, py) if any(fr[3] is None for fr in frames) else None
    fig, axes = _grid(len(frames))
    q = None
    for ax, (time, x, v, wall), sp in zip(axes, frames, speeds):
        if wall is not None:
            ax.scatter(wall[:, 0], wall[:, 1], s=2, c="0.6", lw=0, zorder=0)
        else:
            ax.add_collection(_segments(section))
        if len(x):
            q = ax.quiver(x[:, 0], x[:, 1], v[:, 0], v[:, 1], sp, cmap="turbo", norm=norm, angles="xy",
                          scale_units="xy", scale=vmax / (0.06 * VELOCITY_WINDOW * MM), width=0.004)
        else:
            ax.text(0.5, 0.5, "no fluid in the slab", transform=ax.transAxes, ha="center")
        ax.plot(pylorus[0] * MM, pylorus[2] * MM, "kx", ms=7)
        ax.set_xlim((pylorus[0] - half) * MM, (pylorus[0] + half) * MM)
        ax.set_ylim((pylorus[2] - half) * MM, (pylorus[2] + half) * MM)
        _xz_axes(ax, f"t = {time:.2f} s")
    if q is not None:
        fig.colorbar(q, ax=axes, label="speed (mm/s)", shrink=0.8)
    fig.suptitle(f"Fluid velocity near the pylorus (|y - y_p| < {1.5 * dx * MM:.2g} mm)")
    _save(fig, path, paths)


def _plot_flow(f, t, path, paths):
    flow = f["metrics"].get("flow")
    series = [(k, lab, sc) for k, lab, sc in (("peak_speed", "peak fluid speed (mm/s)", MM),
                                                  ("transpyloric_flux", "transpyloric flux (mL/s)", 1.0e6))
              if flow is not None and k in flow]
    if not series:
        return
    fig, axes = _grid(len(series), panel=4.2)
    for ax, (k, lab, sc) in zip(axes, series):
        ax.plot(t, np.asarray(flow[k], float) * sc, color="tab:blue")
        if k == "transpyloric_flux":
            ax.axhline(0.0, color="0.5", lw=0.8)
            ax.set_title("Transpyloric flux (+ toward duodenum)")
        else:
            ax.set_title("Peak fluid speed")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    fig.suptitle(f.attrs.get("scene_name", ""))
    _save(fig, path, paths)


def plot_run(out_dir: str, *, times: list[float] | None = None, dest: str | None = None,
             h5_name: str | None = None) -> list[str]:
    """Write the paper-style PNGs of the run in ``out_dir`` into ``dest`` (default ``<out_dir>/plots``).

    Reads the one ``*.h5`` file in ``out_dir`` (or ``h5_name``). ``times`` [s] picks the snapshots for the
    shape and velocity pictures (nearest snapshot to each; default 4 spread evenly over the run).
    Figures whose data are missing are skipped. Returns the paths written.
    """
    from warpgut.output import open_h5

    path = _find_h5(out_dir, h5_name)
    dest = dest or os.path.join(out_dir, "plots")
    paths: list[str] = []
    with open_h5(path) as f:
        if "metrics" not in f or "time" not in f["metrics"]:
            raise InputError(f"plot_run: {path!r} has no metrics (metrics/time missing)")
        os.makedirs(dest, exist_ok=True)
        t = np.asarray(f["metrics/time"], float)
        beads = _beads(f)
        colours = {n: f"C{i % 10}" for i, n in enumerate(beads)}
        pylorus, _ = _pylorus(f) if "geometry" in f else (np.zeros(3), None)
        _plot_area_fragments(f, t, beads, colours, os.path.join(dest, "area_fragments.png"), paths)
        if "geometry" in f:
            _plot_paths(f, beads, colours, pylorus, os.path.join(dest, "paths.png"), paths)
        names, st = _snapshot_times(f)
        if names and "geometry" in f:
            if times is None:
                times = np.linspace(st.min(), st.max(), DEFAULT_SNAPSHOTS)
            snaps = list(dict.fromkeys(nearest_snapshots(f, times)))
            if beads:
                _plot_shapes(f, snaps, beads, colours, pylorus, os.path.join(dest, "shapes.png"), paths)
            _plot_velocity(f, snaps, pylorus, os.path.join(dest, "velocity.png"), paths)
        _plot_flow(f, t, os.path.join(dest, "flow.png"), paths)
    return paths
