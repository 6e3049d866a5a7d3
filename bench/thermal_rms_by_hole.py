#!/usr/bin/env python3
"""Which holes carry a camera's reprojection RMS: cv2.calibrateCamera on spectramap's centres of the
views both spectramap and OpenCV detect, per set, and the same fit with some holes' centres put at
the simulator's truth (a diagnostic, never a method: it tells how much of the RMS those holes
carry, not how to detect them).

    B=$CARGO_TARGET_DIR/release/examples/detect_vs_truth
    for n in 1 2 3 4 5 6; do $B /tmp/calib8/sim$n thermal --csv C/$n-thermal.csv > /dev/null; done
    python3 bench/thermal_rms_by_hole.py --csv-dir C --sim /tmp/calib8/sim{1,2,3,4,5,6}

Per set it prints: views both detect, spectramap's centre error against the truth (all holes, the
board's four corner holes, i.e. first and last of the first and last rows, and the others),
calibrateCamera RMS on spectramap's centres, on the same with the corner holes at the truth, with
every hole more than 0.2 px off at the truth, and on OpenCV's centres (findCirclesGrid as in
calib_vs_opencv.py); the corner holes' share of the squared residuals; and the three views with the largest share, with their worst hole.
"""

import argparse
import collections
import csv
import json
import math
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import calib_vs_opencv as bench  # noqa: E402

CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)


def load(path):
    """stem -> (holes x 4) truth x, truth y, detected x, detected y (NaN for a rejected view)."""
    views = collections.defaultdict(dict)
    with open(path) as f:
        for row in csv.reader(f):
            if row[0] == "stem":
                continue
            views[row[0]][int(row[1])] = list(map(float, row[2:6]))
    return {k: np.array([v[h] for h in sorted(v)]) for k, v in views.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim", required=True, nargs="+", help="simulated sets (calib_views DIR 25 SEED)")
    ap.add_argument("--csv-dir", required=True, help="folder of detect_vs_truth --csv files named N-CAMERA.csv, N the set's last digit(s)")
    ap.add_argument("--camera", default="thermal")
    a = ap.parse_args()
    for sim in a.sim:
        n = "".join(ch for ch in os.path.basename(os.path.normpath(sim)) if ch.isdigit())
        board = json.load(open(os.path.join(sim, "calib", "board.json")))
        obj = bench.object_points(board)
        per_row, rows = board["pattern_size"]
        corners = [0, per_row - 1, per_row * (rows - 1), per_row * rows - 1]
        folder = os.path.join(sim, "calib", a.camera)
        found, size = {}, None
        for f in sorted(x for x in os.listdir(folder) if x.endswith(".png")):
            img = bench.read(os.path.join(folder, f))
            size = (img.shape[1], img.shape[0])
            c = bench.find_grid(img, board)
            if c is not None:
                found[os.path.splitext(f)[0]] = c.reshape(-1, 2)
        v = load(os.path.join(a.csv_dir, f"{n}-{a.camera}.csv"))
        both = sorted(k for k in found if k in v and not np.isnan(v[k][:, 2]).any())
        if len(both) < 4:
            print(f"{sim}: only {len(both)} views both detect")
            continue
        err = {k: np.linalg.norm(v[k][:, 2:4] - v[k][:, :2], axis=1) for k in both}
        corner_mask = np.zeros(len(obj), bool)
        corner_mask[corners] = True

        def fit(pts):
            rms, K, D, rv, tv = cv2.calibrateCamera([obj] * len(both), [pts(k).astype(np.float32) for k in both], size, None, None,
                                                    criteria=CRIT)
            sq = {}
            for i, k in enumerate(both):
                p, _ = cv2.projectPoints(obj, rv[i], tv[i], K, D)
                sq[k] = np.sum((p.reshape(-1, 2) - pts(k)) ** 2, axis=1)
            return rms, sq

        def ours(k):
            return v[k][:, 2:4]

        def with_truth(mask):
            def pts(k):
                p = v[k][:, 2:4].copy()
                m = mask(k)
                p[m] = v[k][m, :2]
                return p
            return pts

        def theirs(k):  # OpenCV's centres in the truth's hole order
            c = found[k]
            return c[np.linalg.norm(v[k][:, None, :2] - c[None], axis=2).argmin(axis=1)]

        rms, sq = fit(ours)
        rms_c, _ = fit(with_truth(lambda k: corner_mask))
        rms_b, _ = fit(with_truth(lambda k: err[k] > 0.2))
        rms_cv, _ = fit(theirs)
        n_big = sum(int((err[k] > 0.2).sum()) for k in both)
        e = math.sqrt(np.mean(np.concatenate([err[k] ** 2 for k in both])))
        e_corner = math.sqrt(np.mean(np.concatenate([err[k][corners] ** 2 for k in both])))
        e_other = math.sqrt(np.mean(np.concatenate([err[k][~corner_mask] ** 2 for k in both])))
        total = sum(x.sum() for x in sq.values())
        share = sum(x[corners].sum() for x in sq.values()) / total
        top = sorted(sq.items(), key=lambda kv: -kv[1].sum())[:3]
        tops = "; ".join(f"{k} {100 * x.sum() / total:.0f} % (hole {int(x.argmax())}: residual {math.sqrt(x.max()):.2f}, "
                         f"error {err[k][int(x.argmax())]:.2f} px)" for k, x in top)
        print(f"{sim}: {len(both)} views, error {e:.4f} px (corners {e_corner:.4f}, others {e_other:.4f}); RMS {rms:.4f}, corners at truth {rms_c:.4f}, "
              f"{n_big} holes > 0.2 px at truth {rms_b:.4f}, OpenCV {rms_cv:.4f} px; corners' share {100 * share:.0f} %; "
              f"largest: {tops}")


if __name__ == "__main__":
    main()
