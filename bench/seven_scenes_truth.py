#!/usr/bin/env python3
"""Whether 7-Scenes' poses agree with its own depth images: for each pair of frames a->b,
Open3D point-to-plane ICP of depth frame b onto depth frame a, started once from the poses'
relative motion and once from an estimate's; prints how far the ICP result is from each.

    eval_odometry 7scenes ../shared/data/7scenes_tsdf_demo --out est.tum
    python3 bench/seven_scenes_truth.py ../shared/data/7scenes_tsdf_demo est.tum 121:122 110:140 100:150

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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="the 7-Scenes folder")
    ap.add_argument("estimate", help="TUM trajectory written by eval_odometry --out")
    ap.add_argument("pairs", nargs="+", help="frame pairs a:b")
    a = ap.parse_args()
    est = load_tum(a.estimate)
    print("| frames | ICP start | ICP result vs poses (mm / deg) | ICP result vs estimate (mm / deg) | fitness |")
    print("|---|---|---|---|---|")
    for pair in a.pairs:
        i, j = (int(x) for x in pair.split(":"))
        gi, gj = (load_pose_txt(os.path.join(a.dir, f"frame-{k:06d}.pose.txt")) for k in (i, j))
        G = np.linalg.inv(gi) @ gj
        E = np.linalg.inv(est[i]) @ est[j]
        src, tgt = depth_cloud(a.dir, j), depth_cloud(a.dir, i)
        for name, init in (("poses", G), ("estimate", E)):
            r = o3d.pipelines.registration.registration_icp(
                src, tgt, 0.05, init, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
                o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=100))
            dg = np.linalg.inv(G) @ r.transformation
            de = np.linalg.inv(E) @ r.transformation
            print(f"| {i}->{j} | {name} | {1e3 * np.linalg.norm(dg[:3, 3]):.1f} / {angle_deg(dg[:3, :3]):.2f} | "
                  f"{1e3 * np.linalg.norm(de[:3, 3]):.1f} / {angle_deg(de[:3, :3]):.2f} | {r.fitness:.3f} |", flush=True)


if __name__ == "__main__":
    main()
