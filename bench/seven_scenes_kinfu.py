#!/usr/bin/env python3
"""Does a KinectFusion-style tracker (frame-to-model against a TSDF, projective data
association; the kind of method that made the 7-Scenes poses) reproduce those poses more
closely than spectramap? Open3D's tensor dense SLAM and, for comparison, its frame-to-frame
projective point-to-plane odometry, depth only, on a 7-Scenes folder.

    python3 bench/seven_scenes_kinfu.py ../shared/data/7scenes_tsdf_demo [--voxel 0.01] [--depth-max 4.0] \
        [--trunc 8] [--method kinfu|f2f|both] [--out-prefix o3d] [--estimate spectramap.tum]

`kinfu`: `open3d.t.pipelines.slam.Model` (a TSDF voxel block grid), per frame
`track_frame_to_model` against the model ray cast at the last pose (projective association,
point-to-plane, Open3D's default 3-level pyramid), `integrate`, `synthesize_model_frame`; the
colour image is a constant grey (it is not read: point-to-plane only, colour ray casting off).
`f2f`: `t.pipelines.odometry.rgbd_odometry_multi_scale(frame k, frame k-1, Method.PointToPlane)`,
started from the previous step. Depth in millimetres (scale 1000), fx = fy = 585, cx = 320,
cy = 240 (what `eval_odometry 7scenes` uses). Both start at the first reference pose.

Printed per method: ATE RMSE (rigid Umeyama over positions, no scale, as `eval_odometry`),
RPE between consecutive frames (translation and rotation RMS), and the rotation vector (degrees,
camera frame of the stretch's first frame; y is yaw) over frames 60-120 and 140-200 for the
reference, the method and, with `--estimate`, a spectramap trajectory (`--stretches` for others). `--out-prefix P` writes
P_kinfu.tum / P_f2f.tum (TUM lines, stamps = frame index / 30 s); `--reuse P` reads them
instead of running the methods again, `--trajectory PATH` scores a given one instead. `--splice a:b ...` (with `--estimate`) prints the ATE of the
estimate with its steps over each a:b (and over all of them together) replaced by the method's:
what the method's motion over those frames would do to the estimate's score.
"""
import argparse
import os
import sys
import time

import numpy as np
import open3d as o3d
import open3d.core as o3c

sys.path.insert(0, os.path.dirname(__file__))
from odometry_peers import evaluate  # noqa: E402
from odometry_segments import load_pose_txt, load_tum  # noqa: E402
from seven_scenes_rotation import fmt, rotvec_deg  # noqa: E402

FX, CX, CY, W, H = 585.0, 320.0, 240.0, 640, 480
DEPTH_SCALE = 1000.0


def intrinsic():
    return o3c.Tensor([[FX, 0, CX], [0, FX, CY], [0, 0, 1]], dtype=o3c.float64)


def grey():
    return o3d.t.geometry.Image(o3c.Tensor(np.full((H, W, 3), 128, np.uint8)))


def depth(d, i):
    return o3d.t.io.read_image(os.path.join(d, f"frame-{i:06d}.depth.png"))


def run_kinfu(d, n, gt0, voxel, depth_max, trunc, block_count):
    dev = o3c.Device("CPU:0")
    K = intrinsic()
    T = o3c.Tensor(np.eye(4))
    model = o3d.t.pipelines.slam.Model(voxel, 16, block_count, T, dev)
    frame = o3d.t.pipelines.slam.Frame(H, W, K, dev)
    ray = o3d.t.pipelines.slam.Frame(H, W, K, dev)
    colour = grey()
    poses, times = [], []
    for i in range(n):
        frame.set_data_from_image("depth", depth(d, i))
        frame.set_data_from_image("color", colour)
        t0 = time.perf_counter()
        if i > 0:
            r = model.track_frame_to_model(frame, ray, DEPTH_SCALE, depth_max, 0.07)
            T = T @ r.transformation
        model.update_frame_pose(i, T)
        model.integrate(frame, DEPTH_SCALE, depth_max, trunc)
        model.synthesize_model_frame(ray, DEPTH_SCALE, 0.1, depth_max, trunc, False)
        times.append(time.perf_counter() - t0)
        poses.append(gt0 @ T.numpy())
    return poses, times


def run_f2f(d, n, gt0, depth_max):
    K = intrinsic()
    method = o3d.t.pipelines.odometry.Method.PointToPlane
    colour = grey()
    prev = o3d.t.geometry.RGBDImage(colour, depth(d, 0))
    poses, times, step = [gt0], [], o3c.Tensor(np.eye(4))
    for i in range(1, n):
        cur = o3d.t.geometry.RGBDImage(colour, depth(d, i))
        t0 = time.perf_counter()
        # source = frame i, target = frame i-1: the result maps frame i into frame i-1.
        r = o3d.t.pipelines.odometry.rgbd_odometry_multi_scale(cur, prev, K, step, DEPTH_SCALE, depth_max, method=method)
        times.append(time.perf_counter() - t0)
        step = r.transformation
        poses.append(poses[-1] @ step.numpy())
        prev = cur
    return poses, times


def quat(R):
    """(qx, qy, qz, qw) of a rotation matrix (Shepperd's method)."""
    k = int(np.argmax([R[0, 0] + R[1, 1] + R[2, 2], R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        w = np.sqrt(1 + R[0, 0] + R[1, 1] + R[2, 2]) / 2
        x, y, z = (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)
    elif k == 1:
        x = np.sqrt(1 + R[0, 0] - R[1, 1] - R[2, 2]) / 2
        w, y, z = (R[2, 1] - R[1, 2]) / (4 * x), (R[0, 1] + R[1, 0]) / (4 * x), (R[0, 2] + R[2, 0]) / (4 * x)
    elif k == 2:
        y = np.sqrt(1 - R[0, 0] + R[1, 1] - R[2, 2]) / 2
        w, x, z = (R[0, 2] - R[2, 0]) / (4 * y), (R[0, 1] + R[1, 0]) / (4 * y), (R[1, 2] + R[2, 1]) / (4 * y)
    else:
        z = np.sqrt(1 - R[0, 0] - R[1, 1] + R[2, 2]) / 2
        w, x, y = (R[1, 0] - R[0, 1]) / (4 * z), (R[0, 2] + R[2, 0]) / (4 * z), (R[1, 2] + R[2, 1]) / (4 * z)
    return x, y, z, w


def write_tum(path, poses):
    with open(path, "w") as f:
        for i, T in enumerate(poses):
            q = quat(T[:3, :3])
            f.write(f"{i / 30.0:.6f} " + " ".join(f"{v:.9f}" for v in (*T[:3, 3], *q)) + "\n")


def span(s):
    a, b = s.split(":")
    return int(a), int(b)


def splice(base, other, spans):
    """`base` with its steps i-1 -> i for a < i <= b of every (a, b) in `spans` taken from `other`."""
    inv = np.linalg.inv
    out = [base[0]]
    for i in range(1, min(len(base), len(other))):
        src = other if any(s < i <= e for s, e in spans) else base
        out.append(out[-1] @ inv(src[i - 1]) @ src[i])
    return out


def stretches(poses, spans=((60, 120), (140, 200))):
    inv = np.linalg.inv
    return "; ".join(f"{a}-{b} {fmt(rotvec_deg((inv(poses[a]) @ poses[b])[:3, :3]))}" for a, b in spans if b < len(poses))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="the 7-Scenes folder")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--voxel", type=float, default=0.01, help="TSDF voxel size, m (default 0.01)")
    ap.add_argument("--depth-max", type=float, default=4.0, help="depth cut-off, m (default 4)")
    ap.add_argument("--trunc", type=float, default=8.0, help="TSDF truncation in voxels (default 8)")
    ap.add_argument("--block-count", type=int, default=40000)
    ap.add_argument("--method", choices=["kinfu", "f2f", "both"], default="both")
    ap.add_argument("--out-prefix", help="write PREFIX_kinfu.tum / PREFIX_f2f.tum")
    ap.add_argument("--estimate", help="a spectramap TUM trajectory to print beside")
    ap.add_argument("--stretches", nargs="*", type=span, default=[(60, 120), (140, 200)], help="stretches a:b whose rotation is printed (default 60:120 140:200)")
    ap.add_argument("--reuse", help="read PREFIX_kinfu.tum / PREFIX_f2f.tum instead of running")
    ap.add_argument("--trajectory", help="score this TUM trajectory (e.g. a pose graph's) instead of running a method")
    ap.add_argument("--splice", nargs="*", type=span, default=[], help="stretches a:b of the estimate to replace by the method's steps")
    a = ap.parse_args()
    n = a.frames
    gt = [load_pose_txt(os.path.join(a.dir, f"frame-{i:06d}.pose.txt")) for i in range(n)]
    print(f"reference: {stretches(gt, a.stretches)}")
    if a.estimate:
        est = load_tum(a.estimate)[:n]
        ate, rt, rr = evaluate(est, gt[:len(est)])
        print(f"spectramap ({a.estimate}): ATE {100 * ate:.2f} cm, RPE {1e3 * rt:.2f} mm / {rr:.3f} deg; {stretches(est, a.stretches)}")
    runs = []
    if a.trajectory:
        runs.append((os.path.basename(a.trajectory), lambda: (load_tum(a.trajectory)[:n], [float("nan")])))
    elif a.method in ("kinfu", "both"):
        runs.append(("kinfu", lambda: run_kinfu(a.dir, n, gt[0], a.voxel, a.depth_max, a.trunc, a.block_count)))
    if not a.trajectory and a.method in ("f2f", "both"):
        runs.append(("f2f", lambda: run_f2f(a.dir, n, gt[0], a.depth_max)))
    for name, run in runs:
        if a.reuse and not a.trajectory:
            poses, times = load_tum(f"{a.reuse}_{name}.tum")[:n], [float("nan")]
        else:
            poses, times = run()
        ate, rt, rr = evaluate(poses, gt)
        print(f"{name}: ATE {100 * ate:.2f} cm, RPE {1e3 * rt:.2f} mm / {rr:.3f} deg, median {1e3 * np.median(times):.0f} ms/frame; {stretches(poses, a.stretches)}")
        if a.out_prefix and not a.reuse and not a.trajectory:
            write_tum(f"{a.out_prefix}_{name}.tum", poses)
        if a.estimate and a.splice:
            for spans in [[x] for x in a.splice] + ([a.splice] if len(a.splice) > 1 else []):
                mixed = splice(est, poses, spans)
                label = " + ".join(f"{s}-{e}" for s, e in spans)
                print(f"  the estimate with {name}'s steps over {label}: ATE {100 * evaluate(mixed, gt[:len(mixed)])[0]:.2f} cm")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
