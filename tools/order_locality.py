"""How near in memory a run's liquid neighbours stay: for each particle snapshot of a run's HDF5 file, over the pairs
of liquid particles within the kernel support (2.6 dx), the median gap between their indices and the shares of pairs
fewer than 32 and 256 indices apart (a warp's and a block's reach), as JSON lines. A run built with
``--particle-order cells`` starts in Morton order and keeps it in memory as the liquid moves; this says how fast
that order decays. Snapshots hold the particles in id order (the order built), so for a ``--particle-order sorted``
run, whose memory order is sorted again at every rebuild, this measures the order built, not the run's.

    python tools/order_locality.py runs/liquid_only/liquid_only.h5
"""

import argparse
import json

import numpy as np

from warpgut.output import open_h5


def locality(x: np.ndarray, radius: float) -> dict:
    """Index gaps of the pairs of points x (shape [n, 3], in memory order) closer than radius [m]."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    gap = np.abs(pairs[:, 0] - pairs[:, 1])
    return {"pairs": int(len(gap)), "median_gap": float(np.median(gap)), "within_32": float(np.mean(gap < 32)),
            "within_256": float(np.mean(gap < 256))}


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("h5", help="a run's HDF5 file (its particle snapshots)")
    ap.add_argument("--support", type=float, default=2.6, help="the pair distance in dx (default 2.6, 2h)")
    args = ap.parse_args(argv)
    rows = []
    with open_h5(args.h5) as f:
        dx = float(f.attrs["dx"])
        snaps = f["snapshots"]
        for key in sorted(snaps, key=lambda k: float(snaps[k].attrs["time"])):
            g = snaps[key]
            nf = int(g.attrs["n_fluid"])
            rows.append({"t": float(g.attrs["time"]), "fluid": nf, **locality(g["x"][:nf], args.support * dx)})
            print(json.dumps(rows[-1]))
    return rows


if __name__ == "__main__":
    main()
