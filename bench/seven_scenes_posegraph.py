#!/usr/bin/env python3
"""A depth-consistent trajectory for a 7-Scenes folder: Open3D point-to-plane ICP between
depth frames over several gaps plus overlapping far pairs, fused by a pose graph (Open3D's
multiway registration, Levenberg-Marquardt with line processes on the far pairs). It answers
two questions: how far the sequence's poses (KinectFusion's) are from what their own depth
images say when every overlap is used at once, and how far an estimate is from it.

    python3 bench/seven_scenes_posegraph.py ../shared/data/7scenes_tsdf_demo --init reference \
        [--estimate est.tum ...] [--gaps 1 3 10] [--loop-step 10 --loop-min-gap 40] [--voxel 0.02] [--out depth_graph.tum]

`--init reference|PATH.tum`: the start of every ICP (the relative motion of that trajectory) and
of the graph. Edges: frame i onto frame i+g for every gap g (odometry-like, certain), and for
frames on a `--loop-step` grid at least `--loop-min-gap` apart whose clouds overlap at the start
(fitness >= 0.3 within 5 cm), ICP again (uncertain edges, pruned by the optimiser when they
disagree). Clouds: 2 cm voxels (`--voxel`), normals over 5 cm, depth to 4 m, fx = fy = 585, cx = 320,
cy = 240. ICP: 5 cm then 2 cm reach; information from the 2 cm correspondences.

Printed: ATE (rigid Umeyama, no scale, as eval_odometry) of the graph against the reference and
of the reference and each estimate against the graph, and the rotation vectors over 60-120 and
140-200 of each. A reference built from the same depth by ICP favours ICP-like estimates: read
the graph as the depth's answer, not as ground truth.
"""
import argparse
import os
import sys
import time

import numpy as np
import open3d as o3d

sys.path.insert(0, os.path.dirname(__file__))
from odometry_peers import evaluate  # noqa: E402
from odometry_segments import load_pose_txt, load_tum  # noqa: E402
from seven_scenes_kinfu import stretches, write_tum  # noqa: E402

reg = o3d.pipelines.registration


def depth_cloud(d, i, voxel):
    intr = o3d.camera.PinholeCameraIntrinsic(640, 480, 585.0, 585.0, 320.0, 240.0)
    depth = o3d.io.read_image(os.path.join(d, f"frame-{i:06d}.depth.png"))
    p = o3d.geometry.PointCloud.create_from_depth_image(depth, intr, depth_scale=1000.0, depth_trunc=4.0)
    p = p.voxel_down_sample(voxel)
    p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30))
    return p


def icp(src, dst, init):
    """dst_from_src by point-to-plane ICP (5 cm, then 2 cm), its fitness and information."""
    est = reg.TransformationEstimationPointToPlane()
    r = reg.registration_icp(src, dst, 0.05, init, est, reg.ICPConvergenceCriteria(max_iteration=30))
    r = reg.registration_icp(src, dst, 0.02, r.transformation, est, reg.ICPConvergenceCriteria(max_iteration=30))
    info = reg.get_information_matrix_from_point_clouds(src, dst, 0.02, r.transformation)
    return r.transformation, r.fitness, info


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="the 7-Scenes folder")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--init", default="reference", help="'reference' or a TUM trajectory to start from")
    ap.add_argument("--estimate", nargs="*", default=[], help="TUM trajectories to score against the graph")
    ap.add_argument("--gaps", nargs="*", type=int, default=[1, 3, 10])
    ap.add_argument("--voxel", type=float, default=0.02, help="cloud voxel size, m (default 0.02)")
    ap.add_argument("--loop-step", type=int, default=10)
    ap.add_argument("--loop-min-gap", type=int, default=40)
    ap.add_argument("--out", help="write the graph's trajectory (TUM)")
    a = ap.parse_args()
    n = a.frames
    gt = [load_pose_txt(os.path.join(a.dir, f"frame-{i:06d}.pose.txt")) for i in range(n)]
    init = gt if a.init == "reference" else load_tum(a.init)[:n]
    t0 = time.time()
    clouds = [depth_cloud(a.dir, i, a.voxel) for i in range(n)]
    inv = np.linalg.inv
    graph = reg.PoseGraph()
    for T in init:
        graph.nodes.append(reg.PoseGraphNode(T))
    edges = loops = 0
    for i in range(n):
        for g in a.gaps:
            j = i + g
            if j >= n:
                continue
            T, _, info = icp(clouds[i], clouds[j], inv(init[j]) @ init[i])
            graph.edges.append(reg.PoseGraphEdge(i, j, T, info, uncertain=False))
            edges += 1
    for i in range(0, n, a.loop_step):
        for j in range(i + a.loop_min_gap, n, a.loop_step):
            start = inv(init[j]) @ init[i]
            if reg.evaluate_registration(clouds[i], clouds[j], 0.05, start).fitness < 0.3:
                continue
            T, fit, info = icp(clouds[i], clouds[j], start)
            if fit >= 0.3:
                graph.edges.append(reg.PoseGraphEdge(i, j, T, info, uncertain=True))
                loops += 1
    option = reg.GlobalOptimizationOption(max_correspondence_distance=0.02, edge_prune_threshold=0.25, reference_node=0)
    reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(), reg.GlobalOptimizationConvergenceCriteria(), option)
    poses = [np.asarray(nd.pose) for nd in graph.nodes]
    print(f"graph from {a.init}: {edges} gap edges, {loops} far-pair edges, {time.time() - t0:.0f} s")
    ate, rt, rr = evaluate(poses, gt)
    print(f"graph against the reference: ATE {100 * ate:.2f} cm, RPE {1e3 * rt:.2f} mm / {rr:.3f} deg")
    print(f"reference: {stretches(gt)}")
    print(f"graph:     {stretches(poses)}")
    for path in a.estimate:
        est = load_tum(path)[:n]
        ate_ref = evaluate(est, gt[:len(est)])[0]
        ate, rt, rr = evaluate(est, poses[:len(est)])
        print(f"{path}: against the graph ATE {100 * ate:.2f} cm, RPE {1e3 * rt:.2f} mm / {rr:.3f} deg "
              f"(against the reference {100 * ate_ref:.2f} cm); {stretches(est)}")
    if a.out:
        write_tum(a.out, poses)


if __name__ == "__main__":
    main()
