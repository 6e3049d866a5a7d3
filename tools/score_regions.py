#!/usr/bin/env python3
"""Scores a map's regions against a simulated walk's ground truth, as `spectramap demo` does
(found region on a true one when its centroid lies in the true box grown by 5 cm; warm fixtures
for precision only; no observed-share rule, so pass only walks that show every decal).

    spectramap query MAP.smap --contaminated --json > uv.json; spectramap query MAP.smap --heat --json > heat.json
    python3 tools/score_regions.py SIM/gt/regions.json SIM/gt/groundtruth.tum TRAJ.tum uv.json heat.json
"""
import json
import sys

import numpy as np


def first_pose(path):
    for line in open(path):
        if line.strip() and not line.startswith("#"):
            v = [float(x) for x in line.split()]
            x, y, z, w = v[4:8]
            r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            return v[0], r, np.array(v[1:4])
    raise SystemExit(f"{path}: no pose")


def pose_at(path, stamp):
    best = None
    for line in open(path):
        if line.strip() and not line.startswith("#"):
            t = float(line.split()[0])
            if best is None or abs(t - stamp) < abs(best - stamp):
                best = t
    for line in open(path):
        if line.strip() and not line.startswith("#") and float(line.split()[0]) == best:
            v = [float(x) for x in line.split()]
            x, y, z, w = v[4:8]
            r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            return r, np.array(v[1:4])


def main():
    truth_path, gt_path, est_path, *found_paths = sys.argv[1:]
    stamp, r_est, t_est = first_pose(est_path)
    r_gt, t_gt = pose_at(gt_path, stamp)
    # gt_from_map = gt0 * est0^-1
    r = r_gt @ r_est.T
    t = t_gt - r @ t_est
    truth = json.load(open(truth_path))["regions"]
    found = []
    for p in found_paths:
        for f in json.load(open(p))["regions"]:
            found.append((f["kind"], r @ np.array(f["centroid"]) + t, f["area_m2"]))
    near = lambda tr, c: all(tr["bbox_min"][i] - 0.05 <= c[i] <= tr["bbox_max"][i] + 0.05 for i in range(3))
    for kind in ["uv", "heat"]:
        errs = []
        for tr in [x for x in truth if x["kind"] == kind]:
            on = [f for f in found if f[0] == kind and near(tr, f[1])]
            a = sum(f[2] for f in on)
            scored = tr.get("label") != "warm_fixture"
            e = 100 * (a - tr["area_m2"]) / tr["area_m2"] if on else float("nan")
            if scored and on:
                errs.append(abs(e))
            print(f"{kind:4} {tr['id']:18} true {tr['area_m2'] * 1e4:7.1f} cm2  found {a * 1e4:7.1f} cm2 in {len(on)}  {e:+5.0f} %{'' if scored else '  (fixture)'}")
        fk = [f for f in found if f[0] == kind]
        right = sum(1 for f in fk if any(near(tr, f[1]) for tr in truth if tr["kind"] == kind))
        print(f"{kind}: {len(fk)} found, precision {right / max(len(fk), 1):.2f}, median |area error| {np.median(errs) if errs else float('nan'):.0f} %")


if __name__ == "__main__":
    main()
