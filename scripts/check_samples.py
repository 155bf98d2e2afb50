"""Checks a `posebench prepare-data samples` file with numpy.

Usage: python scripts/check_samples.py FILE.npz

Loads every array, checks the documented shapes and dtypes, that the
direction vectors are unit length, and that each points from its point to
its keypoint (R x_k + t in the camera frame). Exits non-zero on a failure.
"""

import sys

import numpy as np


def main(path: str) -> None:
    data = np.load(path)
    points = data["points"]
    m, n, _ = points.shape
    kp = data["keypoints"]
    k1 = kp.shape[1]
    expected = {
        "points": ((m, n, 3), np.float32),
        "colors": ((m, n, 3), np.float32),
        "choose": ((m, n), np.int64),
        "directions": ((m, n, k1, 3), np.float32),
        "obj_id": ((m,), np.int64),
        "obj_index": ((m,), np.int64),
        "scene_id": ((m,), np.int64),
        "im_id": ((m,), np.int64),
        "gt_id": ((m,), np.int64),
        "crop": ((m, 4), np.int64),
        "R": ((m, 3, 3), np.float32),
        "t": ((m, 3), np.float32),
        "keypoints": ((kp.shape[0], k1, 3), np.float32),
        "keypoint_obj_ids": ((kp.shape[0],), np.int64),
    }
    for name, (shape, dtype) in expected.items():
        array = data[name]
        assert array.shape == shape, f"{name}: shape {array.shape}, expected {shape}"
        assert array.dtype == dtype, f"{name}: dtype {array.dtype}, expected {dtype}"
    dirs = data["directions"].astype(np.float64)
    norms = np.linalg.norm(dirs, axis=-1)
    assert np.abs(norms - 1.0).max() < 1e-5, "directions are not unit vectors"
    keypoints = kp[data["obj_index"]].astype(np.float64)  # [M, K+1, 3]
    rot = data["R"].astype(np.float64)
    cam = np.einsum("mij,mkj->mki", rot, keypoints) + data["t"][:, None, :]
    to_kp = cam[:, None, :, :] - points[:, :, None, :].astype(np.float64)
    to_kp /= np.linalg.norm(to_kp, axis=-1, keepdims=True)
    cos = (to_kp * dirs).sum(-1)
    assert cos.min() > 1.0 - 1e-5, f"a direction is off its keypoint (min cos {cos.min()})"
    assert (data["colors"] >= 0).all() and (data["colors"] <= 1).all()
    assert np.all(data["keypoint_obj_ids"][data["obj_index"]] == data["obj_id"])
    print(f"{path}: {m} instances x {n} points x {k1} keypoints: shapes, unit length and directions OK")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
