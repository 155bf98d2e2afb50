"""Checks a `posebench prepare-data samples` file with numpy.

Usage: python scripts/check_samples.py FILE.npz

Loads every array, checks the documented shapes and dtypes, that the
direction vectors are unit length, and that each points from its point to
its keypoint (R x_k + t in the camera frame). Exits non-zero on a failure.
"""

import json
import sys

import numpy as np


def json_width(path: str) -> int:
    """The image width, from the manifest written beside the .npz."""
    with open(path[: -len(".npz")] + ".json") as f:
        return json.load(f)["image_width"]


def main(path: str) -> None:
    data = np.load(path)
    points = data["points"]
    m, n, _ = points.shape
    kp = data["keypoints"]
    k1 = kp.shape[1]
    side = data["rgb"].shape[-1]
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
        "rgb": ((m, 3, side, side), np.uint8),
        "crop_choose": ((m, n), np.int64),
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
    # Each point's crop cell is the cell of its pixel in the square of side
    # max(w, h) centred on the mask's box, cut into side x side cells.
    width = json_width(path)
    cells = data["crop_choose"]
    x, y, w, h = (data["crop"][:, i, None].astype(np.float64) for i in range(4))
    square = np.maximum(np.maximum(w, h), 1.0)
    u, v = data["choose"] % width, data["choose"] // width
    def cell(c, origin):
        return np.clip(np.floor((c + 0.5 - origin) * side / square), 0, side - 1)

    expected_cells = cell(v, y + h / 2 - square / 2) * side + cell(u, x + w / 2 - square / 2)
    assert np.array_equal(cells, expected_cells.astype(np.int64)), "crop_choose is not each point's crop cell"
    print(f"{path}: {m} instances x {n} points x {k1} keypoints: shapes, unit length and directions OK")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
