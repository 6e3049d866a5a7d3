#!/usr/bin/env python3
"""How much each source says the camera turned over stretches of 7-Scenes: the poses (the
reference, KinectFusion's), an estimate, Open3D depth-only ICP chained over k-frame gaps, and
optionally the colour images' essential matrices; and what the estimate's motion over a stretch
alone costs the reference.

    eval_odometry 7scenes ../shared/data/7scenes_tsdf_demo --out est.tum
    python3 bench/seven_scenes_rotation.py ../shared/data/7scenes_tsdf_demo est.tum 0:60 60:120 140:200 [--gaps 3 6] [--rgb 60:80 80:100]

Per stretch a:b it prints the rotation vector (degrees, in the camera frame of frame a; y is
yaw) of the reference's and the estimate's motion from a to b, and of Open3D point-to-plane
ICP of depth frame a+k onto a+k-k, ... chained (each started from the previous gap's motion;
1 cm voxels, 5 cm reach, fx = fy = 585). "splice" is the ATE (rigid alignment) against the
reference of the reference itself with its steps over a:b replaced by the estimate's: what the
estimate's motion over that stretch costs a trajectory that is perfect elsewhere. Then the SE(3)
and Sim(3) (scale-free) ATE of the whole estimate and the Sim(3) scale.

`--steps a:b` prints each frame's yaw step (reference / estimate) with their running difference.
`--rgb a:b ...` adds the rotation angle between the colour images a and b from SIFT matches and
a RANSAC essential matrix (OpenCV), for colour focal lengths 517, 525 and 535 px (7-Scenes gives
no colour calibration); the angle is independent of the depth, of the depth camera's intrinsics
and of the colour-depth extrinsics, but a noisy, few-match estimate.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from odometry_segments import angle_deg, load_pose_txt, load_tum  # noqa: E402


def rotvec_deg(R):
    a = np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return np.degrees(v / (2 * np.sin(a)) * a) if a > 1e-9 else np.degrees(v / 2)


def fmt(v):
    return "[" + ", ".join(f"{x:.2f}" for x in v) + "]"


def align(a, b, scale):
    """(s, R, t) minimising |s R a + t - b|² (Umeyama 1991); s = 1 unless `scale`."""
    ma, mb = a.mean(0), b.mean(0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))
    D = np.eye(3)
    if np.linalg.det(U @ Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    s = (S * np.diag(D)).sum() / ((A ** 2).sum() / len(a)) if scale else 1.0
    return s, R, mb - s * R @ ma


def ate_cm(est, gt, scale=False):
    a = np.array([T[:3, 3] for T in est])
    b = np.array([T[:3, 3] for T in gt])
    s, R, t = align(a, b, scale)
    e = np.linalg.norm((s * (R @ a.T)).T + t - b, axis=1)
    return np.sqrt((e ** 2).mean()) * 100, s


def o3d_chain(d, a, b, gap):
    import open3d as o3d
    from seven_scenes_truth import depth_cloud

    T, step = np.eye(4), np.eye(4)
    prev = depth_cloud(d, a)
    for i in range(a + gap, b + 1, gap):
        cur = depth_cloud(d, i)
        r = o3d.pipelines.registration.registration_icp(
            cur, prev, 0.05, step, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=60))
        step = r.transformation
        T = T @ step
        prev = cur
    return T, (b - a) // gap * gap + a


def rgb_angles(d, a, b):
    import cv2

    sift = cv2.SIFT_create(4000)
    ims = [cv2.imread(os.path.join(d, f"frame-{i:06d}.color.jpg"), cv2.IMREAD_GRAYSCALE) for i in (a, b)]
    (ka, da), (kb, db) = [sift.detectAndCompute(im, None) for im in ims]
    m = [x for x, y in cv2.BFMatcher().knnMatch(da, db, k=2) if x.distance < 0.75 * y.distance]
    pa = np.float32([ka[x.queryIdx].pt for x in m])
    pb = np.float32([kb[x.trainIdx].pt for x in m])
    out = []
    for f in (517.0, 525.0, 535.0):
        K = np.array([[f, 0, 320], [0, f, 240], [0, 0, 1]])
        try:
            cv2.setRNGSeed(1)
            E, mask = cv2.findEssentialMat(pa, pb, K, cv2.RANSAC, 0.999, 1.0)
            _, R, _, _ = cv2.recoverPose(E[:3], pa, pb, K, mask=mask)
            out.append((angle_deg(R), int(mask.sum())))
        except cv2.error:
            out.append((float("nan"), 0))
    return out, len(m)


def span(s):
    a, b = s.split(":")
    return int(a), int(b)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="the 7-Scenes folder")
    ap.add_argument("estimate", help="TUM trajectory written by eval_odometry --out")
    ap.add_argument("spans", nargs="*", type=span, help="stretches a:b")
    ap.add_argument("--gaps", nargs="*", type=int, default=[3, 6], help="frame gaps of the Open3D chains (default 3 6)")
    ap.add_argument("--steps", type=span, help="frames a:b: each frame's yaw step, reference and estimate, and their summed difference")
    ap.add_argument("--rgb", nargs="*", type=span, default=[], help="frame pairs a:b for the colour images' rotation angle")
    a = ap.parse_args()
    est = load_tum(a.estimate)
    n = len(est)
    gt = [load_pose_txt(os.path.join(a.dir, f"frame-{i:06d}.pose.txt")) for i in range(n)]
    inv = np.linalg.inv
    for s, e in a.spans:
        print(f"frames {s}-{e}: reference {fmt(rotvec_deg((inv(gt[s]) @ gt[e])[:3, :3]))}, estimate {fmt(rotvec_deg((inv(est[s]) @ est[e])[:3, :3]))} deg")
        for g in a.gaps:
            T, end = o3d_chain(a.dir, s, e, g)
            ref = rotvec_deg((inv(gt[s]) @ gt[end])[:3, :3])
            print(f"  Open3D depth ICP chained over {g}-frame gaps to {end}: {fmt(rotvec_deg(T[:3, :3]))} deg (reference to {end}: {fmt(ref)})")
        spliced = [gt[0]]
        for i in range(1, n):
            src = est if s < i <= e else gt
            spliced.append(spliced[-1] @ inv(src[i - 1]) @ src[i])
        print(f"  splice: the reference with the estimate's steps over {s}-{e}: ATE {ate_cm(spliced, gt)[0]:.2f} cm")
    se3, _ = ate_cm(est, gt)
    sim3, scale = ate_cm(est, gt, scale=True)
    print(f"whole estimate: ATE {se3:.2f} cm (SE(3)); Sim(3) ATE {sim3:.2f} cm at scale {scale:.4f}")
    if a.steps:
        s, e = a.steps
        total, row = 0.0, []
        for i in range(s + 1, e + 1):
            g = rotvec_deg((inv(gt[i - 1]) @ gt[i])[:3, :3])[1]
            x = rotvec_deg((inv(est[i - 1]) @ est[i])[:3, :3])[1]
            total += x - g
            row.append(f"{i}: {g:.2f}/{x:.2f} ({total:+.2f})")
        print("yaw per frame, reference/estimate (summed difference), deg:")
        for k in range(0, len(row), 6):
            print("  " + "  ".join(row[k:k + 6]))
    for s, e in a.rgb:
        out, matches = rgb_angles(a.dir, s, e)
        angles = " / ".join(f"{x:.2f}" for x, _ in out)
        print(f"colour {s}-{e}: {angles} deg (f = 517 / 525 / 535 px, {out[1][1]} of {matches} matches inliers); "
              f"reference {angle_deg((inv(gt[s]) @ gt[e])[:3, :3]):.2f}, estimate {angle_deg((inv(est[s]) @ est[e])[:3, :3]):.2f} deg")


if __name__ == "__main__":
    main()
