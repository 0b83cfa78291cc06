"""Copy a run's HDF5 file without the bulk: every group but the snapshots and the checkpoint as they are (of the
checkpoint, the run's wall seconds up to it as the attribute run_wall_s), and in each snapshot the solid particles and
only the fluid particles within a slab around the bend plane through the pylorus (what `warpgut plot` draws). For
bringing runs back from a remote GPU. --resume-only instead writes the least that `warpgut run --resume` goes on from
(to carry a run to a GPU): the metrics, geometry and beads, the checkpoint without the wall's arrays (a resume puts the
wall where its motion has it at the checkpoint's time, the same arrays), and no snapshots (the resumed run's start at 0
again).

    python tools/compact_run.py runs/ep/ep_ys100.h5 small/ep_ys100.h5 [--slab 2] [--keep-checkpoint]
    python tools/compact_run.py runs/eb/eb_ts0025.h5 carry/eb/eb_ts0025.h5 --resume-only
"""

import argparse
import os

import h5py
import numpy as np

from warpgut.output import open_h5, run_wall_seconds


def _copy_all_but_bulk(a, b) -> None:
    """The file's attributes and every group but the snapshots and the checkpoint, as they are; and, from the
    checkpoint (runs written since 2026-12-25), the run's wall seconds up to it as the attribute ``run_wall_s``."""
    for k, v in a.attrs.items():
        b.attrs[k] = v
    wall = run_wall_seconds(a)
    if wall is not None:
        b.attrs["run_wall_s"] = wall
    for name in a:
        if name not in ("snapshots", "checkpoint"):
            a.copy(name, b)


def compact(src: str, dst: str, slab: float = 2.0, keep_checkpoint: bool = False) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(dst)), exist_ok=True)
    with open_h5(src) as a, h5py.File(dst, "w") as b:
        _copy_all_but_bulk(a, b)
        if keep_checkpoint and "checkpoint" in a:
            a.copy("checkpoint", b)
        dx = float(a.attrs["dx"])
        y0 = float(a["geometry"].attrs["pylorus_point"][1]) if "geometry" in a else 0.0
        out = b.create_group("snapshots")
        for key, g in a["snapshots"].items():
            nf = int(g.attrs["n_fluid"])
            x = g["x"][()]
            keep = np.concatenate([np.abs(x[:nf, 1] - y0) < slab * dx, np.ones(len(x) - nf, bool)])
            h = out.create_group(key)
            for k, v in g.attrs.items():
                h.attrs[k] = v
            h.attrs["n_fluid"] = int(keep[:nf].sum())
            for k in g:
                d = g[k][()]
                per_particle = len(d) == len(x) and k != "wall_vertices"  # the wall's vertices: all of them
                c = h.create_dataset(k, data=d[keep] if per_particle else d, compression="gzip", shuffle=True)
                for name, v in g[k].attrs.items():  # the unit
                    c.attrs[name] = v


def resume_only(src: str, dst: str) -> None:
    """dst: what a resume of src needs and no more (see the module's docstring)."""
    os.makedirs(os.path.dirname(os.path.abspath(dst)), exist_ok=True)
    with open_h5(src) as a, h5py.File(dst, "w") as b:
        if "checkpoint" not in a:
            raise SystemExit(f"{src}: no checkpoint to resume from")
        _copy_all_but_bulk(a, b)
        b.create_group("snapshots")
        c = b.create_group("checkpoint")
        for k, v in a["checkpoint"].attrs.items():
            c.attrs[k] = v
        for k in a["checkpoint"]:
            if not k.startswith("wall_"):
                a.copy(f"checkpoint/{k}", c)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--slab", type=float, default=2.0, help="fluid kept within this many dx of the pylorus's y")
    ap.add_argument("--keep-checkpoint", action="store_true",
                    help="keep the checkpoint (the whole state, full precision) so that the run can go on elsewhere")
    ap.add_argument("--resume-only", action="store_true",
                    help="only what a resume needs: metrics, geometry, beads and the checkpoint less the wall arrays")
    args = ap.parse_args(argv)
    if args.resume_only:
        resume_only(args.src, args.dst)
    else:
        compact(args.src, args.dst, args.slab, args.keep_checkpoint)
    print(f"{args.dst}: {os.path.getsize(args.dst) / 1e6:.1f} MB (from {os.path.getsize(args.src) / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
