#!/usr/bin/env python3
"""Mean signed error of the board's outline holes along the outward direction (from the view's mean
hole centre), pixels, positive outwards: the corner holes and the other outline holes, per set.

Reads `detect_vs_truth --csv` files (stem,hole,truth_x,truth_y,det_x,det_y; NaN for a rejected view)
named N-CAMERA.csv in --csv-dir, for the default 4 x 11 board (corners 0, 3, 40, 43).

    python3 bench/outline_bias.py --csv-dir OUT [--camera thermal] [--sets 1 2 3 4 5 6]
"""
import argparse
import csv
import math


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv-dir", required=True)
    ap.add_argument("--camera", default="thermal")
    ap.add_argument("--sets", nargs="+", default=["1", "2", "3", "4", "5", "6"])
    ap.add_argument("--per-row", type=int, default=4)
    ap.add_argument("--rows", type=int, default=11)
    a = ap.parse_args()
    n = a.per_row * a.rows
    corners = {0, a.per_row - 1, a.per_row * (a.rows - 1), n - 1}
    outline = {k for k in range(n) if k % a.per_row in (0, a.per_row - 1) or k < a.per_row or k >= n - a.per_row}
    for s in a.sets:
        views = {}
        with open(f"{a.csv_dir}/{s}-{a.camera}.csv") as f:
            for r in csv.reader(f):
                if not r or not r[1].isdigit():
                    continue
                views.setdefault(r[0], {})[int(r[1])] = tuple(map(float, r[2:6]))
        e_corner, e_other = [], []
        for holes in views.values():
            if any(x != x for t in holes.values() for x in t):
                continue
            cx = sum(t[0] for t in holes.values()) / len(holes)
            cy = sum(t[1] for t in holes.values()) / len(holes)
            for k, (tx, ty, dx, dy) in holes.items():
                if k not in outline:
                    continue
                ox, oy = tx - cx, ty - cy
                e = ((dx - tx) * ox + (dy - ty) * oy) / math.hypot(ox, oy)
                (e_corner if k in corners else e_other).append(e)
        print(f"set {s}: outward error, corner holes {sum(e_corner) / len(e_corner):+.4f} px ({len(e_corner)}), "
              f"other outline holes {sum(e_other) / len(e_other):+.4f} px ({len(e_other)})")


if __name__ == "__main__":
    main()
