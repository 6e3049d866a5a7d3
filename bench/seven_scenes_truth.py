#!/usr/bin/env python3
"""Whether 7-Scenes' poses agree with its own depth images: for each pair of frames a->b,
Open3D point-to-plane ICP of depth frame b onto depth frame a, started once from the poses'
relative motion and once from an estimate's; prints the share of points within 2 cm at each
start and how far the ICP result is from each.

    eval_odometry 7scenes ../shared/data/7scenes_tsdf_demo --out est.tum
    python3 bench/seven_scenes_truth.py ../shared/data/7scenes_tsdf_demo est.tum 121:122 110:140 100:150
    python3 bench/seven_scenes_truth.py ../shared/data/7scenes_tsdf_demo est.tum --splice 122
    python3 bench/seven_scenes_truth.py ../shared/data/7scenes_tsdf_demo est.tum --all-steps

`--splice K` prints the ATE (rigid alignment, as eval_odometry's) against the poses of the poses
themselves with only their step K-1 -> K replaced by the depth frames' own (ICP from identity):
what that one step costs a trajectory that follows the depth.

The 7-Scenes poses come from KinectFusion, not from an external tracker: where the depth frames'
own alignment (the same from both starts) is far from the poses and near the estimate, the
ATE against those poses measures the poses' error as much as the estimate's.
"""
import argparse
import os
import sys

import numpy as np
import open3d as o3d

sys.path.insert(0, os.path.dirname(__file__))
from odometry_segments import angle_deg, load_pose_txt, load_tum  # noqa: E402


def depth_cloud(d, i):
    intr = o3d.camera.PinholeCameraIntrinsic(640, 480, 585.0, 585.0, 320.0, 240.0)
    depth = o3d.io.read_image(os.path.join(d, f"frame-{i:06d}.depth.png"))
    p = o3d.geometry.PointCloud.create_from_depth_image(depth, intr, depth_scale=1000.0, depth_trunc=4.0)
    p = p.voxel_down_sample(0.01)
    p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30))
    return p


def ate_rmse(est, gt):
    """ATE RMSE after a rigid (Umeyama, no scale) alignment of est onto gt, metres."""
    p = np.array([T[:3, 3] for T in est])
    q = np.array([T[:3, 3] for T in gt])
    mp, mq = p.mean(0), q.mean(0)
    u, _, vt = np.linalg.svd((p - mp).T @ (q - mq))
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ s @ u.T
    e = (r @ (p - mp).T).T + mq - q
    return float(np.sqrt((e ** 2).sum(1).mean()))


def splice(d, n, k):
    gt = [load_pose_txt(os.path.join(d, f"frame-{i:06d}.pose.txt")) for i in range(n)]
    r = o3d.pipelines.registration.registration_icp(
        depth_cloud(d, k), depth_cloud(d, k - 1), 0.05, np.eye(4),
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=100))
    fix = gt[k - 1] @ r.transformation @ np.linalg.inv(gt[k])
    spliced = gt[:k] + [fix @ T for T in gt[k:]]
    step = np.linalg.inv(gt[k - 1]) @ gt[k]
    print(f"poses' step {k - 1}->{k}: {1e3 * np.linalg.norm(step[:3, 3]):.1f} mm / {angle_deg(step[:3, :3]):.2f} deg; "
          f"the depth's: {1e3 * np.linalg.norm(r.transformation[:3, 3]):.1f} mm / {angle_deg(r.transformation[:3, :3]):.2f} deg")
    print(f"ATE of the poses with the depth's step {k - 1}->{k}, against the poses: {1e3 * ate_rmse(spliced, gt):.1f} mm")


def all_steps(d, n):
    """RMS of how far the depth frames' ICP moves from the poses' step, over frames 0..n-1."""
    t2, r2 = [], []
    prev = depth_cloud(d, 0)
    gt_prev = load_pose_txt(os.path.join(d, "frame-000000.pose.txt"))
    for i in range(1, n):
        cur = depth_cloud(d, i)
        gt_cur = load_pose_txt(os.path.join(d, f"frame-{i:06d}.pose.txt"))
        G = np.linalg.inv(gt_prev) @ gt_cur
        r = o3d.pipelines.registration.registration_icp(
            cur, prev, 0.05, G, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=100))
        dg = np.linalg.inv(G) @ r.transformation
        t2.append(np.sum(dg[:3, 3] ** 2))
        r2.append(angle_deg(dg[:3, :3]) ** 2)
        prev, gt_prev = cur, gt_cur
    print(f"frame to frame, {n - 1} pairs: the depth frames' ICP is {1e3 * np.sqrt(np.mean(t2)):.2f} mm / "
          f"{np.sqrt(np.mean(r2)):.3f} deg RMS from the poses' steps")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="the 7-Scenes folder")
    ap.add_argument("estimate", help="TUM trajectory written by eval_odometry --out")
    ap.add_argument("pairs", nargs="*", help="frame pairs a:b")
    ap.add_argument("--splice", type=int, help="replace the poses' step K-1 -> K by the depth's")
    ap.add_argument("--all-steps", action="store_true", help="RMS over every consecutive pair, from the poses' start")
    a = ap.parse_args()
    est = load_tum(a.estimate)
    if a.splice:
        splice(a.dir, len(est), a.splice)
    if a.all_steps:
        all_steps(a.dir, len(est))
    print("| frames | ICP start | points within 2 cm at the start | ICP result vs poses (mm / deg) | ICP result vs estimate (mm / deg) | fitness |")
    print("|---|---|---|---|---|---|")
    for pair in a.pairs:
        i, j = (int(x) for x in pair.split(":"))
        gi, gj = (load_pose_txt(os.path.join(a.dir, f"frame-{k:06d}.pose.txt")) for k in (i, j))
        G = np.linalg.inv(gi) @ gj
        E = np.linalg.inv(est[i]) @ est[j]
        src, tgt = depth_cloud(a.dir, j), depth_cloud(a.dir, i)
        for name, init in (("poses", G), ("estimate", E)):
            at_start = o3d.pipelines.registration.evaluate_registration(src, tgt, 0.02, init).fitness
            r = o3d.pipelines.registration.registration_icp(
                src, tgt, 0.05, init, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
                o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=100))
            dg = np.linalg.inv(G) @ r.transformation
            de = np.linalg.inv(E) @ r.transformation
            print(f"| {i}->{j} | {name} | {at_start:.3f} | {1e3 * np.linalg.norm(dg[:3, 3]):.1f} / {angle_deg(dg[:3, :3]):.2f} | "
                  f"{1e3 * np.linalg.norm(de[:3, 3]):.1f} / {angle_deg(de[:3, :3]):.2f} | {r.fitness:.3f} |", flush=True)


if __name__ == "__main__":
    main()
