#!/usr/bin/env python3
"""Peer comparison of the odometry on exactly the same RGB-D frames.

Peers: Open3D RGB-D odometry (hybrid term), Open3D point-to-plane ICP frame to frame, and
KISS-ICP on the depth clouds; spectramap through its evaluation example. Prints one markdown
table: ATE RMSE (rigid Umeyama, no scale), RPE between consecutive frames, time per frame.

    pip install open3d kiss-icp numpy
    cargo build --release -p registration --example eval_odometry
    python3 bench/odometry_peers.py --data ../shared/data \
        --spectramap $CARGO_TARGET_DIR/release/examples/eval_odometry

A simulated walk runs the same way once exported as a frame folder (undistorted depth and
colour with the true poses; `--folder` can be given several times):

    $CARGO_TARGET_DIR/release/examples/trace_sim_odometry --frames 300 --quiet --export-frames /tmp/toilet_300
    python3 bench/odometry_peers.py --sequences "" --folder /tmp/toilet_300 \
        --spectramap $CARGO_TARGET_DIR/release/examples/eval_odometry

Time per frame is wall time of the registration call(s) only (not image loading), on this
machine's 2 cores; Open3D and KISS-ICP use their default thread counts.
"""
import argparse
import os
import re
import subprocess
import sys
import time

import numpy as np
import open3d as o3d
from kiss_icp.config import KISSConfig
from kiss_icp.kiss_icp import KissICP

from tum_poses import read_tum


def load_sequence(kind, root):
    """Frames as (depth_path, color_path, stamp) and ground-truth 4x4 world_from_cam."""
    if kind == "7scenes":
        d = os.path.join(root, "7scenes_tsdf_demo")
        frames, gt = [], []
        i = 0
        while os.path.exists(os.path.join(d, f"frame-{i:06d}.depth.png")):
            frames.append((os.path.join(d, f"frame-{i:06d}.depth.png"), os.path.join(d, f"frame-{i:06d}.color.jpg"), i / 30.0))
            gt.append(np.loadtxt(os.path.join(d, f"frame-{i:06d}.pose.txt")))
            i += 1
        intr = (640, 480, 585.0, 585.0, 320.0, 240.0)
        return frames, gt, intr, 1000.0, True
    d = os.path.join(root, "tum_fr3_cabinet_cubeslam")
    frames, gt = [], []
    for i, (stamp, T) in enumerate(read_tum(os.path.join(d, "truth_cam_poses.txt"))):
        gt.append(T)
        frames.append((os.path.join(d, f"depth/{i:04d}_depth_raw.png"), os.path.join(d, f"rgb/{i:04d}_rgb_raw.jpg"), stamp))
    intr = (640, 480, 535.4, 539.2, 320.1, 247.6)
    return frames, gt, intr, 5000.0, False


def load_folder(d):
    """A frame folder written by `trace_sim_odometry --export-frames`: camera.txt
    (`width height fx fy cx cy`), depth/NNNNNN.png (1/5000 m), rgb/NNNNNN.png, groundtruth.tum."""
    with open(os.path.join(d, "camera.txt")) as f:
        w, h, fx, fy, cx, cy = (float(x) for x in f.read().split())
    frames, gt = [], []
    for i, (stamp, T) in enumerate(read_tum(os.path.join(d, "groundtruth.tum"))):
        gt.append(T)
        frames.append((os.path.join(d, f"depth/{i:06d}.png"), os.path.join(d, f"rgb/{i:06d}.png"), stamp))
    return frames, gt, (int(w), int(h), fx, fy, cx, cy), 5000.0, False


def umeyama_rigid(a, b):
    ca, cb = a.mean(0), b.mean(0)
    cov = (b - cb).T @ (a - ca)
    u, _, vt = np.linalg.svd(cov)
    s = np.eye(3)
    if np.linalg.det(u @ vt) < 0:
        s[2, 2] = -1
    r = u @ s @ vt
    return r, cb - r @ ca


def evaluate(est, gt):
    a = np.array([T[:3, 3] for T in est])
    b = np.array([T[:3, 3] for T in gt])
    r, t = umeyama_rigid(a, b)
    err = np.linalg.norm((r @ a.T).T + t - b, axis=1)
    st, sr = [], []
    for k in range(len(est) - 1):
        de = np.linalg.inv(est[k]) @ est[k + 1]
        dg = np.linalg.inv(gt[k]) @ gt[k + 1]
        d = np.linalg.inv(dg) @ de
        st.append(np.sum(d[:3, 3] ** 2))
        c = np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)
        sr.append(np.degrees(np.arccos(c)) ** 2)
    return np.sqrt(np.mean(err ** 2)), np.sqrt(np.mean(st)), np.sqrt(np.mean(sr))


def rgbd_images(frames, depth_scale, max_depth):
    out = []
    for dpath, cpath, _ in frames:
        depth = o3d.io.read_image(dpath)
        color = o3d.io.read_image(cpath)
        out.append(o3d.geometry.RGBDImage.create_from_color_and_depth(color, depth, depth_scale=depth_scale, depth_trunc=max_depth, convert_rgb_to_intensity=True))
    return out


def run_open3d_rgbd(rgbd, intr, gt0, max_depth):
    w, h, fx, fy, cx, cy = intr
    K = o3d.camera.PinholeCameraIntrinsic(w, h, fx, fy, cx, cy)
    option = o3d.pipelines.odometry.OdometryOption()
    option.depth_max = max_depth
    poses, times = [gt0], []
    init = np.eye(4)
    for k in range(1, len(rgbd)):
        t0 = time.perf_counter()
        # source = frame k, target = frame k-1: the result maps frame k into frame k-1.
        ok, T, _ = o3d.pipelines.odometry.compute_rgbd_odometry(rgbd[k], rgbd[k - 1], K, init, o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm(), option)
        times.append(time.perf_counter() - t0)
        if not ok:
            T = init
        poses.append(poses[-1] @ T)
        init = T
    return poses, times


def depth_cloud(dpath, intr, depth_scale, max_depth):
    w, h, fx, fy, cx, cy = intr
    K = o3d.camera.PinholeCameraIntrinsic(w, h, fx, fy, cx, cy)
    return o3d.geometry.PointCloud.create_from_depth_image(o3d.io.read_image(dpath), K, depth_scale=depth_scale, depth_trunc=max_depth)


def run_open3d_icp(clouds, gt0, max_corr):
    poses, times = [gt0], []
    prev = None
    init = np.eye(4)
    for pc in clouds:
        t0 = time.perf_counter()
        down = pc.voxel_down_sample(0.02)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.08, max_nn=30))
        if prev is not None:
            r = o3d.pipelines.registration.registration_icp(down, prev, max_corr, init, o3d.pipelines.registration.TransformationEstimationPointToPlane(), o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30))
            init = r.transformation
            poses.append(poses[-1] @ r.transformation)
        times.append(time.perf_counter() - t0)
        prev = down
    return poses, times[1:]


def run_kiss(clouds, gt0, initial_threshold):
    cfg = KISSConfig()
    cfg.data.max_range = 4.0
    cfg.data.min_range = 0.2
    cfg.data.deskew = False
    cfg.mapping.voxel_size = 0.04
    cfg.adaptive_threshold.initial_threshold = initial_threshold
    cfg.adaptive_threshold.min_motion_th = 0.002
    kiss = KissICP(cfg)
    poses, times = [], []
    for pc in clouds:
        pts = np.asarray(pc.points, dtype=np.float64)
        t0 = time.perf_counter()
        kiss.register_frame(pts, np.zeros(len(pts)))
        times.append(time.perf_counter() - t0)
        poses.append(gt0 @ kiss.last_pose)
    return poses, times[1:]


def run_spectramap(binary, kind, d):
    out = subprocess.run([binary, kind, d], capture_output=True, text=True, check=True).stdout
    m = re.search(r"ATE RMSE ([0-9.]+) m .*RPE ([0-9.]+) m / ([0-9.]+) deg.* ([0-9.]+) ms median", out)
    if not m:
        raise RuntimeError(f"unexpected output of {binary}: {out}")
    return float(m.group(1)), float(m.group(2)), float(m.group(3)), float(m.group(4))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(os.path.dirname(__file__), "../../shared/data"))
    ap.add_argument("--spectramap", help="path to the eval_odometry example binary")
    ap.add_argument("--sequences", default="7scenes,tum", help="of 7scenes,tum; empty for none")
    ap.add_argument("--folder", action="append", default=[], help="a frame folder (trace_sim_odometry --export-frames)")
    args = ap.parse_args()
    rows = []
    datasets = {"7scenes": "7scenes_tsdf_demo", "tum": "tum_fr3_cabinet_cubeslam"}
    runs = [(k, os.path.join(args.data, datasets[k])) for k in args.sequences.split(",") if k]
    runs += [("folder", d) for d in args.folder]
    for kind, path in runs:
        if kind == "folder":
            frames, gt, intr, scale, depth_only = load_folder(path)
        else:
            frames, gt, intr, scale, depth_only = load_sequence(kind, args.data)
        max_depth = 4.0
        name = os.path.basename(os.path.normpath(path))
        rgbd = rgbd_images(frames, scale, max_depth)
        clouds = [depth_cloud(f[0], intr, scale, max_depth) for f in frames]
        wide = kind == "tum"
        results = {
            "Open3D RGB-D odometry (hybrid)" + (" [colour not registered]" if depth_only else ""): run_open3d_rgbd(rgbd, intr, gt[0], max_depth),
            "Open3D point-to-plane ICP, frame to frame": run_open3d_icp(clouds, gt[0], 0.2 if wide else 0.05),
            "KISS-ICP (depth clouds)": run_kiss(clouds, gt[0], 0.3 if wide else 0.15),
        }
        for peer, (poses, times) in results.items():
            ate, rpe_t, rpe_r = evaluate(poses, gt)
            rows.append((name, peer, ate, rpe_t, rpe_r, 1e3 * float(np.median(times))))
            print(rows[-1], file=sys.stderr)
        if args.spectramap:
            ate, rpe_t, rpe_r, ms = run_spectramap(args.spectramap, kind, path)
            terms = " (depth only)" if depth_only else " (point-to-plane + photometric" + (" + direct)" if kind == "folder" else ")")
            rows.append((name, "spectramap" + terms, ate, rpe_t, rpe_r, ms))
            print(rows[-1], file=sys.stderr)
    print("| sequence | method | ATE RMSE (m) | RPE trans (m/frame) | RPE rot (deg/frame) | time per frame, median (ms) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.4f} | {r[3]:.4f} | {r[4]:.3f} | {r[5]:.1f} |")


if __name__ == "__main__":
    main()
