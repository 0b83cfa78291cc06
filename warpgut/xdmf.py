"""XDMF sidecars of a run's HDF5 file, for ParaView and other VTK-based viewers (h5py imported inside the
functions only).

Two small XML files beside the HDF5 hold no data of their own: ``run.h5`` -> ``run.xdmf`` (XDMF 3, for ParaView's
Xdmf3ReaderT, which shows the grids below as named blocks, and Xdmf3ReaderS, which reads them as pieces of one
dataset) and ``run.xdmf2`` (the same in the XDMF 2 dialect, for
ParaView's legacy "XDMF Reader" and VTK's vtkXdmfReader, the reader of the ``vtk`` wheel). Each describes the
HDF5's particle snapshots as a temporal collection, one time step per ``snapshots/<frame:06d>`` (its ``time``
attribute [s]), each step a spatial collection of up to three grids:

* ``liquid``: the fluid particles (the first ``n_fluid`` rows of the snapshot's per-particle arrays), vertices;
* ``beads``: the bead particles (the rows after them), vertices, with the bead arrays (``body``, ``damage``,
  ``plastic strain``, ``fragment``); the grid's ``bodies`` Information names the bead of each body index;
* ``wall``: the stomach wall's triangle mesh (``geometry/faces``) at the snapshot's time (``wall_vertices``), or
  at rest (``geometry/rest_vertices``, grid ``wall at rest``) for a run written before snapshots held the wall.

Every per-particle array of a snapshot is an Attribute (Scalar, Vector or Tensor, Center="Node") named with its
unit (``velocity [m/s]``, ``density [kg/m^3]``, ``damage [-]``; the unit also in an Information element), and
every DataItem points at the HDF5 dataset by a path relative to the XDMF file (``run.h5:/snapshots/000003/v``).
Where a grid takes part of an array (the liquid's rows, the beads' rows) XDMF 3 selects them in the path
(``run.h5:/snapshots/000003/v|4323 0:1 1:237 3:4560 3``, start:stride:count:dataset shape) and XDMF 2 through a
HyperSlab DataItem: the two dialects differ there only, and neither copies anything. XDMF 3 readers make the
vertex cells of a Polyvertex grid from its connectivity: those point into ``xdmf/vertex_ids`` (0, 1, ... as
int32, one dataset per file, made when the file can be written). See docs/outputs.md.
"""

from __future__ import annotations

import os
from typing import NamedTuple
from xml.sax.saxutils import quoteattr

from warpgut.errors import OutputError

LABELS = {"v": "velocity", "rho": "density", "plastic_strain": "plastic strain", "damage": "damage",
          "body": "body", "fragment": "fragment", "kind": "kind"}
"""Readable names of the snapshot arrays (others: the dataset's name, underscores as spaces)."""

DIALECTS = {"xdmf3": ".xdmf", "xdmf2": ".xdmf2"}
"""The sidecars' dialects and their file extensions (ParaView picks Xdmf3ReaderS for .xdmf and its legacy XDMF
Reader for .xdmf2)."""

VERTEX_IDS = "xdmf/vertex_ids"
"""The HDF5 dataset of 0, 1, ... n-1 (int32) that XDMF 3's Polyvertex connectivities select from."""

_TYPES = {3: "Vector", 6: "Tensor6", 9: "Tensor"}
"""XDMF attribute types by the number of components per particle (1: Scalar)."""


def xdmf_path_of(h5_path: str, dialect: str = "xdmf3") -> str:
    """A sidecar's path: the HDF5's with the dialect's extension (``out/run.h5`` -> ``out/run.xdmf``, and
    ``out/run.xdmf2`` for dialect ``xdmf2``)."""
    return os.path.splitext(os.fspath(h5_path))[0] + DIALECTS[dialect]


def write_xdmf(h5, xdmf_path: str | None = None, *, legacy: bool = True) -> str:
    """Writes the XDMF 3 sidecar of a run's HDF5 (a path, or an open h5py.File) and, with ``legacy``, its XDMF 2
    twin (the same path with extension ``.xdmf2``); returns the XDMF 3 file's path (default
    :func:`xdmf_path_of`). A file with no snapshots gets sidecars without time steps that say so (an Information
    ``note``) and show the wall at rest (or, without a ``geometry`` group, a placeholder point). A file opened by
    path is read, and reopened to add ``xdmf/vertex_ids`` only where it lacks them and can be written (otherwise
    the XDMF 3 grids of particles have points but no cells). Raises InputError for a missing or unreadable HDF5,
    OutputError where a sidecar cannot be written (the previous one, if any, is left as it was)."""
    return XdmfSidecar(h5.filename if hasattr(h5, "filename") else h5, xdmf_path, legacy=legacy).refresh(h5)


def ensure_vertex_ids(f, n: int) -> bool:
    """Makes ``xdmf/vertex_ids`` of an HDF5 file open for writing hold at least 0..n-1 (int32, unit "-"); returns
    whether the file has them (False for a file open read-only that lacks them)."""
    import numpy as np

    d = f.get(VERTEX_IDS)
    if d is not None and d.shape[0] >= n:
        return True
    if f.file.mode != "r+":
        return False
    if d is not None:
        del f[VERTEX_IDS]
    d = f.require_group(os.path.dirname(VERTEX_IDS)).create_dataset(
        os.path.basename(VERTEX_IDS), data=np.arange(n, dtype=np.int32), compression="gzip", shuffle=True)
    d.attrs["unit"] = "-"
    return True


def _particles(f, skip=()) -> int:
    """The most particles of any snapshot of ``f`` (the length of ``x``) but those named in ``skip``."""
    snaps = f.get("snapshots")
    n = 0
    for name in (snaps if snaps is not None else ()):
        if name not in skip and "x" in snaps[name]:
            n = max(n, int(snaps[name]["x"].shape[0]))
    return n


class XdmfSidecar:
    """The XDMF sidecars of one HDF5 run file, rewritten by :meth:`refresh` as the run goes on. The XML of each
    snapshot is made once and kept by its frame name: a snapshot does not change once written, and a frame that a
    resume drops and writes again is seen gone by the refresh after the drop (RunHDF5 refreshes after
    ``truncate_to``). A refresh reads only the snapshots it has not seen and rewrites each file whole (under a
    temporary name, then renamed: a viewer never reads half a file)."""

    def __init__(self, h5_path: str, xdmf_path: str | None = None, *, legacy: bool = True):
        self.h5_path = os.fspath(h5_path)
        self.path = os.fspath(xdmf_path) if xdmf_path is not None else xdmf_path_of(self.h5_path)
        self.paths = {"xdmf3": self.path}
        if legacy:
            self.paths["xdmf2"] = os.path.splitext(self.path)[0] + DIALECTS["xdmf2"]
        rel = os.path.relpath(os.path.abspath(self.h5_path), os.path.dirname(os.path.abspath(self.path)))
        self.href = rel.replace(os.sep, "/")
        self._steps: dict[str, tuple] = {}  # frame name -> (time, vertex ids, {dialect: XML of its step})
        self._written = None  # what the last write showed: the frames, whether the wall and the ids were there

    def refresh(self, h5=None) -> str:
        """Brings the sidecars up to the HDF5's snapshots (``h5``: the open h5py.File, or None or a path to open
        ``h5_path`` for reading) and returns the XDMF 3 file's path; a file is rewritten only if its steps
        changed. An HDF5 open for writing gets ``xdmf/vertex_ids`` as its snapshots need."""
        if h5 is not None and not isinstance(h5, (str, os.PathLike)):
            ensure_vertex_ids(h5, _particles(h5, skip=self._steps))  # the snapshots seen have theirs
            return self._refresh(h5)
        import h5py

        from warpgut.output import open_h5

        path = os.fspath(h5 or self.h5_path)
        with open_h5(path, "r") as f:
            n = _particles(f)
            if ensure_vertex_ids(f, n):
                return self._refresh(f)
        try:  # add the ids (a file another program holds open for writing refuses: its lock)
            with h5py.File(path, "a") as f:
                ensure_vertex_ids(f, n)
        except OSError:
            pass
        with open_h5(path, "r") as f:
            return self._refresh(f)

    def _refresh(self, f) -> str:
        snaps = f.get("snapshots")
        names = sorted(k for k in snaps if k.isdigit()) if snaps is not None else []
        context = _Context(f, self.href)
        ids = context.ids.shape[0] if context.ids is not None else 0
        steps = {}
        for name in names:
            old = self._steps.get(name)
            if old is not None and old[1] == ids:  # seen: a frame is rewritten only after a refresh has seen it go
                steps[name] = old
                continue
            g = snaps[name]
            if "time" not in g.attrs or "x" not in g:
                continue  # a snapshot whose write failed part-way (a resume drops it)
            steps[name] = (float(g.attrs["time"]), ids, _step_xml(context, name, g, self.paths))
        self._steps = steps
        key = ([(k, v[0]) for k, v in steps.items()], context.faces is not None, ids)
        if key != self._written or not all(os.path.exists(p) for p in self.paths.values()):
            for dialect, path in self.paths.items():
                self._write(path, _document(f, context, [v[2][dialect] for v in steps.values()], dialect))
            self._written = key
        return self.path

    @staticmethod
    def _write(path: str, text: str) -> None:
        tmp = path + ".tmp"
        try:
            with open(tmp, "w", encoding="utf-8") as out:
                out.write(text)
            os.replace(tmp, path)
        except OSError as e:
            try:
                os.remove(tmp)
            except OSError:
                pass
            raise OutputError(f"{path}: writing the XDMF file failed ({e.strerror or e})", path) from e


class _Array(NamedTuple):
    """What the XML needs of an HDF5 dataset, read once: its path, shape, dtype and unit."""

    path: str
    shape: tuple
    dtype: object
    unit: str | None


def _array(d) -> _Array:
    from warpgut.output import unit_of

    u = d.attrs.get("unit")
    if isinstance(u, bytes):
        u = u.decode()
    unit = u if u is not None else unit_of(d.name.rsplit("/", 1)[-1])
    return _Array(d.name, tuple(int(n) for n in d.shape), d.dtype, unit)


class _Context:
    """What every step's XML shares: the HDF5's relative path, the wall's faces and rest vertices, the vertex ids
    and the bead names by body."""

    def __init__(self, f, href: str):
        self.href = href
        geometry = f.get("geometry")
        self.faces = _array(geometry["faces"]) if geometry is not None and "faces" in geometry else None
        self.rest = (_array(geometry["rest_vertices"]) if geometry is not None and "rest_vertices" in geometry
                     else None)
        self.ids = _array(f[VERTEX_IDS]) if VERTEX_IDS in f else None
        beads = f.get("beads")
        bodies = []
        if beads is not None:
            for name, b in beads.items():
                if "body" in b.attrs:
                    bodies.append((int(b.attrs["body"]), name))
        self.bodies = ", ".join(f"{i}: {n}" for i, n in sorted(bodies))


def _n_fluid(g, n: int) -> int:
    """The fluid particles of a snapshot of n: its n_fluid attribute, else its ``kind`` array's zeros, else all."""
    import numpy as np

    if "n_fluid" in g.attrs:
        return min(max(int(g.attrs["n_fluid"]), 0), n)
    if "kind" in g:
        return int(np.count_nonzero(np.asarray(g["kind"]) == 0))
    return n


def _number_type(a: _Array) -> tuple[str, int]:
    kind = a.dtype.kind
    size = int(a.dtype.itemsize)
    if kind == "f":
        return "Float", size
    if kind in "iu":
        if size == 1:
            return ("Char" if kind == "i" else "UChar"), 1
        return ("Int" if kind == "i" else "UInt"), size
    if kind == "b":
        return "UChar", 1
    raise ValueError(f"dtype {a.dtype} has no XDMF number type")


def _words(values) -> str:
    return " ".join(str(int(v)) for v in values)


def _item(href: str, a: _Array, rows: tuple[int, int] | None, indent: str, dialect: str) -> str:
    """A DataItem for dataset ``a``: rows ``[start, stop)`` of its first axis (in the path for XDMF 3, through a
    HyperSlab for XDMF 2), or all of it."""
    number, precision = _number_type(a)
    shape = a.shape
    whole = rows is None or (rows[0] == 0 and rows[1] == shape[0])
    count = shape if whole else (rows[1] - rows[0],) + shape[1:]
    start = (0,) * len(shape) if whole else (rows[0],) + (0,) * (len(shape) - 1)
    stride = (1,) * len(shape)
    head = f'<DataItem Dimensions="{_words(count)}" NumberType="{number}" Precision="{precision}" Format="HDF">'
    if whole:
        return f"{indent}{head}{href}:{a.path}</DataItem>"
    if dialect == "xdmf3":
        return (f"{indent}{head}{href}:{a.path}|{_words(start)}:{_words(stride)}:{_words(count)}:{_words(shape)}"
                f"</DataItem>")
    return (f'{indent}<DataItem ItemType="HyperSlab" Type="HyperSlab" Dimensions="{_words(count)}">\n'
            f'{indent}  <DataItem Dimensions="3 {len(shape)}" NumberType="Int" Format="XML">{_words(start)} '
            f"{_words(stride)} {_words(count)}</DataItem>\n"
            f'{indent}  <DataItem Dimensions="{_words(shape)}" NumberType="{number}" Precision="{precision}" '
            f'Format="HDF">{href}:{a.path}</DataItem>\n{indent}</DataItem>')


def field_name(name: str, unit: str | None) -> str:
    """The Attribute name of snapshot array ``name`` with its unit: ``velocity [m/s]``, ``damage [-]`` (unit "1"),
    ``body`` (an index or label: unit "-"), ``... [count]``."""
    label = LABELS.get(name, name.replace("_", " "))
    if not unit or unit in ("-", "unknown"):
        return label
    return f"{label} [{'-' if unit == '1' else unit}]"


def _attribute(href: str, name: str, a: _Array, rows, indent: str, dialect: str) -> str | None:
    """An Attribute (Center="Node") for the per-particle dataset ``a``; None for a shape XDMF has no type for."""
    comps = 1
    for s in a.shape[1:]:
        comps *= s
    ndim = len(a.shape)
    kind = "Scalar" if ndim == 1 else _TYPES.get(comps) if ndim <= 3 else None
    if kind is None or (ndim == 3 and comps != 9) or a.dtype.kind not in "fiub":
        return None
    info = f'\n{indent}  <Information Name="unit" Value={quoteattr(a.unit)}/>' if a.unit else ""
    return (f'{indent}<Attribute Name={quoteattr(field_name(name, a.unit))} AttributeType="{kind}" Center="Node">'
            f"{info}\n{_item(href, a, rows, indent + '  ', dialect)}\n{indent}</Attribute>")


def _points_grid(c: _Context, grid: str, x: _Array, rows: tuple[int, int], arrays: list, info: str,
                 dialect: str) -> str:
    """A Polyvertex grid of rows ``[start, stop)`` of the snapshot's particles: implicit vertex cells in XDMF 2,
    their connectivity from ``xdmf/vertex_ids`` in XDMF 3 (none where the file lacks the ids)."""
    start, stop = rows
    n = stop - start
    i = "        "
    out = [f'{i}<Grid Name="{grid}" GridType="Uniform">']
    if info:
        out.append(f"{i}  {info}")
    topology = f'{i}  <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"'
    if dialect == "xdmf3" and c.ids is not None and c.ids.shape[0] >= n:
        out.append(f"{topology}>\n{_item(c.href, c.ids, (0, n), i + '    ', dialect)}\n{i}  </Topology>")
    else:
        out.append(topology + "/>")
    out.append(f'{i}  <Geometry GeometryType="XYZ">\n{_item(c.href, x, rows, i + "    ", dialect)}\n'
               f"{i}  </Geometry>")
    for name, a, r in arrays:
        xml = _attribute(c.href, name, a, r, i + "  ", dialect)
        if xml is not None:
            out.append(xml)
    out.append(f"{i}</Grid>")
    return "\n".join(out)


def _wall_grid(c: _Context, wall: _Array, name: str, i: str, dialect: str) -> str:
    return (f'{i}<Grid Name="{name}" GridType="Uniform">\n'
            f'{i}  <Topology TopologyType="Triangle" NumberOfElements="{c.faces.shape[0]}">\n'
            f"{_item(c.href, c.faces, None, i + '    ', dialect)}\n{i}  </Topology>\n"
            f'{i}  <Geometry GeometryType="XYZ">\n{_item(c.href, wall, None, i + "    ", dialect)}\n'
            f"{i}  </Geometry>\n{i}</Grid>")


def _has_wall(c: _Context, wall) -> bool:
    return c.faces is not None and wall is not None and len(c.faces.shape) == 2 and c.faces.shape[1] == 3


def _step_xml(c: _Context, frame: str, g, dialects) -> dict[str, str]:
    """The spatial collection of one snapshot, liquid, beads and wall grids, in each dialect (the datasets read
    once for all)."""
    arrays = {name: _array(d) for name, d in g.items() if hasattr(d, "shape") and d.ndim > 0}
    x = arrays.pop("x")
    wall_now = arrays.pop("wall_vertices", None)
    n = x.shape[0]
    nf = _n_fluid(g, n)
    ns = n - nf
    liquid, beads = [], []
    for name, a in arrays.items():
        if a.shape[0] == n:
            liquid.append((name, a, (0, nf)))
            beads.append((name, a, (nf, n)))
        elif a.shape[0] == ns:  # a bead-only array (body, damage, plastic strain, fragment)
            beads.append((name, a, None))
    t = float(g.attrs["time"])
    wall = wall_now if wall_now is not None else c.rest
    info = f'<Information Name="bodies" Value={quoteattr(c.bodies)}/>' if c.bodies else ""
    out = {}
    for dialect in dialects:
        xml = [f'      <Grid Name="frame {frame}" GridType="Collection" CollectionType="Spatial">',
               f'        <Time Value="{t!r}"/>']
        if nf:
            xml.append(_points_grid(c, "liquid", x, (0, nf), liquid, "", dialect))
        if ns:
            xml.append(_points_grid(c, "beads", x, (nf, n), beads, info, dialect))
        if _has_wall(c, wall):
            xml.append(_wall_grid(c, wall, "wall" if wall_now is not None else "wall at rest", "        ", dialect))
        xml.append("      </Grid>")
        out[dialect] = "\n".join(xml)
    return out


_PLACEHOLDER = """    <Grid Name="no snapshots yet" GridType="Uniform">
      <Topology TopologyType="Polyvertex" NumberOfElements="1" NodesPerElement="1"/>
      <Geometry GeometryType="XYZ">
        <DataItem Dimensions="1 3" NumberType="Float" Precision="4" Format="XML">0 0 0</DataItem>
      </Geometry>
    </Grid>"""
"""What a file without snapshots nor geometry shows: one point at the origin (VTK's XDMF reader fails on a domain
or collection without a grid, and on a grid of no points)."""


def _document(f, c: _Context, steps: list[str], dialect: str) -> str:
    name = f.attrs.get("scene_name", "run")
    if isinstance(name, bytes):
        name = name.decode()
    version = "3.0" if dialect == "xdmf3" else "2.0"
    out = ['<?xml version="1.0" encoding="utf-8"?>', f'<Xdmf Version="{version}">', "  <Domain>",
           f"    <Information Name=\"source\" Value={quoteattr(c.href)}/>",
           '    <Information Name="units" Value="SI: positions [m], times [s]; each field\'s unit in its name"/>']
    if steps:
        out.append(f'    <Grid Name={quoteattr(str(name))} GridType="Collection" CollectionType="Temporal">')
        out += steps
        out.append("    </Grid>")
    else:  # no time steps: the wall at rest where the file has it, else a placeholder
        out.append('    <Information Name="note" Value="no snapshots yet: the run has written none (rewritten at '
                   'each snapshot; warpgut xdmf RUN.h5 writes it again)"/>')
        out.append(_wall_grid(c, c.rest, "wall at rest", "    ", dialect) if _has_wall(c, c.rest) else _PLACEHOLDER)
    return "\n".join(out + ["  </Domain>", "</Xdmf>", ""])
