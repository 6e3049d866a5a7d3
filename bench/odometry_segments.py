#!/usr/bin/env python3
"""Where a 7-Scenes odometry run drifts: per-stretch relative pose errors and the absolute
orientation and position error (no alignment) against the sequence's poses.

    eval_odometry 7scenes ../shared/data/7scenes_tsdf_demo --out est.tum
    python3 bench/odometry_segments.py est.tum ../shared/data/7scenes_tsdf_demo [--step 20]

Both trajectories start at the first ground-truth pose (eval_odometry starts there), so the
absolute errors need no alignment. RPE is between consecutive frames, RMS over each stretch.
"""
import argparse
import os

import numpy as np

from tum_poses import read_tum


def load_tum(path):
    return [T for _, T in read_tum(path)]


def load_pose_txt(path):
    """A 7-Scenes 4x4 camera-to-world matrix, its rotation made orthonormal (the files' are
    scaled by up to 1e-4, which alone reads as a 0.7 degree angle through arccos)."""
    T = np.loadtxt(path)
    U, _, Vt = np.linalg.svd(T[:3, :3])
    T[:3, :3] = U @ Vt
    return T


def angle_deg(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("estimate", help="TUM trajectory written by eval_odometry --out")
    ap.add_argument("dir", help="the 7-Scenes folder (frame-NNNNNN.pose.txt)")
    ap.add_argument("--step", type=int, default=20, help="frames per stretch (default 20)")
    a = ap.parse_args()
    est = load_tum(a.estimate)
    gt = [load_pose_txt(os.path.join(a.dir, f"frame-{i:06d}.pose.txt")) for i in range(len(est))]
    n = len(est)
    rpe_t, rpe_r, mot_t, mot_r = [], [], [], []
    for i in range(1, n):
        de = np.linalg.inv(est[i - 1]) @ est[i]
        dg = np.linalg.inv(gt[i - 1]) @ gt[i]
        e = np.linalg.inv(dg) @ de
        rpe_t.append(np.linalg.norm(e[:3, 3]))
        rpe_r.append(angle_deg(e[:3, :3]))
        mot_t.append(np.linalg.norm(dg[:3, 3]))
        mot_r.append(angle_deg(dg[:3, :3]))
    print("| frames | RPE trans (mm) | RPE rot (deg) | true motion (mm / deg per frame) | orientation error at end (deg) | position error at end (mm) |")
    print("|---|---|---|---|---|---|")
    for s in range(0, n - 1, a.step):
        k = slice(s, min(s + a.step, n - 1))
        end = min(s + a.step, n - 1)
        rms = lambda x: np.sqrt(np.mean(np.square(x[k])))
        ori = angle_deg(gt[end][:3, :3].T @ est[end][:3, :3])
        pos = 1e3 * np.linalg.norm(gt[end][:3, 3] - est[end][:3, 3])
        print(f"| {s}-{end} | {1e3 * rms(np.array(rpe_t)):.1f} | {rms(np.array(rpe_r)):.3f} | "
              f"{1e3 * np.mean(mot_t[k]):.1f} / {np.mean(mot_r[k]):.2f} | {ori:.2f} | {pos:.1f} |")
    print(f"all: RPE {1e3 * np.sqrt(np.mean(np.square(rpe_t))):.2f} mm / {np.sqrt(np.mean(np.square(rpe_r))):.3f} deg per frame")


if __name__ == "__main__":
    main()
