"""Write the paper's meal scenes (warpgut.stomach.author.PAPER_SCENES) into scenes/ as USD stages.

    python tools/make_scenes.py [--out scenes] [--dx 1e-3] [--end-time 12] [--output-interval 0.05]

Each is what `warpgut author --paper NAME scenes/NAME.usda` writes: Table 1's liquid filling the antrum to the
proximal cut and, except liquid_only, six 12.7 mm beads of the set's material (elastic-plastic YS 100 / 250 /
500 Pa, elastic-brittle TS 0.025 / 0.01 / 0.05) placed as the paper's Fig. 5. They share one wall mesh,
scenes/antrum.usda, which each references."""

import argparse
import os

from warpgut.stomach.author import PAPER_SCENES, paper_scene
from warpgut.stomach.scene import check_scene, write_scene


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "scenes"))
    ap.add_argument("--dx", type=float, default=1.0e-3, help="run spacing stored in the scenes [m]")
    ap.add_argument("--end-time", type=float, default=12.0, help="simulated time [s] (the first TAC)")
    ap.add_argument("--output-interval", type=float, default=0.05, help="output interval [s]")
    args = ap.parse_args(argv)
    for name in PAPER_SCENES:
        scene = paper_scene(name, dx=args.dx, end_time=args.end_time, output_interval=args.output_interval)
        check_scene(scene)
        path = write_scene(scene, os.path.join(args.out, f"{name}.usda"),
                           stomach_file=os.path.join(args.out, "antrum.usda"))
        print(f"{path}: {len(scene.beads)} beads, {os.path.getsize(path) // 1024} KB")


if __name__ == "__main__":
    main()
