"""Poses in TUM form (`stamp tx ty tz qx qy qz qw`) for the bench scripts: quaternion to rotation
matrix and a pose file read into 4x4 matrices."""

import numpy as np


def quat_to_rot(qx, qy, qz, qw):
    """The rotation matrix of the (normalised) quaternion qx qy qz qw."""
    q = np.array([qw, qx, qy, qz]) / np.linalg.norm([qw, qx, qy, qz])
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def read_tum(path):
    """[(stamp s, 4x4 world_from_camera)] of the non-empty, non-comment lines of a TUM pose file."""
    out = []
    with open(path) as f:
        for line in f:
            if not line.strip() or line.startswith("#"):
                continue
            v = [float(x) for x in line.split()]
            T = np.eye(4)
            T[:3, :3] = quat_to_rot(*v[4:8])
            T[:3, 3] = v[1:4]
            out.append((v[0], T))
    return out
