#!/usr/bin/env python3
"""Hole-centre error of blends of two detector settings, against the simulator's truth.

Two runs of `detect_vs_truth ... --csv` on the same sets (e.g. the rim's ellipse fit forced on every
hole, `{"detect": {"edge_fit_max_snr": 1e9}}`, and turned off, `{"detect": {"edge_fit_max_snr": 0}}`)
give each hole's truth and two detections A and B. For each weight w this prints the RMS centre error
per axis (px) of w * B + (1 - w) * A over the holes both runs detect, per camera and set:

    B=$CARGO_TARGET_DIR/release/examples/detect_vs_truth
    for n in 1 2 3 4 5 6; do for c in rgb thermal uv; do
        $B /tmp/calib8/sim$n $c --config off.json --csv A/$n-$c.csv > /dev/null
        $B /tmp/calib8/sim$n $c --config on.json --csv B/$n-$c.csv > /dev/null
    done; done
    python3 bench/centre_blend.py A B --sets 1 2 3 4 5 6
"""

import argparse
import csv
import math


def load(path):
    """(stem, hole) -> (truth x, truth y, detected x, detected y) of the holes of detected views."""
    holes = {}
    with open(path) as f:
        for row in csv.reader(f):
            if row[0] == "stem" or "nan" in row[4].lower():
                continue
            holes[(row[0], int(row[1]))] = tuple(map(float, row[2:6]))
    return holes


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", help="folder of N-CAMERA.csv from the first setting (w = 0)")
    ap.add_argument("b", help="folder of N-CAMERA.csv from the second setting (w = 1)")
    ap.add_argument("--sets", nargs="+", default=["1", "2", "3", "4", "5", "6"])
    ap.add_argument("--cameras", nargs="+", default=["rgb", "thermal", "uv"])
    ap.add_argument("--weights", nargs="+", type=float, default=[0.0, 0.25, 0.5, 0.75, 1.0])
    args = ap.parse_args()
    print("| camera | set | holes | " + " | ".join(f"w = {w:g}" for w in args.weights) + " |")
    print("|---|---|---|" + "---|" * len(args.weights))
    for cam in args.cameras:
        for n in args.sets:
            a, b = load(f"{args.a}/{n}-{cam}.csv"), load(f"{args.b}/{n}-{cam}.csv")
            keys = [k for k in a if k in b]
            if not keys:
                continue
            cells = []
            for w in args.weights:
                sq = 0.0
                for k in keys:
                    tx, ty, ax, ay = a[k]
                    bx, by = b[k][2], b[k][3]
                    sq += (w * bx + (1 - w) * ax - tx) ** 2 + (w * by + (1 - w) * ay - ty) ** 2
                cells.append(f"{math.sqrt(sq / len(keys) / 2):.4f}")
            print(f"| {cam} | {n} | {len(keys)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
